"""Learning plots of a trained agent: Fig. 7 style learning curve, Fig. 9 style returns."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..rl.planning import start_value
from ..rl.td import TD


def write_plots(agent, plan_views: list[int], folder: Path) -> list[Path]:
    """Fig. 7 style learning curve and Fig. 9 style estimated-vs-actual return along the plan."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    h = np.asarray(agent.history, dtype=float)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(h, lw=0.5, alpha=0.4, label="views per episode")
    if len(h):
        w = max(1, len(h) // 50)
        ax.plot(np.arange(w - 1, len(h)), np.convolve(h, np.ones(w) / w, mode="valid"), lw=2,
                label=f"moving average ({w})")
    ax.set(xlabel="episode", ylabel="views", title=f"{agent.name}: learning curve")
    ax.legend()
    curve = folder / f"{agent.name}_learning_curve.png"
    fig.savefig(curve, dpi=120, bbox_inches="tight")
    plt.close(fig)

    states = [tuple(sorted(plan_views[:k])) for k in range(1, len(plan_views) + 1)]
    estimated = [start_value(agent, s[0]) if len(s) == 1 else
                 (agent.v(s) if isinstance(agent, TD) else max(agent.q(s, a) for a in range(len(agent.config.lambdas))))
                 for s in states]
    actual = [-(len(plan_views) - k + 1) for k in range(1, len(plan_views) + 1)]  # terminal target -1 included
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(range(1, len(states) + 1), actual, "o-", label="actual return")
    ax.plot(range(1, len(states) + 1), estimated, "s--", label="estimated value")
    ax.set(xlabel="views chosen", ylabel="return", title=f"{agent.name}: estimated vs actual return")
    ax.legend()
    ret = folder / f"{agent.name}_returns.png"
    fig.savefig(ret, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return [curve, ret]
