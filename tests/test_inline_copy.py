"""quadctl._inline_copy: numba's inliner copies a callee's IR with one memo per inlined call,
which copies each variable once instead of once per block, and compiles to the same machine
code."""

from __future__ import annotations

import os
import re

import numpy as np
import pytest
from numba import njit
from numba.core import ir

from quadctl import _inline_copy
from quadctl._inline_copy import MEMO_COPY
from quadctl._jit import INLINE_MEMO


# A callee of many blocks (a loop with branches) inlined at several sites, and inlined into a
# callee that is inlined in turn: the shape of quadctl's kernels, small.
@njit(inline="always")
def _leaf(a, i):
    s = 0.0
    for j in range(3):
        if a[i] > j:
            s += a[i] * j
        elif a[i] < -j:
            s -= a[i]
        else:
            s -= 1.0
    return s


@njit(inline="always")
def _mid(a):
    t = 0.0
    for i in range(a.shape[0]):
        t += _leaf(a, i)
        if t > 100.0:
            t = t * 0.5
    return t + _leaf(a, 0)


def _top(a):
    return _mid(a) + _mid(a[::-1].copy())


def _top_python(a):
    """_top written out in plain Python, for the compiled value to be checked against."""
    def leaf(b, i):
        return sum(b[i] * j if b[i] > j else (-b[i] if b[i] < -j else -1.0) for j in range(3))

    def mid(b):
        t = 0.0
        for i in range(b.shape[0]):
            t += leaf(b, i)
            t = t * 0.5 if t > 100.0 else t
        return t + leaf(b, 0)

    return mid(a) + mid(a[::-1].copy())


def _machine_code(asm: str) -> str:
    """The assembly with the names that differ between two compilations of one function (the
    mangled symbols carry a compilation counter) taken out."""
    lines = [line for line in asm.splitlines() if "missing Environment" not in line]
    return re.sub(r"_ZN\w+", "SYM", "\n".join(lines))


@pytest.fixture
def count_var_copies(monkeypatch):
    counter = {"n": 0}
    plain = ir.Var.__deepcopy__

    def counting(self, memo):
        counter["n"] += 1
        return plain(self, memo)

    monkeypatch.setattr(ir.Var, "__deepcopy__", counting)
    yield counter
    MEMO_COPY.enabled = True


def test_the_inliner_copies_with_one_memo_by_default():
    if os.environ.get("QUADCTL_INLINE_MEMO", "1") == "0":
        assert not INLINE_MEMO and not _inline_copy.install()
        return
    assert INLINE_MEMO, "numba's inliner changed shape: quadctl._inline_copy is not in place"
    assert _inline_copy.install()          # idempotent


def test_one_memo_copies_each_variable_once_and_compiles_the_same_code(count_var_copies):
    if not INLINE_MEMO:
        pytest.skip("numba's inliner changed shape: quadctl._inline_copy is not in place")
    a = np.linspace(-3.0, 3.0, 7)
    compiled = {}
    for enabled in (False, True):
        MEMO_COPY.enabled = enabled
        count_var_copies["n"] = 0
        f = njit(_top)                       # a new dispatcher: compiled afresh, not cached
        value = f(a)
        compiled[enabled] = (value, count_var_copies["n"], f.inspect_asm(f.signatures[0]))
    (plain_value, plain_copies, plain_asm), (memo_value, memo_copies, memo_asm) = (
        compiled[False], compiled[True])
    assert plain_value == memo_value == pytest.approx(_top_python(a), rel=1e-15)
    # Block by block, every block's copy copied the scope with all of the callee's variables;
    # with one memo each variable is copied once per copy (~10x fewer here, for callees of
    # some 20 blocks; quadctl's loop inlines callees of hundreds).
    assert memo_copies * 5 < plain_copies
    assert _machine_code(memo_asm) == _machine_code(plain_asm)


def test_the_memo_is_only_used_inside_inline_ir():
    assert MEMO_COPY.memo is None
    x = [[1.0], [2.0]]
    y = MEMO_COPY.deepcopy(x)
    assert y == x and y[0] is not x[0]
