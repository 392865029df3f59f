"""Issue #14's targets, every one measured in one run on this machine:
``python benchmarks/targets.py [--repeat 3] [--json benchmarks/targets.json]``.

- the machine: its CPU as LLVM names it, whether it has AVX-512, dgemm's GFLOP/s on one and on
  two threads (numpy's BLAS, 3000 x 3000, best of 3), and the ceiling #14 defines from it
  (`_ceiling`): the two-thread dgemm rate over the floating-point work of one vehicle-step, as
  `instruction_mix.py` last counted it (`instruction_mix.json`, paper-asmc-noise);
- batch throughput (`run_batch`, 512 runs of 10 s, a fresh process per scenario running
  `pipeline.KERNEL`, kernels loaded first): paper-asmc, paper-fl and paper-asmc-noise on two
  threads, wall M vehicle-steps/s, and on one thread, for the scaling from one core to two;
- the kernel alone for 1000 noisy 45 s missions (`run_batch`, paper-asmc-noise), wall s;
- the commands end to end, as `pipeline.py` measures them: ``quadctl sweep paper-asmc-noise
  --runs 1000``, a sweep of 20000 x 5 s against its kernel (throughput ratio, peak memory),
  ``quadctl reproduce --seeds 5`` into a new report and again into the same one.

Each number is the best of ``--repeat`` (fastest wall, highest throughput, largest peak
memory), the measurements interleaved round by round so that they share the machine's load.
Prints a Markdown table of target, measured and met; nothing here is asserted.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from _ceiling import counted_flops, dgemm_gflops, host
from pipeline import KERNEL, _best, _env, _json, measurements

SCENARIOS = ("paper-asmc", "paper-fl", "paper-asmc-noise")
TARGET_MS = {"paper-asmc": 50.0, "paper-fl": 50.0, "paper-asmc-noise": 30.0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    env = _env(None)
    cmds = {k: v for k, v in measurements(quick=False).items() if k != "help"}
    got: dict = {"machine": [], "kernel_1000": [], **{k: [] for k in cmds}}
    got |= {f"batch/{s}/{th}": [] for s in SCENARIOS for th in (1, 2)}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        print("warm-up", file=sys.stderr, flush=True)
        for s in SCENARIOS:
            _json(KERNEL, [64, 1.0, s, 2], env, d)
        for _, fn in measurements(quick=True).values():
            fn(env, d)
        for r in range(args.repeat):
            got["machine"].append({"dgemm_gflops_1": dgemm_gflops(1),
                                   "dgemm_gflops_2": dgemm_gflops(2)})
            for s in SCENARIOS:
                for th in (2, 1):
                    got[f"batch/{s}/{th}"].append(_json(KERNEL, [512, 10.0, s, th], env, d))
            got["kernel_1000"].append(_json(KERNEL, [1000, 45.0, "paper-asmc-noise", 2], env, d))
            for name, (_, fn) in cmds.items():
                got[name].append(fn(env, d))
            print(f"[{r + 1}/{args.repeat}] done", file=sys.stderr, flush=True)

    m = {f: max(x[f] for x in got["machine"]) for f in ("dgemm_gflops_1", "dgemm_gflops_2")}
    m |= host()
    flops, counted = counted_flops()
    ceiling = m["dgemm_gflops_2"] * 1e9 / flops / 1e6
    best = {k: {f: _best(v, f) for f in v[0]} for k, v in got.items() if k != "machine"}
    rows = []

    def row(target, measured, met):
        rows.append({"target": target, "measured": measured, "met": bool(met)})

    for s in SCENARIOS:
        two, one = best[f"batch/{s}/2"]["Msteps_s"], best[f"batch/{s}/1"]["Msteps_s"]
        row(f"batch throughput, {s}, 2 cores >= {TARGET_MS[s]:g} M vehicle-steps/s",
            f"{two:.1f} M/s ({two / ceiling:.0%} of the ceiling; 1 core {one:.1f} M/s, "
            f"scaling {two / one:.2f}x)", two >= TARGET_MS[s])
    k = best["kernel_1000"]["wall_s"]
    row("kernel of 1000 noisy 45 s missions <= 1.5 s", f"{k:.2f} s", k <= 1.5)
    sw = best["sweep"]["wall_s"]
    row("`quadctl sweep paper-asmc-noise --runs 1000` end to end <= 3 s", f"{sw:.2f} s", sw <= 3)
    # The round with the best ratio, its two throughputs (measured side by side in it).
    sh = max(got["short"], key=lambda x: x["sweep_over_kernel"])
    ratio = sh["sweep_over_kernel"]
    row("sweep of 20000 x 5 s within 20 % of its kernel's throughput, memory bounded",
        f"{ratio:.2f} of the kernel ({sh['sweep_Msteps_s']:.1f} against "
        f"{sh['kernel_Msteps_s']:.1f} M/s in that round), peak "
        f"{best['short']['peak_rss_mb']:.0f} MB", ratio >= 0.8)
    rc, rw = best["reproduce"]["cold_wall_s"], best["reproduce"]["warm_wall_s"]
    row("`quadctl reproduce` end to end <= 5 s (into a new report)",
        f"{rc:.2f} s into a new report, {rw:.2f} s into the same one", rc <= 5)

    print(f"\nmachine: {m['cpu']}, AVX-512 {'yes' if m['avx512'] else 'no'}, dgemm "
          f"{m['dgemm_gflops_1']:.1f} GFLOP/s on one thread, {m['dgemm_gflops_2']:.1f} on two; "
          f"ceiling {ceiling:.1f} M vehicle-steps/s on two cores ({flops:.0f} flops per "
          f"vehicle-step, counted by instruction_mix.py for {counted}); best of {args.repeat}\n")
    print("| target (#14) | measured | met |\n|---|---|---|")
    for r in rows:
        print(f"| {r['target']} | {r['measured']} | {'yes' if r['met'] else 'no'} |")
    if args.json:
        args.json.write_text(json.dumps({"machine": m, "ceiling_M_per_s_2_cores": ceiling,
                                         "flops_per_vehicle_step": flops, "targets": rows,
                                         "raw": got}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
