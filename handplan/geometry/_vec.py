"""Small fixed-size vector helpers for the hot path.

``numpy.cross`` costs about 10 us per call on 3-vectors (axis handling); the step calls it thousands of
times, so the 3-vector cross product is written out here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def cross(a: np.ndarray | Sequence[float], b: np.ndarray | Sequence[float]) -> np.ndarray:
    """Cross product of two 3-vectors."""
    a0, a1, a2 = a[0], a[1], a[2]
    b0, b1, b2 = b[0], b[1], b[2]
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))
