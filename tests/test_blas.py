"""quadctl._blas: BLAS on one thread while runs are set up and flown, the caller's setting back
after (OpenBLAS's spinning threads took the cores from the compiled runs)."""

import threading

import numpy as np
import pytest
from threadpoolctl import ThreadpoolController

import quadctl
from quadctl._blas import one_blas_thread
from quadctl.sim import engine


def _blas_threads():
    return [lib.num_threads
            for lib in ThreadpoolController().select(user_api="blas").lib_controllers]


@pytest.fixture
def two_blas_threads():
    """BLAS at two threads around the test (whatever the machine's default), so that a limit to
    one and its restoration can both be seen."""
    ctl = ThreadpoolController()
    if not ctl.select(user_api="blas").lib_controllers:
        pytest.skip("no BLAS library that threadpoolctl can control is loaded")
    with ctl.limit(limits=2, user_api="blas"):
        yield


def test_one_blas_thread_limits_and_restores(two_blas_threads):
    assert set(_blas_threads()) == {2}
    with one_blas_thread():
        assert set(_blas_threads()) == {1}
        with one_blas_thread():           # nested: still one, and not restored by the inner exit
            assert set(_blas_threads()) == {1}
        assert set(_blas_threads()) == {1}
    assert set(_blas_threads()) == {2}


def test_on_another_thread_it_changes_nothing(two_blas_threads):
    seen = []

    def other():
        with one_blas_thread():
            seen.append(set(_blas_threads()))

    t = threading.Thread(target=other)
    t.start()
    t.join(10)
    assert seen == [{2}]
    assert set(_blas_threads()) == {2}
    # Inside a block of the main thread, the other thread's block sees the limit.
    seen.clear()
    with one_blas_thread():
        t = threading.Thread(target=other)
        t.start()
        t.join(10)
    assert seen == [{1}]
    assert set(_blas_threads()) == {2}


def test_an_error_inside_restores_the_setting(two_blas_threads):
    with pytest.raises(ZeroDivisionError), one_blas_thread():
        raise ZeroDivisionError
    assert set(_blas_threads()) == {2}


def test_kernel_inputs_does_its_algebra_on_one_blas_thread(two_blas_threads, monkeypatch):
    # The sliding-mode command filter is a matrix exponential: watch the threads it runs on.
    from quadctl.control import sliding_mode

    seen = []
    expm = sliding_mode.expm

    def watched(a):
        seen.append(set(_blas_threads()))
        return expm(a)

    monkeypatch.setattr(sliding_mode, "expm", watched)
    sc = quadctl.load_scenario("paper-asmc")
    ki = engine.kernel_inputs(sc)
    assert seen and all(s == {1} for s in seen)
    assert set(_blas_threads()) == {2}
    monkeypatch.undo()
    # The same inputs as computed with BLAS at its own setting.
    ref = engine._kernel_inputs(sc)
    np.testing.assert_array_equal(ki.ctrl_p, ref.ctrl_p)
