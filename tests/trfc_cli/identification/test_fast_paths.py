"""The fast paths of issue 16 against the straightforward code they replace.

Each fast path is compared with a plain reference on simulated data: bit-identical where
it performs the same arithmetic in another order of loops, or within a stated tolerance
where the arithmetic itself differs (the reason is given with each tolerance).
"""

import numpy as np
import pytest
from scipy import signal
from trfc.identification.spectral import welch_spectra


@pytest.mark.parametrize(("nperseg", "size"), [(62, 20_001), (100, 9_000), (31, 62)])
def test_welch_spectra_is_scipys_csd_and_welch(nperseg, size):
    rng = np.random.default_rng(3)
    u = rng.standard_normal(size) + 0.5
    y = np.convolve(u, [0.5, 0.3, 0.2], mode="same") + 0.1 * rng.standard_normal(size)
    freq, s_uy, s_uu = welch_spectra(u, y, nperseg=nperseg, rate_hz=250.0)
    ref_freq, ref_uy = signal.csd(u, y, fs=250.0, nperseg=nperseg)
    _, ref_uu = signal.welch(u, fs=250.0, nperseg=nperseg)
    np.testing.assert_array_equal(freq, ref_freq)
    # the same sums, the segments transformed in one batch and averaged in another order:
    # equal to round-off of a few hundred segments (1e-16 each), far below 1e-11
    np.testing.assert_allclose(s_uy, ref_uy, rtol=1e-11, atol=0)
    np.testing.assert_allclose(s_uu, ref_uu, rtol=1e-11, atol=0)
