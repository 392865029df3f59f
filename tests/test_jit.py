"""quadctl._jit.borrow: the uncounted views the simulation loop works on alias the original
memory, both ways, and only arrays and Generators can be borrowed. quadctl._jit.fixed_tuple:
the first entries of an array as a tuple, the same values as numba's `to_fixed_tuple`."""

from __future__ import annotations

import numba
import numpy as np
import pytest
from numba import njit
from numba.core.errors import TypingError
from numba.np.unsafe.ndarray import to_fixed_tuple

from quadctl._jit import borrow, fixed_tuple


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


@njit(inline="always")
def _bump(a, j):
    v = a[0, j] + 1.0
    a[0, j] = v
    return v


@njit
def _bump_twice(a, j):
    a = borrow(a)
    _bump(a, j)
    return _bump(a, j)         # its store is the function's last: nothing reads it afterwards


@njit
def _keep_row(m, keep):
    m = borrow(m)
    for k in range(3):
        row = (m, 0, 1, keep)      # an array in a tuple, stored through after a branch
        a = row[0]
        if row[3]:
            a[14] = k * 1.0


def test_borrow_keeps_last_store():
    """Numba 0.68's dead-code pass dropped the last store of an inlined kernel into a borrowed
    array (an inlined `borrow` defined the view in a block after its uses, so the alias
    analysis missed it): the lane engine's last metric and a generator's last state were lost.
    `borrow` is now called, not inlined, and declared an alias (quadctl._jit)."""
    a = np.full((1, 1), 7.0)
    assert _bump_twice(a, 0) == 9.0
    assert a[0, 0] == 9.0
    m = np.zeros(22)
    _keep_row(m, True)
    assert m[14] == 2.0


def test_borrowed_generator_draws_the_generators_stream():
    got = _normals(np.random.default_rng(5), 100)
    np.testing.assert_array_equal(got, np.random.default_rng(5).standard_normal(100))


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="pure Python: borrow is the identity")
def test_only_arrays_and_generators():
    @njit
    def bad(x):
        return borrow(x)

    with pytest.raises(TypingError):
        bad(1.0)


def test_borrow_is_only_taken_of_the_functions_own_parameters():
    """The rule that keeps the uncounted views safe, checked on the package's source: every
    `borrow(...)` is `name = borrow(name)` on a parameter of the enclosing function (its caller
    holds the array for the whole call), and that function is not inlined into its caller."""
    import ast
    from pathlib import Path

    import quadctl

    def own_nodes(fn):
        """The nodes of `fn`'s body, not those of the functions defined inside it (each is
        checked as a function of its own: e.g. `envs.kernel._step_of`'s `step`)."""
        todo = list(fn.body)
        while todo:
            node = todo.pop()
            yield node
            if not isinstance(node, (ast.FunctionDef, ast.Lambda)):
                todo.extend(ast.iter_child_nodes(node))

    root = Path(quadctl.__file__).parent
    checked = 0
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for fn in [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)]:
            calls = [n for n in own_nodes(fn) if isinstance(n, ast.Call)
                     and isinstance(n.func, ast.Name) and n.func.id == "borrow"]
            if not calls:
                continue
            where = f"{path.relative_to(root)}:{fn.name}"
            params = {a.arg for a in fn.args.args}
            ok = set()
            for node in own_nodes(fn):
                if (isinstance(node, ast.Assign) and isinstance(node.value, ast.Call)
                        and node.value in calls):
                    (target,) = node.targets
                    (arg,) = node.value.args
                    assert isinstance(target, ast.Name) and isinstance(arg, ast.Name), where
                    assert target.id == arg.id and arg.id in params, where
                    ok.add(node.value)
            assert ok == set(calls), f"{where}: borrow() outside `name = borrow(name)`"
            decorators = [ast.unparse(d) for d in fn.decorator_list]
            assert "hot" not in decorators, f"{where}: inlined, its caller's arrays unknown"
            checked += len(calls)
    assert checked >= 20      # the simulation loop borrows all its arrays


@njit
def _tuples(a):
    return fixed_tuple(a, 1), fixed_tuple(a, 12), fixed_tuple(a, 52)


@njit
def _numbas_tuples(a):
    return to_fixed_tuple(a, 1), to_fixed_tuple(a, 12), to_fixed_tuple(a, 52)


def _bits(values):
    """The 64 bits of each entry (NaN payloads and signed zeros told apart)."""
    return np.ascontiguousarray(values).view(np.int64)


@pytest.mark.parametrize("kind", ["float", "int", "strided", "reversed"])
def test_fixed_tuple_is_the_arrays_first_entries(kind):
    """The tuple the engine reads its parameters from: entries 0..n-1, strided views and
    integer arrays included, bit for bit, and the bits numba's `to_fixed_tuple` gives (the
    loop it replaces, 0.7.7)."""
    rng = np.random.default_rng(3)
    base = rng.standard_normal(120) * 10.0 ** rng.integers(-300, 300, 120)
    base[[5, 17, 40]] = [np.nan, -0.0, 5e-324]
    a = {"float": base[:60], "int": rng.integers(-2**62, 2**62, 60),
         "strided": base[::2], "reversed": base[::-1]}[kind]
    got = _tuples(a)
    assert [len(t) for t in got] == [1, 12, 52]
    for t in got:
        np.testing.assert_array_equal(_bits(np.array(t, dtype=a.dtype)), _bits(a[:len(t)]))
    if not numba.config.DISABLE_JIT:
        for mine, theirs in zip(got, _numbas_tuples(a)):
            np.testing.assert_array_equal(_bits(np.array(mine, dtype=a.dtype)),
                                          _bits(np.array(theirs, dtype=a.dtype)))


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="pure Python: any length is accepted")
def test_fixed_tuple_needs_a_constant_length():
    @njit
    def bad(a, n):
        return fixed_tuple(a, n)

    with pytest.raises(TypingError):
        bad(np.zeros(4), 2)
