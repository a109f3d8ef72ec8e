"""Persistent state: one SQLite database plus content-addressed files under the data dir.

Every state change is one transaction; files are written to a temporary name and renamed,
so a crash never leaves a half-written mesh or result behind.
"""

from __future__ import annotations

import json
import os
import sqlite3
import tempfile
import time
import uuid
from pathlib import Path

QUEUED, RUNNING, SUCCEEDED, FAILED, CANCELLED = "queued", "running", "succeeded", "failed", "cancelled"
TERMINAL = (SUCCEEDED, FAILED, CANCELLED)
MAX_ATTEMPTS = 3

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meshes (
    id TEXT PRIMARY KEY, filename TEXT NOT NULL, size INTEGER NOT NULL,
    faces INTEGER NOT NULL, vertices INTEGER NOT NULL, created REAL NOT NULL);
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY, state TEXT NOT NULL, spec TEXT NOT NULL, progress TEXT NOT NULL,
    error TEXT NOT NULL DEFAULT '', created REAL NOT NULL, updated REAL NOT NULL,
    attempts INTEGER NOT NULL DEFAULT 0, cancel INTEGER NOT NULL DEFAULT 0);
CREATE INDEX IF NOT EXISTS jobs_state ON jobs(state, created);
"""


def _interrupted(db: sqlite3.Connection, row, cause: str) -> None:
    """A running job whose run was cut short by ``cause``: a cancelled one ends cancelled, one cut
    short MAX_ATTEMPTS times fails, any other goes back to the queue. ``updated`` moves, so that
    watchers see the change."""
    now = time.time()
    if row["cancel"]:
        db.execute("UPDATE jobs SET state = ?, error = 'cancelled by request', updated = ? WHERE id = ?",
                   (CANCELLED, now, row["id"]))
    elif row["attempts"] >= MAX_ATTEMPTS:
        db.execute("UPDATE jobs SET state = ?, error = ?, updated = ? WHERE id = ?",
                   (FAILED, f"interrupted {row['attempts']} times ({cause})", now, row["id"]))
    else:
        db.execute("UPDATE jobs SET state = ?, progress = ?, error = ?, updated = ? WHERE id = ?",
                   (QUEUED, json.dumps({"stage": "queued"}), f"re-queued: {cause}", now, row["id"]))


def atomic_write(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class Store:
    """Jobs and meshes. Safe to open from several processes (WAL, short transactions)."""

    def __init__(self, data_dir):
        self.root = Path(data_dir)
        for sub in ("meshes", "results", "cache", "uploads"):
            (self.root / sub).mkdir(parents=True, exist_ok=True)
        self.db_path = self.root / "viewplan.sqlite3"
        with self._connect() as db:
            db.executescript(_SCHEMA)

    def clear_uploads(self) -> int:
        """Remove partial uploads a killed server left behind (call once at start); returns how many."""
        stale = [f for f in (self.root / "uploads").iterdir() if f.is_file()]
        for f in stale:
            f.unlink(missing_ok=True)
        return len(stale)

    def _connect(self) -> sqlite3.Connection:
        db = sqlite3.connect(self.db_path, timeout=30, isolation_level=None)
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("PRAGMA synchronous=FULL")
        db.row_factory = sqlite3.Row
        return _Closing(db)

    # -- meshes
    def mesh_path(self, mesh_id: str, filename: str) -> Path:
        return self.root / "meshes" / f"{mesh_id}{Path(filename).suffix.lower()}"

    def get_mesh(self, mesh_id: str) -> dict | None:
        with self._connect() as db:
            row = db.execute("SELECT * FROM meshes WHERE id = ?", (mesh_id,)).fetchone()
        return dict(row) if row else None

    def add_mesh(self, mesh_id: str, filename: str, size: int, faces: int, vertices: int) -> None:
        with self._connect() as db:
            db.execute("INSERT OR IGNORE INTO meshes VALUES (?, ?, ?, ?, ?, ?)",
                       (mesh_id, filename, size, faces, vertices, time.time()))

    # -- jobs
    def create_job(self, spec: dict, max_queued: int) -> dict | None:
        """Insert a queued job; None when the queue already holds ``max_queued`` jobs."""
        now = time.time()
        job_id = uuid.uuid4().hex
        with self._connect() as db:
            db.execute("BEGIN IMMEDIATE")
            (queued,) = db.execute("SELECT COUNT(*) FROM jobs WHERE state = ?", (QUEUED,)).fetchone()
            if queued >= max_queued:
                db.execute("ROLLBACK")
                return None
            db.execute("INSERT INTO jobs (id, state, spec, progress, created, updated) VALUES (?, ?, ?, ?, ?, ?)",
                       (job_id, QUEUED, json.dumps(spec), json.dumps({"stage": "queued"}), now, now))
            db.execute("COMMIT")
        return self.get_job(job_id)

    def get_job(self, job_id: str) -> dict | None:
        with self._connect() as db:
            row = db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return _job(row) if row else None

    def list_jobs(self, after: tuple | None = None, limit: int = -1) -> list[dict]:
        """Jobs oldest first; ``after`` = (created, id) of the last job of the previous page."""
        return [_job(r) for r in self._page("jobs", after, limit)]

    def _page(self, table: str, after: tuple | None, limit: int) -> list:
        """Rows of ``table`` ordered by (created, id), after the key ``after``."""
        where, args = ("WHERE (created, id) > (?, ?) ", after) if after is not None else ("", ())
        with self._connect() as db:
            return db.execute(f"SELECT * FROM {table} {where}ORDER BY created, id LIMIT ?", (*args, limit)).fetchall()

    def delete_job(self, job_id: str) -> bool:
        """Remove a finished job and its files; False when it is queued or running (or unknown)."""
        with self._connect() as db:
            db.execute("BEGIN IMMEDIATE")
            cur = db.execute(f"DELETE FROM jobs WHERE id = ? AND state IN ({', '.join('?' * len(TERMINAL))})",
                             (job_id, *TERMINAL))
            db.execute("COMMIT")
        if cur.rowcount:
            self.checkpoint_path(job_id).unlink(missing_ok=True)
            self.result_path(job_id).unlink(missing_ok=True)
            self.visibility_path(job_id).unlink(missing_ok=True)
        return bool(cur.rowcount)

    def list_meshes(self, after: tuple | None = None, limit: int = -1) -> list[dict]:
        return [dict(r) for r in self._page("meshes", after, limit)]

    def delete_mesh(self, mesh_id: str) -> str:
        """``deleted`` | ``missing`` | ``in use`` (a queued or running job names it)."""
        with self._connect() as db:
            db.execute("BEGIN IMMEDIATE")
            row = db.execute("SELECT filename FROM meshes WHERE id = ?", (mesh_id,)).fetchone()
            if row is None:
                db.execute("ROLLBACK")
                return "missing"
            (busy,) = db.execute("SELECT COUNT(*) FROM jobs WHERE state IN (?, ?) AND "
                                 "json_extract(spec, '$.mesh_id') = ?", (QUEUED, RUNNING, mesh_id)).fetchone()
            if busy:
                db.execute("ROLLBACK")
                return "in use"
            db.execute("DELETE FROM meshes WHERE id = ?", (mesh_id,))
            db.execute("COMMIT")
        self.mesh_path(mesh_id, row["filename"]).unlink(missing_ok=True)
        return "deleted"

    def claim_next(self) -> dict | None:
        """Move the oldest queued job to running (one transaction) and return it."""
        with self._connect() as db:
            db.execute("BEGIN IMMEDIATE")
            row = db.execute("SELECT * FROM jobs WHERE state = ? ORDER BY created LIMIT 1", (QUEUED,)).fetchone()
            if row is None:
                db.execute("ROLLBACK")
                return None
            db.execute("UPDATE jobs SET state = ?, attempts = attempts + 1, updated = ? WHERE id = ?",
                       (RUNNING, time.time(), row["id"]))
            db.execute("COMMIT")
        return self.get_job(row["id"])

    def set_progress(self, job_id: str, progress: dict) -> bool:
        """Record progress; returns True when a cancel was requested."""
        with self._connect() as db:
            db.execute("UPDATE jobs SET progress = ?, updated = ? WHERE id = ? AND state = ?",
                       (json.dumps(progress), time.time(), job_id, RUNNING))
            row = db.execute("SELECT cancel FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return bool(row and row["cancel"])

    def finish(self, job_id: str, state: str, error: str = "", result: dict | None = None) -> None:
        """End a running job; the result file is in place before the state says so, and the
        training checkpoint is gone after."""
        if result is not None:
            atomic_write(self.result_path(job_id), json.dumps(result).encode())
        progress = None
        if state == SUCCEEDED:  # the last event carries the final figures
            job = self.get_job(job_id)
            progress = {**(job["progress"] if job else {}), "stage": "done", "fraction": 1.0}
            if result is not None and not result.get("visibility_only"):
                progress.update(current_views=result.get("n_views", 0), best_views=result.get("n_views", 0))
                if result.get("episodes") is not None:
                    progress["episode"] = result["episodes"]
        with self._connect() as db:
            if progress is None:
                db.execute("UPDATE jobs SET state = ?, error = ?, updated = ? WHERE id = ? AND state IN (?, ?)",
                           (state, error, time.time(), job_id, RUNNING, QUEUED))
            else:
                db.execute("UPDATE jobs SET state = ?, error = ?, progress = ?, updated = ? "
                           "WHERE id = ? AND state IN (?, ?)",
                           (state, error, json.dumps(progress), time.time(), job_id, RUNNING, QUEUED))
        self.checkpoint_path(job_id).unlink(missing_ok=True)

    def request_cancel(self, job_id: str) -> dict | None:
        """Queued jobs are cancelled at once; running ones are flagged and stop at their next check."""
        with self._connect() as db:
            db.execute("BEGIN IMMEDIATE")
            db.execute("UPDATE jobs SET cancel = 1, updated = ? WHERE id = ?", (time.time(), job_id))
            db.execute("UPDATE jobs SET state = ?, error = 'cancelled by request', updated = ? "
                       "WHERE id = ? AND state = ?", (CANCELLED, time.time(), job_id, QUEUED))
            db.execute("COMMIT")
        return self.get_job(job_id)

    def requeue(self, job_id: str, cause: str) -> None:
        """A running job whose worker was lost (``cause``) ends or goes back to the queue, as after
        a crash (:meth:`recover`): the attempt counts."""
        with self._connect() as db:
            db.execute("BEGIN IMMEDIATE")
            row = db.execute("SELECT id, attempts, cancel FROM jobs WHERE id = ? AND state = ?",
                             (job_id, RUNNING)).fetchone()
            if row is not None:
                _interrupted(db, row, cause)
            db.execute("COMMIT")

    def recover(self, graceful: bool = False) -> list[str]:
        """Running jobs go back to the queue. After a crash an attempt counts, and a job fails after
        MAX_ATTEMPTS; a graceful stop (SIGTERM) does not count it."""
        notes = []
        with self._connect() as db:
            db.execute("BEGIN IMMEDIATE")
            for row in db.execute("SELECT id, attempts, cancel FROM jobs WHERE state = ?", (RUNNING,)).fetchall():
                if graceful and not row["cancel"]:
                    db.execute("UPDATE jobs SET state = ?, progress = ?, attempts = MAX(attempts - 1, 0), error = ? "
                               "WHERE id = ?", (QUEUED, json.dumps({"stage": "queued"}),
                                                "re-queued: the server restarted", row["id"]))
                else:
                    _interrupted(db, row, "the server stopped while this job ran")
                notes.append(row["id"])
            db.execute("COMMIT")
        return notes

    def result_path(self, job_id: str) -> Path:
        return self.root / "results" / f"{job_id}.json"

    def checkpoint_path(self, job_id: str) -> Path:
        """Where a training job keeps its latest model, so a re-queued run resumes (not from episode 0)."""
        return self.root / "results" / f"{job_id}.ckpt.npz"

    def visibility_path(self, job_id: str) -> Path:
        return self.root / "results" / f"{job_id}.npz"

    def result(self, job_id: str) -> dict:
        return json.loads(self.result_path(job_id).read_text())


def _job(row) -> dict:
    d = dict(row)
    d["spec"], d["progress"] = json.loads(d["spec"]), json.loads(d["progress"])
    d["cancel"] = bool(d["cancel"])
    return d


class _Closing:
    """sqlite3.Connection as a context manager that also closes (the stdlib one only commits)."""

    def __init__(self, db: sqlite3.Connection):
        self._db = db

    def __enter__(self) -> sqlite3.Connection:
        return self._db

    def __exit__(self, *exc) -> None:
        self._db.close()
