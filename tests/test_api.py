"""The public API: what ``import viewplan`` shows, the documented example, and a script without a
``__main__`` guard that renders in two processes."""

import pydoc
import re
import subprocess
import sys
from dataclasses import fields
from pathlib import Path

import viewplan

ROOT = Path(__file__).resolve().parents[1]


def test_the_api_shows_itself_and_stays_light():
    for name in viewplan.__all__:
        assert getattr(viewplan, name) is not None and name in dir(viewplan)
    text = pydoc.render_doc(viewplan.JobSpec, renderer=pydoc.plaintext)
    for f in fields(viewplan.JobSpec):
        assert re.search(rf"{f.name} : default {re.escape(repr(f.default))}", text), f.name
        if f.metadata["unit"]:
            assert f"{f.name} : default {f.default!r}; unit: {f.metadata['unit']}" in text
    code = "import sys, viewplan; print([m for m in ('numba', 'scipy', 'OpenGL', 'trimesh') if m in sys.modules])"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout.strip() == "[]"


def test_the_documented_example_runs(tmp_path):
    doc = (ROOT / "docs" / "api.md").read_text()
    code = re.search(r"```python\n(.*?)```", doc, re.S).group(1)
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                       env={"VIEWPLAN_CACHE_DIR": str(tmp_path / "cache"), "PATH": "/usr/bin:/bin"})
    assert r.returncode == 0, r.stderr
    assert re.search(r"\d+ views of 60 cover", r.stdout) and "refused: rcc:" in r.stdout, r.stdout
    png, csv = tmp_path / "coverage.png", tmp_path / "waypoints.csv"
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    n_views = int(r.stdout.split()[0])
    assert len(csv.read_text().splitlines()) >= n_views + 1  # a header and a row per view at least


def test_a_script_without_a_main_guard_renders_in_two_processes(tmp_path):
    script = tmp_path / "plan_it.py"
    script.write_text("import viewplan\nfrom viewplan import mesh as vm\n"
                      f"p = viewplan.plan(vm.builtin('sphere'), cameras='sphere:60', width=64, height=48, jobs=2, "
                      f"cache_dir={str(tmp_path / 'cache')!r})\nprint('views', len(p.views))\n")
    r = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0 and r.stdout.startswith("views "), r.stderr[-2000:]
