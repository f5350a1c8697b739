"""The method registry: one estimator per name in trfc.defaults.METHODS, in that order."""

from trfc import defaults
from trfc.identification.identify import ALL_METHODS, identify
from trfc.identification.methods import ESTIMATORS

from tests.helpers import simulated


def test_registry_holds_every_method_in_the_column_order():
    assert tuple(ESTIMATORS) == defaults.METHODS == ALL_METHODS
    assert set(defaults.DEFAULT_METHODS) <= set(ESTIMATORS)
    assert defaults.DEFAULT_METHOD in defaults.DEFAULT_METHODS


def test_each_estimator_runs_under_its_name():
    log, _ = simulated(duration_s=5.0, noise=0.02)
    result = identify(log, methods=("rls", "ct"))  # asked out of order: registry order kept
    for sub in result.subsystems.values():
        assert list(sub.tracks) == ["ct", "rls"]
        assert [t.method for t in sub.tracks.values()] == ["ct", "rls"]
        assert sub.spectra is None and sub.arx_order is None
