"""Parse uploaded mesh files into the store's arrays, each in a process of its own.

Parsing takes many times a file's size in memory (trimesh's PLY reader about 18x); in a child
process that memory is returned when it ends, and the server process never holds a parsed mesh.
The child is forked from the server's fork server (:mod:`viewplan_server.forks`), trimesh already
imported, so an upload waits only for the parse. It reads the upload (any format of
:func:`viewplan.mesh.load`), writes its arrays (:func:`viewplan_server.store.write_arrays`) and sends
back ``{"faces": F, "vertices": n, "arrays_size": bytes}`` or ``{"error": message}``.
"""

from __future__ import annotations

import os
import signal
import threading
from pathlib import Path

from . import forks

#: Seconds a parse may take before the upload is refused (docs/benchmarks.md times a 72 MB PLY).
TIMEOUT_S = 300.0


def _parse(src: str, dst: str, label: str, conn, server_pid: int) -> None:
    """Child process entry point."""
    forks.end_with(server_pid)
    for sig in forks.GROUP_SIGNALS:  # the server ends its parsers itself, as its workers
        signal.signal(sig, signal.SIG_IGN)
    from viewplan import mesh as vm
    from viewplan.errors import MeshError

    from .store import write_arrays

    try:
        mesh = vm.load(src, name=label)
    except MeshError as exc:
        conn.send({"error": str(exc).removeprefix(f"{exc.field}: ")})
        return
    size = write_arrays(mesh, Path(dst))
    conn.send({"faces": mesh.n_faces, "vertices": len(mesh.vertices), "arrays_size": size})


class Parsers:
    """Child processes that parse one mesh each."""

    def __init__(self):
        self._ctx = forks.context()
        self._lock = threading.Lock()
        self._live: set = set()

    def parse(self, src: Path, dst: Path, label: str) -> dict:
        """Parse ``src`` into ``dst``; returns the child's answer (``internal`` set when the child
        died without one)."""
        recv, send = self._ctx.Pipe(duplex=False)
        proc = self._ctx.Process(target=_parse, args=(str(src), str(dst), label, send, os.getpid()),
                                 daemon=True)
        with self._lock:
            proc.start()
            self._live.add(proc)
        send.close()
        try:
            if not recv.poll(TIMEOUT_S):
                proc.kill()
                return {"error": f"{label} took more than {TIMEOUT_S:g} s to parse"}
            return recv.recv()
        except EOFError:
            proc.join()
            return {"internal": f"the mesh parser exited with code {proc.exitcode}"}
        finally:
            recv.close()
            proc.join()
            with self._lock:
                self._live.discard(proc)

    def close(self) -> None:
        """Kill the parsers still running (uploads that outlived the server's grace)."""
        with self._lock:
            live, self._live = list(self._live), set()
        for proc in live:
            proc.kill()
            proc.join()
