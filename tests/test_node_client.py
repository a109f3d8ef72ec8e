"""The Node.js example client (examples/node) against a real server: the same plan as Python's."""

import json
import shutil
import subprocess
from pathlib import Path

import pytest
import trimesh

import viewplan_client as vcl

from .serving import InProcess

NODE_DIR = Path(__file__).resolve().parent.parent / "examples" / "node"
pytestmark = [pytest.mark.node, pytest.mark.skipif(
    not (shutil.which("node") and (NODE_DIR / "node_modules" / "@grpc" / "grpc-js").is_dir()),
    reason="needs Node.js and examples/node's packages (scripts/setup.sh --dev)")]


def test_node_client_plans_like_the_python_client(tmp_path):
    node = shutil.which("node")
    mesh = tmp_path / "ico.ply"
    trimesh.creation.icosphere(subdivisions=3).export(mesh)
    s = InProcess(tmp_path / "data", workers=1)
    try:
        args = ["--method", "alternating", "--cameras", "sphere:20", "--width", "96", "--height", "72"]
        r = subprocess.run([node, str(NODE_DIR / "client.js"), "--address", s.address, *args, str(mesh)],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        plan = json.loads(r.stdout)
        assert "JOB_STATE_SUCCEEDED" in r.stderr  # watch events arrived
        with vcl.Client(s.address) as c:
            job = c.create_job(c.upload_mesh(mesh), method="alternating", cameras="sphere:20", width=96, height=72)
            assert c.wait(job)["state"] == "succeeded"
            mine = c.result(job)
        assert plan["views"] == mine["views"] and plan["n_views"] == mine["n_views"] > 0
        bad = subprocess.run([node, str(NODE_DIR / "client.js"), "--address", s.address, "--rcc", "1.5", str(mesh)],
                             capture_output=True, text=True, timeout=60)
        assert bad.returncode == 1 and "INVALID_ARGUMENT" in bad.stderr and "rcc" in bad.stderr
    finally:
        s.stop()
