"""Parse uploaded mesh files into the store's arrays, each in a process of its own.

Parsing takes many times a file's size in memory (trimesh's PLY reader about 18x); in a child
process that memory is returned when it ends, and the server process never holds a parsed mesh.
A child parses one mesh and exits; one more is started ahead, its imports done, so an upload
waits only for the parse.

Protocol of ``python -m viewplan_server.ingest``: one JSON line ``[SRC, DST, LABEL]`` on stdin; it
reads ``SRC`` (any format of :func:`viewplan.mesh.load`), writes its arrays to ``DST``
(:func:`viewplan_server.store.write_arrays`) and prints one JSON line:
``{"faces": F, "vertices": n, "arrays_size": bytes}`` or ``{"error": message}``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from pathlib import Path

#: Seconds a parse may take before the upload is refused (docs/benchmarks.md times a 72 MB PLY).
TIMEOUT_S = 300.0


class Parsers:
    """Child processes that parse one mesh each, one kept started ahead."""

    def __init__(self):
        self._lock = threading.Lock()
        self._spare: subprocess.Popen | None = None

    def _start(self) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", "viewplan_server.ingest"], stdin=subprocess.PIPE,
                                stdout=subprocess.PIPE, text=True)

    def parse(self, src: Path, dst: Path, label: str) -> dict:
        """Parse ``src`` into ``dst``; returns the child's JSON line as a dict (``internal`` set when
        the child died without one)."""
        with self._lock:
            spare = self._spare if self._spare is not None and self._spare.poll() is None else self._start()
            proc, self._spare = spare, self._start()
        try:
            out, _ = proc.communicate(json.dumps([str(src), str(dst), label]) + "\n", timeout=TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            return {"error": f"{label} took more than {TIMEOUT_S:g} s to parse"}
        try:
            return json.loads(out.strip().splitlines()[-1])
        except (IndexError, ValueError):
            return {"internal": f"the mesh parser exited with code {proc.returncode}"}

    def close(self) -> None:
        with self._lock:
            spare, self._spare = self._spare, None
        if spare is not None:
            spare.kill()
            spare.wait()


def main() -> int:
    import signal

    import trimesh  # noqa: F401 -- imported before the request comes, so an upload waits only for the parse

    for sig in (signal.SIGINT, signal.SIGTERM):  # the server ends its parsers itself, as its workers
        signal.signal(sig, signal.SIG_IGN)

    from viewplan import mesh as vm
    from viewplan.errors import MeshError

    from .store import write_arrays

    line = sys.stdin.readline()
    if not line:  # the server stopped before it needed this process
        return 0
    src, dst, label = json.loads(line)
    try:
        mesh = vm.load(src, name=label)
    except MeshError as exc:
        print(json.dumps({"error": str(exc).removeprefix(f"{exc.field}: ")}), flush=True)
        return 0
    size = write_arrays(mesh, Path(dst))
    print(json.dumps({"faces": mesh.n_faces, "vertices": len(mesh.vertices), "arrays_size": size}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
