"""numpy's standard normals on each lane's own PCG64 stream, drawn in SIMD lanes.

The lane engine (`quadctl.sim.lanes`) gives every run of a lane group its own
``numpy.random.default_rng(seed)``. Drawing from it in compiled code (`rng.standard_normal()`,
numba's copy of numpy's ziggurat) costs an indirect call per 64-bit word and cannot vectorise.
Here the generators' states are taken out of them into a (4, LANES) array (`pcg_lanes`), the
draws are made from that array, and the advanced states are written back (`pcg_restore`):
every lane gets exactly the bits its own Generator would have given, and the Generator ends in
exactly the state it would be in after as many `standard_normal()` calls. In use:

    P = pcg_lanes(rngs)                       # (4, LANES) uint64, from the lanes' Generators
    ...                                       # in the compiled loop, each control step:
    normals_block(P, active, E, 6, n)         # E (6, LANES): six normals per active lane
    ...                                       # E[i, l] * sigma_i is lane l's noise
    pcg_restore(rngs, P)                      # the Generators where their draws left them

The generator is PCG64 as numpy has it (O'Neill 2014, "PCG: a family of simple fast
space-efficient statistically good algorithms for random number generation", the 128-bit LCG
with the XSL RR output; numpy's ``random/src/pcg64/pcg64.h``): each 64-bit word first steps the
state, s <- s MULT + inc (mod 2^128), and then outputs the new state,

    word = rotr64(hi(s) xor lo(s), s >> 122).

The normal is numpy's ``random_standard_normal`` (``random/src/distributions/distributions.c``),
the ziggurat of Marsaglia & Tsang (2000), "The ziggurat method for generating random variables",
J. Stat. Softw. 5(8), with 256 strips: from one word, idx = its low 8 bits, then a sign bit and
a 52-bit rabs; x = +-rabs wi[idx] is returned if rabs < ki[idx] (98.5 % of the draws). Otherwise
the base strip (idx = 0) samples the tail beyond r with two doubles and log1p, any other strip
makes the wedge test with one double and exp, and a failed test starts over with a new word.

`normals_lanes` and `normals_block` make the common case in one loop over the lanes without
branches or calls, which LLVM compiles to SIMD instructions: the 128-bit multiply from 32-bit
halves, the table lookups as gathers, "not accepted" as a bit of a lane mask (and a NaN in the
output). The few lanes that were not accepted (~1.5 % of the draws: at 32 lanes, a third of
the passes has one) then finish their draw in scalar code (`normal_scalar`'s rejection paths)
from the state after that first word, as numpy continues, before the next pass. The tables
and constants are numpy's, as numba ships them (``numba.np.random._constants``, copied there
from numpy's ``ziggurat_constants.h``).

That vector loop is SIMD code only where LLVM takes the table lookups as gathers (AVX-512 CPUs);
elsewhere (AMD Zen 1-3, Intel Haswell, whose gathers are slow) it compiles to scalar code, and
`normals_block` then draws lane by lane instead: each lane's state in registers for all its rows,
stepped by 128-bit integer arithmetic, with about half the instructions of the scalar form of
the vector loop and 0.6 of its time (`VECTOR_DRAWS`; 0.7.6). The bits are the same either way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import llvmlite.binding as llvm_binding
import numba
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic
from numba.np.random import _constants as _zig

from quadctl._jit import ERROR_MODEL, LANES, flat, hot
from quadctl._jit import lane as at

# Rows of the lane state array P (4, LANES), uint64: the 128-bit state and increment of each
# lane's PCG64 as high and low 64-bit halves.
PCG_STATE_HI = 0
PCG_STATE_LO = 1
PCG_INC_HI = 2
PCG_INC_LO = 3

# numpy's PCG64 multiplier PCG_DEFAULT_MULTIPLIER_128 (pcg64.h) in 64-bit halves.
_MULT_HI = np.uint64(0x2360ED051FC65DA4)
_MULT_LO = np.uint64(0x4385DF649FCCF645)
# Its 32-bit halves, for the high word of lo(s) MULT_LO.
_MULT_LO_1 = np.uint64(0x4385DF64)
_MULT_LO_0 = np.uint64(0x9FCCF645)

_U0 = np.uint64(0)
_U1 = np.uint64(1)
_U8 = np.uint64(8)
_U9 = np.uint64(9)
_U11 = np.uint64(11)
_U32 = np.uint64(32)
_U58 = np.uint64(58)
_U63 = np.uint64(63)
_U64 = np.uint64(64)
_LOW32 = np.uint64(0xFFFFFFFF)
_LOW8 = np.uint64(0xFF)
_MANTISSA = np.uint64(0x000FFFFFFFFFFFFF)   # 52 bits
_TWO_M53 = 1.0 / 9007199254740992.0          # 2^-53, numpy's next_double

# The ziggurat of numpy's random_standard_normal: strip widths x_i / 2^52 (wi), acceptance
# bounds floor(2^52 x_{i-1} / x_i) (ki), densities exp(-x_i^2 / 2) (fi), and the tail's start r
# and 1 / r. Checked against their construction from r (tests/test_lanerng.py).
WI = np.ascontiguousarray(_zig.wi_double, dtype=np.float64)
KI = np.ascontiguousarray(_zig.ki_double, dtype=np.uint64)
# The bounds as int64 (all below 2^52): the acceptance test compares 52-bit words, and a
# signed 64-bit compare is one AVX2 instruction where an unsigned one is three.
KI_SIGNED = KI.astype(np.int64)
FI = np.ascontiguousarray(_zig.fi_double, dtype=np.float64)
ZIGGURAT_NOR_R = float(_zig.ziggurat_nor_r)
ZIGGURAT_NOR_INV_R = float(_zig.ziggurat_nor_inv_r)


# --- Python side: the Generators' states in and out ------------------------------------------

def pcg_lanes(generators: Sequence[np.random.Generator]) -> np.ndarray:
    """The PCG64 states of up to LANES Generators as a lane state array.

    Parameters
    ----------
    generators
        ``numpy.random.Generator`` objects on PCG64 bit generators (``default_rng(seed)``);
        generator l is lane l.

    Returns
    -------
    numpy.ndarray
        P, shape (4, LANES), uint64, C order: rows state_hi, state_lo, inc_hi, inc_lo
        (`PCG_STATE_HI` ...); the columns of lanes beyond ``len(generators)`` are zero.

    Raises
    ------
    ValueError
        If there are more than LANES generators, or one of them is not on PCG64.
    """
    generators = list(generators)
    if len(generators) > LANES:
        raise ValueError(f"pcg_lanes: {len(generators)} generators for {LANES} lanes")
    P = np.zeros((4, LANES), dtype=np.uint64)
    mask = (1 << 64) - 1
    for l, g in enumerate(generators):
        state = _pcg64_state(g, l)
        s, inc = int(state["state"]["state"]), int(state["state"]["inc"])
        P[PCG_STATE_HI, l] = s >> 64
        P[PCG_STATE_LO, l] = s & mask
        P[PCG_INC_HI, l] = inc >> 64
        P[PCG_INC_LO, l] = inc & mask
    return P


def pcg_seeded(seeds, spawn: int = -1) -> np.ndarray:
    """The lane state array of ``numpy.random.default_rng(seed)`` for each seed, made without
    the Generators: `pcg_lanes` of them, bit for bit, in a fortieth of the time
    (`pcg_seed_lanes`, compiled). A lane group whose Generators are only drawn from in the lanes
    (`quadctl.sim.batch.run_group`) needs no Generator objects at all.

    Parameters
    ----------
    seeds
        Up to LANES non-negative integers below 2^63; seed l is lane l.
    spawn
        If >= 0 (below 2^32), the Generators are instead
        ``default_rng(SeedSequence(seed, spawn_key=(spawn,)))``, the streams spawned from the
        seeds (a run's wind has spawn key 1: `quadctl.sim.engine.wind_generator`).

    Returns
    -------
    numpy.ndarray
        P, shape (4, LANES), uint64 (as `pcg_lanes`; lanes beyond ``len(seeds)`` are zero).
    """
    seeds = np.asarray(seeds, dtype=np.int64).reshape(-1)
    if len(seeds) > LANES:
        raise ValueError(f"pcg_seeded: {len(seeds)} seeds for {LANES} lanes")
    if len(seeds) and seeds.min() < 0:
        raise ValueError(f"pcg_seeded: seed {int(seeds.min())} is negative")
    if not -1 <= spawn < 2**32:
        raise ValueError(f"pcg_seeded: spawn key {spawn} is not a 32-bit word")
    P = np.zeros((4, LANES), dtype=np.uint64)
    pcg_seed_lanes(seeds, int(spawn), P)
    return P


def pcg_restore(generators: Sequence[np.random.Generator], P: np.ndarray) -> None:
    """Write the lane states P (from `pcg_lanes`, advanced by draws) back into the Generators.

    Each Generator's PCG64 state becomes its lane's column of P; its buffered 32-bit word
    (``has_uint32``, ``uinteger``), which 64-bit draws do not use, is kept as it was. After
    drawing k normals in lane l, Generator l is where k ``standard_normal()`` calls leave it.

    Parameters
    ----------
    generators
        The Generators P was taken from, in lane order.
    P
        Lane state array, shape (4, LANES), uint64.

    Raises
    ------
    ValueError
        If P has the wrong shape or dtype, a Generator is not on PCG64, or a lane's increment
        is not the Generator's own (P taken from other Generators).
    """
    generators = list(generators)
    P = np.asarray(P)
    if P.shape != (4, LANES) or P.dtype != np.uint64:
        raise ValueError(f"pcg_restore: P must be (4, {LANES}) uint64, not {P.shape} {P.dtype}")
    if len(generators) > LANES:
        raise ValueError(f"pcg_restore: {len(generators)} generators for {LANES} lanes")
    for l, g in enumerate(generators):
        state = _pcg64_state(g, l)
        inc = (int(P[PCG_INC_HI, l]) << 64) | int(P[PCG_INC_LO, l])
        if inc != int(state["state"]["inc"]):
            raise ValueError(f"pcg_restore: lane {l}'s increment is not its Generator's "
                             "(P was taken from other Generators)")
        s = (int(P[PCG_STATE_HI, l]) << 64) | int(P[PCG_STATE_LO, l])
        g.bit_generator.state = {
            "bit_generator": "PCG64",
            "state": {"state": s, "inc": inc},
            "has_uint32": state["has_uint32"],
            "uinteger": state["uinteger"],
        }


def _pcg64_state(g, l):
    """Generator g's bit generator state dict, checked to be PCG64's."""
    bit_generator = getattr(g, "bit_generator", None)
    state = getattr(bit_generator, "state", None)
    if not isinstance(state, dict) or state.get("bit_generator") != "PCG64":
        name = type(bit_generator).__name__ if bit_generator is not None else type(g).__name__
        raise ValueError(f"lane {l}: the lane generator reproduces numpy's PCG64 only, "
                         f"not {name} (use numpy.random.default_rng(seed))")
    return state


# --- Compiled: two primitives LLVM sees through -----------------------------------------------
#
# numba intrinsics (a struct built in registers, one instruction), called directly from the
# compiled code; under NUMBA_DISABLE_JIT, the plain Python operations. Not wrapped in
# `numba.extending.overload(..., inline="always")`: an overload so inlined into a function
# into which `hot` kernels are inlined made numba 0.68.1 lose a store to the 2-D state array
# (indexed by a constant and a variable) and draw a wrong normal after a failed wedge test
# (cf. numba issues #9778 and #10037 on IR-level inlining).

def _lowest_lane_py(mask):
    return (int(mask) & -int(mask)).bit_length() - 1


@intrinsic
def _lowest_lane_ir(typingctx, mask):
    """Index (int64) of the lowest set bit of the nonzero uint64 `mask`: one ``tzcnt``."""
    if not isinstance(mask, types.Integer):
        return None

    def codegen(context, builder, sig, args):
        tz = builder.cttz(args[0], ir.Constant(ir.IntType(1), 0))
        return context.cast(builder, tz, sig.args[0], types.int64)

    return types.int64(mask), codegen


_lowest_lane = _lowest_lane_py if numba.config.DISABLE_JIT else _lowest_lane_ir


def _u52_to_double_py(v):
    return float(int(v))


@intrinsic
def _u52_to_double_ir(typingctx, v):
    """The double of the integer 0 <= v < 2^52, exactly (the value uitofp gives): the bits of
    2^52 + v as a double, minus 2^52. An integer or, a bit cast and a subtraction, which
    vectorise on AVX2; a 64-bit integer to double conversion has no vector instruction before
    AVX-512DQ, and with it LLVM kept the ziggurat's loop scalar on such CPUs (0.7.2)."""
    if not isinstance(v, types.Integer):
        return None

    def codegen(context, builder, sig, args):
        bits = builder.or_(args[0], ir.Constant(ir.IntType(64), 0x4330000000000000))
        return builder.fsub(builder.bitcast(bits, ir.DoubleType()),
                            ir.Constant(ir.DoubleType(), 4503599627370496.0))

    return types.float64(v), codegen


_u52_to_double = _u52_to_double_py if numba.config.DISABLE_JIT else _u52_to_double_ir


def _negate_if_py(x, sign):
    return -x if sign else x


@intrinsic
def _negate_if_ir(typingctx, x, sign):
    """-x if the integer `sign` (0 or 1) is 1, else x: the double's sign bit flipped by an
    integer xor with sign << 63, which is what negation is in IEEE 754 (the same bits as
    ``-x if sign else x``, zeros included). Neither a select nor a branch: in a loop that stays
    scalar LLVM made the select a branch on the word's random sign bit, mispredicted every
    other draw, 6-10 ns a normal on the Zen 1 machine of 0.7.6."""
    if not (isinstance(x, types.Float) and isinstance(sign, types.Integer)):
        return None

    def codegen(context, builder, sig, args):
        i64 = ir.IntType(64)
        bits = builder.bitcast(args[0], i64)
        flip = builder.shl(context.cast(builder, args[1], sig.args[1], types.uint64),
                           ir.Constant(i64, 63))
        return builder.bitcast(builder.xor(bits, flip), ir.DoubleType())

    return types.float64(types.float64, sign), codegen


_negate_if = _negate_if_py if numba.config.DISABLE_JIT else _negate_if_ir


_MULT_128 = (int(_MULT_HI) << 64) | int(_MULT_LO)


def _pcg_step_wide_py(hi, lo, inc_hi, inc_lo):
    s = ((int(hi) << 64) | int(lo)) * _MULT_128 + ((int(inc_hi) << 64) | int(inc_lo))
    return np.uint64((s >> 64) & 0xFFFFFFFFFFFFFFFF), np.uint64(s & 0xFFFFFFFFFFFFFFFF)


@intrinsic
def _pcg_step_wide_ir(typingctx, hi, lo, inc_hi, inc_lo):
    """`_pcg_step` on 128-bit integers: (hi, lo) MULT + (inc_hi, inc_lo) mod 2^128, which x86-64
    computes with one widening multiply, two 64-bit multiplies and an add with carry, where the
    32-bit halves take four multiplies and a dozen shifts, masks and adds. For scalar code
    only: LLVM does not vectorise 128-bit arithmetic, so the vector pass keeps `_pcg_step`."""
    if not all(isinstance(a, types.Integer) for a in (hi, lo, inc_hi, inc_lo)):
        return None
    sig = types.UniTuple(types.uint64, 2)(types.uint64, types.uint64, types.uint64,
                                          types.uint64)

    def codegen(context, builder, sig, args):
        i64, i128 = ir.IntType(64), ir.IntType(128)
        shift = ir.Constant(i128, 64)

        def wide(h, l):
            return builder.or_(builder.shl(builder.zext(h, i128), shift), builder.zext(l, i128))

        s = builder.add(builder.mul(wide(args[0], args[1]), ir.Constant(i128, _MULT_128)),
                        wide(args[2], args[3]))
        return context.make_tuple(builder, sig.return_type,
                                  [builder.trunc(builder.lshr(s, shift), i64),
                                   builder.trunc(s, i64)])

    return sig, codegen


_pcg_step_wide = _pcg_step_wide_py if numba.config.DISABLE_JIT else _pcg_step_wide_ir


# --- Compiled: PCG64 --------------------------------------------------------------------------

@hot
def _mul_mult_lo(a):
    """The 128-bit product a MULT_LO as (high, low) 64-bit words, from 32-bit halves (32 x 32
    -> 64 bit multiplies, one SIMD instruction each; the low word reuses the cross products)."""
    a0 = a & _LOW32
    a1 = a >> _U32
    p00 = a0 * _MULT_LO_0
    p01 = a0 * _MULT_LO_1
    p10 = a1 * _MULT_LO_0
    p11 = a1 * _MULT_LO_1
    mid = (p00 >> _U32) + (p01 & _LOW32) + (p10 & _LOW32)     # < 3 2^32: no overflow
    high = p11 + (p01 >> _U32) + (p10 >> _U32) + (mid >> _U32)
    low = (mid << _U32) | (p00 & _LOW32)
    return high, low


@hot
def _pcg_step(hi, lo, inc_hi, inc_lo):
    """The LCG step (hi, lo) <- (hi, lo) MULT + (inc_hi, inc_lo) mod 2^128, in 64-bit halves:
    lo MULT_LO in full, lo MULT_HI and hi MULT_LO modulo 2^64, then the add with its carry."""
    m_hi, m_lo = _mul_mult_lo(lo)
    m_hi = m_hi + lo * _MULT_HI + hi * _MULT_LO
    n_lo = m_lo + inc_lo
    carry = _U1 if n_lo < m_lo else _U0
    return m_hi + inc_hi + carry, n_lo


# numpy's SeedSequence (``numpy/random/bit_generator.pyx``, after M. E. O'Neill's
# "Developing a seed_seq Alternative", 2015): a pool of 4 32-bit words mixed from the seed's
# 32-bit words by multiply-xorshift hashes, then the state words drawn from the pool. All
# arithmetic modulo 2^32, carried in uint64 and masked.
_SS_INIT_A = np.uint64(0x43B0D7E5)
_SS_MULT_A = np.uint64(0x931E8875)
_SS_INIT_B = np.uint64(0x8B51F9DD)
_SS_MULT_B = np.uint64(0x58F38DED)
_SS_MIX_L = np.uint64(0xCA01F9DD)
_SS_MIX_R = np.uint64(0x4973F715)
_U16 = np.uint64(16)


@hot
def _ss_hashmix(value, hc):
    """SeedSequence's ``hashmix``: returns (hashed value, next hash constant)."""
    value = value ^ hc
    hc = (hc * _SS_MULT_A) & _LOW32
    value = (value * hc) & _LOW32
    return value ^ (value >> _U16), hc


@hot
def _ss_mix(x, y):
    """SeedSequence's ``mix`` of two pool words."""
    r = (_SS_MIX_L * x - _SS_MIX_R * y) & _LOW32
    return r ^ (r >> _U16)


@hot
def _seed_state(seed, spawn):
    """The four 64-bit words of ``SeedSequence(seed).generate_state(4, numpy.uint64)`` for a
    seed 0 <= seed < 2^63 (its entropy: one 32-bit word, or two, low word first), or with
    spawn >= 0 of ``SeedSequence(seed, spawn_key=(spawn,))`` (the seed's words padded with zeros
    to the pool's 4, then the spawn key's word: one more word to mix in)."""
    s = np.uint64(seed)
    # The pool: the entropy words hashed in, zeros past its end (so that a seed below 2^32,
    # one word, and the same seed as two words with a zero high word give the same pool), ...
    hc = _SS_INIT_A
    m0, hc = _ss_hashmix(s & _LOW32, hc)
    m1, hc = _ss_hashmix(s >> _U32, hc)
    m2, hc = _ss_hashmix(_U0, hc)
    m3, hc = _ss_hashmix(_U0, hc)
    pool = [m0, m1, m2, m3]
    # ... then every word mixed into every other, so that late words affect early ones.
    for i_src in range(4):
        for i_dst in range(4):
            if i_src != i_dst:
                h, hc = _ss_hashmix(pool[i_src], hc)
                pool[i_dst] = _ss_mix(pool[i_dst], h)
    # Entropy beyond the pool (the spawn key), mixed into every word.
    if spawn >= 0:
        for i_dst in range(4):
            h, hc = _ss_hashmix(np.uint64(spawn), hc)
            pool[i_dst] = _ss_mix(pool[i_dst], h)
    # generate_state: eight 32-bit words cycling over the pool, paired little-endian.
    hb = _SS_INIT_B
    out = [_U0, _U0, _U0, _U0]
    for i in range(8):
        v = pool[i % 4] ^ hb
        hb = (hb * _SS_MULT_B) & _LOW32
        v = (v * hb) & _LOW32
        v = v ^ (v >> _U16)
        if i % 2 == 0:
            out[i // 2] = v
        else:
            out[i // 2] = out[i // 2] | (v << _U32)
    return out[0], out[1], out[2], out[3]


@njit(cache=True, nogil=True, error_model=ERROR_MODEL)
def pcg_seed_lanes(seeds, spawn, P):
    """Column l of P (4, LANES) uint64 <- the PCG64 state of ``default_rng(seeds[l])`` (spawn
    -1) or of the stream with spawn key (spawn,), for l < len(seeds) (seeds: int64,
    0 <= seed < 2^63; see `pcg_seeded`). numpy's PCG64 seeds
    itself with ``pcg64_set_seed``: from the SeedSequence words (w0, w1, w2, w3), initstate =
    w0 2^64 + w1 and initseq = w2 2^64 + w3; then inc = 2 initseq + 1, the state s = inc (one
    step from 0), s += initstate, and one more step."""
    for l in range(min(seeds.size, LANES)):
        w0, w1, w2, w3 = _seed_state(seeds[l], spawn)
        inc_hi = (w2 << _U1) | (w3 >> _U63)
        inc_lo = (w3 << _U1) | _U1
        lo = inc_lo + w1
        carry = _U1 if lo < inc_lo else _U0
        hi = inc_hi + w0 + carry
        hi, lo = _pcg_step(hi, lo, inc_hi, inc_lo)
        P[PCG_STATE_HI, l] = hi
        P[PCG_STATE_LO, l] = lo
        P[PCG_INC_HI, l] = inc_hi
        P[PCG_INC_LO, l] = inc_lo


@hot
def _pcg_output(hi, lo):
    """XSL RR: the 64-bit word of state (hi, lo): (hi xor lo) rotated right by hi >> 58."""
    v = hi ^ lo
    rot = hi >> _U58
    return (v >> rot) | (v << ((_U64 - rot) & _U63))


@hot
def _next64(ps, lane):
    """The next 64-bit word of lane `lane` (numpy's ``next_uint64``): step, then output; ps is
    the flat view of the lane state array, advanced in place."""
    hi, lo = _pcg_step_wide(ps[at(PCG_STATE_HI, lane)], ps[at(PCG_STATE_LO, lane)],
                            ps[at(PCG_INC_HI, lane)], ps[at(PCG_INC_LO, lane)])
    ps[at(PCG_STATE_HI, lane)] = hi
    ps[at(PCG_STATE_LO, lane)] = lo
    return _pcg_output(hi, lo)


@hot
def _next_double(ps, lane):
    """The next double in [0, 1) of lane `lane` (numpy's ``next_double``): the top 53 bits of a
    word times 2^-53."""
    return (_next64(ps, lane) >> _U11) * _TWO_M53


@hot
def _zig_first(r):
    """The ziggurat's common case from the word r: (x, accepted, idx, rabs), x = +-rabs wi[idx]
    and accepted = rabs < ki[idx]. Branch-free (the sign is a bit flipped: `_negate_if`)."""
    idx = np.int64(r & _LOW8)
    sign = (r >> _U8) & _U1
    rabs = (r >> _U9) & _MANTISSA
    x = _negate_if(_u52_to_double(rabs) * WI[idx], sign)
    return x, np.int64(rabs) < KI_SIGNED[idx], idx, rabs


@hot
def _zig_slow(ps, lane, x, idx, rabs):
    """The rejection paths of numpy's ``random_standard_normal`` after a first word that was
    not accepted: (the normal, True), or (x, False) when the wedge test fails and the draw
    starts over with a new word. The tail (idx = 0) always ends with a value."""
    if idx == 0:
        while True:
            xx = -ZIGGURAT_NOR_INV_R * math.log1p(-_next_double(ps, lane))
            yy = -math.log1p(-_next_double(ps, lane))
            if yy + yy > xx * xx:
                if (rabs >> _U8) & _U1:
                    return -(ZIGGURAT_NOR_R + xx), True
                return ZIGGURAT_NOR_R + xx, True
    if (FI[idx - 1] - FI[idx]) * _next_double(ps, lane) + FI[idx] < math.exp(-0.5 * x * x):
        return x, True
    return x, False


# The scalar paths are compiled once as functions of their own, not inlined at numba's IR level
# as `hot` code is: inlined into every caller, they would multiply its compile time for ~1.5 %
# of the draws; and their stores to the state stay out of reach of numba's dead-code pass in
# the caller, which can drop a store through a view (`flat`) it does not know to alias P when
# the caller also inlines an overload (`quadctl._jit.borrow`; tests/test_lanerng.py). They
# take flat views without reference counts, so a call costs a few ns.
_rare = njit(cache=True, error_model=ERROR_MODEL)


@_rare
def _word(ps, lane):
    """`_next64` as a function of its own."""
    return _next64(ps, lane)


@_rare
def _double(ps, lane):
    """`_next_double` as a function of its own."""
    return _next_double(ps, lane)


@_rare
def _normal(ps, lane):
    """One standard normal of lane `lane` by numpy's ``random_standard_normal``; ps flat."""
    while True:
        x, accepted, idx, rabs = _zig_first(_next64(ps, lane))
        if accepted:
            return x
        x, done = _zig_slow(ps, lane, x, idx, rabs)
        if done:
            return x


@_rare
def _normal_rejected(ps, lane):
    """Finish lane `lane`'s draw whose first word, the output of its current state, was not
    accepted: the rejection paths, then new draws if needed."""
    x, accepted, idx, rabs = _zig_first(_pcg_output(ps[at(PCG_STATE_HI, lane)],
                                                    ps[at(PCG_STATE_LO, lane)]))
    x, done = _zig_slow(ps, lane, x, idx, rabs)
    if done:
        return x
    return _normal(ps, lane)


@hot
def pcg_next64(P, lane):
    """The next 64-bit word (uint64) of lane `lane`'s PCG64, numpy's ``next_uint64``: the state
    steps, then the new state is output. P is the lane state array (4, LANES) uint64 (C order),
    advanced in place."""
    return _word(flat(P), lane)


@hot
def pcg_next_double(P, lane):
    """The next double in [0, 1) of lane `lane`, numpy's ``next_double``: (word >> 11) 2^-53.
    P is the lane state array (4, LANES) uint64, advanced in place."""
    return _double(flat(P), lane)


@hot
def normal_scalar(P, lane):
    """One standard normal (float64) of lane `lane`: numpy's ``random_standard_normal`` on its
    PCG64 state in P (4, LANES) uint64, advanced in place; the same bits as the lane's
    ``Generator.standard_normal()``."""
    return _normal(flat(P), lane)


@hot
def _draw_row(ps, act, o, row, n):
    """The vector pass of one draw for lanes 0..n-1 into row `row` of o (flat, row length
    LANES): each active lane steps its state once and writes the ziggurat's common-case value
    to o[lane(row, l)], or NaN if its word was not accepted; inactive lanes keep their state
    and output. Returns the bit mask (uint64, bit l for lane l) of the lanes that wrote a NaN.

    No calls in the loop, and conditional expressions that LLVM turns into selects: it compiles
    the loop to SIMD instructions (the state's rows read through a flat view with the constant
    row length LANES, the tables as gathers, the mask as an or-reduction)."""
    rejected = _U0
    for l in range(n):
        hi = ps[at(PCG_STATE_HI, l)]
        lo = ps[at(PCG_STATE_LO, l)]
        n_hi, n_lo = _pcg_step(hi, lo, ps[at(PCG_INC_HI, l)], ps[at(PCG_INC_LO, l)])
        x, accepted, idx, rabs = _zig_first(_pcg_output(n_hi, n_lo))
        a = act[l]
        ps[at(PCG_STATE_HI, l)] = n_hi if a else hi
        ps[at(PCG_STATE_LO, l)] = n_lo if a else lo
        k = at(row, l)
        o[k] = (x if accepted else math.nan) if a else o[k]
        rejected |= (_U1 << np.uint64(l)) if a & (not accepted) else _U0
    return rejected


@_rare
def _finish_row(ps, o, row, rejected):
    """The scalar pass after the vector pass of row `row`: each lane in the bit mask `rejected`
    finishes its draw by the rejection paths, from the state after its first word."""
    while rejected != _U0:
        l = _lowest_lane(rejected)
        o[at(row, l)] = _normal_rejected(ps, l)
        rejected &= rejected - _U1


@hot
def normals_lanes(P, active, out, n):
    """One standard normal for each active lane l < n into out[l], from lane l's PCG64 state
    in P: the bits of that lane's ``Generator.standard_normal()``.

    P is the lane state array (4, LANES) uint64 (C order, from `pcg_lanes`), advanced in place;
    active is (LANES,) bool; out is (LANES,) float64; n <= LANES (larger n counts as LANES).
    Inactive lanes draw nothing: their state and out[l] are left as they were. One SIMD loop
    over the lanes draws the common case; the ~1.5 % of draws it does not accept finish in
    scalar code.
    """
    ps = flat(P)
    rejected = _draw_row(ps, active, out, 0, min(n, LANES))
    if rejected != _U0:
        _finish_row(ps, out, 0, rejected)


def _vector_draws() -> bool:
    """Whether `normals_block` takes its vector pass (`_normals_in_vectors`): when the code is
    compiled for a CPU with AVX-512, else it draws lane by lane (`_normals_by_lane`).

    The vector pass is SIMD code only where LLVM's cost model takes the ziggurat's table
    lookups as gathers, which it does for AVX-512 CPUs (Intel Rocket Lake: 2.2 ns a normal) and
    not for those whose gathers are slow (AMD Zen 1-3, Intel Haswell): there it compiles to
    scalar code that still pays for the vector form (the LCG from 32-bit halves, a state
    store and an output select per lane and row), 77 instructions a normal against 42 drawn
    lane by lane (0.7.6, Zen 1; with the sign branch-free in both, 8.8 against 5.3 ns:
    benchmarks/lanerng_0.7.6.json). The target is numba's: its
    NUMBA_CPU_FEATURES if set (as `quadctl._jit` sets it on AVX-512 hosts), else the host's
    unless NUMBA_CPU_NAME names another CPU. Both forms give the same bits, so the choice
    changes no result; numba's cache is keyed by the same target."""
    features = numba.config.CPU_FEATURES
    if features is None:
        if numba.config.CPU_NAME:
            return False
        features = llvm_binding.get_host_cpu_features().flatten()
    return "+avx512f" in features.split(",")


VECTOR_DRAWS = _vector_draws()
"""The form `normals_block` takes on this process's compile target (see `_vector_draws`)."""


@hot
def _normals_in_vectors(P, active, E, rows, n):
    """`normals_block` by vector passes: for each of the rows, one SIMD loop over the lanes
    (`_draw_row`), then the scalar pass of the lanes it did not accept (`_finish_row`)."""
    ps = flat(P)
    es = flat(E)
    n = min(n, LANES)
    for i in range(min(rows, E.shape[0])):
        rejected = _draw_row(ps, active, es, i, n)
        if rejected != _U0:
            _finish_row(ps, es, i, rejected)


@hot
def _normals_by_lane(P, active, E, rows, n):
    """`normals_block` lane by lane, for CPUs where the vector pass stays scalar code: each
    active lane's state is loaded once, steps by 128-bit arithmetic (`_pcg_step_wide`) and
    draws its rows in registers, and a word the ziggurat's first test does not accept is
    finished where it occurs (`_normal_rejected`, from the state stored after that word). The
    draws of a lane are those of the vector passes in the same order, so the same bits."""
    ps = flat(P)
    es = flat(E)
    n = min(n, LANES)
    rows = min(rows, E.shape[0])
    for l in range(n):
        if not active[l]:
            continue
        hi = ps[at(PCG_STATE_HI, l)]
        lo = ps[at(PCG_STATE_LO, l)]
        inc_hi = ps[at(PCG_INC_HI, l)]
        inc_lo = ps[at(PCG_INC_LO, l)]
        for i in range(rows):
            hi, lo = _pcg_step_wide(hi, lo, inc_hi, inc_lo)
            x, accepted, idx, rabs = _zig_first(_pcg_output(hi, lo))
            if not accepted:
                ps[at(PCG_STATE_HI, l)] = hi
                ps[at(PCG_STATE_LO, l)] = lo
                x = _normal_rejected(ps, l)
                hi = ps[at(PCG_STATE_HI, l)]
                lo = ps[at(PCG_STATE_LO, l)]
            es[at(i, l)] = x
        ps[at(PCG_STATE_HI, l)] = hi
        ps[at(PCG_STATE_LO, l)] = lo


normals_block = _normals_in_vectors if VECTOR_DRAWS else _normals_by_lane
"""E[i, l] for i < rows: `rows` standard normals of each active lane l < n, in the order of
lane l's stream (E[0, l] first); the same as `rows` calls of `normals_lanes`, row by row.

P is the lane state array (4, LANES) uint64 (C order, from `pcg_lanes`), advanced in place;
active is (LANES,) bool; E is (m, LANES) float64 in C order, m >= rows (the engine's (6, LANES)
noise block, which it then scales by the standard deviations; rows beyond m are not drawn);
n <= LANES. Inactive lanes' states and columns of E are left as they were.

One of two compiled forms with the same bits, chosen for the compile target (`VECTOR_DRAWS`):
`_normals_in_vectors` on AVX-512 CPUs, `_normals_by_lane` elsewhere."""
