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
                 views: list[int] | None = None, size=(800, 600), direction=None) -> Path:
    """Render the mesh with per-face colours and headlight shading; draw selected cameras.

    Uses the exact face-ID renderer, so every pixel shows the colour of the face that is
    really visible there; camera positions (dots) and view directions (lines) are projected.
    """
    from PIL import Image, ImageDraw

    from ..cameras import make
    from ..render import IdRenderer

    center, radius = mesh.bounding_sphere
    reach = radius
    if cameras is not None and views:
        reach = max(reach, float(np.linalg.norm(cameras.position[views] - center, axis=1).max()))
    d = np.asarray(direction if direction is not None else (1.0, -1.2, 0.9), dtype=float)
    d /= np.linalg.norm(d)
    eye = center + d * reach * 2.2
    w, h = size
    view = make([eye], [center - eye], yfov=np.radians(40), znear=reach * 0.05, zfar=reach * 10, width=w, height=h)
    with IdRenderer(mesh, w, h) as r:
        ids = r.render_ids(view, 0)
    shade = 0.35 + 0.65 * np.abs(mesh.face_normals @ -view.forward[0])
    rgb = np.ones((h, w, 3))
    hit = ids >= 0
    rgb[hit] = face_colors[ids[hit]] * shade[ids[hit], None]
    img = Image.fromarray((np.clip(rgb, 0, 1) * 255).astype(np.uint8))
    if cameras is not None and views:
        draw = ImageDraw.Draw(img)
        pos = cameras.position[views]
        tips = pos + cameras.forward[views] * 0.35 * radius
        a, b = _project(view, pos), _project(view, tips)
        for (x0, y0), (x1, y1) in zip(a, b, strict=True):
            draw.line([(x0, y0), (x1, y1)], fill=(20, 20, 20), width=2)
            draw.ellipse([x0 - 4, y0 - 4, x0 + 4, y0 + 4], fill=(200, 0, 0))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path)
    return path


def _project(cams: Cameras, points: np.ndarray) -> np.ndarray:
    """(n, 2) pixel coordinates of world points in camera 0 (row 0 at the top)."""
    hpts = np.c_[points, np.ones(len(points))] @ (cams.projection_matrix(0) @ cams.view_matrix(0)).T
    ndc = hpts[:, :2] / hpts[:, 3:]
    return np.c_[(ndc[:, 0] + 1) / 2 * cams.width, (1 - ndc[:, 1]) / 2 * cams.height]


def coverage_render(mesh: Mesh, seen, cameras: Cameras, views: list[int], path, **kw) -> Path:
    """Fig. 5: each face coloured by the selected camera that covers it first; cameras drawn."""
    owner = face_owner(mesh, seen, views)
    colors = np.where(owner[:, None] >= 0, palette(max(len(views), 1))[np.maximum(owner, 0)], UNCOVERED)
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
