"""Whole numbers at the boundary, said once: counts, sizes and label ids are never truncated."""

from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np


def exact_int(value: Any) -> Optional[int]:
    """``value`` as an int when it is one exactly: an integer, or a finite float with no
    fractional part; None for anything else (bools included: ``True`` is not a size or an id).

    Examples
    --------
    >>> exact_int(3), exact_int(4.0), exact_int(4.5), exact_int(True), exact_int("7"), exact_int(float("inf"))
    (3, 4, None, None, None, None)
    """
    if isinstance(value, (bool, np.bool_)):
        return None
    if isinstance(value, (int, np.integer)):
        return int(value)
    try:
        f = float(value)
    except (TypeError, ValueError, OverflowError):
        return None
    return int(f) if math.isfinite(f) and f.is_integer() and not isinstance(value, str) else None
