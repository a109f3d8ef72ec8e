"""``viewplan serve --ray ADDRESS``: jobs run as Ray tasks instead of local worker processes. The
server finds :class:`RayManager` through the entry point group ``viewplan_server.managers``.

The job state stays in this server's SQLite database; a task gets the spec and the mesh, reports
progress to a small board actor (whose answer carries the cancel flag, as the store's does for a
local worker) and returns the result, which the server stores. Nodes need no shared file system.
A task whose worker or node is lost is re-queued; the attempt counts, so a job that keeps killing
its worker fails after ``store.MAX_ATTEMPTS``.
"""

from __future__ import annotations

import threading
import time

from viewplan_server import store as st
from viewplan_server.worker import CANCEL_GRACE_S, Reporter


class Board:
    """Latest progress per job (drained by the server) and the jobs asked to stop."""

    def __init__(self):
        self.progress, self.cancelled = {}, set()

    def report(self, job_id: str, progress: dict) -> bool:
        self.progress[job_id] = progress
        return job_id in self.cancelled

    def cancel(self, job_id: str) -> None:
        self.cancelled.add(job_id)

    def take(self) -> dict:
        progress, self.progress = self.progress, {}
        return progress


def run_job(board, job_id: str, spec) -> tuple:
    """Ray task: ``(state, error, result dict, visibility)`` of one job; lost workers raise in the server."""
    import ray

    from viewplan import pipeline
    from viewplan.errors import Cancelled, InvalidInputError

    reporter = Reporter(lambda progress: ray.get(board.report.remote(job_id, progress)))
    try:
        result = pipeline.run(spec, reporter)
    except Cancelled:
        return st.CANCELLED, "cancelled by request", None, None
    except InvalidInputError as exc:
        return st.FAILED, str(exc), None, None
    return st.SUCCEEDED, "", result.to_dict(), result.visibility


class RayManager(threading.Thread):
    """Starts queued jobs as Ray tasks, at most ``workers`` at a time (the Manager's interface)."""

    def __init__(self, store: st.Store, address: str, workers: int):
        super().__init__(daemon=True, name="ray-job-manager")
        from . import RayExecutor

        RayExecutor(address)  # joins the cluster, or fails fast with an error naming ``ray``
        import ray

        self.store, self.workers, self._ray = store, workers, ray
        self._board = ray.remote(num_cpus=0)(Board).remote()
        self._task = ray.remote(num_cpus=1, max_retries=0)(run_job)
        self._running: dict[str, tuple[object, float | None]] = {}
        self._halt = threading.Event()
        self.wake = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            try:
                self._step()
            except Exception:  # noqa: BLE001 -- a hiccup of the cluster must not stop the manager
                import traceback

                traceback.print_exc()
            self.wake.wait(0.2)
            self.wake.clear()

    def _step(self) -> None:
        ray = self._ray
        for job_id, progress in ray.get(self._board.take.remote()).items():
            if job_id in self._running:
                self.store.set_progress(job_id, progress)
        if self._running:
            refs = {ref: job_id for job_id, (ref, _) in self._running.items()}
            done, _ = ray.wait(list(refs), num_returns=len(refs), timeout=0)
            for ref in done:
                self._collect(refs[ref], ref)
        self._cancels()
        while len(self._running) < self.workers:
            job = self.store.claim_next()
            if job is None:
                break
            self._submit(job)

    def _submit(self, job: dict) -> None:
        from viewplan.errors import InvalidInputError
        from viewplan_server.convert import StoredJob

        stored = StoredJob.from_dict(job["spec"])
        try:
            mesh = self.store.load_mesh(stored.mesh_id)
        except InvalidInputError as exc:
            self.store.finish(job["id"], st.FAILED, str(exc))
            return
        ref = self._task.remote(self._board, job["id"], stored.spec.replace(mesh=mesh))
        self._running[job["id"]] = (ref, None)

    def _collect(self, job_id: str, ref) -> None:
        from viewplan import visibility as vv

        ray = self._ray
        del self._running[job_id]
        try:
            state, error, result, vis = ray.get(ref)
        except ray.exceptions.TaskCancelledError:
            self.store.finish(job_id, st.CANCELLED, "cancelled by request")
            return
        except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                ray.exceptions.ObjectLostError, ray.exceptions.LocalRayletDiedError):
            self.store.requeue(job_id, "its Ray worker or node was lost")
            return
        except ray.exceptions.RayTaskError:
            import traceback

            traceback.print_exc()
            self.store.finish(job_id, st.FAILED, "internal error while running the job (see the server log)")
            return
        if vis is not None:
            vv.save(vis, self.store.visibility_path(job_id))
        self.store.finish(job_id, state, error, result=result)

    def _cancels(self) -> None:
        for job_id, (ref, cancel_seen) in list(self._running.items()):
            job = self.store.status(job_id)
            if not (job and job["cancel"]):
                continue
            if cancel_seen is None:
                self._board.cancel.remote(job_id)  # the task stops at its next progress report
                self._running[job_id] = (ref, time.monotonic())
            elif time.monotonic() - cancel_seen > CANCEL_GRACE_S:  # e.g. inside a MILP solve
                self._ray.cancel(ref, force=True)

    def stop(self) -> None:
        """Stop starting jobs, cancel the running tasks and put their jobs back in the queue."""
        self._halt.set()
        self.wake.set()
        self.join(timeout=5)
        for ref, _ in self._running.values():
            self._ray.cancel(ref, force=True)
        self._running.clear()
        self.store.requeue_running(graceful=True)
