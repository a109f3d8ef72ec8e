"""Progress bars of the commands: the pipeline's events as tqdm bars on stderr."""

from __future__ import annotations

import sys


def progress_bar(desc: str, total: int | None = None, unit: str = "view"):
    from tqdm import tqdm

    # no monitor thread: with one running, rendering processes must be spawned rather than forked
    # (viewplan.visibility.start_method), each importing everything again
    tqdm.monitor_interval = 0
    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True, leave=False)



class Bars:
    """Pipeline progress events as tqdm bars on stderr: views rendered, then episodes trained."""

    def __init__(self, name: str):
        self.name, self.bar, self.stage = name, None, None

    def __call__(self, event: dict) -> None:
        stage = event["stage"]
        done = event.get("done", event.get("episode", 0))
        total = event.get("total") or None
        if stage != self.stage:
            self.close()
            unit = "view" if stage == "visibility" else "ep"
            desc = f"rendering {self.name}" if stage == "visibility" else "planning"
            self.bar, self.stage = progress_bar(desc, total, unit), stage
        if event.get("best_views") and (event.get("episode") or not event.get("total")):  # agents, or best
            self.bar.set_postfix(views=event["current_views"], best=event["best_views"], refresh=False)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
