"""This machine's ceiling for the engine's work, as issue #14 defines it: dgemm's rate over the
floating-point work of one vehicle-step (for stages.py and targets.py).

The work is counted once by `instruction_mix.py` (valgrind: the flops of the compiled lane
loop, `instruction_mix.json`); dgemm's rate is measured here, in this process, so that a
number taken on one machine is never set against another machine's rate.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import llvmlite.binding as llvm
import numpy as np
from threadpoolctl import threadpool_limits

HERE = Path(__file__).resolve().parent


def dgemm_gflops(threads: int, n: int = 3000, repeats: int = 3) -> float:
    """numpy's BLAS on `threads` threads: GFLOP/s of an n x n product, best of `repeats`."""
    a, b = np.random.default_rng(0).random((2, n, n))
    with threadpool_limits(threads):
        a @ b
        best = float("inf")
        for _ in range(repeats):
            t = time.perf_counter()
            a @ b
            best = min(best, time.perf_counter() - t)
    return 2 * n ** 3 / best / 1e9


def counted_flops(scenario: str = "paper-asmc-noise") -> tuple[float, str]:
    """Flops of one vehicle-step of `scenario` as instruction_mix.py last counted them, and the
    tree and CPU it counted them on."""
    mix = json.loads((HERE / "instruction_mix.json").read_text())
    row = [r for r in mix["rows"] if r["scenario"] == scenario][-1]
    return row["flops"], f"{row['tree']} on {mix['host_cpu']}"


def host() -> dict:
    """The CPU as LLVM names it and whether it has AVX-512."""
    features = llvm.get_host_cpu_features().flatten().split(",")
    return {"cpu": llvm.get_host_cpu_name(), "avx512": "+avx512f" in features}
