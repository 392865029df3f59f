"""The Python around the runs of `quadctl reproduce`: ``python benchmarks/study_overheads.py``.

Three costs that 0.7.1 removed, each measured in one run of this script against the way it was
done before (the baseline, run in the same process or from the same interpreter):

- **results of forked workers** (`quadctl.plotting.render.fork_map`, which shares out the
  study's runs): recorded runs (paper-asmc-noise, 45 s at 1 kHz, ~28 MB each) come back
  through a spool file on /dev/shm (shipped) against the pool's pipe (baseline: every buffer
  pickled in-band, as before 0.7.1). Wall time of the whole map, two workers, alternating.
- **g_r of a record** (`Result.derived`): `ground_effect_array` on a 45 001-row record against
  `ground_effect` called on each row (the baseline; the same bits, checked).
- **the interpreter's teardown** after a batch: seconds from the last line of a script to the
  end of its process, with `gc.freeze()` before the exit (as `quadctl.cli.main` does) and
  without.

Writes benchmarks/study_overheads.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

import quadctl
from quadctl.plant.model import ground_effect, ground_effect_array
from quadctl.plotting import render

HERE = Path(__file__).resolve().parent


def _recorded(seed):
    return quadctl.simulate("paper-asmc-noise", seed=seed)


def fork_results(n_items: int, repeats: int) -> dict:
    _recorded(0)                                   # compile (or load) the loop here, once
    rows = []
    shipped_min = render.SPOOL_MIN_BYTES
    for rep in range(repeats):
        for mode in ("spool", "pipe"):
            render.SPOOL_MIN_BYTES = shipped_min if mode == "spool" else 1 << 62
            try:
                t = time.perf_counter()
                got = list(render.fork_map(_recorded, range(n_items), workers=2))
                wall = time.perf_counter() - t
            finally:
                render.SPOOL_MIN_BYTES = shipped_min
            assert [r.seed for r in got] == list(range(n_items))
            rows.append({"repeat": rep, "mode": mode, "wall_s": wall})
    best = {m: min(r["wall_s"] for r in rows if r["mode"] == m) for m in ("spool", "pipe")}
    size = sum(a.nbytes for a in (got[0].t, got[0].x, got[0].reference, got[0].measurement,
                                  got[0].u, got[0].internals))
    return {"items": n_items, "mb_per_item": size / 1e6, "rows": rows, "best_s": best,
            "speedup": best["pipe"] / best["spool"]}


def ground_effect_rows(repeats: int) -> dict:
    pl = quadctl.load_scenario("paper-asmc").plant
    z = np.linspace(-0.1, 2.0 * pl.z0, 45_001)
    fast, slow = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        a = ground_effect_array(z, pl.A, pl.z_cg, pl.z0)
        fast.append(time.perf_counter() - t)
        t = time.perf_counter()
        b = np.array([ground_effect(zi, pl.A, pl.z_cg, pl.z0) for zi in z])
        slow.append(time.perf_counter() - t)
    assert a.tobytes() == b.tobytes()
    return {"rows": len(z), "array_s": min(fast), "per_row_s": min(slow),
            "speedup": min(slow) / min(fast)}


_SCRIPT = """
import gc, sys, time
import quadctl
from quadctl.sim.batch import run_batch
run_batch(quadctl.load_scenario("paper-asmc-noise", {{"sim.duration": 2.0}}), range(64))
{freeze}
print(repr(time.time()), flush=True)
"""


def teardown(repeats: int) -> dict:
    out = {"frozen": [], "plain": []}
    for _ in range(repeats):
        for mode in ("frozen", "plain"):
            code = _SCRIPT.format(freeze="gc.freeze()" if mode == "frozen" else "")
            p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                               check=True)
            out[mode].append(time.time() - float(p.stdout.strip().splitlines()[-1]))
    best = {m: min(v) for m, v in out.items()}
    return {"seconds": out, "best_s": best, "saved_s": best["plain"] - best["frozen"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--items", type=int, default=16)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    out = {"machine": {"python": platform.python_version(), "platform": platform.platform()},
           "quadctl": quadctl.__version__,
           "fork_results": fork_results(args.items, args.repeats),
           "ground_effect_rows": ground_effect_rows(max(args.repeats, 3)),
           "teardown": teardown(args.repeats)}
    (HERE / "study_overheads.json").write_text(json.dumps(out, indent=1))
    f, g, d = out["fork_results"], out["ground_effect_rows"], out["teardown"]
    print(f"fork_map of {f['items']} recorded runs ({f['mb_per_item']:.1f} MB each), 2 workers: "
          f"spool {f['best_s']['spool']:.2f} s, pipe {f['best_s']['pipe']:.2f} s "
          f"({f['speedup']:.2f}x)")
    print(f"g_r of {g['rows']} rows: {g['array_s'] * 1e3:.2f} ms against "
          f"{g['per_row_s'] * 1e3:.0f} ms ({g['speedup']:.0f}x)")
    print(f"teardown after a batch: {d['best_s']['frozen']:.3f} s frozen, "
          f"{d['best_s']['plain']:.3f} s plain ({d['saved_s']:.3f} s saved)")


if __name__ == "__main__":
    main()
