"""Measured evidence for speeding up the compiled loop: each candidate change applied to a copy
of the package, and the whole `simulate` loop timed, against the unchanged copy.

Run: ``python benchmarks/kernel_variants.py`` (a few minutes: every variant compiles afresh).
Writes benchmarks/KERNEL_VARIANTS.md. Nothing in src/ is modified: each variant is a patched copy
in a temporary directory, imported through PYTHONPATH in its own subprocess, with its own numba
cache. Rounds are interleaved and the best of each is kept, so a busy machine biases every
variant alike. Each variant also reports whether its results are bit-identical to the base.

Variants (a patch whose anchor text is no longer in the source is reported as not applicable):

- ``error_model_numpy``: ``error_model="numpy"`` on every compiled function (no Python
  ZeroDivisionError checks on each division; a zero divisor gives inf/nan, which the loop's
  non-finite checks already end as "diverged").
- ``smc_no_slices``: the sliding-mode step indexes its work array directly instead of taking
  four slices (views) per step.
- ``reference_no_pow``: the smoothstep powers by repeated multiplication instead of ``**``.
- ``measure_index``: the sensor reads ``noise[k, i]`` instead of a row view ``noise[k]``.
- ``rk4_scalar``: `rk4_scalar.py`, a micro-benchmark of the RK4 step written on scalars
  (tuples) instead of arrays, with the same operations in the same order.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
SRC = HERE.parent / "src" / "quadctl"

TIMER = r"""
import json, sys, time
import numpy as np
import quadctl
assert quadctl.__file__.startswith(sys.argv[1]), quadctl.__file__
from quadctl.sim import engine
out = {}
for name in ("paper-asmc-noise", "paper-fl"):
    sc = quadctl.load_scenario(name)
    r = quadctl.simulate(sc)
    best = 1e9
    for _ in range(7):
        t0 = time.perf_counter(); r = quadctl.simulate(sc); best = min(best, time.perf_counter() - t0)
    tn = 1e9
    for _ in range(5):
        t0 = time.perf_counter(); engine.run_noise(sc, 0, len(r.t)); tn = min(tn, time.perf_counter() - t0)
    out[name] = {"ns_per_step": (best - tn) / len(r.t) * 1e9,
                 "digest": float(np.sum(r.x[-1] * np.arange(1, 13)))}
print(json.dumps(out))
"""


def _sub(path: Path, old: str, new: str, regex: bool = False) -> None:
    s = path.read_text()
    if regex:
        s2 = re.sub(old, new, s)
    else:
        if old not in s:
            raise LookupError(f"{path.name}: anchor not found: {old[:40]!r}")
        s2 = s.replace(old, new)
    if s2 == s:
        raise LookupError(f"{path.name}: nothing to change for {old[:40]!r}")
    path.write_text(s2)


def error_model_numpy(pkg: Path) -> None:
    if "error_model" in (pkg / "_jit.py").read_text():
        raise LookupError("already in the source (quadctl._jit sets error_model)")
    n = 0
    for p in pkg.rglob("*.py"):
        s = p.read_text()
        if "njit(cache=True" in s:
            p.write_text(s.replace("njit(cache=True", 'njit(cache=True, error_model="numpy"'))
            n += 1
    if not n:
        raise LookupError("no njit(cache=True ...) found")


def smc_no_slices(pkg: Path) -> None:
    p = pkg / "control" / "sliding_mode.py"
    for line in ("    xd = work[0:6]\n", "    dxd = work[6:12]\n", "    ddxd = work[12:18]\n",
                 "    rr = work[18:24]\n"):
        _sub(p, line, "")
    for name, off in (("ddxd", 12), ("dxd", 6), ("xd", 0), ("rr", 18)):
        _sub(p, rf"\b{name}\[", f"work[{off} + ", regex=True)


def reference_no_pow(pkg: Path) -> None:
    p = pkg / "reference" / "smoothstep.py"
    _sub(p, """    out = 0.0
    for i in range(5):
        n = 5 + i
        coef = _C[i]
        for j in range(k):
            coef *= n - j
        out += coef * tau ** (n - k)
""", """    p = 1.0
    for _ in range(5 - k):
        p *= tau
    out = 0.0
    for i in range(5):
        n = 5 + i
        coef = _C[i]
        for j in range(k):
            coef *= n - j
        out += coef * p
        p *= tau
""")


def measure_index(pkg: Path) -> None:
    k = pkg / "sim" / "kernel.py"
    e = pkg / "sensors" / "estimation.py"
    _sub(k, "measure(x, noise[k], sensor_p", "measure_k(x, noise, k, sensor_p")
    _sub(k, "from quadctl.sensors.estimation import",
         "from quadctl.sensors.estimation import measure_k,")
    s = e.read_text()
    i = s.index("def measure(")
    i = s.rindex("@", 0, i)
    j = s.find("\n\n\n", i)
    j = len(s) if j < 0 else j
    body = s[i:j]
    new = re.sub(r"def measure\(x, noise_k,", "def measure_k(x, noise, k,", body)
    new = new.replace("noise_k[i]", "noise[k, i]")
    if new == body or "noise_k" in new:
        raise LookupError("estimation.py: measure() no longer has the expected form")
    e.write_text(s[:j] + "\n\n\n" + new + s[j:])


VARIANTS = {"base": None, "error_model_numpy": error_model_numpy, "smc_no_slices": smc_no_slices,
            "reference_no_pow": reference_no_pow, "measure_index": measure_index}


def main(rounds: int = 3) -> int:
    tmp = Path(tempfile.mkdtemp(prefix="quadctl-variants-"))
    ready, notes = {}, {}
    try:
        for name, patch in VARIANTS.items():
            root = tmp / name
            shutil.copytree(SRC, root / "quadctl",
                            ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
            try:
                if patch is not None:
                    patch(root / "quadctl")
                ready[name] = root
            except LookupError as exc:
                notes[name] = f"not applicable: {exc}"
        best: dict = {}
        digests: dict = {}
        for r in range(rounds):
            for name, root in ready.items():
                env = dict(os.environ, PYTHONPATH=str(root),
                           QUADCTL_CACHE_DIR=str(tmp / "cache"))
                env.pop("NUMBA_CACHE_DIR", None)
                out = subprocess.run([sys.executable, "-c", TIMER, str(root)], env=env,
                                     capture_output=True, text=True, check=False)
                if out.returncode:
                    notes[name] = "failed: " + out.stderr.strip().splitlines()[-1]
                    continue
                res = json.loads(out.stdout.strip().splitlines()[-1])
                for sc, v in res.items():
                    b = best.setdefault(name, {})
                    b[sc] = min(b.get(sc, 1e9), v["ns_per_step"])
                    digests.setdefault(name, {})[sc] = v["digest"]
                print(f"round {r + 1}: {name}: " + ", ".join(
                    f"{sc} {v['ns_per_step']:.0f} ns" for sc, v in res.items()), file=sys.stderr)
        rk4 = subprocess.run([sys.executable, str(HERE / "rk4_scalar.py")], capture_output=True,
                             text=True, check=False)
        text = report(best, digests, notes, rk4.stdout.strip() or rk4.stderr.strip())
        (HERE / "KERNEL_VARIANTS.md").write_text(text)
        print(text)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


def report(best, digests, notes, rk4_text) -> str:
    L = ["# Kernel variants: measured speed of candidate changes", "",
         ("Generated by `python benchmarks/kernel_variants.py`: the whole `quadctl.simulate` loop "
         "(45 s at 1 kHz, noise draw subtracted), ns per control step, best of interleaved "
         "rounds, one thread. `same result` compares the final state with the base."), "",
         ("| variant | paper-asmc-noise [ns/step] | paper-fl [ns/step] | change (asmc) | "
         "same result |"), "|---|---|---|---|---|"]
    base = best.get("base", {})
    for name in VARIANTS:
        if name not in best:
            L.append(f"| {name} | - | - | - | {notes.get(name, 'not run')} |")
            continue
        b = best[name]
        a = b.get("paper-asmc-noise", float("nan"))
        ch = (a / base["paper-asmc-noise"] - 1) * 100 if base else float("nan")
        same = all(digests[name][k] == digests["base"][k] for k in digests[name])
        L.append(f"| {name} | {a:.0f} | {b.get('paper-fl', float('nan')):.0f} | {ch:+.0f}% | "
                 f"{'bit-identical' if same else 'differs (rounding)'} |")
    L += ["", "## RK4 on scalars (`benchmarks/rk4_scalar.py`)", "", "```", rk4_text, "```", ""]
    return "\n".join(L)


if __name__ == "__main__":
    sys.exit(main())
