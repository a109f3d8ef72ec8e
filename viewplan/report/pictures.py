"""Coverage renders (Fig. 5 style) with pyrender, and plots with matplotlib."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..cameras import Cameras
from ..mesh import Mesh

UNCOVERED = np.array([0.55, 0.55, 0.55])


def palette(n: int) -> np.ndarray:
    """(n, 3) distinct colours (golden-ratio hues)."""
    import colorsys

    return np.array([colorsys.hsv_to_rgb((0.61803398875 * k) % 1.0, 0.65, 0.95) for k in range(n)])


def face_owner(mesh: Mesh, seen, views: list[int]) -> np.ndarray:
    """(F,) index into ``views`` of the first selected view seeing each face, -1 if none."""
    owner = np.full(mesh.n_faces, -1, dtype=np.int64)
    for k, v in enumerate(views):
        faces = seen.indices[seen.indptr[v]:seen.indptr[v + 1]]
        owner[faces[owner[faces] < 0]] = k
    return owner


def render_faces(mesh: Mesh, face_colors: np.ndarray, path, cameras: Cameras | None = None,
                 views: list[int] | None = None, size=(800, 600), direction=None, caption: str = "",
                 tour: dict | None = None) -> Path:
    """Render the mesh with per-face colours and headlight shading, framed on the object.

    Uses the exact face-ID renderer, so every pixel shows the colour of the face that is really
    visible there. Selected cameras are drawn in their palette colour: a dot with its view
    direction where it falls inside the picture, an arrow at the border pointing to it otherwise.
    ``tour`` (the plan's ``legs`` and ``order``, :mod:`viewplan.tour`) widens the frame to the
    whole flight and draws its legs, one colour per flight, with each view's place in the order.
    """
    from PIL import Image, ImageDraw

    from ..cameras import make
    from ..render import IdRenderer

    center, radius = mesh.bounding_sphere
    d = np.asarray(direction if direction is not None else (1.0, -1.2, 0.9), dtype=float)
    d /= np.linalg.norm(d)
    w, h = size
    fov = np.radians(40)
    legs = tour["legs"] if tour else []
    reach = max([radius] + [float(np.linalg.norm(np.asarray(leg["path"]) - center, axis=1).max()) for leg in legs])
    eye = center + d * 1.1 * reach / np.sin(0.5 * fov * min(1.0, w / h))
    view = make([eye], [center - eye], yfov=fov, znear=radius * 0.05, zfar=reach * 50, width=w, height=h)
    with IdRenderer(mesh, w, h) as r:
        ids = r.render_ids(view, 0)
    shade = 0.35 + 0.65 * np.abs(mesh.face_normals @ -view.forward[0])
    rgb = np.ones((h, w, 3))
    hit = ids >= 0
    rgb[hit] = face_colors[ids[hit]] * shade[ids[hit], None]
    img = Image.fromarray((np.clip(rgb, 0, 1) * 255).astype(np.uint8))
    draw = ImageDraw.Draw(img)
    if cameras is not None and views:
        colors = (palette(len(views)) * 200).astype(int)
        pos = cameras.position[views]
        a, b = _project(view, pos), _project(view, pos + cameras.forward[views] * 0.25 * radius)
        ahead = (pos - eye) @ view.forward[0] > 0
        for k, ((x0, y0), (x1, y1)) in enumerate(zip(a, b, strict=True)):
            c = tuple(colors[k])
            if ahead[k] and 0 <= x0 < w and 0 <= y0 < h:
                draw.line([(x0, y0), (x1, y1)], fill=(20, 20, 20), width=2)
                draw.ellipse([x0 - 5, y0 - 5, x0 + 5, y0 + 5], fill=c, outline=(0, 0, 0))
            else:
                _border_arrow(draw, w, h, x0 - w / 2, y0 - h / 2, ahead[k], c)
    if legs:
        _draw_tour(draw, view, tour, cameras, views)
    if caption:
        draw.rectangle([0, 0, w, 18], fill=(255, 255, 255))
        draw.text((6, 3), caption, fill=(0, 0, 0))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path)
    return path


def _draw_tour(draw, view: Cameras, tour: dict, cameras: Cameras | None, views) -> None:
    flight_colors = [(20, 20, 20), (200, 40, 40), (30, 90, 200), (20, 140, 60), (160, 60, 170)]
    for leg in tour["legs"]:
        xy = _project(view, np.asarray(leg["path"]))
        draw.line([tuple(p) for p in xy], fill=flight_colors[(leg.get("flight", 1) - 1) % len(flight_colors)], width=2)
    if cameras is not None:
        for rank, v in enumerate(tour["order"], start=1):
            (x, y), = _project(view, cameras.position[[v]])
            draw.text((x + 7, y - 7), str(rank), fill=(0, 0, 0))
    start = _project(view, np.asarray([tour["tour_start"]]))[0]
    draw.rectangle([start[0] - 5, start[1] - 5, start[0] + 5, start[1] + 5], outline=(0, 0, 0), width=2)


def _border_arrow(draw, w, h, dx, dy, ahead, color) -> None:
    """A small triangle on the picture's border, pointing towards an off-picture camera."""
    if not ahead:
        dx, dy = -dx, -dy  # behind the viewer: its projection is mirrored through the centre
    scale = 1.0 / max(abs(dx) / (w / 2 - 12), abs(dy) / (h / 2 - 12), 1e-9)
    x, y = w / 2 + dx * scale, h / 2 + dy * scale
    n = np.hypot(dx, dy) or 1.0
    ux, uy = dx / n, dy / n
    tip = (x + 9 * ux, y + 9 * uy)
    draw.polygon([tip, (x - 6 * uy, y + 6 * ux), (x + 6 * uy, y - 6 * ux)], fill=color, outline=(0, 0, 0))


def _project(cams: Cameras, points: np.ndarray) -> np.ndarray:
    """(n, 2) pixel coordinates of world points in camera 0 (row 0 at the top)."""
    hpts = np.c_[points, np.ones(len(points))] @ (cams.projection_matrix(0) @ cams.view_matrix(0)).T
    ndc = hpts[:, :2] / hpts[:, 3:]
    return np.c_[(ndc[:, 0] + 1) / 2 * cams.width, (1 - ndc[:, 1]) / 2 * cams.height]


def coverage_render(mesh: Mesh, seen, cameras: Cameras, views: list[int], path, **kw) -> Path:
    """Fig. 5: each face coloured by the first selected camera that covers it (grey: uncovered);
    the selected cameras drawn in the same colours."""
    owner = face_owner(mesh, seen, views)
    colors = np.where(owner[:, None] >= 0, palette(max(len(views), 1))[np.maximum(owner, 0)], UNCOVERED)
    caption = f"{mesh.name}: {len(views)} views; faces coloured by the first view covering them, grey: not covered"
    if kw.get("tour"):
        t = kw["tour"]
        flights = f", {len(t['flights'])} flights" if t.get("flights") else ""
        caption += f"; tour {t['tour_length']:.3g} mesh units{flights} (square: start)"
    kw.setdefault("caption", caption)
    return render_faces(mesh, colors, path, cameras, views, **kw)


def multiplicity_render(mesh: Mesh, seen, views: list[int], path, **kw) -> Path:
    """Fig. 2: green where one selected view covers a face, red where several do."""
    counts = np.asarray(seen[views].sum(axis=0)).ravel()
    several = np.where(counts[:, None] > 1, [0.85, 0.2, 0.2], UNCOVERED)
    colors = np.where(counts[:, None] == 1, [0.2, 0.75, 0.3], several)
    return render_faces(mesh, colors, path, **kw)


def frusta(cameras: Cameras, views: list[int], depth: float) -> np.ndarray:
    """(k, 5, 3) apex and four far corners of each selected camera's view pyramid."""
    out = []
    for v in views:
        r = cameras.rotation(v)
        h = np.tan(0.5 * cameras.yfov[v]) * depth
        w = h * cameras.width / cameras.height
        corners = [(-w, -h), (w, -h), (w, h), (-w, h)]
        out.append([cameras.position[v]] + [cameras.position[v] + r @ np.array([x, y, -depth]) for x, y in corners])
    return np.asarray(out)


def export_coverage_scene(mesh: Mesh, seen, cameras: Cameras, views: list[int], path) -> Path:
    """A .glb with the mesh coloured by covering camera and each selected camera's frustum."""
    import trimesh

    owner = face_owner(mesh, seen, views)
    colors = palette(max(len(views), 1))
    face_colors = np.where(owner[:, None] >= 0, colors[np.maximum(owner, 0)], UNCOVERED)
    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    tm.visual.face_colors = np.c_[face_colors * 255, np.full(mesh.n_faces, 255)].astype(np.uint8)
    scene = trimesh.Scene({"coverage": tm})
    _, radius = mesh.bounding_sphere
    pyramid = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1]])
    for k, corners in enumerate(frusta(cameras, views, 0.3 * radius)):
        f = trimesh.Trimesh(corners, pyramid, process=False)
        f.visual.face_colors = np.r_[colors[k] * 255, 160].astype(np.uint8)
        scene.add_geometry(f, geom_name=f"camera_{views[k]}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    scene.export(path)
    return path
