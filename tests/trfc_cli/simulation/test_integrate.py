"""The exact piecewise integrator against a general ODE solver."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import integrate
from trfc.errors import ParameterError
from trfc.simulation.integrate import Segment, simulate_piecewise
from trfc.simulation.models import steering_model, wheel_model
from trfc.simulation.vehicle import PRESETS


def _reference(segments, inputs, step, x0, times):
    """RK45 at tight tolerance, restarted at every input step (u is piecewise constant)."""
    bounds = [s.first_step for s in segments] + [inputs.shape[0]]
    out, x, t_grid = [], np.array(x0, float), 0.0
    seg_of_step = np.searchsorted(bounds, np.arange(inputs.shape[0]), side="right") - 1
    ti = 0
    for j in range(inputs.shape[0]):
        seg = segments[seg_of_step[j]]
        t0, t1 = j * step, (j + 1) * step
        want = [t for t in times[ti:] if t < t1]
        sol = integrate.solve_ivp(
            lambda _t, y, a=seg.a, bu=seg.b @ inputs[j]: a @ y + bu,
            (t0, t1),
            x,
            t_eval=[*want, t1],
            rtol=1e-11,
            atol=1e-12,
        )
        out.extend(sol.y[:, :-1].T)
        ti += len(want)
        x = sol.y[:, -1]
        t_grid = t1
    assert t_grid == pytest.approx(inputs.shape[0] * step)
    return np.array(out), x


@pytest.mark.parametrize("subsystem", ["steering", "wheel"])
def test_matches_ode_solver_across_a_friction_step(subsystem):
    rng = np.random.default_rng(7)
    vehicle = PRESETS["light-damping"]
    if subsystem == "steering":
        models = [steering_model(vehicle.steering, mu=m, speed_mps=15.0) for m in (0.8, 0.2)]
        inputs = rng.standard_normal((400, 1))
        x0 = np.array([0.01, -0.2, 3.0])
    else:
        models = [wheel_model(vehicle.wheel, mu=m, speed_mps=15.0) for m in (0.8, 0.2)]
        inputs = np.column_stack([20 + 10 * rng.standard_normal(400), np.ones(400)])
        x0 = np.array([50.0, 80.0])
    step = 1e-3
    segments = [Segment(0, models[0].a, models[0].b), Segment(230, models[1].a, models[1].b)]
    times = np.sort(rng.uniform(0, 0.4, 57))
    states, final = simulate_piecewise(segments, inputs, step_s=step, x0=x0, sample_times_s=times)
    ref_states, ref_final = _reference(segments, inputs, step, x0, times)
    # The modal form is exact; the reference integrates to rtol 1e-11, so 1e-7 of the state's
    # scale bounds the difference with a wide margin for eigenvector round-off.
    scale = np.abs(ref_states).max(axis=0)
    assert_allclose(states, ref_states, atol=1e-7 * scale.max(), rtol=1e-7)
    assert_allclose(final, ref_final, rtol=1e-7, atol=1e-7 * scale.max())


def test_unstable_matrix_is_refused():
    a = np.array([[0.1, 0.0], [0.0, -1.0]])
    with pytest.raises(ParameterError, match="model is not stable"):
        simulate_piecewise(
            [Segment(0, a, np.ones((2, 1)))],
            np.zeros((10, 1)),
            step_s=0.01,
            x0=np.zeros(2),
            sample_times_s=np.array([0.0]),
        )
