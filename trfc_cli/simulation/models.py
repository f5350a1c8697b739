"""The two linear models of docs/method.md: state space, transfer function, natural frequency.

Steering states x = [θ, ω, Tα]: column angle [rad], column speed [rad/s] and aligning torque
[N m], positive when it turns the column back to centre. Input: assist-motor current iq [A].
Output: ω.

    Jd ω̇ = Gm K iq - Bd ω - Tα / Gs,     τ Ṫα = kα θ / Gs - Tα,     τ = ry / vx

In-wheel-motor states x = [ωw, Fx]: wheel speed [rad/s] and longitudinal tire force [N].
Inputs: motor current iw [A] and a constant 1 that carries the rolling-speed offset of the
slip. Output: ωw.

    J ω̇w = Kw iw - R Fx - Bw ωw,     (σx / vx) Ḟx + Fx = Cx (R ωw - vx) / vx
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import optimize
from trfc.errors import ParameterError
from trfc.simulation.vehicle import SteeringParameters, WheelParameters

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LinearModel:
    """Continuous-time state space ẋ = A x + B u, y = C x, with a transfer function."""

    a: FloatArray
    """State matrix A [1/s]."""
    b: FloatArray
    """Input matrix B; column 0 is the motor current, further columns constant inputs."""
    c: FloatArray
    """Output row C selecting the measured speed."""
    num: FloatArray
    """Numerator of y/u0 in descending powers of s."""
    den: FloatArray
    """Denominator of y/u0 in descending powers of s."""
    natural_frequency_hz: float
    """Undamped natural frequency of the friction mode [Hz] (eq. 23 for the steering)."""
    damping_ratio: float
    """Damping ratio ζ of the friction mode's second-order part [1]."""

    def frf(self, frequency_hz: FloatArray) -> NDArray[np.complex128]:
        """Frequency response y/u0 at `frequency_hz` [output unit per A]."""
        s = 2j * np.pi * np.asarray(frequency_hz, dtype=float)
        return np.asarray(np.polyval(self.num, s) / np.polyval(self.den, s))

    def frf_peak_hz(self, low_hz: float, high_hz: float) -> float:
        """Frequency of the largest |y/u0| between `low_hz` and `high_hz` [Hz]."""
        grid = np.geomspace(low_hz, high_hz, 2000)
        k = int(np.argmax(np.abs(self.frf(grid))))
        lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
        result = optimize.minimize_scalar(
            lambda f: -abs(self.frf(np.array([f]))[0]),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-9},
        )
        return float(result.x)


def steering_model(p: SteeringParameters, *, mu: float, speed_mps: float) -> LinearModel:
    """Steering model at friction `mu` and vehicle speed `speed_mps`.

    Raises:
        ParameterError: the model is unstable (the tire relaxation condition of docs/method.md).
    """
    _check_speed(speed_mps)
    tau = p.ry_m / speed_mps
    k_alpha = p.aligning_stiffness(mu)
    if k_alpha <= 0:
        raise ParameterError(
            f"aligning stiffness kα = {k_alpha:.4g} N m/rad at μ = {mu:g} is not positive; "
            "check a_mu and b_mu of the steering parameters"
        )
    k_col = k_alpha / p.gs**2  # column-side stiffness [N m/rad]
    lhs = p.bd * (p.jd + tau * p.bd)
    rhs = tau * p.jd * k_col
    if lhs <= rhs:
        raise ParameterError(
            f"steering model unstable at μ = {mu:g}, vx = {speed_mps:g} m/s: the tire relaxation "
            f"needs Bd·(Jd + τ·Bd) > τ·Jd·kα/Gs², here {lhs:.4g} ≤ {rhs:.4g} "
            f"(Bd = {p.bd:.4g} N m s/rad, τ = {tau:.4g} s); raise Bd, lower ry or drive faster"
        )
    a = np.array(
        [
            [0.0, 1.0, 0.0],
            [0.0, -p.bd / p.jd, -1.0 / (p.gs * p.jd)],
            [k_alpha / (p.gs * tau), 0.0, -1.0 / tau],
        ]
    )
    b = np.array([[0.0], [p.gm * p.k_nm_per_a / p.jd], [0.0]])
    c = np.array([[0.0, 1.0, 0.0]])
    gain = p.gm * p.k_nm_per_a
    num = np.array([gain * tau, gain, 0.0])
    den = np.array([tau * p.jd, p.jd + tau * p.bd, p.bd, k_col])
    omega_n = math.sqrt(k_col / p.jd)
    return LinearModel(
        a=a,
        b=b,
        c=c,
        num=num,
        den=den,
        natural_frequency_hz=omega_n / (2 * math.pi),
        damping_ratio=p.bd / (2 * math.sqrt(k_col * p.jd)),
    )


def wheel_model(p: WheelParameters, *, mu: float, speed_mps: float) -> LinearModel:
    """In-wheel-motor model at friction `mu` and vehicle speed `speed_mps`.

    Raises:
        ParameterError: the slip stiffness is not positive at `mu`.
    """
    _check_speed(speed_mps)
    cx = p.slip_stiffness(mu)
    if cx <= 0:
        raise ParameterError(
            f"slip stiffness Cx = {cx:.4g} N at μ = {mu:g} is not positive; "
            "check cx_per_mu_n and cx_offset_n of the wheel parameters"
        )
    j, r, bw = p.inertia_kg_m2, p.radius_m, p.bw_nm_s_per_rad
    tau_x = p.sigma_x_m / speed_mps
    a = np.array([[-bw / j, -r / j], [cx * r / p.sigma_x_m, -1.0 / tau_x]])
    b = np.array([[p.kw_nm_per_a / j, 0.0], [0.0, -cx * speed_mps / p.sigma_x_m]])
    c = np.array([[1.0, 0.0]])
    num = np.array([p.kw_nm_per_a * tau_x, p.kw_nm_per_a])
    den = np.array([j * tau_x, j + bw * tau_x, bw + r**2 * cx / speed_mps])
    omega_n = math.sqrt(den[2] / den[0])
    return LinearModel(
        a=a,
        b=b,
        c=c,
        num=num,
        den=den,
        natural_frequency_hz=omega_n / (2 * math.pi),
        damping_ratio=float(den[1] / (2 * math.sqrt(den[0] * den[2]))),
    )


def _check_speed(speed_mps: float) -> None:
    if not (math.isfinite(speed_mps) and speed_mps > 0):
        raise ParameterError(
            f"vehicle speed {speed_mps!r} m/s must be positive: both tire models divide by vx"
        )
