"""One BLAS thread while quadctl sets up and flies its runs.

A run's setup solves a few matrices of size 4 to 12 (the sliding-mode command filter's
`scipy.linalg.expm`, the LQR gains' Riccati equations, inverses). OpenBLAS, which numpy and
scipy ship, runs such calls on its thread pool, and its threads then keep spinning for ~0.1 s
in case more work comes. A batch builds its inputs and starts its own threads right after, so
that spin took the cores from the compiled runs: 256 paper-asmc-noise runs of 10 s in one batch
on one thread used 1.40 s of process CPU per second of that thread's, and short missions chunk
by chunk ran 40-50 % slower than in one batch (benchmarks/RESULTS.md, 0.6.2). One thread is
also the faster way to solve a 12 x 12 system.

`one_blas_thread` limits every BLAS found loaded (OpenBLAS, MKL, BLIS, through
`threadpoolctl`) to one thread, and puts the setting it found back when the outermost block
ends. It acts on the main thread only: OpenBLAS (0.3.30, 0.3.31 here) ignores, at times, a
change of its thread count made from another thread (measured: a limit set from a worker
thread, or a setting put back from there, did not take in some orders of calls), so a block on
another thread changes nothing. The batch engine and the sweeps set their runs up on the main
thread, and a sweep holds the block there around all its chunks.
"""

from __future__ import annotations

import threading
from contextlib import contextmanager
from functools import cache

_DEPTH = [0, None]   # main-thread blocks open, the limiter that puts the setting back


@cache
def _controller():
    # The libraries are found among those loaded when the controller is made: scipy's OpenBLAS
    # is a library of its own beside numpy's, so scipy.linalg is loaded first.
    import scipy.linalg  # noqa: F401
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


@contextmanager
def one_blas_thread():
    """Run the body with BLAS (and LAPACK) limited to one thread in this process, the setting
    found put back after the outermost block; on a thread other than the main one, the body
    alone."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if _DEPTH[0] == 0:
        _DEPTH[1] = _controller().limit(limits=1, user_api="blas")
    _DEPTH[0] += 1
    try:
        yield
    finally:
        _DEPTH[0] -= 1
        if _DEPTH[0] == 0:
            _DEPTH[1].restore_original_limits()
            _DEPTH[1] = None
