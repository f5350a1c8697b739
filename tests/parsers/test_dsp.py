"""parsers.dsp: scipy.signal's routines without importing it, bit for bit where it filters.

The filters, designs and discretisation must equal scipy's exactly (assert_array_equal):
trfc's results must not change by a bit for the faster start-up. The Welch pair is a
batched FFT whose sums run in another order than scipy's: equal to rounding (rtol 1e-12;
it feeds only a gate's ratio and a two-digit message).
"""

import math
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg
from numpy.testing import assert_array_equal
from scipy import signal
from trfc.parsers import dsp

RNG_SEED = 3


@pytest.mark.parametrize("order", [2, 3, 5, 6, 8])
@pytest.mark.parametrize("rate_hz", [100.0, 250.0, 997.3])
@pytest.mark.parametrize("share", [0.02, 0.2, 0.33, 0.49])
def test_butterworth_design_and_zero_phase_filter_equal_scipy(order, rate_hz, share):
    ref = signal.butter(order, share * rate_hz, fs=rate_hz, output="sos")
    sos = dsp.butter_lowpass_sos(order, share * rate_hz, rate_hz)
    assert_array_equal(sos, ref)
    x = np.random.default_rng(RNG_SEED).standard_normal(2000).cumsum()
    for padlen in (None, 0, 40):
        assert_array_equal(
            dsp.sosfiltfilt(sos, x, padlen=padlen), signal.sosfiltfilt(ref, x, padlen=padlen)
        )


def test_butterworth_refuses_a_cutoff_at_or_above_nyquist():
    with pytest.raises(ValueError, match=r"0 < Wn < fs/2 \(fs=100.0 -> fs/2=50.0\)"):
        dsp.butter_lowpass_sos(4, 50.0, 100.0)


def test_zero_phase_filter_refuses_a_signal_shorter_than_its_padding():
    sos = dsp.butter_lowpass_sos(6, 10.0, 100.0)  # 3 sections: 3 * 7 taps of padding
    with pytest.raises(ValueError, match="greater than padlen, which is 21") as mine:
        dsp.sosfiltfilt(sos, np.ones(21))
    with pytest.raises(ValueError, match="padlen") as scipy_error:
        signal.sosfiltfilt(sos, np.ones(21))
    assert str(mine.value) == str(scipy_error.value)  # callers may match scipy's message


def test_linear_filters_equal_scipy():
    rng = np.random.default_rng(RNG_SEED)
    x = rng.standard_normal(3000)
    for b, a in (
        ([1.0, -1.0], [1.0, -0.95]),
        ([1.0], [1.0, -0.999]),
        (rng.standard_normal(4), np.array([1.0, -1.2, 0.5, -0.1])),
        (np.array([0.2, 0.1]), np.array([2.0, -1.0])),  # a[0] != 1: scipy normalises
    ):
        assert_array_equal(dsp.lfilter(b, a, x), signal.lfilter(b, a, x))
    with pytest.raises(ValueError, match="recursive filters"):
        dsp.lfilter([1.0, 2.0], [1.0], x)


@pytest.mark.parametrize(("rate_hz", "corner_hz"), [(250.0, 1.0), (1000.0, 5.0), (200.0, 0.7)])
def test_first_order_hold_and_transfer_functions_equal_scipy(rate_hz, corner_hz):
    wc = 2 * math.pi * corner_hz  # ct's prefilter chain: F = wc^3 / (s + wc)^3
    a = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-(wc**3), -3 * wc**2, -3 * wc]])
    b, c, d = np.array([[0.0], [0.0], [wc**3]]), np.eye(3), np.zeros((3, 1))
    ref = signal.cont2discrete((a, b, c, d), 1.0 / rate_hz, method="foh")[:4]
    mine = dsp.cont2discrete_foh(a, b, c, d, 1.0 / rate_hz)
    for r, m in zip(ref, mine, strict=True):
        assert_array_equal(m, r)
    for k in range(3):
        num, den = signal.ss2tf(ref[0], ref[1], ref[2][k : k + 1], ref[3][k : k + 1])
        my_num, my_den = dsp.ss2tf(mine[0], mine[1], mine[2][k : k + 1], mine[3][k : k + 1])
        assert_array_equal(my_num, num)
        assert_array_equal(my_den, den)


def test_matrix_exponential_equals_scipy():
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(100):
        n = int(rng.integers(2, 7))
        a = rng.standard_normal((n, n)) * rng.choice([0.01, 1.0, 30.0])
        assert_array_equal(dsp.expm(a), scipy.linalg.expm(a))
    triangular = np.triu(rng.standard_normal((4, 4)))  # scipy's own special case
    assert_array_equal(dsp.expm(triangular), scipy.linalg.expm(triangular))


@pytest.mark.parametrize("n", [1, 2, 7, 64, 500, 1001])
def test_hann_window_equals_scipy(n):
    assert_array_equal(dsp.hann(n), signal.get_window("hann", n))


def test_the_compiled_loops_load_without_scipy_signal(tmp_path):
    """In a fresh interpreter: filtering and expm import neither scipy.signal nor scipy.linalg."""
    out = tmp_path / "filtered.npy"
    code = (
        "import sys, numpy as np\nfrom trfc.parsers import dsp\n"
        "x = np.random.default_rng(3).standard_normal(500).cumsum()\n"
        "sos = dsp.butter_lowpass_sos(6, 20.0, 250.0)\n"
        "a = np.array([[0.0, 1.0], [-4.0, -0.5]])\n"
        "np.save(sys.argv[1], np.concatenate([dsp.sosfiltfilt(sos, x), "
        "dsp.lfilter([1.0, -1.0], [1.0, -0.9], x), dsp.expm(a).ravel()]))\n"
        "print(sorted(m for m in ('scipy.signal', 'scipy.linalg') if m in sys.modules))"
    )
    run = subprocess.run(
        [sys.executable, "-c", code, str(out)], capture_output=True, text=True, check=True
    )
    assert run.stdout.strip() == "[]"
    x = np.random.default_rng(3).standard_normal(500).cumsum()
    sos = signal.butter(6, 20.0, fs=250.0, output="sos")
    expected = np.concatenate(
        [
            signal.sosfiltfilt(sos, x),
            signal.lfilter([1.0, -1.0], [1.0, -0.9], x),
            scipy.linalg.expm(np.array([[0.0, 1.0], [-4.0, -0.5]])).ravel(),
        ]
    )
    assert_array_equal(np.load(out), expected)


def test_threads_filtering_at_once_load_the_compiled_loops_once():
    """identify's threads filter at the same time, each possibly the first to load a loop.

    Seen once under load before the lock: a thread took the module another thread had
    registered but not yet initialised (AttributeError: no attribute '_sosfilt'). The race
    is rare; this runs 16 threads released at once in three fresh interpreters.
    """
    code = (
        "import sys, threading, numpy as np\nfrom trfc.parsers import dsp\n"
        "sys.setswitchinterval(1e-6)\n"  # threads switch as often as they can
        "x = np.ones(200); sos = dsp.butter_lowpass_sos(4, 10.0, 100.0)\n"
        "barrier, errors = threading.Barrier(16), []\n"
        "def run():\n    barrier.wait()\n    try:\n"
        "        dsp._compiled('_sosfilt')._sosfilt, dsp._compiled('_sigtools')._linear_filter\n"
        "        dsp.sosfiltfilt(sos, x); dsp.lfilter([1.0], [1.0, -0.5], x)\n"
        "    except Exception as err:\n        errors.append(repr(err))\n"
        "threads = [threading.Thread(target=run) for _ in range(16)]\n"
        "[t.start() for t in threads]; [t.join() for t in threads]\nprint(errors)"
    )
    for _ in range(3):  # fresh interpreters: the loops load anew in each
        run = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        )
        assert run.stdout.strip() == "[]"


def test_filtering_in_place_equals_sosfilt_bit_for_bit():
    """`sosfilt_in_place` on a slice of a buffer: sosfilt's numbers and final state, the
    state carried across pieces as across one call (the zero-phase filter's blocks)."""
    x = np.random.default_rng(11).normal(size=10_001)
    sos = dsp.butter_lowpass_sos(6, 20.0, 1000.0)
    zi = dsp.sosfilt_zi(sos) * x[0]
    expected, final = dsp.sosfilt(sos, x, zi)
    buffer = x.copy()
    state = zi.copy()
    for a in range(0, x.size, 4096):
        dsp.sosfilt_in_place(sos, buffer[a : a + 4096], state)
    assert buffer.tobytes() == expected.tobytes()
    assert state.tobytes() == final.tobytes()
