"""A physical camera (sensor, lens, image size) and the ground sample distance it gives.

The candidates are rendered at the job's ``width`` (the image the visibility needs), with the
camera's field of view and aspect; a target ground sample distance becomes the resolution rule of
:class:`viewplan.rules.Settings` at the rendered size, so a face counts as seen only where the real
camera resolves it that finely.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from .errors import InvalidInputError

#: The pitch range of common drone gimbals, and what Litchi and DJI's WPML accept (degrees above
#: the horizon).
GIMBAL_PITCH_DEG = (-90.0, 30.0)

#: Named cameras: (sensor width mm, focal length mm, image width px, image height px), from the makers'
#: specifications.
PRESETS = {
    "phantom4pro": (13.2, 8.8, 5472, 3648),  # DJI Phantom 4 Pro, 1" sensor
    "mavic3": (17.3, 12.29, 5280, 3956),  # DJI Mavic 3 Hasselblad, 4/3 sensor
}


@dataclass(frozen=True)
class Camera:
    sensor_width_mm: float
    focal_mm: float
    width_px: int
    height_px: int

    @property
    def yfov_deg(self) -> float:
        """Vertical field of view (square pixels: the sensor's height is its width times the aspect)."""
        sensor_h = self.sensor_width_mm * self.height_px / self.width_px
        return math.degrees(2.0 * math.atan(0.5 * sensor_h / self.focal_mm))

    def gsd_mm(self, distance_m: float) -> float:
        """Ground sample distance (mm per pixel) on a surface facing the camera ``distance_m`` away."""
        return 1000.0 * distance_m * self.sensor_width_mm / (self.width_px * self.focal_mm)

    def render_height(self, width: int) -> int:
        """The rendered image's height at ``width`` pixels, keeping the camera's aspect."""
        return max(1, round(width * self.height_px / self.width_px))

    def min_resolution(self, gsd_mm: float, metres_per_unit: float, render_height: int) -> float:
        """The resolution rule (pixels per mesh unit at the rendered size) equal to ``gsd_mm`` on the
        real camera: it resolves ``1000 * metres_per_unit / gsd_mm`` pixels per mesh unit at its own
        size, and the render has ``render_height / height_px`` of its pixels."""
        return 1000.0 * metres_per_unit / gsd_mm * render_height / self.height_px

    def to_dict(self) -> dict:
        return {"sensor_width_mm": self.sensor_width_mm, "focal_mm": self.focal_mm, "width_px": self.width_px,
                "height_px": self.height_px, "yfov_deg": self.yfov_deg}


def parse_camera(text: str) -> Camera:
    """``SENSOR_MM,FOCAL_MM,WIDTH_PX,HEIGHT_PX`` or a name of :data:`PRESETS`."""
    if text in PRESETS:
        return Camera(*PRESETS[text])
    parts = str(text).split(",")
    number = re.compile(r"[0-9]+(\.[0-9]*)?|\.[0-9]+")
    if len(parts) == 4 and all(number.fullmatch(p.strip()) for p in parts) and \
            all(p.strip().isdigit() for p in parts[2:]):
        cam = Camera(float(parts[0]), float(parts[1]), int(parts[2]), int(parts[3]))
        if 0 < cam.sensor_width_mm <= 1000 and 0 < cam.focal_mm <= 10_000 and 1 <= cam.width_px <= 200_000 \
                and 1 <= cam.height_px <= 200_000:
            return cam
    raise InvalidInputError(f"expected SENSOR_MM,FOCAL_MM,WIDTH_PX,HEIGHT_PX (positive; whole pixels) or one of "
                            f"{', '.join(PRESETS)}, got {text!r}", "camera")
