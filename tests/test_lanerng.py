"""The lane generator (`quadctl.sensors.lanerng`) against numpy: the same PCG64 words, the same
ziggurat tables, the same standard normals bit for bit on each lane's own stream (rejection
paths included, counted), the same Generator states afterwards, and N(0, 1) statistics."""

from __future__ import annotations

import math
import os
import re
import subprocess
import sys
import textwrap

import llvmlite.binding as llvm
import numba
import numpy as np
import pytest
from numba import njit
from scipy import stats

from quadctl._jit import ERROR_MODEL, LANES, borrow
from quadctl.sensors.lanerng import (
    FI, KI, KI_SIGNED, VECTOR_DRAWS, WI, ZIGGURAT_NOR_INV_R, ZIGGURAT_NOR_R, _negate_if,
    _negate_if_py, _normals_by_lane, _normals_in_vectors, _pcg_step, _pcg_step_wide,
    _pcg_step_wide_py, _u52_to_double, normal_scalar, normals_block, normals_lanes, pcg_lanes,
    pcg_next64, pcg_next_double, pcg_restore, pcg_seeded,
)

SEEDS = [20260 + 7919 * lane for lane in range(LANES)]
STEPS = 2000            # 2000 x 6 x 32 = 384k normals: ~100 tail draws, ~5000 wedge tests
SENTINEL = -7.25
# The ways `_run` draws a step's rows: row by row (`normals_lanes`), and the two compiled forms
# of `normals_block`, of which `VECTOR_DRAWS` picks one for this CPU.
ROWS, IN_VECTORS, BY_LANE = 0, 1, 2
CHOSEN = IN_VECTORS if VECTOR_DRAWS else BY_LANE


@njit(error_model=ERROR_MODEL)
def _run(P, masks, rows, n, form):
    """Draw `rows` normals per step for the lanes masks[s] (< n), in the way `form` (ROWS,
    IN_VECTORS, BY_LANE); E starts every step at SENTINEL. Returns E of every step."""
    E = np.empty((rows, LANES))
    out = np.empty((masks.shape[0], rows, LANES))
    for s in range(masks.shape[0]):
        E[:, :] = SENTINEL
        if form == IN_VECTORS:
            _normals_in_vectors(P, masks[s], E, rows, n)
        elif form == BY_LANE:
            _normals_by_lane(P, masks[s], E, rows, n)
        else:
            for i in range(rows):
                normals_lanes(P, masks[s], E[i], n)
        out[s] = E
    return out


@njit(error_model=ERROR_MODEL)
def _scalar(P, lane, k):
    """k words, k doubles and k normals of one lane, in that order."""
    words = np.empty(k, dtype=np.uint64)
    doubles = np.empty(k)
    normals = np.empty(k)
    for i in range(k):
        words[i] = pcg_next64(P, lane)
    for i in range(k):
        doubles[i] = pcg_next_double(P, lane)
    for i in range(k):
        normals[i] = normal_scalar(P, lane)
    return words, doubles, normals


@njit(error_model=ERROR_MODEL)
def _next_to_an_overload(P, active, E, out):
    """Every kernel once, inlined into a function that also inlines an overload (`borrow`):
    numba then runs a dead-code pass over the whole function, which must keep the stores."""
    out = borrow(out)
    out[0] = np.float64(pcg_next64(P, 0) >> np.uint64(11))
    out[1] = pcg_next_double(P, 1)
    out[2] = normal_scalar(P, 2)
    normals_lanes(P, active, E[0], LANES)
    _normals_in_vectors(P, active, E, 6, LANES)
    _normals_by_lane(P, active, E, 6, LANES)


def _walk(words, n):
    """numpy's random_standard_normal replayed in plain Python on a stream of raw PCG64 words:
    the first n normals and how often each path of the ziggurat was taken."""
    w = np.asarray(words, dtype=np.uint64)
    idx = (w & np.uint64(0xFF)).astype(np.int64)
    rabs = (w >> np.uint64(9)) & np.uint64(0x000FFFFFFFFFFFFF)
    x = rabs * WI[idx]
    x = np.where((w >> np.uint64(8)) & np.uint64(1) == 1, -x, x)
    accepted = (rabs < KI[idx]).tolist()
    u = ((w >> np.uint64(11)) * 2.0 ** -53).tolist()
    idx, rabs, x = idx.tolist(), rabs.tolist(), x.tolist()
    counts = dict(tail=0, tail_retry=0, wedge_accept=0, wedge_reject=0)
    out = []
    pos = 0
    while len(out) < n:
        j = pos
        pos += 1
        if accepted[j]:
            out.append(x[j])
            continue
        if idx[j] == 0:
            counts["tail"] += 1
            while True:
                xx = -ZIGGURAT_NOR_INV_R * math.log1p(-u[pos])
                yy = -math.log1p(-u[pos + 1])
                pos += 2
                if yy + yy > xx * xx:
                    break
                counts["tail_retry"] += 1
            out.append(-(ZIGGURAT_NOR_R + xx) if (rabs[j] >> 8) & 1 else ZIGGURAT_NOR_R + xx)
            continue
        f0, f1 = FI[idx[j] - 1], FI[idx[j]]
        pos += 1
        if (f0 - f1) * u[pos - 1] + f1 < math.exp(-0.5 * x[j] * x[j]):
            counts["wedge_accept"] += 1
            out.append(x[j])
        else:
            counts["wedge_reject"] += 1
    return np.array(out), counts


@pytest.fixture(scope="module", params=[IN_VECTORS, BY_LANE], ids=["in_vectors", "by_lane"])
def block_run(request):
    """STEPS blocks of 6 normals in all 32 lanes by each form of `normals_block`, and each
    lane's numpy stream."""
    P = pcg_lanes([np.random.default_rng(s) for s in SEEDS])
    out = _run(P, np.ones((STEPS, LANES), dtype=np.bool_), 6, LANES, request.param)
    ref = np.stack([np.random.default_rng(s).standard_normal(STEPS * 6) for s in SEEDS], axis=1)
    return P, out, ref


def test_pcg_words_and_doubles_are_numpys():
    g = np.random.default_rng(11)
    ref = np.random.default_rng(11)
    words, doubles, normals = _scalar(pcg_lanes([g]), 0, 5000)
    np.testing.assert_array_equal(words, ref.bit_generator.random_raw(5000))
    np.testing.assert_array_equal(doubles, ref.random(5000))
    np.testing.assert_array_equal(normals, ref.standard_normal(5000))


def test_ziggurat_tables_are_their_construction_from_r():
    """Marsaglia & Tsang's (2000) construction with 256 strips of equal area v from the tail's
    start r alone (v = r f(r) + the tail's area, f(x) = exp(-x^2/2)), against the tables."""
    r, n, m = ZIGGURAT_NOR_R, 256, 2.0 ** 52
    v = r * math.exp(-0.5 * r * r) + math.sqrt(math.pi / 2) * math.erfc(r / math.sqrt(2))
    q = v / math.exp(-0.5 * r * r)
    k, w, f = np.zeros(n), np.zeros(n), np.zeros(n)
    k[0], w[0], w[n - 1], f[0], f[n - 1] = r / q * m, q / m, r / m, 1.0, math.exp(-0.5 * r * r)
    x_next, x_i = r, r
    for i in range(n - 2, 0, -1):
        x_i = math.sqrt(-2.0 * math.log(v / x_next + math.exp(-0.5 * x_next * x_next)))
        k[i + 1] = x_i / x_next * m
        f[i] = math.exp(-0.5 * x_i * x_i)
        w[i] = x_i / m
        x_next = x_i
    assert KI[1] == 0 and KI.dtype == np.uint64 and len(WI) == len(FI) == n
    assert np.max(np.abs(k - KI.astype(float))) / m < 1e-12
    np.testing.assert_allclose(w, WI, rtol=1e-12, atol=0)
    np.testing.assert_allclose(f, FI, rtol=1e-12, atol=0)
    assert abs(ZIGGURAT_NOR_INV_R * r - 1.0) < 4e-16


def test_blocks_are_each_lanes_numpy_stream_with_every_rejection_path(block_run):
    P, out, ref = block_run
    got = out.reshape(STEPS * 6, LANES)        # step-major, then row: each lane's draw order
    bad = np.argwhere(got != ref)
    assert bad.size == 0, f"first mismatches (draw, lane): {bad[:5].tolist()}"
    totals = dict(tail=0, tail_retry=0, wedge_accept=0, wedge_reject=0)
    for lane, seed in enumerate(SEEDS):
        words = np.random.default_rng(seed).bit_generator.random_raw(int(STEPS * 6 * 1.05))
        walked, counts = _walk(words, STEPS * 6)
        np.testing.assert_array_equal(walked, ref[:, lane])
        for key in totals:
            totals[key] += counts[key]
    # In the 384k draws (these seeds): 91 tails (6 of them drawing a second pair), 3016 passed
    # and 2554 failed wedge tests.
    assert totals["tail"] >= 50 and totals["tail_retry"] >= 1, totals
    assert totals["wedge_accept"] >= 2000 and totals["wedge_reject"] >= 1500, totals


def test_some_lanes_active_each_step_still_draw_their_own_streams():
    rng = np.random.default_rng(5)
    steps, n = 400, 29                          # lanes 29..31 never draw
    masks = rng.random((steps, LANES)) < 0.6
    for form in (ROWS, IN_VECTORS, BY_LANE):
        gens = [np.random.default_rng(s) for s in SEEDS]
        P = pcg_lanes(gens)
        P0 = P.copy()
        out = _run(P, masks, 6, n, form)
        for lane in range(LANES):
            on = masks[:, lane] & (lane < n)
            k = int(on.sum()) * 6
            ref = np.random.default_rng(SEEDS[lane]).standard_normal(k)
            np.testing.assert_array_equal(out[on, :, lane].reshape(-1), ref)
            assert np.all(out[~on, :, lane] == SENTINEL)      # not drawn: E untouched
        np.testing.assert_array_equal(P[:, n:], P0[:, n:])    # lanes >= n: state untouched
        np.testing.assert_array_equal(P[2:], P0[2:])          # increments never change


def test_restore_leaves_each_generator_where_numpy_would():
    gens = [np.random.default_rng(s) for s in SEEDS[:20]]
    refs = [np.random.default_rng(s) for s in SEEDS[:20]]
    for g, ref in zip(gens[:3], refs[:3]):       # a buffered 32-bit half word, to be kept
        g.integers(0, 2 ** 32, dtype=np.uint32)
        ref.integers(0, 2 ** 32, dtype=np.uint32)
    masks = np.random.default_rng(9).random((300, LANES)) < 0.5
    P = pcg_lanes(gens)
    _run(P, masks, 6, len(gens), CHOSEN)
    pcg_restore(gens, P)
    for lane, (g, ref) in enumerate(zip(gens, refs)):
        ref.standard_normal(int(masks[:, lane].sum()) * 6)
        assert g.bit_generator.state == ref.bit_generator.state, lane
        assert g.integers(0, 2 ** 32, dtype=np.uint32) == ref.integers(0, 2 ** 32,
                                                                        dtype=np.uint32)
        np.testing.assert_array_equal(g.standard_normal(50), ref.standard_normal(50))
    assert refs[0].bit_generator.state["has_uint32"] == 0    # the half word was used above


def test_state_updates_survive_inlining_next_to_an_overload():
    gens = [np.random.default_rng(s) for s in SEEDS]
    P = pcg_lanes(gens)
    E, out = np.zeros((6, LANES)), np.zeros(3)
    for _ in range(30):                          # 30 x 13 normals a lane: rejections included
        _next_to_an_overload(P, np.ones(LANES, dtype=np.bool_), E, out)
    pcg_restore(gens, P)
    for lane, (g, seed) in enumerate(zip(gens, SEEDS)):
        ref = np.random.default_rng(seed)
        for _ in range(30):                      # lanes 0 and 1 take a word, lane 2 a normal
            if lane < 2:
                ref.bit_generator.random_raw(1)
            ref.standard_normal(14 if lane == 2 else 13)
        assert g.bit_generator.state == ref.bit_generator.state, lane


def test_lane_state_array_layout_and_padding():
    gens = [np.random.default_rng(s) for s in SEEDS[:3]]
    P = pcg_lanes(gens)
    assert P.shape == (4, LANES) and P.dtype == np.uint64 and P.flags.c_contiguous
    assert not P[:, 3:].any()
    st = gens[1].bit_generator.state["state"]
    assert (int(P[0, 1]) << 64) | int(P[1, 1]) == st["state"]
    assert (int(P[2, 1]) << 64) | int(P[3, 1]) == st["inc"]


# Seeds of one and of two 32-bit words, the word boundary and the int64 limit.
EDGE_SEEDS = [0, 1, 2, 12345, 2**31 - 1, 2**31, 2**32 - 1, 2**32, 2**32 + 1, 2**33,
              2**53 + 7, 2**62, 2**63 - 2, 2**63 - 1]


def test_seeded_states_are_those_of_default_rng():
    """`pcg_seeded` (numpy's SeedSequence and PCG64 seeding, compiled) gives the state of
    default_rng(seed) for every seed: the edge seeds and 4096 random ones below 2^63."""
    rs = np.random.default_rng(2026).integers(0, 2**63 - 1, 4096, dtype=np.int64, endpoint=True)
    small = np.random.default_rng(2027).integers(0, 2**32, 1024, dtype=np.int64)
    groups = [EDGE_SEEDS] + [rs[k:k + LANES] for k in range(0, rs.size, LANES)]
    groups += [small[k:k + LANES] for k in range(0, small.size, LANES)]
    for seeds in groups:
        P = pcg_seeded(seeds)
        Q = pcg_lanes([np.random.default_rng(int(s)) for s in seeds])
        np.testing.assert_array_equal(P, Q, err_msg=f"seeds {list(seeds)[:4]}...")
    # ... and so the same draws: the lanes' normals are each Generator's own.
    P = pcg_seeded(EDGE_SEEDS)
    E = np.zeros((6, LANES))
    normals_block(P, np.ones(LANES, dtype=np.bool_), E, 6, len(EDGE_SEEDS))
    for lane, seed in enumerate(EDGE_SEEDS):
        np.testing.assert_array_equal(E[:, lane], np.random.default_rng(seed).standard_normal(6))
    assert not P[:, len(EDGE_SEEDS):].any()


@pytest.mark.parametrize("spawn", [1, 7, 2**32 - 1])
def test_seeded_spawned_states_are_those_of_the_spawned_streams(spawn):
    """With a spawn key: the state of default_rng(SeedSequence(seed, spawn_key=(spawn,))), the
    way a run's wind stream is made (`quadctl.sim.engine.wind_generator`, key 1)."""
    from quadctl.sim.engine import wind_generator

    rs = np.random.default_rng(spawn).integers(0, 2**63 - 1, 256, dtype=np.int64)
    for seeds in [EDGE_SEEDS] + [rs[k:k + LANES] for k in range(0, rs.size, LANES)]:
        want = [np.random.default_rng(np.random.SeedSequence(int(s), spawn_key=(spawn,)))
                for s in seeds]
        np.testing.assert_array_equal(pcg_seeded(seeds, spawn=spawn), pcg_lanes(want))
    np.testing.assert_array_equal(pcg_seeded(EDGE_SEEDS, spawn=1),
                                  pcg_lanes([wind_generator(s) for s in EDGE_SEEDS]))


def test_seeded_refuses_what_default_rng_would_not_take_here():
    with pytest.raises(ValueError, match="negative"):
        pcg_seeded([3, -1])
    with pytest.raises(ValueError, match="lanes"):
        pcg_seeded(range(LANES + 1))
    with pytest.raises(ValueError, match="spawn key"):
        pcg_seeded([1], spawn=2**32)
    assert not pcg_seeded([]).any()


@pytest.mark.parametrize("bit_generator", [np.random.MT19937, np.random.PCG64DXSM,
                                           np.random.Philox, np.random.SFC64])
def test_other_bit_generators_are_refused(bit_generator):
    gens = [np.random.default_rng(1), np.random.Generator(bit_generator(2))]
    with pytest.raises(ValueError, match=r"lane 1: .*PCG64 only, not " + bit_generator.__name__):
        pcg_lanes(gens)
    P = pcg_lanes(gens[:1])
    with pytest.raises(ValueError, match="PCG64 only"):
        pcg_restore(gens, P)


def test_wrong_inputs_are_refused():
    with pytest.raises(ValueError, match="lanes"):
        pcg_lanes([np.random.default_rng(i) for i in range(LANES + 1)])
    with pytest.raises(ValueError, match="lane 0"):
        pcg_lanes([np.random.RandomState(0)])
    gens = [np.random.default_rng(1), np.random.default_rng(2)]
    P = pcg_lanes(gens)
    with pytest.raises(ValueError, match="increment"):
        pcg_restore(gens[::-1], P)
    with pytest.raises(ValueError, match="uint64"):
        pcg_restore(gens, P.astype(np.int64))


def test_normals_are_standard_normal(block_run):
    _, out, _ = block_run
    x = out.reshape(-1)
    n = x.size
    assert abs(x.mean()) < 5 / math.sqrt(n)
    assert abs(x.var() - 1.0) < 5 * math.sqrt(2 / n)
    assert abs(stats.skew(x)) < 5 * math.sqrt(6 / n)
    assert abs(stats.kurtosis(x)) < 5 * math.sqrt(24 / n)
    assert stats.kstest(x, "norm").pvalue > 1e-3
    # The tail beyond r comes from the idx = 0 path: its share is 2 Phi(-r) ~ 2.6e-4.
    p_tail = math.erfc(ZIGGURAT_NOR_R / math.sqrt(2))
    assert abs(np.mean(np.abs(x) > ZIGGURAT_NOR_R) - p_tail) < 5 * math.sqrt(p_tail / n)


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="pure Python: nothing is compiled")
def test_compiled_equals_the_same_code_uncompiled():
    """The compiled kernels against their own source run as plain Python (NUMBA_DISABLE_JIT=1):
    a short masked run whose draws take the wedge and the tail paths, both forms of
    `normals_block` in turn, step by step."""
    steps = 40
    code = textwrap.dedent(f"""
        import sys
        import numpy as np
        from quadctl.sensors.lanerng import (
            _normals_by_lane, _normals_in_vectors, normal_scalar, pcg_lanes, pcg_seeded)
        seeds = {SEEDS!r}
        masks = np.random.default_rng(3).random(({steps}, 32)) < 0.9
        with np.errstate(over="ignore"):
            P = pcg_seeded(seeds)
        assert (P == pcg_lanes([np.random.default_rng(s) for s in seeds])).all()
        with np.errstate(over="ignore"):
            P2 = pcg_seeded({EDGE_SEEDS!r})
        assert (P2 == pcg_lanes([np.random.default_rng(s) for s in {EDGE_SEEDS!r}])).all()
        E = np.zeros((6, 32))
        vals = []
        with np.errstate(over="ignore"):
            for s in range({steps}):
                (_normals_in_vectors if s % 2 else _normals_by_lane)(P, masks[s], E, 6, 32)
                vals.extend(E.reshape(-1).tolist())
            vals.extend(normal_scalar(P, 5) for _ in range(200))
        sys.stdout.write(" ".join(float(v).hex() for v in vals) + " ")
        sys.stdout.write(" ".join(str(int(v)) for v in P.reshape(-1)))
    """)
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    fields = res.stdout.split()
    nvals = steps * 6 * LANES + 200
    py_vals = np.array([float.fromhex(v) for v in fields[:nvals]])
    py_P = np.array([int(v) for v in fields[nvals:]], dtype=np.uint64).reshape(4, LANES)

    masks = np.random.default_rng(3).random((steps, LANES)) < 0.9
    P = pcg_lanes([np.random.default_rng(s) for s in SEEDS])
    E = np.zeros((6, LANES))
    vals = []
    for s in range(steps):
        (_normals_in_vectors if s % 2 else _normals_by_lane)(P, masks[s], E, 6, LANES)
        vals.extend(E.reshape(-1).tolist())
    vals.extend(normal_scalar(P, 5) for _ in range(200))
    np.testing.assert_array_equal(np.array(vals), py_vals)
    np.testing.assert_array_equal(P, py_P)
    # The run took both rejection paths in some lane.
    tails = wedges = 0
    for lane, seed in enumerate(SEEDS):
        k = int(masks[:, lane].sum()) * 6
        _, counts = _walk(np.random.default_rng(seed).bit_generator.random_raw(2 * k + 50), k)
        tails += counts["tail"]
        wedges += counts["wedge_accept"] + counts["wedge_reject"]
    assert tails >= 1 and wedges >= 50, (tails, wedges)


@njit(error_model=ERROR_MODEL)
def _steps_both_ways(s, inc, out):
    for i in range(s.shape[0]):
        a = _pcg_step(s[i, 0], s[i, 1], inc[i, 0], inc[i, 1])
        b = _pcg_step_wide(s[i, 0], s[i, 1], inc[i, 0], inc[i, 1])
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = a[0], a[1], b[0], b[1]


def test_the_128_bit_step_is_the_step_from_32_bit_halves():
    """`_pcg_step_wide` (128-bit integers, for scalar code) against `_pcg_step` (32-bit halves,
    for vector code), compiled, and against Python's integers, on random states and on the
    words where carries and the wrap-around at 2^128 happen."""
    rng = np.random.default_rng(17)
    top = np.uint64(2 ** 64 - 1)
    edges = np.array([[0, 0], [0, top], [top, top], [top, 0], [1, top], [top, 1]],
                     dtype=np.uint64)
    s = np.concatenate([edges, rng.integers(0, 2 ** 64, (20_000, 2), dtype=np.uint64)])
    inc = np.concatenate([edges[::-1], rng.integers(0, 2 ** 64, (20_000, 2), dtype=np.uint64)])
    out = np.zeros((len(s), 4), dtype=np.uint64)
    _steps_both_ways(s, inc, out)
    np.testing.assert_array_equal(out[:, :2], out[:, 2:])
    mult = 0x2360ED051FC65DA44385DF649FCCF645
    for i in list(range(len(edges))) + [100, 5000, 19_999]:
        v = (((int(s[i, 0]) << 64) | int(s[i, 1])) * mult
             + ((int(inc[i, 0]) << 64) | int(inc[i, 1]))) % 2 ** 128
        assert (int(out[i, 2]), int(out[i, 3])) == (v >> 64, v & (2 ** 64 - 1))
        assert tuple(int(w) for w in _pcg_step_wide_py(*s[i], *inc[i])) == (v >> 64,
                                                                              v & (2 ** 64 - 1))


def test_negation_by_the_sign_bit_is_negation():
    @njit(error_model=ERROR_MODEL)
    def negate(x, sign, out):
        for i in range(x.size):
            out[i] = _negate_if(x[i], sign[i])

    x = np.concatenate([[0.0, -0.0, 1.0, -2.5, np.inf, -np.inf, 5e-324, 1.7976931348623157e308],
                        np.random.default_rng(4).standard_normal(10_000)])
    for sign in (np.zeros(x.size, dtype=np.uint64), np.ones(x.size, dtype=np.uint64)):
        out = np.empty_like(x)
        negate(x, sign, out)
        ref = np.array([_negate_if_py(v, w) for v, w in zip(x, sign)])
        np.testing.assert_array_equal(out.view(np.uint64), ref.view(np.uint64))
        np.testing.assert_array_equal(ref.view(np.uint64), (-x if sign[0] else x).view(np.uint64))


@pytest.mark.parametrize("env, vector", [
    ({"NUMBA_CPU_NAME": "generic"}, False),
    ({"NUMBA_CPU_NAME": "znver1", "NUMBA_CPU_FEATURES": "+64bit,+avx,+avx2,+fma,-avx512f"}, False),
    ({"NUMBA_CPU_NAME": "icelake-server", "NUMBA_CPU_FEATURES": "+64bit,+avx2,+avx512f"}, True),
])
def test_the_form_drawn_follows_the_compile_target(env, vector):
    """`normals_block` draws in vectors exactly when numba compiles for AVX-512."""
    code = ("from quadctl.sensors import lanerng as r; "
            "print(r.VECTOR_DRAWS, r.normals_block is r._normals_in_vectors)")
    clean = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_CPU")}
    res = subprocess.run([sys.executable, "-c", code], env={**clean, **env},
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.split() == [str(vector), str(vector)]
    assert normals_block is (_normals_in_vectors if VECTOR_DRAWS else _normals_by_lane)


def test_the_52_bit_word_to_double_is_the_exact_conversion():
    """`_u52_to_double` (2^52 + w from its bits, minus 2^52) is the exact double of every word
    the ziggurat makes (0 <= w < 2^52): at both ends, around powers of two and on random words;
    and the signed bounds are the unsigned ones (all below 2^52, so both compares agree)."""
    @njit(error_model=ERROR_MODEL)
    def convert(w, out):
        for i in range(w.size):
            out[i] = _u52_to_double(w[i])

    rng = np.random.default_rng(7)
    edges = [0, 1, 2, 3, 2 ** 52 - 1, 2 ** 52 - 2] + [2 ** k + d for k in range(1, 52)
                                                      for d in (-1, 0, 1)]
    w = np.concatenate([np.array(edges, dtype=np.uint64),
                        rng.integers(0, 2 ** 52, 100_000, dtype=np.uint64)])
    out = np.empty(w.size)
    convert(w, out)
    assert np.array_equal(out, np.array([float(int(v)) for v in w]))
    assert int(KI.max()) < 2 ** 52 and np.array_equal(KI_SIGNED.astype(np.uint64), KI)


def _llvm_vectorises_a_table_lookup():
    """Whether LLVM, tuned for this CPU, vectorises a plain loop of table lookups (with
    gathers). Its cost models for CPUs whose gathers are slow (AMD Zen 1-3, Intel Haswell and
    Broadwell) keep such a loop scalar, and with it the ziggurat's."""
    @njit(error_model=ERROR_MODEL)
    def lookups(table, idx, out, n):
        for i in range(n):
            out[i] = table[idx[i] & 255] * 2.0

    lookups(np.zeros(256), np.zeros(LANES, dtype=np.uint64), np.zeros(LANES), LANES)
    return re.search(r"\bvp?gather", lookups.inspect_asm(lookups.signatures[0])) is not None


@pytest.mark.skipif(numba.config.DISABLE_JIT, reason="pure Python: nothing is compiled")
@pytest.mark.skipif("+avx2" not in llvm.get_host_cpu_features().flatten().split(","),
                    reason="SIMD gathers need AVX2")
def test_the_lane_loop_is_vectorised():
    """The common case compiles to SIMD code: packed 32 x 32 -> 64-bit multiplies for the LCG
    and gathers for the ziggurat tables (a scalar loop has neither), wherever LLVM vectorises
    table lookups at all on this CPU (the word-to-double conversion and the acceptance test
    are vector operations of AVX2 since 0.7.2: `_u52_to_double`, `KI_SIGNED`). On an AVX-512
    target (`VECTOR_DRAWS`) it must be: that is the promise the choice of `normals_block`
    rests on, even where LLVM keeps the plain probe loop scalar (AMD Zen 5, whose cost model
    takes gathers only with enough vector work around them)."""
    if not VECTOR_DRAWS and not _llvm_vectorises_a_table_lookup():
        pytest.skip("LLVM keeps table lookups scalar on this CPU (slow gathers)")
    @njit(error_model=ERROR_MODEL)          # not cached: numba inspects only fresh code
    def one_draw(P, active, out):
        normals_lanes(P, active, out, LANES)

    P = pcg_lanes([np.random.default_rng(s) for s in SEEDS])
    out = np.zeros(LANES)
    one_draw(P, np.ones(LANES, dtype=np.bool_), out)
    asm = one_draw.inspect_asm(one_draw.signatures[0])
    assert "vpmuludq" in asm and "gatherq" in asm, "lane loop not vectorised"
    np.testing.assert_array_equal(out, [np.random.default_rng(s).standard_normal()
                                        for s in SEEDS])
