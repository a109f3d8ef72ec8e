"""Job execution: each job runs in its own spawned process (its own GL context); a manager
thread in the server hands queued jobs to at most N such processes and enforces cancels."""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import signal
import threading
import time

from . import store as st

CANCEL_GRACE_S = 2.0


def _die_with_parent() -> None:
    """Linux: get SIGKILL when the server dies, so a kill -9 leaves no orphan writing results."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:
        pass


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


def run_job(data_dir: str, job_id: str) -> None:
    """Process entry point: run the job's spec through the pipeline, store the result."""
    _die_with_parent()
    from viewplan import pipeline
    from viewplan import visibility as vv
    from viewplan.errors import Cancelled, InvalidInputError

    from .convert import StoredJob

    store = st.Store(data_dir)
    job = StoredJob.from_dict(store.get_job(job_id)["spec"])
    reporter = Reporter(lambda progress: store.set_progress(job_id, progress))
    try:
        from viewplan import mesh as vm

        meta = store.get_mesh(job.mesh_id)
        mesh = vm.load(store.mesh_path(job.mesh_id, meta["filename"]), name=meta["filename"])
        spec = job.spec.replace(mesh=mesh, cache_dir=str(store.root / "cache"))
        result = pipeline.run(spec, reporter, checkpoint=store.checkpoint_path(job_id))
        vv.save(result.visibility, store.visibility_path(job_id))
        store.finish(job_id, st.SUCCEEDED, result=result.to_dict())
    except Cancelled:
        store.finish(job_id, st.CANCELLED, "cancelled by request")
    except InvalidInputError as exc:
        store.finish(job_id, st.FAILED, str(exc))
    except Exception:  # noqa: BLE001 -- a job's failure is recorded, never lost; details stay in the log
        import traceback

        traceback.print_exc()
        store.finish(job_id, st.FAILED, "internal error while running the job (see the server log)")


class Manager(threading.Thread):
    """Starts queued jobs in worker processes, at most ``workers`` at a time."""

    def __init__(self, store: st.Store, workers: int):
        super().__init__(daemon=True, name="job-manager")
        self.store, self.workers = store, workers
        self._ctx = mp.get_context("spawn")
        self._running: dict[str, tuple[mp.Process, float | None]] = {}
        self._halt = threading.Event()
        self.wake = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            self._reap()
            while len(self._running) < self.workers:
                job = self.store.claim_next()
                if job is None:
                    break
                proc = self._ctx.Process(target=run_job, args=(str(self.store.root), job["id"]), daemon=True)
                proc.start()
                self._running[job["id"]] = (proc, None)
            self.wake.wait(0.2)
            self.wake.clear()

    def _reap(self) -> None:
        for job_id, (proc, cancel_seen) in list(self._running.items()):
            if not proc.is_alive():
                proc.join()
                del self._running[job_id]
                job = self.store.get_job(job_id)
                if job and job["state"] == st.RUNNING:  # died without recording an outcome
                    self.store.finish(job_id, st.FAILED, f"worker process exited with code {proc.exitcode}")
                continue
            job = self.store.get_job(job_id)
            if job and job["cancel"]:
                if cancel_seen is None:
                    self._running[job_id] = (proc, time.monotonic())
                elif time.monotonic() - cancel_seen > CANCEL_GRACE_S:  # e.g. inside a MILP solve
                    proc.kill()
                    proc.join()
                    del self._running[job_id]
                    self.store.finish(job_id, st.CANCELLED, "cancelled by request")

    def stop(self) -> None:
        """Stop starting jobs, kill running ones and put them back in the queue."""
        self._halt.set()
        self.wake.set()
        self.join(timeout=5)
        for proc, _ in self._running.values():
            proc.kill()
            proc.join()
        self._running.clear()
        self.store.recover(graceful=True)
