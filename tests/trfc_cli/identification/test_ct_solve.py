"""ct's window solves against `lsq.solve_moments`: the same numbers, bit for bit.

`ct_solve` repeats solve_moments' operations on the numbers ct keeps, so the test asks for
equality, not a tolerance: a difference in the last digit means an operation differs.
"""

import numpy as np
import pytest
from trfc.identification import ct_solve
from trfc.identification.lsq import solve_moments, span_moments


def _moments(windows, seed):
    """Moments of six noisy columns (the last the target) over windows, some spoiled or bad."""
    rng = np.random.default_rng(seed)
    n = 40 * windows + 200
    columns = rng.standard_normal((n, 6)) * [1.0, 30.0, 0.5, 2.0, 1.0, 1e3]
    columns[:, 4] = 1.0  # the constant regressor
    columns[:, 5] += columns[:, :4] @ [0.3, -2.0, 1.5, 0.1]
    columns[n // 3, 2] = np.nan  # spoils the windows holding it
    # two columns equal to 1e-9 over one window: invertible, but conditioned far worse than 1e12
    columns[80:140, 3] = columns[80:140, 1] * (1 + 1e-9 * rng.standard_normal(60))
    start = np.arange(windows) * 40
    return span_moments(columns, start, start + 60, trend=True)


@pytest.mark.parametrize("windows", [1, 2, 9, 500])
@pytest.mark.parametrize(
    "regressors", [[0, 1, 2, 3, 4], [0, 1, 4], [0, 1, 2, 3, 4, 6], [0, 1, 4, 6]]
)
def test_the_kept_numbers_are_solve_moments(windows, regressors):
    moments = _moments(windows, seed=windows)
    assert moments.spoiled.any() or windows < 9
    reference = solve_moments(moments, regressors, 5)
    fit = ct_solve.fit(moments, regressors, 5)
    np.testing.assert_array_equal(fit.theta, reference.theta)
    np.testing.assert_array_equal(fit.cov_a, reference.covariance[:, :2, :2])
    np.testing.assert_array_equal(fit.residual_variance, reference.residual_variance)
    alone = ct_solve.residual_variance(moments, regressors, 5)
    np.testing.assert_array_equal(alone, reference.residual_variance)
    assert np.isfinite(fit.theta[~moments.spoiled]).any()
    if windows > 2 and 3 in regressors:  # window 2 holds the near-equal columns
        assert np.isnan(fit.theta[2]).all()


def test_singular_and_not_finite_windows_give_nan_as_solve_moments_does():
    moments = _moments(9, seed=3)
    sums = moments.sums.copy()
    sums[1] = 0.0  # no data: singular
    sums[2, 0, 0] = np.inf
    bad = type(moments)(sums=sums, scale=moments.scale, spoiled=moments.spoiled, rows=moments.rows)
    fit = ct_solve.fit(bad, [0, 1, 2, 3, 4], 5)
    reference = solve_moments(bad, [0, 1, 2, 3, 4], 5)
    assert np.isnan(fit.theta[[1, 2]]).all()
    np.testing.assert_array_equal(fit.theta, reference.theta)
    np.testing.assert_array_equal(fit.cov_a, reference.covariance[:, :2, :2])
