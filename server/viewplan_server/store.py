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

import numpy as np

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
#: Columns added since the first schema (name, declaration); :class:`Store` adds what a data dir lacks.
#: Replies are served from the small ``summary_pb`` (the spec without its camera list) and the
#: ``spec_pb`` bytes, never by re-reading the JSON spec, which only a worker parses.
_ADDED = {"meshes": (("arrays_size", "INTEGER NOT NULL DEFAULT 0"),),
          "jobs": (("mesh_id", "TEXT NOT NULL DEFAULT ''"), ("n_cameras", "INTEGER NOT NULL DEFAULT 0"),
                   ("spec_pb", "BLOB"), ("summary_pb", "BLOB"))}
#: What a reply needs of a job: everything but the JSON spec.
_REPLY = "id, state, progress, error, created, updated, attempts, cancel, mesh_id, n_cameras"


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
            for table, columns in _ADDED.items():
                have = {r["name"] for r in db.execute(f"PRAGMA table_info({table})")}
                for name, decl in columns:
                    if name not in have:
                        db.execute(f"ALTER TABLE {table} ADD COLUMN {name} {decl}")
                        if name == "mesh_id":
                            db.execute("UPDATE jobs SET mesh_id = json_extract(spec, '$.mesh_id')")
            db.execute("CREATE INDEX IF NOT EXISTS jobs_mesh ON jobs(mesh_id, state)")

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

    def arrays_path(self, mesh_id: str) -> Path:
        """The mesh as parsed once at upload: ``vertices`` and ``faces`` arrays (:func:`write_arrays`)."""
        return self.root / "meshes" / f"{mesh_id}.arrays.npz"

    def get_mesh(self, mesh_id: str) -> dict | None:
        with self._connect() as db:
            row = db.execute("SELECT * FROM meshes WHERE id = ?", (mesh_id,)).fetchone()
        return dict(row) if row else None

    def stored_bytes(self) -> int:
        """Bytes the stored meshes hold on disk: uploaded files and their arrays."""
        with self._connect() as db:
            return _stored_bytes(db)

    def add_mesh(self, mesh_id: str, filename: str, size: int, faces: int, vertices: int, arrays_size: int,
                 max_bytes: int | None = None) -> bool:
        """Record a mesh whose files are in place; False (nothing recorded) when it would take the
        stored meshes past ``max_bytes``. Re-adding a stored id is a no-op (True)."""
        with self._connect() as db:
            db.execute("BEGIN IMMEDIATE")
            if max_bytes is not None and db.execute("SELECT 1 FROM meshes WHERE id = ?", (mesh_id,)).fetchone() \
                    is None:
                if _stored_bytes(db) + size + arrays_size > max_bytes:
                    db.execute("ROLLBACK")
                    return False
            db.execute("INSERT OR IGNORE INTO meshes (id, filename, size, faces, vertices, created, arrays_size) "
                       "VALUES (?, ?, ?, ?, ?, ?, ?)", (mesh_id, filename, size, faces, vertices, time.time(),
                                                        arrays_size))
            db.execute("COMMIT")
        return True

    def load_mesh(self, mesh_id: str):
        """The stored mesh as a :class:`viewplan.mesh.Mesh` (from its arrays; a mesh stored before
        arrays were kept is parsed from its file once and its arrays written). Call it in a worker."""
        from viewplan import mesh as vm

        meta = self.get_mesh(mesh_id)
        if meta is None:
            raise vm.MeshError("the mesh was deleted", "spec.mesh_id")
        path = self.arrays_path(mesh_id)
        if not path.exists():
            mesh = vm.load(self.mesh_path(mesh_id, meta["filename"]), name=meta["filename"])
            write_arrays(mesh, path)
            return mesh
        with np.load(path) as z:
            return vm.from_arrays(z["vertices"], z["faces"], name=Path(meta["filename"]).stem,
                                  source=meta["filename"])

    # -- jobs
    def create_job(self, spec: dict, replies: tuple[bytes, bytes, int], max_queued: int) -> str | dict:
        """Insert a queued job for ``spec["mesh_id"]`` in one transaction with the checks that the mesh
        is stored and the queue holds fewer than ``max_queued`` jobs.

        ``replies`` is (``spec_pb``, ``summary_pb``, ``n_cameras``): the spec as a reply carries it,
        in full and without its camera list. Returns the job, or ``"no mesh"`` | ``"queue full"``.
        """
        now = time.time()
        job_id = uuid.uuid4().hex
        spec_pb, summary_pb, n_cameras = replies
        with self._connect() as db:
            db.execute("BEGIN IMMEDIATE")
            if db.execute("SELECT 1 FROM meshes WHERE id = ?", (spec["mesh_id"],)).fetchone() is None:
                db.execute("ROLLBACK")
                return "no mesh"
            (queued,) = db.execute("SELECT COUNT(*) FROM jobs WHERE state = ?", (QUEUED,)).fetchone()
            if queued >= max_queued:
                db.execute("ROLLBACK")
                return "queue full"
            db.execute("INSERT INTO jobs (id, state, spec, progress, created, updated, mesh_id, n_cameras, spec_pb, "
                       "summary_pb) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                       (job_id, QUEUED, json.dumps(spec), json.dumps({"stage": "queued"}), now, now,
                        spec["mesh_id"], n_cameras, spec_pb, summary_pb))
            db.execute("COMMIT")
        return self.reply_row(job_id)

    def get_job(self, job_id: str) -> dict | None:
        """The whole job, its JSON ``spec`` parsed (what a worker runs)."""
        with self._connect() as db:
            row = db.execute("SELECT * FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return _job(row) if row else None

    def status(self, job_id: str) -> dict | None:
        """A job's ``state``, ``cancel`` flag, ``progress`` and ``updated`` time: what the job runners poll."""
        with self._connect() as db:
            row = db.execute("SELECT id, state, cancel, progress, updated FROM jobs WHERE id = ?", (job_id,)).fetchone()
        return None if row is None else {**dict(row), "cancel": bool(row["cancel"]),
                                         "progress": json.loads(row["progress"])}

    def reply_row(self, job_id: str, summary: bool = False) -> dict | None:
        """What a reply needs of a job: its state columns and ``spec_pb`` (``summary_pb`` for a summary)."""
        with self._connect() as db:
            row = db.execute(f"SELECT {_REPLY}, {'summary_pb' if summary else 'spec_pb'} AS spec_pb FROM jobs "
                             "WHERE id = ?", (job_id,)).fetchone()
        return _job(row) if row else None

    def summaries(self, job_ids) -> dict[str, dict]:
        """Job id -> its summary row (as :meth:`reply_row` with ``summary``), for the ids still stored."""
        ids = list(job_ids)
        if not ids:
            return {}
        with self._connect() as db:
            rows = db.execute(f"SELECT {_REPLY}, summary_pb AS spec_pb FROM jobs WHERE id IN "
                              f"({', '.join('?' * len(ids))})", ids).fetchall()
        return {r["id"]: _job(r) for r in rows}

    def without_replies(self) -> list[tuple[str, dict]]:
        """(id, spec) of jobs stored before replies were kept (see :meth:`set_replies`)."""
        with self._connect() as db:
            rows = db.execute("SELECT id, spec FROM jobs WHERE spec_pb IS NULL").fetchall()
        return [(r["id"], json.loads(r["spec"])) for r in rows]

    def set_replies(self, job_id: str, replies: tuple[bytes, bytes, int]) -> None:
        with self._connect() as db:
            db.execute("UPDATE jobs SET spec_pb = ?, summary_pb = ?, n_cameras = ? WHERE id = ?", (*replies, job_id))

    def list_jobs(self, after: tuple | None = None, limit: int = -1) -> list[dict]:
        """Job summaries oldest first; ``after`` = (created, id) of the last job of the previous page."""
        return [_job(r) for r in self._page("jobs", after, limit, f"{_REPLY}, summary_pb AS spec_pb")]

    def _page(self, table: str, after: tuple | None, limit: int, columns: str = "*") -> list:
        """Rows of ``table`` ordered by (created, id), after the key ``after``."""
        where, args = ("WHERE (created, id) > (?, ?) ", after) if after is not None else ("", ())
        with self._connect() as db:
            return db.execute(f"SELECT {columns} FROM {table} {where}ORDER BY created, id LIMIT ?",
                              (*args, limit)).fetchall()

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
            (busy,) = db.execute("SELECT COUNT(*) FROM jobs WHERE mesh_id = ? AND state IN (?, ?)",
                                 (mesh_id, QUEUED, RUNNING)).fetchone()
            if busy:
                db.execute("ROLLBACK")
                return "in use"
            db.execute("DELETE FROM meshes WHERE id = ?", (mesh_id,))
            db.execute("COMMIT")
        self.mesh_path(mesh_id, row["filename"]).unlink(missing_ok=True)
        self.arrays_path(mesh_id).unlink(missing_ok=True)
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
            job = self.status(job_id)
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
        return self.reply_row(job_id)

    def requeue(self, job_id: str, cause: str) -> None:
        """A running job whose worker was lost (``cause``) ends or goes back to the queue, as after
        a crash (:meth:`requeue_running`): the attempt counts."""
        with self._connect() as db:
            db.execute("BEGIN IMMEDIATE")
            row = db.execute("SELECT id, attempts, cancel FROM jobs WHERE id = ? AND state = ?",
                             (job_id, RUNNING)).fetchone()
            if row is not None:
                _interrupted(db, row, cause)
            db.execute("COMMIT")

    def requeue_running(self, graceful: bool = False) -> list[str]:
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


def _stored_bytes(db: sqlite3.Connection) -> int:
    (total,) = db.execute("SELECT COALESCE(SUM(size + arrays_size), 0) FROM meshes").fetchone()
    return int(total)


def write_arrays(mesh, path: Path) -> int:
    """Write a mesh's vertex and face arrays (faces as int32 where they fit); returns the bytes written."""
    import io

    faces = mesh.faces.astype(np.int32) if len(mesh.vertices) < 2**31 else mesh.faces
    buf = io.BytesIO()
    np.savez(buf, vertices=mesh.vertices, faces=faces)
    atomic_write(path, buf.getvalue())
    return buf.tell()


def _job(row) -> dict:
    d = dict(row)
    d["progress"] = json.loads(d["progress"])
    if "spec" in d:
        d["spec"] = json.loads(d["spec"])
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
