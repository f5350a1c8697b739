"""Subsystems and methods on a thread pool, BLAS on one thread: the same results, bit for bit."""

import threading

import numpy as np
import pytest
import trfc.identification.identify as identify_module
from numpy.testing import assert_array_equal
from threadpoolctl import threadpool_info
from trfc.errors import UsageError
from trfc.identification.identify import ALL_METHODS, identify, parallel

from tests.helpers import simulated


def _arrays(result):
    for name, sub in result.subsystems.items():
        for method, track in sub.tracks.items():
            for field in ("f0_hz", "zeta", "f0_std_hz", "flags"):
                yield f"{name}.{method}.{field}", getattr(track, field)
        if sub.spectra is not None:
            yield f"{name}.spectra.h1", sub.spectra.h1
        yield f"{name}.current", sub.current


def test_parallel_and_serial_results_are_identical():
    log, _ = simulated("paper", ((0.0, 0.8), (8.0, 0.2)), duration_s=16.0, noise=0.1, seed=3)
    serial = identify(log, methods=ALL_METHODS, workers=1)
    threaded = identify(log, methods=ALL_METHODS, workers=3)
    assert set(threaded.subsystems) == {"steering", "wheel"}
    assert list(threaded.subsystems["wheel"].tracks) == ["ct", "arx", "spectral", "rls"]
    got = dict(_arrays(threaded))
    for key, expected in _arrays(serial):
        assert_array_equal(got[key], expected, err_msg=key)  # exact: same arithmetic, other thread
    assert threaded.subsystems["steering"].arx_order == serial.subsystems["steering"].arx_order


def test_blas_is_held_to_one_thread_only_inside():
    def blas_threads():
        return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}

    np.ones((4, 4)) @ np.ones((4, 4))  # BLAS loaded
    before = blas_threads()
    with parallel(2):
        assert blas_threads() == {1}
    assert blas_threads() == before


def test_an_error_in_a_worker_reaches_the_caller():
    log, _ = simulated(duration_s=6.0, seed=1)
    with pytest.raises(UsageError, match="unknown method 'fft'"):
        identify(log, methods=("ct", "fft"), workers=2)
    with parallel(2) as pool:
        future = pool.submit(lambda: 1 / 0)
        with pytest.raises(ZeroDivisionError):
            future.result()
    with parallel(1) as pool:
        future = pool.submit(lambda: 1 / 0)
        with pytest.raises(ZeroDivisionError):
            future.result()


def test_a_subsystems_methods_start_while_the_next_is_prepared(monkeypatch):
    """Start-up (issue 16): the steering's methods use the second thread while the wheel's
    signals are still being prepared (its latency search, the longer one), not after."""
    prepare, run = identify_module._prepare, identify_module._run
    started = threading.Event()

    def wheel_waits(data, settings, *args):
        if settings.name == "wheel":
            assert started.wait(timeout=60)  # else no method ran before every preparation ended
        return prepare(data, settings, *args)

    def run_seen(prepared, name, *args):
        started.set()
        return run(prepared, name, *args)

    monkeypatch.setattr(identify_module, "_prepare", wheel_waits)
    monkeypatch.setattr(identify_module, "_run", run_seen)
    log, _ = simulated("paper", ((0.0, 0.8),), duration_s=6.0, noise=0.1, seed=4)
    result = identify(log, methods=("ct",), workers=2)
    assert set(result.subsystems) == {"steering", "wheel"}
