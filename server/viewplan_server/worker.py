"""Job execution: each job runs in its own process (its own GL context), forked from the server's
fork server (:mod:`viewplan_server.forks`); a manager thread in the server hands queued jobs to at
most N such processes and enforces cancels."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import threading
import time

from . import forks
from . import store as st

CANCEL_GRACE_S = 2.0


class Reporter:
    """Pipeline progress events as throttled writes to ``sink(progress) -> cancel requested``
    (the store here, the job board on Ray); each write doubles as a cancel check."""

    def __init__(self, sink):
        self.sink = sink
        self._last = 0.0

    def __call__(self, event: dict) -> None:
        from viewplan.errors import Cancelled

        total = max(event.get("total") or 0, 1)
        if event["stage"] == "visibility":
            progress, force = {"stage": "visibility", "fraction": event["done"] / total}, event["done"] in (0, total)
        else:
            progress = {"stage": "planning", "fraction": event["episode"] / total, "episode": event["episode"],
                        "current_views": event["current_views"], "best_views": event["best_views"]}
            force = event["episode"] == 0
        now = time.monotonic()
        if not force and now - self._last < 0.25:
            return
        self._last = now
        if self.sink(progress):
            raise Cancelled("cancelled by request")


def finite_result(result: dict) -> dict:
    """``result`` unchanged when it holds only finite numbers and at least one view; otherwise an
    :class:`InvalidInputError` (an input so extreme that the computation overflowed)."""
    from viewplan.errors import InvalidInputError

    try:
        json.dumps(result, allow_nan=False)
    except ValueError:
        raise InvalidInputError("the plan has non-finite numbers (inputs too large or too small for the "
                                "computation: camera positions, tour_start, limits)", "spec") from None
    if not result.get("visibility_only") and not result.get("views"):
        raise InvalidInputError("the plan selected no view: no candidate sees the mesh under the spec's limits",
                                "spec")
    return result


def run_job(data_dir: str, job_id: str, server_pid: int) -> None:
    """Process entry point: run the job's spec through the pipeline, store the result."""
    forks.end_with(server_pid)
    for sig in forks.GROUP_SIGNALS:  # blocked in the fork server; ignored, they stay so in every thread
        signal.signal(sig, signal.SIG_IGN)
    from viewplan import pipeline
    from viewplan import visibility as vv
    from viewplan.errors import Cancelled, InvalidInputError

    from .convert import StoredJob

    store = st.Store(data_dir)
    job = StoredJob.from_dict(store.get_job(job_id)["spec"])
    reporter = Reporter(lambda progress: store.set_progress(job_id, progress))
    try:
        mesh = store.load_mesh(job.mesh_id)
        spec = job.spec.replace(mesh=mesh, cache_dir=str(store.root / "cache"))
        result = pipeline.run(spec, reporter, checkpoint=store.checkpoint_path(job_id))
        record = finite_result(result.to_dict())
        vv.save(result.visibility, store.visibility_path(job_id))
        store.finish(job_id, st.SUCCEEDED, result=record)
    except Cancelled:
        store.finish(job_id, st.CANCELLED, "cancelled by request")
    except InvalidInputError as exc:
        store.finish(job_id, st.FAILED, str(exc))
    except Exception:  # noqa: BLE001 -- a job's failure is recorded, never lost; details stay in the log
        import traceback

        traceback.print_exc()
        store.finish(job_id, st.FAILED, "internal error while running the job (see the server log)")


class Manager(threading.Thread):
    """Starts queued jobs in worker processes, at most ``workers`` at a time; a job running longer
    than ``max_job_seconds`` (rendering included) is stopped and fails."""

    def __init__(self, store: st.Store, workers: int, max_job_seconds: float = float("inf")):
        super().__init__(daemon=True, name="job-manager")
        self.store, self.workers, self.max_job_seconds = store, workers, max_job_seconds
        self._ctx = forks.context()
        self._running: dict[str, tuple[mp.Process, float, float | None]] = {}  # process, start, cancel seen
        self._halt = threading.Event()
        self.wake = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            self._reap()
            while len(self._running) < self.workers and not self._halt.is_set():
                job = self.store.claim_next()
                if job is None:
                    break
                proc = self._ctx.Process(target=run_job, args=(str(self.store.root), job["id"], os.getpid()),
                                         daemon=True)
                proc.start()
                self._running[job["id"]] = (proc, time.monotonic(), None)
            self.wake.wait(0.2)
            self.wake.clear()

    def _reap(self) -> None:
        for job_id, (proc, started, cancel_seen) in list(self._running.items()):
            if not proc.is_alive():
                proc.join()
                del self._running[job_id]
                job = self.store.status(job_id)
                if job and job["state"] == st.RUNNING and not self._halt.is_set():  # died without an outcome
                    self.store.finish(job_id, st.FAILED, f"worker process exited with code {proc.exitcode}")
                continue
            if time.monotonic() - started > self.max_job_seconds:
                self._end(job_id, st.FAILED, f"stopped after {self.max_job_seconds:g} s, this server's limit per "
                          "job (rendering and planning); ask for fewer cameras, smaller images or a shorter "
                          "time_limit")
                continue
            job = self.store.status(job_id)
            if job and job["cancel"]:
                if cancel_seen is None:
                    self._running[job_id] = (proc, started, time.monotonic())
                elif time.monotonic() - cancel_seen > CANCEL_GRACE_S:  # e.g. inside a MILP solve
                    self._end(job_id, st.CANCELLED, "cancelled by request")

    def _end(self, job_id: str, state: str, error: str) -> None:
        proc = self._running.pop(job_id)[0]
        proc.kill()
        proc.join()
        self.store.finish(job_id, state, error)

    def stop(self) -> None:
        """Stop starting jobs, kill running ones and put them back in the queue."""
        self._halt.set()
        self.wake.set()
        self.join(timeout=5)
        for proc, _, _ in self._running.values():
            proc.kill()
            proc.join()
        self._running.clear()
        self.store.requeue_running(graceful=True)
