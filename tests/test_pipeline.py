"""The one pipeline: defaults agree everywhere, no import cycles, immutable inputs, run() end to end."""

import ast
import re
import subprocess
import sys
from contextlib import nullcontext
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

import viewplan
from viewplan import cameras as vc
from viewplan import mesh as vm
from viewplan import methods, pipeline
from viewplan import visibility as vv
from viewplan.cli import build_parser, flag
from viewplan.coverage import Instance
from viewplan.errors import Cancelled, InvalidInputError
from viewplan.spec import JobSpec, defaults

ROOT = Path(__file__).resolve().parent.parent
PROTO = ROOT / "proto" / "viewplan" / "v1" / "viewplan.proto"


def proto_defaults() -> dict:
    """Field name -> the default its proto comment documents ('unset' -> None)."""
    out = {}
    for line in PROTO.read_text().splitlines():
        m = re.match(r"\s*(?:optional\s+)?\w+\s+(\w+)\s*=\s*\d+;\s*//.*?default: ([^;(]+)", line)
        if m:
            value = m.group(2).strip()
            out[m.group(1)] = None if value.startswith("unset") else json_value(value)
    return out


def json_value(text: str):
    import json

    return json.loads(text.replace("generator ", "").strip())


def test_proto_documents_the_spec_defaults():
    spec, doc = defaults(), proto_defaults()
    shared = set(doc) & set(spec)
    assert {"width", "height", "yfov_deg", "rcc", "seed", "episodes", "min_pixels", "time_limit", "visibility",
            "max_range", "max_incidence_deg", "min_resolution", "method", "start", "prune", "cameras",
            "visibility_only"} <= shared
    assert {k: doc[k] for k in shared} == {k: spec[k] for k in shared}


def test_cli_flags_take_the_spec_defaults():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command").choices
    args = sub["plan"].parse_args(["mesh.ply"])
    for f in fields(JobSpec):
        if hasattr(args, f.name) and f.name != "mesh":
            assert getattr(args, f.name) == f.default, f.name
    assert flag("yfov_deg") == "--yfov" and flag("max_incidence_deg") == "--max-incidence"
    assert sub["train"].parse_args(["m.ply", "--out", "x"]).method == "td"  # the one documented override


def test_the_library_functions_take_the_spec_defaults():
    import inspect

    spec = defaults()
    plan = inspect.signature(methods.plan).parameters
    assert (plan["rcc"].default, plan["time_limit"].default, plan["beam_width"].default, plan["method"].default,
            plan["views_per_face"].default, plan["prune_views"].default) == \
        (spec["rcc"], spec["time_limit"], spec["beam_width"], spec["method"], spec["views_per_face"], spec["prune"])
    generate = inspect.signature(vc.generate).parameters
    assert (generate["width"].default, generate["height"].default, generate["yfov_deg"].default) == \
        (spec["width"], spec["height"], spec["yfov_deg"])
    settings = vv.Settings()
    assert (settings.mode, settings.min_pixels, settings.max_range, settings.max_incidence_deg,
            settings.min_resolution) == (spec["visibility"], spec["min_pixels"], spec["max_range"],
                                         spec["max_incidence_deg"], spec["min_resolution"])
    doc = vc.from_dict({"cameras": [{"position": [0, 0, 5], "look_at": [0, 0, 0]}]})
    assert (doc.width, doc.height) == (spec["width"], spec["height"])
    from viewplan.planners import best, exact, multiview

    for f in (exact.solve, multiview.plan_k, best.plan_best):  # below the edge: told, never defaulted
        params = inspect.signature(f).parameters
        assert all(params[p].default is inspect.Parameter.empty for p in ("time_limit", "beam_width") if p in params)


def test_server_fills_unset_fields_with_the_spec_defaults():
    from viewplan_proto.v1 import viewplan_pb2 as pb
    from viewplan_server.convert import spec_from_proto, spec_to_proto

    job = spec_from_proto(pb.JobSpec(mesh_id="m"))
    assert job.spec == JobSpec()
    full = pb.JobSpec(mesh_id="m", method="td", rcc=0.9, visibility="pixels", max_range=3.0, max_incidence_deg=70,
                      min_resolution=5.0, episodes=7, start="value", cameras=pb.CameraSpec(generator="surface:9"))
    back = spec_from_proto(spec_to_proto(spec_from_proto(full)))
    assert back.spec == spec_from_proto(full).spec and back.spec.min_resolution == 5.0
    with pytest.raises(InvalidInputError) as err:
        spec_from_proto(pb.JobSpec(mesh_id="m", intrinsics=pb.Intrinsics(height=0)))
    assert err.value.field == "spec.intrinsics.height"
    with pytest.raises(InvalidInputError) as err:
        spec_from_proto(pb.JobSpec(mesh_id="m", episodes=2**64 - 1))
    assert err.value.field == "spec.episodes"


def project_imports() -> dict[str, set[str]]:
    """module -> project modules it imports (anywhere in the file, function bodies included)."""
    packages = {"viewplan": ROOT / "viewplan", "viewplan_server": ROOT / "server" / "viewplan_server",
                "viewplan_client": ROOT / "client" / "viewplan_client", "viewplan_ray": ROOT / "viewplan_ray"}
    modules = {}
    for pkg, folder in packages.items():
        for path in folder.rglob("*.py"):
            if "v1" in path.parts:
                continue
            rel = path.relative_to(folder).with_suffix("").parts
            name = ".".join((pkg, *rel)).removesuffix(".__init__")
            modules[name] = path
    graph = {}
    for name, path in modules.items():
        is_pkg = path.name == "__init__.py"
        base = name if is_pkg else name.rpartition(".")[0]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                parts = base.split(".")
                if node.level:
                    parts = parts[:len(parts) - node.level + 1]
                target = ".".join(parts + ([node.module] if node.module else [])) if node.level else node.module
                for alias in node.names:
                    full = f"{target}.{alias.name}"
                    deps.add(full if full in modules else target)
            elif isinstance(node, ast.Import):
                deps |= {a.name for a in node.names}
        graph[name] = {d for d in deps if d in modules and d != name}
    return graph


def test_no_import_cycles():
    graph = project_imports()
    assert "viewplan.methods" in graph["viewplan.pipeline"] and len(graph) > 30
    state, cycles = {}, []

    def visit(node, stack):
        state[node] = 1
        for dep in graph[node]:
            if state.get(dep) == 1:
                cycles.append(stack[stack.index(dep):] + [dep])
            elif dep not in state:
                visit(dep, stack + [dep])
        state[node] = 2

    for node in graph:
        # a package's own __init__ runs before its modules: only edges between modules count
        if node not in state:
            visit(node, [node])
    cycles = [c for c in cycles if not any(b.startswith(a + ".") for a, b in zip(c, c[1:], strict=False))]
    assert not cycles


#: Layers from the bottom: a module imports from its own layer and those below it, never above.
LAYERS = [
    ("viewplan.errors", "viewplan.checks", "viewplan._kernels", "viewplan._surface"),
    ("viewplan.mesh", "viewplan.registry", "viewplan.rules", "viewplan.tour", "viewplan.waypoints", "viewplan.optics",
     "viewplan.solid",
     "viewplan.clearance", "viewplan.motion"),
    ("viewplan.cameras", "viewplan.scene", "viewplan.shapes", "viewplan.preflight"),
    ("viewplan.spec", "viewplan.coverage", "viewplan.render"),
    ("viewplan.visibility", "viewplan.pairs", "viewplan.planners", "viewplan.rl"),
    ("viewplan.methods", "viewplan.report.pictures", "viewplan.viewer"),
    ("viewplan.pipeline",),
    ("viewplan.batch", "viewplan.report", "viewplan.bench", "viewplan.bench_scale", "viewplan.cli", "viewplan"),
    ("viewplan_client", "viewplan_server", "viewplan_ray"),
]


def layer(module: str) -> int:
    for rank, names in enumerate(LAYERS):
        if any(module == n or module.startswith(n + ".") for n in names):
            return rank
    raise AssertionError(f"{module} is in no layer: add it to LAYERS")


def test_no_module_imports_a_layer_above_it():
    graph = {k: v for k, v in project_imports().items() if not k.startswith("tests")}
    up = [(a, b) for a, deps in graph.items() for b in deps if layer(b) > layer(a)]
    assert not up
    assert layer("viewplan.registry") < layer("viewplan.spec") < layer("viewplan.methods")


def test_a_jobspec_is_built_and_checked_without_the_planners():
    code = ("import sys; from viewplan.spec import JobSpec; JobSpec(mesh='m.ply', method='lambda-greedy:0.5', "
            "views_per_face=1, rcc=0.9); print(sorted(m for m in ('numba', 'scipy', 'trimesh', 'OpenGL', "
            "'viewplan.methods', 'viewplan.visibility') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "[]", out.stderr


def test_the_registry_names_what_the_planners_run():
    from viewplan import registry
    from viewplan.rl.planning import AGENT_CLASSES

    assert registry.AGENTS == tuple(AGENT_CLASSES)
    inst = Instance(vm.builtin("two-boxes"), vv.compute(vm.builtin("two-boxes"), vc.generate(
        "sphere:12", vm.builtin("two-boxes"), 48, 36)).seen())
    for m in registry.METHODS.values():
        full = f"{m.name}:0.5" if m.argument else m.name
        options = {"episodes": 3} if m.kind == "agent" else {}
        p = methods.plan(inst, full, 1.0, time_limit=10, **options)
        assert p.n_views > 0 and p.coverage == 1.0, full
        with pytest.raises(InvalidInputError, match="views_per_face") if not m.multiview else nullcontext():
            methods.plan(inst, full, 1.0, time_limit=10, views_per_face=2, **options)
    for bad in ("nope", "greedy:1", "lambda-greedy", "lambda-greedy:-1", "lambda-greedy:inf"):
        with pytest.raises(InvalidInputError, match="method"):
            JobSpec(method=bad)


def test_cli_starts_without_heavy_modules():
    code = "import sys, viewplan.cli as c; c.build_parser(); print(sorted(m for m in ('numba', 'scipy', " \
           "'matplotlib', 'OpenGL', 'trimesh') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "[]", out.stderr


def test_inputs_are_copied_and_read_only(tmp_path):
    import trimesh

    box = trimesh.creation.box().subdivide()
    vertices, faces = np.array(box.vertices), np.array(box.faces)
    m = vm.from_arrays(vertices, faces, name="box")
    cams = vc.generate("sphere:6", m, 32, 24)
    before = vv.cached(m, cams, cache_dir=tmp_path)
    h, area = m.hash, m.face_areas.sum()
    vertices *= 10.0  # the caller's array, not ours
    assert m.hash == h and m.face_areas.sum() == area
    again = vv.cached(vm.from_arrays(box.vertices, box.faces, name="box"), cams, cache_dir=tmp_path)
    assert (again.pixels != before.pixels).nnz == 0
    scaled = vm.from_arrays(vertices, faces)
    assert scaled.hash != h and scaled.face_areas.sum() == pytest.approx(100 * area)
    for a in (m.vertices, m.faces, m.face_areas, m.face_normals, m.face_centers, cams.position, cams.forward):
        with pytest.raises(ValueError):
            a[0] = 0
    position = np.array(cams.position)
    c2 = vc.make(position, -position)
    position[:] = 0
    assert np.abs(c2.position).sum() > 0


def test_run_is_the_library_call_and_reports_progress(tmp_path):
    mesh = vm.builtin("two-boxes")
    spec = JobSpec(mesh=mesh, cameras="surface:30", width=96, height=72, method="alternating", jobs=1,
                   cache_dir=str(tmp_path))
    events = []
    result = viewplan.run(spec, progress=events.append)
    vis = vv.compute(mesh, vc.generate("surface:30", mesh, 96, 72), vv.Settings())
    direct = methods.plan(Instance(mesh, vis.seen()), "alternating", 1.0)
    assert result.plan.views == direct.views
    d = result.to_dict()
    assert d["mesh_hash"] == mesh.hash and d["visibility"] == "surface" and len(d["view_face_counts"]) == d["n_views"]
    renders = [e["done"] for e in events if e["stage"] == "visibility"]
    assert renders == sorted(renders) and renders[-1] == 30
    assert viewplan.plan(mesh, "alternating", cameras="surface:30", width=96, height=72, jobs=1,
                         cache_dir=str(tmp_path)).views == direct.views
    with pytest.raises(Cancelled):
        viewplan.run(spec.replace(cache_dir=str(tmp_path / "fresh")), cancel=lambda: True)


def test_agent_progress_and_bad_spec():
    mesh = vm.builtin("box")
    events = []
    pipeline.run(JobSpec(mesh=mesh, cameras="sphere:8", width=32, height=24, method="td", episodes=25, jobs=1),
                 progress=events.append)
    episodes = [e["episode"] for e in events if e["stage"] == "planning"]
    assert episodes[0] == 0 and episodes[-1] == 25 and episodes == sorted(episodes)
    for bad, name in [({"visibility": "bogus"}, "visibility"), ({"min_resolution": float("nan")}, "min_resolution"),
                      ({"jobs": 0}, "jobs"), ({"episodes": -1}, "episodes"), ({"rcc": 1e-12 - 1}, "rcc"),
                      ({"time_limit": 0}, "time_limit"), ({"method": "nope"}, "method"), ({"start": "x"}, "start"),
                      ({"height": 0}, "height")]:
        with pytest.raises(InvalidInputError) as err:
            JobSpec(mesh=mesh, **bad)
        assert err.value.field == name


def test_the_client_cli_sends_every_job_option_the_proto_has():
    from viewplan_client.cli import JOB_OPTIONS
    from viewplan_proto.v1 import viewplan_pb2 as pb

    sent = {key for key, _ in JOB_OPTIONS.values()} | {"prune", "tour", "tour_closed", "cameras"}
    proto = {f.name for f in pb.JobSpec.DESCRIPTOR.fields} - {"mesh_id", "intrinsics", "visibility_only"}
    proto |= {f.name for f in pb.Intrinsics.DESCRIPTOR.fields}
    assert proto <= sent, proto - sent
