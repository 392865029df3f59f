"""The decorator of the compiled hot path, and where its compiled code is cached.

Small kernels called once or more per simulation step are inlined into their caller at numba's
IR level (`hot`): a call that passes arrays costs ~35 ns in reference counting alone, as much as
the vector field's arithmetic.

Numba's on-disk cache checks only the time stamp of the file that defines a function, not of the
functions it inlines or calls from other files, so an edited controller could run stale inside a
cached loop. quadctl therefore keeps its cache in a directory keyed by a hash of its compiled
modules' sources (and numba's version): any change to them gets a fresh cache. The location is
``$QUADCTL_CACHE_DIR`` or ``~/.cache/quadctl``; a user-set ``NUMBA_CACHE_DIR`` is respected.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import llvmlite.binding as llvm_binding
import numba
from numba import njit, types
from numba.core import cgutils, errors, ir_utils
from numba.extending import intrinsic, overload

from quadctl import _inline_copy


def _source_digest() -> str:
    """Hash of every module of the package (and numba's version)."""
    h = hashlib.sha1(numba.__version__.encode())
    # Every module: compiled code reaches the loop through imports that need not name numba
    # (a controller decorated with quadctl.control.compiled, a plant's functions).
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        h.update(str(path.relative_to(Path(__file__).parent)).encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def cache_dir() -> Path:
    """The directory holding quadctl's compiled kernels for this exact source tree."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    base = os.environ.get("QUADCTL_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "quadctl")
    return Path(base) / f"numba-{_source_digest()}"


if not os.environ.get("NUMBA_CACHE_DIR"):
    numba.config.CACHE_DIR = str(cache_dir())

# numba's inliner copies a callee's IR in time O(blocks x variables); one memo per inlined call
# makes it linear, with the same machine code: ~5x less time to compile a loop (_inline_copy).
INLINE_MEMO = _inline_copy.install()

# LLVM vectorises a loop only if it can check, in few comparisons made before the loop, that the
# arrays it reads and writes do not overlap (default: at most 8 checks). The lane loops of
# `quadctl.sim.lanes` read and write some 30 rows of a group's state and command arrays, whose
# strides are known only at run time, and need more. These are cost-model settings of LLVM's
# loop vectoriser, for code compiled in this process: they change no result.
LLVM_OPTIONS = ("-runtime-memory-check-threshold=1024", "-vectorize-memory-check-threshold=1024")
for _option in LLVM_OPTIONS:
    llvm_binding.set_option("", _option)


def _wide_vectors() -> str | None:
    """The CPU feature string that lets LLVM use 512-bit vectors, or None to keep numba's.

    On AVX-512 CPUs LLVM's tuning prefers 256-bit vectors (older Xeons lowered their clock for
    512-bit work); the lane loops run ~1.3x faster with 512-bit ones here (docs/engine.md).
    Only when the CPU has AVX-512, the user has not set NUMBA_CPU_FEATURES or NUMBA_CPU_NAME,
    and QUADCTL_WIDE_VECTORS is not "0". Compiled code and numba's cache are keyed by the
    feature string, so code compiled either way is never mixed.
    """
    if os.environ.get("QUADCTL_WIDE_VECTORS", "1") == "0":
        return None
    if os.environ.get("NUMBA_CPU_FEATURES") or os.environ.get("NUMBA_CPU_NAME"):
        return None
    features = llvm_binding.get_host_cpu_features().flatten()
    if "+avx512f" not in features.split(","):
        return None
    return features + ",-prefer-256-bit"


if numba.config.CPU_FEATURES is None and _wide_vectors() is not None:
    numba.config.CPU_NAME = llvm_binding.get_host_cpu_name()
    numba.config.CPU_FEATURES = _wide_vectors()

# error_model="numpy": a division by zero gives inf/nan (which the engine's divergence rules turn
# into a "diverged" result) instead of raising inside the loop; it also drops the zero checks
# from every division (-15 % per step, bit-identical results).
ERROR_MODEL = "numpy"

# Runs per lane group of the lane engine (`quadctl.sim.lanes`): the row length of its structure
# of arrays, a compile-time constant so that LLVM knows the strides of the lane loops. 32 lanes
# are four AVX-512 vectors (eight AVX2 ones) per row, and a group's working set (~1 kB a lane)
# stays in the L1 and L2 caches.
LANES = 32
hot = njit(cache=True, inline="always", error_model=ERROR_MODEL)


@hot
def lane(row, col):
    """Index of (row, col) in the flat view (``a.reshape(-1)``) of a lane group's (rows, LANES)
    array: with the row length a constant, LLVM knows the strides of a loop over the lanes."""
    return row * LANES + col


# A *row* says where one run's vector of values (metrics, sensor state, measurement...) is kept
# in an array a: row = (j, s, keep), entry i at a[j + s * i]. One run's own 1-D array has the
# row `single()`; lane l of a lane group's (rows, LANES) array, seen flat, has `column(l, keep)`.
# The kernels that write such vectors (`quadctl.sim.kernel.update_metrics`,
# `quadctl.sensors.estimation.measure_row`) are written once on (array, row), for the single run
# and for the lane loop, where the constant stride LANES lets LLVM vectorise over l. `keep`
# False makes every `put` store the old value back: a lane that has ended is left as it was,
# without a branch in the lane loop.

def _flat_py(a):
    if not a.flags.c_contiguous:      # a reshaped copy would not take the loop's stores
        raise ValueError("lane arrays must be C-contiguous")
    return a.reshape(-1)


@intrinsic
def _flat_ir(typingctx, a):
    """The flat view ``a.reshape(-1)`` of the C-ordered array `a`, built in registers.

    numba's reshape calls a C helper on a copy of the shape and strides in memory, and the view
    it returns is reference-counted: LLVM then cannot keep the view's data pointer out of a
    loop that stores into it ("cannot identify array bounds"), and every call a loop makes
    with the view increments and decrements its count (a call: the loop does not vectorise).
    This view has no reference count of its own (as `borrow`): it is valid while `a` is."""
    if not (isinstance(a, types.Array) and a.layout == "C"):
        return None
    view_type = a.copy(ndim=1, layout="C")

    def codegen(context, builder, sig, args):
        src = context.make_array(sig.args[0])(context, builder, value=args[0])
        view = context.make_array(sig.return_type)(context, builder)
        context.populate_array(
            view, data=src.data, shape=cgutils.pack_array(builder, [src.nitems]),
            strides=cgutils.pack_array(builder, [src.itemsize]), itemsize=src.itemsize,
            meminfo=cgutils.get_null_value(src.meminfo.type), parent=None)
        return view._getvalue()

    return view_type(a), codegen


# flat(a): the flat view of a lane group's (rows, LANES) array, read with `lane(row, col)`;
# under NUMBA_DISABLE_JIT, ``a.reshape(-1)`` (which must then be a view, not a copy).
flat = _flat_py if numba.config.DISABLE_JIT else _flat_ir


@hot
def lane12(flat_view, col):
    """Rows 0..11 of lane `col` (the paper's 12-state, or the measured one) as a tuple, from the
    flat view of a lane group's array: constant indices, so that a lane loop reading it
    vectorises."""
    a = flat_view
    return (a[lane(0, col)], a[lane(1, col)], a[lane(2, col)], a[lane(3, col)],
            a[lane(4, col)], a[lane(5, col)], a[lane(6, col)], a[lane(7, col)],
            a[lane(8, col)], a[lane(9, col)], a[lane(10, col)], a[lane(11, col)])


def _fixed_tuple_py(a, n):
    return tuple(a[:n])


@intrinsic
def _fixed_tuple_ir(typingctx, a, n):
    """The first n entries of the 1-D array `a` as a tuple, n a literal: n loads at constant
    indices, one tuple built from them in registers.

    numba's `to_fixed_tuple` builds its tuple in a loop of `tuple_setitem` at a run-time index,
    each of which copies the whole tuple through memory: O(n^2) moves, which LLVM unrolls away
    only for the shortest tuples. Measured on Zen 1 (0.7.7): 66 ns for 12 entries, 169 ns for
    the reference's 18 (once per control step of every controller's step), 711 ns for ASMC's 34
    parameters and 1.8-2.0 us for the paper plant's 52 (once per plant step of a lane group:
    the plant's lane loop took 145 ns per vehicle, 84 without it); this form takes 2 ns for
    52. The same values (like `to_fixed_tuple`, no bounds check: `a` must have at least n
    entries)."""
    if not isinstance(n, types.IntegerLiteral):
        raise errors.RequireLiteralValue("fixed_tuple: the length must be a constant")
    if not (isinstance(a, types.Array) and a.ndim == 1):
        return None
    count = int(n.literal_value)
    tuple_type = types.UniTuple(a.dtype, count)

    def codegen(context, builder, sig, args):
        ary = context.make_array(sig.args[0])(context, builder, value=args[0])
        out = context.get_constant_undef(tuple_type)
        for i in range(count):
            ptr = cgutils.get_item_pointer(context, builder, sig.args[0], ary,
                                           [context.get_constant(types.intp, i)])
            out = builder.insert_value(out, builder.load(ptr), i)
        return out

    return tuple_type(a, n), codegen


# fixed_tuple(a, N): the first N entries of array a as a tuple, N a compile-time constant (a
# loop then knows they do not change while it stores into arrays a might alias).
fixed_tuple = _fixed_tuple_py if numba.config.DISABLE_JIT else _fixed_tuple_ir


@hot
def single():
    """The row of a 1-D array: entry i is a[i]."""
    return (0, 1, True)


@hot
def column(col, keep):
    """The row of lane `col` in the flat view of a (rows, LANES) array; stores only if `keep`."""
    return (col, LANES, keep)


@hot
def get(a, row, i):
    """Entry i of `row` in a."""
    return a[row[0] + row[1] * i]


@hot
def put(a, row, i, v):
    """Set entry i of `row` in a to v (if the row keeps its stores; else the old value stays)."""
    j = row[0] + row[1] * i
    a[j] = v if row[2] else a[j]


def borrow(obj):
    """A view of the array (or numpy Generator, or tuple of either) `obj` that numba's runtime
    does not count.

    Numba reference-counts every array variable with atomic increments and decrements. Inside
    the simulation loop, each array handed to an inlined kernel is counted on entry and exit,
    ~20 atomic operations per step that its pruning pass cannot remove across branches and
    loops: 40 % of the step time on the profile, and contention between threads whose runs share
    parameter arrays. The view returned in compiled code has a null meminfo, so those operations
    reduce to a null test. It is only valid while `obj` itself is alive: call it on arguments of
    the function that uses the view (the caller holds them), never on a temporary.

    Called from Python (the loop run uncompiled, as the Python controller path does, or under
    NUMBA_DISABLE_JIT) it is the identity: Python has no reference counts to save.
    """
    return obj


@intrinsic
def _borrowed_view(typingctx, obj):
    """The compiled body of `borrow`: `obj` with its meminfo and parent set to null."""
    if not isinstance(obj, (types.Array, types.NumPyRandomGeneratorType)):
        return None

    def codegen(context, builder, sig, args):
        view = cgutils.create_struct_proxy(sig.return_type)(context, builder, value=args[0])
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        return view._getvalue()

    return obj(obj), codegen


@intrinsic
def _borrowed_tuple(typingctx, obj):
    """`borrow` of a homogeneous tuple of arrays or Generators: each element borrowed (the lane
    engine's per-lane generators)."""
    if not (isinstance(obj, types.UniTuple)
            and isinstance(obj.dtype, (types.Array, types.NumPyRandomGeneratorType))):
        return None

    def codegen(context, builder, sig, args):
        out = cgutils.get_null_value(context.get_value_type(sig.return_type))
        for i in range(obj.count):
            item = builder.extract_value(args[0], i)
            view = cgutils.create_struct_proxy(obj.dtype)(context, builder, value=item)
            view.meminfo = cgutils.get_null_value(view.meminfo.type)
            view.parent = cgutils.get_null_value(view.parent.type)
            out = builder.insert_value(out, view._getvalue(), i)
        return out

    return obj(obj), codegen


@overload(borrow)
def _borrow_overload(obj):
    if isinstance(obj, types.UniTuple) and isinstance(
            obj.dtype, (types.Array, types.NumPyRandomGeneratorType)):
        def impl_tuple(obj):
            return _borrowed_tuple(obj)

        return impl_tuple
    if not isinstance(obj, (types.Array, types.NumPyRandomGeneratorType)):
        return None

    def impl(obj):
        return _borrowed_view(obj)

    return impl


def _alias_of_first_argument(lhs, args, alias_map, arg_aliases):
    ir_utils._add_alias(lhs, args[0].name, alias_map, arg_aliases)


# A borrowed view is the same memory as its array, and numba's dead-code pass (`remove_dead`)
# must know it: it keeps a store into an array that nothing reads afterwards only if the array
# aliases an argument. Two things see to it. The overload of `borrow` is not inlined into the
# numba IR: numba 0.68's alias analysis walks the blocks once, in order, and an inlined body
# puts the view's definition in a block after the statements that use it, so that the last
# store of an inlined kernel into a borrowed array was dropped (it hit the lane engine's
# metrics and the in-lane normals; LLVM inlines the compiled call anyway). And the view is
# declared an alias of its argument (tests/test_lanes.py::test_borrow_keeps_last_store).
for _name in ("borrow", "_borrowed_view", "_borrowed_tuple", "_flat_ir"):
    ir_utils.alias_func_extensions[(_name, __name__)] = _alias_of_first_argument

