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
    """Throttled progress writes that double as cancel checks."""

    def __init__(self, store: st.Store, job_id: str, episodes: int):
        self.store, self.job_id, self.episodes = store, job_id, max(episodes, 1)
        self._last = 0.0

    def report(self, progress: dict, force: bool = False) -> None:
        from viewplan.errors import Cancelled

        now = time.monotonic()
        if not force and now - self._last < 0.25:
            return
        self._last = now
        if self.store.set_progress(self.job_id, progress):
            raise Cancelled("cancelled by request")

    def views(self, done: int, total: int) -> None:
        self.report({"stage": "visibility", "fraction": done / total}, force=done == total)

    def episode(self, agent) -> None:
        self.report({"stage": "planning", "fraction": agent.episodes_done / self.episodes,
                     "episode": agent.episodes_done, "current_views": agent.history[-1],
                     "best_views": len(agent.best_views)})


def run_job(data_dir: str, job_id: str) -> None:
    """Process entry point: compute the job's visibility and plan, store the result."""
    _die_with_parent()
    from viewplan import mesh as vm
    from viewplan import planners
    from viewplan import visibility as vv
    from viewplan.coverage import Instance
    from viewplan.errors import Cancelled, InvalidInputError
    from viewplan.rl.agent import Config

    from .convert import build_cameras

    store = st.Store(data_dir)
    job = store.get_job(job_id)
    spec = job["spec"]
    episodes = spec["episodes"] if spec["episodes"] is not None else Config.episodes
    reporter = Reporter(store, job_id, episodes)
    try:
        reporter.report({"stage": "visibility", "fraction": 0.0}, force=True)
        meta = store.get_mesh(spec["mesh_id"])
        mesh = vm.load(store.mesh_path(spec["mesh_id"], meta["filename"]))
        cams = build_cameras(spec, mesh)
        vis = vv.cached(mesh, cams, vv.Settings(spec["min_pixels"]), cache_dir=store.root / "cache",
                        progress=reporter.views)
        vv.save(vis, store.visibility_path(job_id))
        inst = Instance(mesh, vis.seen())
        counts = vis.faces_per_view()
        if spec["visibility_only"]:
            result = {"visibility_only": True, "method": "", "views": [], "n_views": 0,
                      "n_candidates": vis.n_views, "coverage": 0.0, "rcc": spec["rcc"],
                      "coverable_faces": int(inst.coverable.sum()), "view_face_counts": counts.tolist()}
        else:
            reporter.report({"stage": "planning", "fraction": 0.0}, force=True)
            name, _ = planners.parse_method(spec["method"])
            options = {"episodes": episodes, "seed": spec["seed"], "callback": reporter.episode} \
                if name in planners.AGENTS else {}
            plan = planners.plan(inst, spec["method"], spec["rcc"], time_limit=spec["time_limit"],
                                 prune_views=spec["prune"], **options)
            plan.mesh_hash, plan.camera_hash = mesh.hash, cams.hash
            result = plan.to_dict()
            result["view_face_counts"] = counts[plan.views].tolist()
        store.finish(job_id, st.SUCCEEDED, result=result)
    except Cancelled:
        store.finish(job_id, st.CANCELLED, "cancelled by request")
    except InvalidInputError as exc:
        store.finish(job_id, st.FAILED, str(exc))
    except Exception as exc:  # noqa: BLE001 -- a job's failure is recorded, never lost
        store.finish(job_id, st.FAILED, f"{type(exc).__name__}: {exc}")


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
        self.store.recover()
