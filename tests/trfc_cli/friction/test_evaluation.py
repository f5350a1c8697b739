"""Accounting of estimates against a reference."""

import numpy as np
from trfc.friction.evaluation import after_changes


def test_after_changes_holds_exactly_the_rows_a_window_mixes():
    """An ideal window estimator (the mean of the true μ over its 0.314 s of data) is off
    only while its data reach back past a step: those rows, and no others, are marked.

    Estimates every 0.05 s, steps 0.8 → 0.2 at 12 s and 0.2 → 0.5 at 24 s (between rows).
    """
    hop, reach = 0.05, 0.314
    t = np.round(np.arange(0.0, 36.0, hop), 6)
    fine = np.arange(0.0, 36.0, 0.001)
    mu_fine = np.where(fine < 11.99, 0.8, np.where(fine < 23.99, 0.2, 0.5))
    mu_ref = np.interp(t, fine, mu_fine)
    estimate = np.array([mu_fine[(fine > x - reach) & (fine <= x)].mean() for x in t])
    marked = after_changes(t, mu_ref, reach_s=reach)
    mixed = np.abs(estimate - mu_ref) > 1e-9
    mixed[t < reach] = False  # the first rows' data start at 0, not a step
    np.testing.assert_array_equal(marked, mixed)
    assert marked.sum() == 2 * 7  # 0.314 s at a 0.05 s hop: 7 rows after each step


def test_after_changes_ignores_a_missing_reference():
    t = np.arange(10) * 0.1
    # a gap in the reference is no step; the change after it is
    mu_ref = np.array([0.8, 0.8, np.nan, np.nan, 0.8, 0.8, 0.2, 0.2, 0.2, 0.2])
    marked = after_changes(t, mu_ref, reach_s=0.25)
    np.testing.assert_array_equal(np.flatnonzero(marked), [6, 7, 8])  # 0.6 + 0.25 s
