"""Type tests for values at the edge (a JobSpec, a camera document, visibility settings): Python and
NumPy numbers pass, ``bool`` does not (it is an ``int`` to Python, never a count or a length here)."""

from __future__ import annotations

import math
import numbers

from .errors import InvalidInputError


def is_int(x) -> bool:
    return type(x) is int or (isinstance(x, numbers.Integral) and not isinstance(x, bool))  # fast path first


def is_real(x) -> bool:
    return type(x) in (float, int) or (isinstance(x, numbers.Real) and not isinstance(x, bool))


def is_finite(x) -> bool:
    return is_real(x) and math.isfinite(x)


def check_triangulation_angle(value) -> tuple[float, float]:
    """``(min, max)`` degrees with 0 <= min < max <= 180, as floats; raises
    :class:`viewplan.errors.InvalidInputError` naming ``triangulation_angle``."""
    try:
        lo, hi = (float(x) for x in value)
    except (TypeError, ValueError):
        lo = hi = math.nan
    if not (0 <= lo < hi <= 180):
        raise InvalidInputError("must be MIN,MAX degrees with 0 <= MIN < MAX <= 180", "triangulation_angle")
    return lo, hi


def check_pair_views(views_per_face: int) -> None:
    """A triangulation range needs two views per face or more."""
    if views_per_face < 2:
        raise InvalidInputError("needs views_per_face of 2 or more (a pair of views per face)", "triangulation_angle")
