"""The search that found the retuned gains of `quadctl study vehicles` (`RETUNED` there).

The issue (#10, section 4): "Where a controller needs retuning to fly a vehicle at all, report
both: the paper's gains as printed, and a retuned set (written down, with how it was found)."
This module is the "how it was found": a small grid over two to four scale factors of each
controller kind's printed gains (`SPACES`), flown on the study's cells of the (kind, vehicle)
(the rigid-body preset, the controller's model set to it, the ground effect on, the paper's
mission): once in each noise-free condition ``ideal`` and ``motors``, and under
``motors+noise`` on the seeds `SEARCH_SEEDS` (1000-1011, disjoint from the study's seeds
0 .. N-1 for any N up to 1000). Criterion (`Score.key`), lexicographic: the number of
noise-free conditions in which it succeeds (the study's success rule), then the success rate
under ``motors+noise``, then the smaller mean rms tracking error of the completed noisy runs.
The noise-free runs come first because a set that lands only with noise is not flying the
vehicle: without integral action, the thrust the rotors lose to noise (docs/vehicles.md) can
cancel the ground effect's lift by chance. The grid is evaluated in one batch
(`quadctl.sim.batch.run_batch`): deterministic, so the same command gives the same table.

Run it with

    python -m quadctl.experiments.retune [--kinds asmc,pid] [--vehicles paper] [--threads 1]

It prints, per (vehicle, kind), the printed gains' score and the best grid point's, and, when
the best point is kept (it succeeds in both noise-free conditions and on at least half of the
noisy search runs, `MIN_SUCCESS`, and beats the printed gains), its controller keys and search
record: the entries of `quadctl.experiments.study_vehicles.RETUNED` and `RETUNED_SEARCH`. The
study itself never searches: it flies the values written down there. The whole search (about
37 000 runs of 45 s) took 11 minutes of one core.
"""

from __future__ import annotations

import argparse
import itertools
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

SEARCH_SEEDS = tuple(range(1000, 1012))
SEARCH_CONDITION = "motors+noise"
CLEAN_CONDITIONS = ("ideal", "motors")   # flown once each (no noise: the seed does not matter)
MIN_SUCCESS = 0.5      # a best grid point below this noisy success rate is not written down


def _fl(vehicle, q, r):
    """FL: the LQR design of the printed gains (section 3, eq. (46): Q = diag(1, 10, 5, 1) on
    (e, e', e'', e'''), R = 0.01) with the weight on e times `q` and R times `r`. A larger
    weight on e alone lowers k3/k1, the ratio that sets how far an unmodelled constant vertical
    acceleration (the ground effect (3), a thrust deficit) holds the vehicle off its reference
    (FL has no integral action), without raising the gain on e''' much."""
    from quadctl.control.params import FLParams

    d = FLParams()
    return {"Q": [d.Q[0] * q, *d.Q[1:]], "R": d.R * r}


def _sm(vehicle, wf, outer, att, z):
    """ASMC / SMC: the command filter's natural frequency `wf` [rad/s] (printed 30), the
    outer-loop gains k_phi = k_theta of (36)-(37) times `outer`, the attitude rows (phi, theta,
    psi) of (28), (31) time-scaled by `att` (K_i and C_i times att), and the switching gain c3
    of the z row times `z` (for SMC, which has no ground-effect estimate, the stiffness that
    holds it against an unmodelled vertical acceleration)."""
    from quadctl.control.params import SMCParams

    d = SMCParams()
    K = list(d.K)
    C = list(d.C)
    for i in (3, 4, 5):
        K[i] *= att
        C[i] *= att
    C[2] *= z
    return {"filter_omega": float(wf), "k_phi": d.k_phi * outer, "k_theta": d.k_theta * outer,
            "K": K, "C": C}


def _pid(vehicle, outer, att, rate):
    """PID cascade: position and velocity loops time-scaled by `outer` (P gains times outer,
    I gains times outer^2), the attitude P gains times `att`, the rate loop time-scaled by
    `rate` (P times rate, I times rate^2, D unchanged)."""
    from quadctl.control.baselines.pid import PIDParams

    d = PIDParams()
    return {"kp_xy": d.kp_xy * outer, "kp_z": d.kp_z * outer,
            "kv_xy": d.kv_xy * outer, "kv_z": d.kv_z * outer,
            "kiv_xy": d.kiv_xy * outer ** 2, "kiv_z": d.kiv_z * outer ** 2,
            "k_att": [k * att for k in d.k_att],
            "k_rate": [k * rate for k in d.k_rate],
            "ki_rate": [k * rate ** 2 for k in d.ki_rate]}


def _lqr(vehicle, pos, att, r):
    """LQR: the horizontal position weights (Q on x, y) times `pos`, the attitude weights (phi,
    theta, psi) times `att`, the weights R on the moment inputs u2, u3, u4 times `r`; the
    altitude loop (Q on z, R on u1) as printed."""
    from quadctl.control.baselines.lqr_hover import LQRParams

    d = LQRParams()
    Q = list(d.Q)
    Q[0] *= pos
    Q[1] *= pos
    for i in range(3, 6):
        Q[i] *= att
    return {"Q": Q, "R": [d.R[0], *(x * r for x in d.R[1:])]}


def _geometric(vehicle, wp, wa, zeta):
    """Geometric: the printed gains' design rule (docs/baselines.md) on this vehicle's mass and
    inertia, k_x = m wp^2, k_v = 2 zeta m wp, k_R = J1 wa^2, k_Omega = 2 J1 wa: a position loop
    of natural frequency wp [rad/s] and damping ratio zeta, a critically damped attitude loop of
    natural frequency wa [rad/s] (printed: wp = 2.5, zeta = 1, wa = 20 on the paper's m = 2.5
    kg, J1 = 2 kg m^2). A lower zeta passes less of the velocity estimate's noise."""
    m, J = vehicle.mass, vehicle.Ixx
    return {"k_x": m * wp ** 2, "k_v": 2 * zeta * m * wp, "k_R": J * wa ** 2,
            "k_Omega": 2 * J * wa}


@dataclass(frozen=True)
class Space:
    """The grid of one controller kind.

    Attributes
    ----------
    factors : tuple of str
        The names of the scale factors.
    levels : tuple of tuples of float
        The values of each factor on the grid (the grid is their product).
    overrides : callable
        ``overrides(vehicle, *values) -> dict``: the controller keys of a grid point on the
        vehicle (a `RigidBodyPlant`; the geometric law's gains scale with its m and J1).
    """

    factors: tuple
    levels: tuple
    overrides: object

    def points(self):
        """Every grid point, as a tuple of factor values (the product of the levels)."""
        return list(itertools.product(*self.levels))

    def at(self, vehicle, values) -> dict:
        """The controller keys of the grid point `values` (a tuple in the order of `factors`,
        or a dict by factor name) on `vehicle` (a `RigidBodyPlant`), rounded to 4 significant
        digits as written down in `RETUNED`."""
        if isinstance(values, dict):
            values = tuple(values[f] for f in self.factors)
        return {k: _rounded(x) for k, x in self.overrides(vehicle, *values).items()}


_SM_SPACE = Space(("wf", "outer", "att", "z"),
                  ((2.0, 4.0, 8.0, 15.0, 30.0), (0.05, 0.1, 0.2, 0.5, 1.0), (0.5, 1.0, 2.0, 4.0),
                   (1.0, 3.0, 10.0)), _sm)
SPACES = {
    "fl": Space(("q", "r"), ((1.0, 10.0, 100.0, 1e3, 1e4, 1e5, 1e6),
                            (1.0, 3.0, 10.0, 30.0, 100.0)),
                _fl),
    "asmc": _SM_SPACE,
    "smc": _SM_SPACE,
    "pid": Space(("outer", "att", "rate"),
                 ((0.25, 0.5, 1.0, 2.0, 4.0), (0.125, 0.25, 0.5, 1.0), (0.125, 0.25, 0.5, 1.0)),
                 _pid),
    "lqr": Space(("pos", "att", "r"),
                 ((0.01, 0.1, 1.0), (1e-4, 1e-3, 0.01, 0.1, 1.0), (1.0, 10.0, 100.0, 1e3, 1e4)),
                 _lqr),
    "geometric": Space(("wp", "wa", "zeta"),
                       ((0.5, 1.0, 1.5, 2.5, 4.0), (2.0, 4.0, 8.0, 15.0, 25.0),
                        (0.15, 0.3, 0.6, 1.0)),
                       _geometric),
}


class Score(NamedTuple):
    """How one gain set flew the search runs of a (kind, vehicle)."""

    clean: int        # noise-free conditions (`CLEAN_CONDITIONS`) in which it succeeds
    success: float    # success rate under `SEARCH_CONDITION` over the search seeds
    rms: float        # mean rms tracking error of its completed noisy runs [m] (inf if none)

    def key(self) -> tuple:
        """The criterion, larger is better: noise-free successes, then the noisy success rate,
        then the smaller rms tracking error."""
        return (self.clean, self.success, -self.rms)

    @property
    def flies(self) -> bool:
        """Succeeds in every noise-free condition and on at least `MIN_SUCCESS` of the noisy
        search runs."""
        return self.clean == len(CLEAN_CONDITIONS) and self.success >= MIN_SUCCESS


def _rate_and_rms(runs: list) -> tuple:
    from quadctl.experiments.study_vehicles import success

    done = [r for r in runs if r["status"] == "completed"]
    rms = [math.sqrt(r["rms_error_x_m"] ** 2 + r["rms_error_y_m"] ** 2 + r["rms_error_z_m"] ** 2)
           for r in done]
    return sum(success(r) for r in runs) / len(runs), float(np.mean(rms)) if rms else math.inf


def evaluate(kind: str, vehicle: str, candidates: list, *, seeds=SEARCH_SEEDS,
             threads: int | None = None) -> list:
    """The `Score` of each controller-override dict of `candidates` ({} for the printed gains)
    on the study's cells of (kind, vehicle): one run in each noise-free condition, one per seed
    under `SEARCH_CONDITION`, all in one batch."""
    from quadctl.experiments.study_vehicles import cell_scenario
    from quadctl.sim.batch import run_batch

    seeds = tuple(seeds)
    plan = [(cond, (seeds[0],)) for cond in CLEAN_CONDITIONS] + [(SEARCH_CONDITION, seeds)]
    scs, run_seeds, slices = [], [], []
    for c in candidates:
        for cond, ss in plan:
            sc = cell_scenario(kind, vehicle, cond, controller=c)
            slices.append(slice(len(scs), len(scs) + len(ss)))
            scs += [sc] * len(ss)
            run_seeds += ss
    b = run_batch(scs, run_seeds, threads=threads)
    runs = [{"status": b.status(j), **b.metrics(j)} for j in range(len(scs))]
    out = []
    for i in range(len(candidates)):
        per = [runs[s] for s in slices[i * len(plan):(i + 1) * len(plan)]]
        clean = sum(_rate_and_rms(r)[0] == 1.0 for r in per[:-1])
        out.append(Score(clean, *_rate_and_rms(per[-1])))
    return out


@dataclass
class SearchResult:
    """The outcome of `search` for one (kind, vehicle)."""

    kind: str
    vehicle: str
    printed: Score              # the printed gains
    best: tuple                 # factor values of the best grid point
    best_score: Score
    overrides: dict             # controller keys of the best grid point
    table: list                 # [(factor values, Score)] of the whole grid

    @property
    def kept(self) -> bool:
        """The best grid point is written down as the retuned set: it flies (`Score.flies`)
        and does better than the printed gains by the criterion."""
        return self.best_score.flies and self.best_score.key()[:2] > self.printed.key()[:2]


def _rounded(value):
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    return float(f"{value:.4g}") if isinstance(value, float) else value


def search(kind: str, vehicle: str, *, seeds=SEARCH_SEEDS, threads: int | None = None,
           space: Space | None = None) -> SearchResult:
    """Fly the printed gains and every point of the kind's grid (`SPACES`) in the search runs
    (`evaluate`); the best point by `Score.key`, the first on the grid among equals."""
    from quadctl.plant.rigid_body_plant import RigidBodyPlant

    space = space or SPACES[kind]
    v = RigidBodyPlant(preset=vehicle)
    points = space.points()
    cands = [space.at(v, p) for p in points]
    scores = evaluate(kind, vehicle, [{}] + cands, seeds=seeds, threads=threads)
    table = list(zip(points, scores[1:]))
    i = max(range(len(points)), key=lambda j: scores[1 + j].key())
    return SearchResult(kind, vehicle, scores[0], points[i], scores[1 + i], cands[i], table)


def _line(s: Score) -> str:
    return (f"noise-free {s.clean}/{len(CLEAN_CONDITIONS)}, {SEARCH_CONDITION} "
            f"{100 * s.success:.0f} % (rms {s.rms:.3g} m)")


def main(argv=None) -> None:
    """The command line: search the (vehicle, kind) pairs named and print what to write down."""
    from quadctl.experiments.study_vehicles import DEFAULT_CONTROLLERS, VEHICLES

    ap = argparse.ArgumentParser(prog="python -m quadctl.experiments.retune",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--kinds", default=",".join(DEFAULT_CONTROLLERS))
    ap.add_argument("--vehicles", default=",".join(VEHICLES))
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--table", action="store_true", help="print every grid point's score")
    a = ap.parse_args(argv)
    for v in a.vehicles.split(","):
        for kind in a.kinds.split(","):
            res = search(kind, v, threads=a.threads)
            names = SPACES[kind].factors
            best = dict(zip(names, res.best))
            print(f"# {v} {kind}: printed {_line(res.printed)}; best {best}: "
                  f"{_line(res.best_score)}")
            if a.table:
                for p, s in sorted(res.table, key=lambda t: t[1].key(), reverse=True):
                    print(f"#    {dict(zip(names, p))}: {_line(s)}")
            if res.kept:
                print(f"RETUNED[{v!r}][{kind!r}] = {res.overrides!r}")
                print(f"RETUNED_SEARCH[{v!r}][{kind!r}] = ({best!r}, "
                      f"{tuple(res.printed[:2])!r}, {tuple(res.best_score[:2])!r})")
            else:
                print(f"# not kept: {v} {kind}")


if __name__ == "__main__":
    main()
