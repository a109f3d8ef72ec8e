"""Type tests for values at the edge (a JobSpec, a camera document, visibility settings): Python and
NumPy numbers pass, ``bool`` does not (it is an ``int`` to Python, never a count or a length here)."""

from __future__ import annotations

import math
import numbers


def is_int(x) -> bool:
    return type(x) is int or (isinstance(x, numbers.Integral) and not isinstance(x, bool))  # fast path first


def is_real(x) -> bool:
    return type(x) in (float, int) or (isinstance(x, numbers.Real) and not isinstance(x, bool))


def is_finite(x) -> bool:
    return is_real(x) and math.isfinite(x)
