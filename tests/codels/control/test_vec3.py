"""cross3 gives numpy.cross's result bit for bit, for lists and arrays, over many magnitudes."""

import numpy as np

from codels.control.vec3 import cross3


def test_cross3_is_numpy_cross_to_the_bit():
    rng = np.random.default_rng(7)
    for _ in range(5000):
        a = rng.normal(size=3) * 10.0 ** rng.integers(-6, 6)
        b = rng.normal(size=3) * 10.0 ** rng.integers(-6, 6)
        assert np.array_equal(cross3(a, b), np.cross(a, b))
        assert np.array_equal(cross3(a.tolist(), b), np.cross(a.tolist(), b))


def test_cross3_of_the_axes():
    x, y, z = np.eye(3)
    assert np.array_equal(cross3(x, y), z) and np.array_equal(cross3(y, x), -z)
