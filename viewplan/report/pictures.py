"""Coverage renders (Fig. 5 style) with pyrender, and plots with matplotlib."""

from __future__ import annotations

import os

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from ..cameras import Cameras  # noqa: E402
from ..mesh import Mesh  # noqa: E402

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
    """Render the mesh with per-face colours, lit, and draw the selected cameras as lines."""
    import pyrender
    import trimesh
    from PIL import Image

    center, radius = mesh.bounding_sphere
    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    tm.visual.face_colors = np.c_[np.clip(face_colors, 0, 1) * 255, np.full(len(face_colors), 255)].astype(np.uint8)
    scene = pyrender.Scene(bg_color=[1, 1, 1, 1], ambient_light=[0.45, 0.45, 0.45])
    scene.add(pyrender.Mesh.from_trimesh(tm, smooth=False, material=pyrender.MetallicRoughnessMaterial(
        doubleSided=True, baseColorFactor=[1, 1, 1, 1], metallicFactor=0.0, roughnessFactor=1.0)))
    reach = radius
    if cameras is not None and views:
        pos = cameras.position[views]
        tips = pos + cameras.forward[views] * 0.35 * radius
        segments = np.stack([pos, tips], axis=1).reshape(-1, 3)
        lines = pyrender.Primitive(positions=segments, mode=1, color_0=np.tile([0.1, 0.1, 0.1, 1.0], (len(segments), 1)))
        scene.add(pyrender.Mesh([lines]))
        points = pyrender.Primitive(positions=pos, mode=0, color_0=np.tile([0.8, 0.0, 0.0, 1.0], (len(pos), 1)))
        scene.add(pyrender.Mesh([points]))
        reach = max(reach, float(np.linalg.norm(pos - center, axis=1).max()))
    d = np.asarray(direction if direction is not None else (1.0, -1.2, 0.9), dtype=float)
    d /= np.linalg.norm(d)
    eye = center + d * reach * 2.4
    pose = _look_at(eye, center)
    scene.add(pyrender.PerspectiveCamera(yfov=np.radians(35), znear=reach * 0.05, zfar=reach * 10), pose=pose)
    scene.add(pyrender.DirectionalLight(intensity=3.0), pose=pose)
    r = pyrender.OffscreenRenderer(*size, point_size=6.0)
    try:
        color, _ = r.render(scene)
    finally:
        r.delete()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(color).save(path)
    return path


def _look_at(eye, target) -> np.ndarray:
    f = target - eye
    f /= np.linalg.norm(f)
    up = np.array([0.0, 0.0, 1.0]) if abs(f[2]) < 0.99 else np.array([0.0, 1.0, 0.0])
    right = np.cross(f, up)
    right /= np.linalg.norm(right)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, np.cross(right, f), -f, eye
    return m


def coverage_render(mesh: Mesh, seen, cameras: Cameras, views: list[int], path, **kw) -> Path:
    """Fig. 5: each face coloured by the selected camera that covers it first; cameras drawn."""
    owner = face_owner(mesh, seen, views)
    colors = np.where(owner[:, None] >= 0, palette(max(len(views), 1))[np.maximum(owner, 0)], UNCOVERED)
    return render_faces(mesh, colors, path, cameras, views, **kw)


def multiplicity_render(mesh: Mesh, seen, views: list[int], path, **kw) -> Path:
    """Fig. 2: green where one selected view covers a face, red where several do."""
    counts = np.asarray(seen[views].sum(axis=0)).ravel()
    colors = np.where(counts[:, None] == 1, [0.2, 0.75, 0.3], np.where(counts[:, None] > 1, [0.85, 0.2, 0.2], UNCOVERED))
    return render_faces(mesh, colors, path, **kw)
