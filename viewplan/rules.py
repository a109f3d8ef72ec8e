"""What decides whether a face counts as seen by a view: the rule and the limits on top of it
(docs/planning.md). Checked here, imported by the JobSpec without the renderer."""

from __future__ import annotations

from dataclasses import dataclass

from .checks import is_finite, is_int, is_real
from .errors import InvalidInputError

MODES = ("surface", "pixels")


@dataclass(frozen=True)
class Settings:
    """What decides whether a face counts as seen by a view.

    ``mode``: ``"surface"`` (default) counts a face when it owns ``min_pixels`` pixels of the ID
    buffer *or* its centroid is in the frustum and not occluded (docs/planning.md); ``"pixels"`` is
    the paper's rule alone. Limits on top of either rule (``None`` disables one):
    ``max_range`` (mesh units) camera-to-centroid distance; ``max_incidence_deg`` angle between
    the viewing ray and the face normal (either side); ``min_resolution`` (pixels per mesh unit
    along the surface) ``f_px * cos(incidence) / distance``, with ``f_px`` the focal length in pixels.
    """

    min_pixels: int = 1
    max_range: float | None = None
    max_incidence_deg: float | None = None
    mode: str = "surface"
    min_resolution: float | None = None

    def __post_init__(self):
        if self.mode not in MODES:
            raise InvalidInputError(f"must be one of {', '.join(MODES)}, got {self.mode!r}", "visibility")
        if not (is_int(self.min_pixels) and self.min_pixels >= 1):
            raise InvalidInputError(f"must be an integer >= 1, got {self.min_pixels!r}", "min_pixels")
        for name in ("max_range", "min_resolution"):
            value = getattr(self, name)
            if value is not None and not (is_finite(value) and value > 0):
                raise InvalidInputError(f"must be a positive number, got {value!r}", name)
        value = self.max_incidence_deg
        if value is not None and not (is_real(value) and 0 < value <= 90):
            raise InvalidInputError(f"must lie in (0, 90], got {value!r}", "max_incidence_deg")
