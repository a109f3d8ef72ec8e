"""``viewplan view``: a plan (or a visibility matrix) as one self-contained HTML page in 3D.

The page holds its data and the viewer's script (``viewer/src``, bundled with three.js by
``npm run build`` in ``viewer/``, which ``scripts/setup.sh`` runs) and opens from ``file://`` with no
network. Coordinates are shifted to the object's centre, so the page's float32 arrays stay precise
far from the origin.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

import numpy as np

from . import visibility as vv
from .errors import InvalidInputError, ViewplanError
from .scene import AXES

BUNDLE = Path(__file__).resolve().parents[1] / "viewer" / "dist" / "viewer.js"
#: A page without a plan shows every candidate as selected; past this many (view, face) pairs it
#: would be too big to open, and a plan is asked for instead.
MAX_PAIRS = 20_000_000


def _b64(a: np.ndarray, dtype) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode()


def visibility_of(plan: dict, visibility=None, cache_dir=None) -> vv.Visibility:
    """The visibility matrix a plan JSON was made on: ``visibility`` (a ``.npz``), or the cache entry
    its ``visibility_key`` names; either must match its mesh and cameras."""
    if visibility is None:
        key = plan.get("visibility_key")
        path = Path(cache_dir or vv.default_cache_dir()) / "visibility" / f"{key}.npz"
        if not key or not path.is_file():
            raise InvalidInputError("the plan's visibility matrix is not in the cache; pass it with --visibility "
                                    "(viewplan visibility --out)", "visibility")
        visibility = path
    vis = vv.load(visibility)
    if (plan.get("mesh_hash"), plan.get("camera_hash")) != (vis.mesh.hash, vis.cameras.hash):
        raise InvalidInputError("the visibility file is of another mesh or other cameras than the plan",
                                "visibility")
    return vis


def page_data(vis: vv.Visibility, plan: dict | None = None) -> dict:
    """What the page shows, as JSON-ready values (arrays base64-encoded)."""
    mesh, cams = vis.mesh, vis.cameras
    center, radius = mesh.bounding_sphere
    seen = vis.seen()
    if plan is None:
        if seen.nnz > MAX_PAIRS:
            raise InvalidInputError(f"{seen.nnz} (view, face) pairs are too many to show without a plan; "
                                    "view a plan JSON of it instead", "input")
        views = list(range(vis.n_views))
        plan = {"method": "candidates (no plan)", "views": views, "rcc": 1.0, "n_candidates": vis.n_views,
                "coverage": 1.0 if seen.nnz else 0.0}
    views = [int(v) for v in plan["views"]]
    rows = [np.asarray(seen.indices[seen.indptr[v]:seen.indptr[v + 1]]) for v in views]
    offsets = np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(np.uint32)
    coverable = np.zeros(mesh.n_faces, dtype=np.uint8)
    coverable[np.asarray(seen.indices)] = 1

    def shifted(p):
        return (np.asarray(p, dtype=np.float64) - center).tolist()

    poses = [{"view": v, "position": shifted(cams.position[v]), "forward": cams.forward[v].tolist(),
              "up": cams.up[v].tolist(), "yfov_deg": float(np.degrees(cams.yfov[v]))} for v in views]
    tour = None
    if plan.get("legs"):
        sphere = plan.get("safety_sphere") or {"radius": radius}
        tour = {"legs": [{"flight": int(leg.get("flight", 1)), "path": [shifted(p) for p in leg["path"]]}
                         for leg in plan["legs"]],
                "start": shifted(plan["tour_start"]) if plan.get("tour_start") is not None else None,
                "length": float(plan.get("tour_length", 0.0)),
                "flights": len(plan.get("flights") or []) or 1, "safe_radius": float(sphere["radius"])}
    up = AXES.get((plan.get("scene") or {}).get("up", "+z"), AXES["+z"])
    return {"positions": _b64(mesh.vertices - center, "<f4"), "faces": _b64(mesh.faces, "<u4"),
            "coverable": _b64(coverable, "u1"), "view_faces": _b64(np.concatenate(rows) if rows else [], "<u4"),
            "view_offsets": _b64(offsets, "<u4"), "candidates": _b64(cams.position - center, "<f4"),
            "views": views, "view_poses": poses, "method": plan.get("method", ""),
            "n_candidates": int(plan.get("n_candidates", vis.n_views)), "coverage": float(plan.get("coverage", 0)),
            "rcc": plan.get("rcc"), "lower_bound": plan.get("lower_bound"), "gap": plan.get("gap"),
            "tour": tour, "up": list(up), "object": {"center": [0.0, 0.0, 0.0], "radius": float(radius)},
            "image": {"width": cams.width, "height": cams.height}, "name": mesh.name}


def page(vis: vv.Visibility, plan: dict | None = None) -> str:
    """The HTML page of ``plan`` (a plan JSON's dict) on ``vis``, or of the candidates alone."""
    if not BUNDLE.is_file():
        raise ViewplanError("the viewer's script is not built: run scripts/setup.sh (or npm ci && npm run build "
                            "in viewer/)")
    data = json.dumps(page_data(vis, plan)).replace("</", "<\\/")
    title = html.escape(f"viewplan: {vis.mesh.name}")
    script = BUNDLE.read_text().replace("</script", "<\\/script")
    return _TEMPLATE.format(title=title, data=data, script=script)


def write(vis: vv.Visibility, plan: dict | None, out) -> Path:
    """Write :func:`page` to ``out``; returns its path."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(page(vis, plan), encoding="utf-8")
    return out


def serve(path: Path):
    """Serve the page at ``path`` from 127.0.0.1 on a free port; returns the started
    ``ThreadingHTTPServer`` (its ``server_address`` holds the port) and the page's address."""
    import threading
    from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

    body = Path(path).read_bytes()

    class Page(BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802 -- the handler's API
            if self.path not in ("/", "/" + Path(path).name):
                self.send_error(404)
                return
            self.send_response(200)
            self.send_header("Content-Type", "text/html; charset=utf-8")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Page)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, f"http://127.0.0.1:{server.server_address[1]}/{Path(path).name}"


_TEMPLATE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ margin: 0; display: flex; height: 100vh; font: 14px system-ui, sans-serif; color: #222; }}
#stage {{ position: relative; flex: 1; }}
#view {{ width: 100%; height: 100%; display: block; }}
#labels {{ position: absolute; inset: 0; pointer-events: none; overflow: hidden; }}
.label {{ position: absolute; left: 0; top: 0; padding: 0 3px; font-size: 12px; background: #fffc;
  border: 1px solid #444; border-radius: 3px; pointer-events: auto; cursor: pointer; }}
.label.on {{ background: #cc79a7; }}
#panel {{ width: 300px; padding: 12px; overflow-y: auto; border-left: 1px solid #ccc; }}
#panel h1 {{ font-size: 16px; margin: 0 0 8px; }}
#figures td:first-child {{ color: #555; padding-right: 12px; }}
#view-list button {{ margin: 2px; }}
.swatch {{ display: inline-block; width: 12px; height: 12px; margin-right: 6px; vertical-align: middle; }}
#replay {{ width: 100%; }}
</style></head>
<body>
<div id="stage"><canvas id="view"></canvas><div id="labels"></div></div>
<div id="panel">
<h1>{title}</h1>
<table id="figures"></table>
<h2>Replay</h2>
<input id="replay" type="range" min="0" step="1">
<div><span id="replay-views"></span>, coverage <span id="replay-coverage"></span></div>
<h2>Views</h2><div id="view-list"></div><div id="picked"></div>
<h2>Show</h2>
<label><input id="show-candidates" type="checkbox"> candidates</label><br>
<label><input id="show-tour" type="checkbox"> tour and flights</label><br>
<label><input id="show-safety" type="checkbox"> safety volume</label>
<h2>Faces</h2><div id="legend"></div>
</div>
<script type="application/json" id="viewplan-data">{data}</script>
<script>{script}</script>
</body></html>
"""
