"""Three-vector arithmetic for the codels' inner loops.

``numpy.cross`` handles any shape and axis, and takes about 15 µs for two 3-vectors, where the
same six products and three differences written out take 1 µs: a 100 Hz codel calling it
twice a cycle spent more time there than in its own arithmetic. The results are the same to
the bit (same operations, same order: tests/codels/control/test_vec3.py).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

__all__ = ["cross3"]


def cross3(a: Sequence[float], b: Sequence[float]) -> np.ndarray:
    """``a × b`` for two 3-vectors (lists or arrays), as ``numpy.cross`` gives it."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])
