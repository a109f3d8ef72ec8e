"""``viewplan`` command line: visibility, plan, train, export, demo, report, bench (and ``serve``
from the server package).

The parser is here; the flags of the job options (derived from :class:`viewplan.spec.JobSpec`) in
:mod:`.options`, the commands in :mod:`.commands`, the progress bars in :mod:`.progress`.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import MISSING, fields
from importlib.metadata import entry_points

from ..errors import InvalidInputError, ViewplanError
from .commands import (
    cmd_batch,
    cmd_bench,
    cmd_check_mission,
    cmd_demo,
    cmd_export,
    cmd_plan,
    cmd_report,
    cmd_train,
    cmd_view,
    cmd_visibility,
)
from .options import AGENT_OPTIONS, TOUR_OPTIONS, VISIBILITY_OPTIONS, add_spec_options, flag, joined

__all__ = ["build_parser", "flag", "main"]


def build_parser() -> argparse.ArgumentParser:
    from .. import waypoints
    from ..report.settings import REPORT_DEFAULTS, ReportSpec

    parser = argparse.ArgumentParser(prog="viewplan", description="Rendering-based view planning (Kaba et al. 2017)")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("visibility", help="render the views x faces visibility matrix")
    p.add_argument("mesh")
    add_spec_options(p, VISIBILITY_OPTIONS)
    p.add_argument("--out", required=True, help="output .npz (docs/formats.md)")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="render in shards on a Ray cluster: host:port, auto, or local (one started here)")
    p.set_defaults(func=cmd_visibility)

    p = sub.add_parser("batch", help="one job spec over many meshes and a grid of RCCs, methods, seeds")
    p.add_argument("source", help="a mesh folder or file, or a job spec .json (JobSpec fields; mesh: a folder)")
    p.add_argument("--out", required=True, help="folder: jobs/KEY.json per job, summary.csv, summary.md")
    add_spec_options(p, VISIBILITY_OPTIONS + ("method", "rcc", "time_limit", "episodes", "seed"))
    p.add_argument("--rccs", type=float, nargs="*", default=[], help="grid of RCCs (default: --rcc)")
    p.add_argument("--methods", nargs="*", default=[], help="grid of methods (default: --method)")
    p.add_argument("--seeds", type=int, nargs="*", default=[], help="grid of seeds (default: --seed)")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run the jobs as tasks on a Ray cluster: host:port, auto, or local (one started here)")
    p.set_defaults(func=cmd_batch)

    p = sub.add_parser("plan", help="plan views")
    p.add_argument("input", help="mesh file or visibility .npz")
    add_spec_options(p, VISIBILITY_OPTIONS + ("method", "rcc", "time_limit", "prune", "views_per_face",
                                              "triangulation_angle", "beam_width", "start", "plots")
                     + AGENT_OPTIONS + TOUR_OPTIONS)
    p.add_argument("--json", action="store_true")
    p.add_argument("--picture", default=None, help="write the coverage picture (with the tour) to this PNG")
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("train", help="train an RL agent")
    p.add_argument("input", help="mesh file or visibility .npz")
    add_spec_options(p, VISIBILITY_OPTIONS + ("method", "rcc") + AGENT_OPTIONS, method="td")
    p.add_argument("--out", required=True, help="model file (.npz)")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("export", help="write a plan's waypoints as " + ", ".join(waypoints.FORMATS))
    p.add_argument("plan", help="a plan JSON (viewplan plan --json)")
    for name, options in waypoints.OPTIONS.items():
        p.add_argument(name, **options)
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("check-mission", help="fly a mission file (MAVLink, QGC .plan, Litchi CSV, DJI WPML .kmz) "
                       "as its autopilot would and check it against the mesh: exit 1 when unsafe")
    p.add_argument("mission", help="the mission file")
    p.add_argument("--mesh", required=True, help="the scene's mesh")
    p.add_argument("--origin", required=True, help="lat,lon,alt of the mesh origin (degrees, degrees, metres AMSL)")
    p.add_argument("--plan", default=None, help="the plan JSON it was exported from: its clearance, ground, "
                   "take-off point and views (each must be photographed at its pose)")
    p.add_argument("--axes", default=None, help="where the mesh's x, y, z point (default: from the plan, else ENU)")
    p.add_argument("--unit", type=float, default=None, help="metres per mesh unit (default: the plan's, else 1.0)")
    p.add_argument("--min-clearance", type=float, default=None, help="least distance from the mesh [mesh units] "
                   "(default: the plan's)")
    p.add_argument("--ground", type=float, default=None, help="the ground's height along up [mesh units] "
                   "(default: the plan's)")
    p.add_argument("--min-altitude", type=float, default=0.0, help="least height above the ground [mesh units] "
                   "(default: the plan's with its ground, else 0)")
    p.add_argument("--autopilot", default="px4", choices=waypoints.AUTOPILOTS,
                   help="what flies a MAVLink or .plan mission (default: px4)")
    p.add_argument("--takeoff", default=None, help="x,y,z take-off point of a Litchi or WPML mission [mesh units] "
                   "(default: the plan's tour_start)")
    p.add_argument("--rtl-alt", type=float, default=None, help="return altitude [m above take-off] (default: "
                   "ArduPilot 15, PX4 60, DJI apps 30)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.set_defaults(func=cmd_check_mission)

    p = sub.add_parser("view", help="a plan in 3D: one HTML page that opens offline in a browser")
    p.add_argument("input", help="a plan JSON (viewplan plan --json) or a visibility .npz")
    p.add_argument("--visibility", default=None, metavar="VIS_NPZ",
                   help="the plan's visibility file (default: the cache entry the plan names)")
    p.add_argument("--out", default=None, help="the page (default: INPUT's name with .html)")
    p.add_argument("--serve", action="store_true", help="also serve it from 127.0.0.1 on a free port")
    p.set_defaults(func=cmd_view)

    p = sub.add_parser("demo", help="plan a built-in mesh end to end and write pictures")
    p.add_argument("--out", default="viewplan-demo")
    p.add_argument("--episodes", type=int, default=300)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("report", help="Table 1 and Figures 5, 7, 8 of the paper on a set of meshes")
    report = {f.name: f.default for f in fields(ReportSpec) if f.default is not MISSING}
    p.add_argument("inputs", nargs="*", help="mesh files or folders of meshes")
    p.add_argument("--out", required=True)
    p.add_argument("--from-results", nargs="+", default=None, metavar="RESULTS_JSON",
                   help="only rebuild table and figures from earlier runs' results.json")
    add_spec_options(p, VISIBILITY_OPTIONS + ("rcc", "episodes", "seed", "time_limit"), **REPORT_DEFAULTS)
    p.add_argument("--methods", nargs="+", default=list(report["methods"]),
                   help="planning methods; AGENT:paper plans with the paper's protocol")
    p.add_argument("--paper-rcc", action="store_true",
                   help="RCC 0.99 for the paper's first group of objects, 1.0 for the rest (MANIFEST.tsv 'object')")
    p.add_argument("--episodes-for", nargs="*", default=[], metavar="NAME=N",
                   help="episodes per agent on the mesh of that file stem (others: --episodes)")
    p.add_argument("--fig8-rccs", type=float, nargs="*", default=list(report["fig8_rccs"]),
                   help="RCCs Figure 8 re-plans every method at")
    p.add_argument("--fig8-episodes", type=int, default=report["fig8_episodes"],
                   help="episodes per agent at each Figure 8 RCC")
    p.add_argument("--fig8-time-limit", type=float, default=report["fig8_time_limit"],
                   help="seconds of the exact solver at each Figure 8 RCC")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="each mesh a task on a Ray cluster: host:port, auto, or local (one started here)")
    p.add_argument("--resume", action="store_true",
                   help="keep the meshes already in OUT/results.json and run the rest")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("bench", help="print speed figures")
    bsub = p.add_subparsers(dest="what", required=True)
    b = bsub.add_parser("visibility", help="renderer views/s (1 and N processes) beside a ray caster")
    b.add_argument("mesh")
    add_spec_options(b, VISIBILITY_OPTIONS)
    b.add_argument("--views", type=int, default=None, help="render only the first N cameras")
    small = {"cameras": "sphere:300", "width": 320, "height": 240}
    b = bsub.add_parser("nbv")
    b.add_argument("input", nargs="?", default=None, help="mesh or .npz (default: a generated 100K-face mesh)")
    add_spec_options(b, VISIBILITY_OPTIONS, **small)
    b = bsub.add_parser("rl")
    b.add_argument("input", nargs="?", default=None)
    add_spec_options(b, VISIBILITY_OPTIONS, **small)
    b.add_argument("--episodes", type=int, default=2000)
    b = bsub.add_parser("branch", help="the branch and bound's search on 1 and N threads")
    b.add_argument("input", help="mesh or .npz")
    add_spec_options(b, VISIBILITY_OPTIONS + ("rcc", "time_limit"), **small)
    b.add_argument("--k", type=int, required=True, help="views the search asks about")
    b.add_argument("--threads", type=int, default=2, help="threads sharing the search (default 2)")
    b = bsub.add_parser("batch", help="a batch in one process against the same batch on Ray")
    add_spec_options(b, VISIBILITY_OPTIONS + ("method", "rcc", "time_limit"), **small)
    b.add_argument("--meshes", type=int, default=8)
    b.add_argument("--ray", default="local", metavar="ADDRESS", help="host:port, auto, or local (default)")
    b = bsub.add_parser("viewer", help="the 3D viewer's load time in headless Chromium, beside a blank page")
    b.add_argument("mesh")
    add_spec_options(b, VISIBILITY_OPTIONS, **small)
    b.add_argument("--repeat", type=int, default=3, help="loads of each page; the best counts (default 3)")
    b.add_argument("--chromium", default="/usr/bin/chromium", help="the browser (default: Debian's)")
    b = bsub.add_parser("scale", help="every step on a generated scan-like mesh: time and peak memory, beside "
                        "a ray caster")
    b.add_argument("--faces", type=int, default=1_310_720, help="faces of the generated mesh (default 1,310,720)")
    b.add_argument("--views", type=int, default=500, help="sphere:N candidates (default 500)")
    b.add_argument("--width", type=int, default=640, help="image width [pixels] (default 640)")
    b.add_argument("--height", type=int, default=480, help="image height [pixels] (default 480)")
    b.add_argument("--noise", type=float, default=0.03,
                   help="radial vertex noise, a fraction of the radius (default 0.03: a noisy scan)")
    b.add_argument("--seed", type=int, default=0, help="seed of the generated mesh (default 0)")
    b.add_argument("--time-limit", type=float, default=60.0, help="best's time limit [s] (default 60)")
    b.add_argument("--reference-views", type=int, default=100,
                   help="views the ray caster casts (default 100; it reports views/s)")
    b.add_argument("--jobs", type=int, default=None, help="rendering processes (unset: all cores)")
    b.add_argument("--keep", default=None, metavar="DIR", help="keep the mesh and the matrix in DIR")
    b.add_argument("--out", default=None, help="write the figures as JSON here, after every step")
    p.set_defaults(func=cmd_bench)

    # Other layers add commands (``serve`` from viewplan_server) without this package importing them.
    for entry in entry_points(group="viewplan.commands"):
        entry.load()(sub)
    return parser



def main(argv=None) -> int:
    args = build_parser().parse_args(joined(list(sys.argv[1:] if argv is None else argv)))
    try:
        return args.func(args)
    except InvalidInputError as exc:
        print(f"viewplan: invalid input: {exc}", file=sys.stderr)
        return 2
    except ViewplanError as exc:
        print(f"viewplan: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
