"""Parse an uploaded mesh file into the store's arrays, in a process of its own.

``python -m viewplan_server.ingest SRC DST LABEL`` reads ``SRC`` (any format of
:func:`viewplan.mesh.load`), writes its arrays to ``DST`` (:func:`viewplan_server.store.write_arrays`)
and prints one JSON line: ``{"faces": F, "vertices": n, "arrays_size": bytes}`` or ``{"error": message}``.
Parsing takes many times a file's size in memory; here that memory is returned when the process
ends, and the server process never holds a parsed mesh.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

#: Seconds a parse may take before the upload is refused (a 76 MB PLY takes about 10).
TIMEOUT_S = 300.0


def parse(src: Path, dst: Path, label: str) -> dict:
    """Run the parse in a child process; returns its JSON line as a dict."""
    try:
        out = subprocess.run([sys.executable, "-m", "viewplan_server.ingest", str(src), str(dst), label],
                             capture_output=True, text=True, timeout=TIMEOUT_S, check=False)
    except subprocess.TimeoutExpired:
        return {"error": f"{label} took more than {TIMEOUT_S:g} s to parse"}
    lines = out.stdout.strip().splitlines()
    try:
        return json.loads(lines[-1])
    except (IndexError, ValueError):
        sys.stderr.write(out.stderr)
        return {"internal": f"the mesh parser exited with code {out.returncode}"}


def main(argv: list[str]) -> int:
    from viewplan import mesh as vm
    from viewplan.errors import MeshError

    from .store import write_arrays

    src, dst, label = argv
    try:
        mesh = vm.load(src, name=label)
    except MeshError as exc:
        print(json.dumps({"error": str(exc).removeprefix(f"{exc.field}: ")}))
        return 0
    size = write_arrays(mesh, Path(dst))
    print(json.dumps({"faces": mesh.n_faces, "vertices": len(mesh.vertices), "arrays_size": size}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
