"""quadctl._jit.borrow: the uncounted views the simulation loop works on alias the original
memory, both ways, and only arrays and Generators can be borrowed."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit
from numba.core.errors import TypingError

from quadctl._jit import borrow


@njit
def _scale_in_place(a, c):
    v = borrow(a)
    for i in range(v.shape[0]):
        v[i] *= c
    return v[0] + a[-1]          # reads through the view and through the original


@njit
def _normals(rng, n):
    g = borrow(rng)
    out = np.empty(n)
    for i in range(n):
        out[i] = g.standard_normal()
    return out


def test_borrowed_view_aliases_the_array():
    a = np.arange(1.0, 6.0)
    assert _scale_in_place(a, 2.0) == 2.0 + 10.0
    np.testing.assert_array_equal(a, [2.0, 4.0, 6.0, 8.0, 10.0])


def test_borrowed_generator_draws_the_generators_stream():
    got = _normals(np.random.default_rng(5), 100)
    np.testing.assert_array_equal(got, np.random.default_rng(5).standard_normal(100))


def test_only_arrays_and_generators():
    @njit
    def bad(x):
        return borrow(x)

    with pytest.raises(TypingError):
        bad(1.0)
