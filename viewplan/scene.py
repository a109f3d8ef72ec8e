"""The scene frame of a flight: which way is up, where the ground is, and which candidate cameras a
drone can take there (high enough above the ground, its gimbal within its pitch range).

Candidates that break a constraint are dropped before rendering; :func:`constrain` says how many
and why. Without a ground nothing is dropped, as in the paper's setting (an object in free space).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import cameras as vc
from .clearance import surface_distance
from .errors import InvalidInputError
from .mesh import Mesh
from .optics import GIMBAL_PITCH_DEG

AXES = {"+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "+y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0),
        "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0)}
UP_CHOICES = ("auto", *AXES)
#: Files whose convention is y up (glTF's, and what most OBJ exporters write); every other file,
#: and a mesh given as arrays, is taken as z up.
Y_UP_SUFFIXES = (".gltf", ".glb", ".obj")


@dataclass(frozen=True)
class Frame:
    """``up`` one of :data:`AXES` and where it came from (``up_source``); ``ground`` the ground's
    height along up (mesh units; None: no ground, nothing dropped); cameras must be ``min_altitude``
    above it with a pitch in ``gimbal_pitch`` (degrees, min and max)."""

    up: str
    up_source: str
    ground: float | None = None
    min_altitude: float = 0.0
    gimbal_pitch: tuple[float, float] | None = None
    #: Cameras keep at least this distance from the surface (None: no limit).
    min_clearance: float | None = None

    @property
    def vector(self) -> np.ndarray:
        return np.array(AXES[self.up])

    @property
    def floor(self) -> float | None:
        """The lowest height a camera may take, or None."""
        return None if self.ground is None else self.ground + self.min_altitude

    def to_dict(self) -> dict:
        return {"up": self.up, "up_source": self.up_source, "ground": self.ground,
                "min_altitude": self.min_altitude,
                "gimbal_pitch": None if self.gimbal_pitch is None else list(self.gimbal_pitch),
                "min_clearance": self.min_clearance}


def frame(mesh: Mesh, up: str = "auto", ground=None, min_altitude: float = 0.0, gimbal_pitch=None,
          source: str | Path | None = None, min_clearance: float | None = None) -> Frame:
    """The frame of a job on ``mesh`` read from file ``source`` (None: given as arrays).

    ``up``: one of :data:`UP_CHOICES`; ``auto`` takes the file format's convention. ``ground``:
    None, ``"auto"`` (the mesh's lowest point along up) or a height along up. ``gimbal_pitch``: None
    takes :data:`viewplan.optics.GIMBAL_PITCH_DEG` once a ground is set.
    """
    if up == "auto":
        suffix = Path(source).suffix.lower() if source is not None else ""
        up, why = ("+y", f"the {suffix} convention") if suffix in Y_UP_SUFFIXES else \
            ("+z", f"the {suffix} convention" if suffix else "the default for arrays")
    else:
        why = "given"
    axis = np.array(AXES[up])
    height = None
    if ground == "auto":
        height = float((mesh.vertices @ axis).min())
    elif ground is not None:
        height = float(ground)
    pitch = gimbal_pitch if gimbal_pitch is not None else (GIMBAL_PITCH_DEG if height is not None else None)
    return Frame(up, why, height, float(min_altitude), None if pitch is None else tuple(map(float, pitch)),
                 min_clearance)


def pitch_deg(forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(n,) degrees above the horizon of (n, 3) unit view directions."""
    return np.degrees(np.arcsin(np.clip(forward @ up, -1.0, 1.0)))


def constrain(cams: vc.Cameras, f: Frame, mesh: Mesh | None = None) -> tuple[vc.Cameras, dict]:
    """The candidates a drone can take in frame ``f``, and ``{reason: count}`` of those dropped:
    ``below_min_altitude`` (under the ground plus the minimum altitude), ``gimbal_pitch`` (pitch
    outside the range) and ``clearance`` (nearer ``mesh``'s surface than ``f.min_clearance``). A camera
    that breaks several counts under the first.

    Raises
    ------
    InvalidInputError
        When no candidate is left (``field`` is ``cameras``).
    """
    up = f.vector
    keep = np.ones(len(cams), dtype=bool)
    dropped = {}
    if f.floor is not None:
        low = cams.position @ up < f.floor
        dropped["below_min_altitude"] = int(low.sum())
        keep &= ~low
    if f.gimbal_pitch is not None:
        p = pitch_deg(cams.forward, up)
        out = keep & ((p < f.gimbal_pitch[0] - 1e-9) | (p > f.gimbal_pitch[1] + 1e-9))
        dropped["gimbal_pitch"] = int(out.sum())
        keep &= ~out
    if f.min_clearance is not None and mesh is not None:
        near = keep.copy()
        near[keep] = surface_distance(cams.position[keep], mesh) < f.min_clearance
        dropped["clearance"] = int(near.sum())
        keep &= ~near
    if keep.all():
        return cams, dropped
    if not keep.any():
        reasons = ", ".join(f"{n} {why.replace('_', ' ')}" for why, n in dropped.items() if n)
        raise InvalidInputError(f"every candidate camera breaks the scene's limits ({reasons}); lower "
                                "min_altitude, widen gimbal_pitch or choose other cameras", "cameras")
    idx = np.flatnonzero(keep)
    return vc.make(cams.position[idx], cams.forward[idx], cams.up[idx], cams.yfov[idx], cams.znear[idx],
                   cams.zfar[idx], cams.width, cams.height), dropped
