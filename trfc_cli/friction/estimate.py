"""From natural frequencies to μ per subsystem (calibration) and to fused μ."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from trfc.friction.agreement import DISAGREE_MODE, Disagreement, disagreement
from trfc.friction.calibration import MU_RANGE, Calibration, SubsystemCalibration
from trfc.friction.fusion import (
    Fused,
    FusionSettings,
    Step,
    adaptive,
    complementary,
    detect_steps,
)
from trfc.friction.recovery import refit_across_gaps
from trfc.identification.ct import (
    SETTLING_TIME_CONSTANTS,
    TARGET,
    judge,
    model_columns,
    refit_stiffness,
    regression_columns,
    torque_columns,
)
from trfc.identification.identify import Identification, SubsystemIdentification
from trfc.identification.lsq import solve_moments, span_moments
from trfc.identification.modes import Flag, FlagArray, ModeTrack
from trfc.identification.settings import SubsystemSettings
from trfc.identification.windows import runs

FloatArray = NDArray[np.float64]
RESTART_METHOD = "ct"
"""The method whose fit restarts after a step: its parameters are physical (`refit_stiffness`)."""


@dataclass(frozen=True)
class FrictionEstimates:
    """μ per estimate time."""

    lateral: FloatArray
    """From the steering natural frequency [1]."""
    lateral_std: FloatArray
    """Its standard uncertainty [1]."""
    lateral_flags: FlagArray
    """Why `lateral` is empty, where it is."""
    longitudinal: FloatArray
    """From the in-wheel-motor natural frequency [1]."""
    longitudinal_std: FloatArray
    """Its standard uncertainty [1]."""
    longitudinal_flags: FlagArray
    """Why `longitudinal` is empty, where it is."""
    fused: FloatArray
    """Fused by the chosen method [1]."""
    fused_std: FloatArray
    """Its standard uncertainty (adaptive fusion; NaN for eq. 26) [1]."""
    fusion_mode: list[str]
    """What each fused value was made of (`fusion.MODES`)."""
    fused_paper: FloatArray
    """Eq. 26 with the paper's τ0 [1]."""
    fused_adaptive: FloatArray
    """Uncertainty-weighted, step-aware fusion [1]."""
    steps_s: FloatArray
    """Friction steps the adaptive fusion detected [s]."""
    steering_track: ModeTrack | None = None
    """The steering f0 track μ_lateral was computed from, where it is not the main method's
    own (the lateral fit restarted after steps); None otherwise."""
    warnings: tuple[str, ...] = ()
    """What the agreement check found (`agreement`)."""


def friction(
    identification: Identification,
    calibration: Calibration,
    *,
    method: str,
    fusion: FusionSettings,
) -> FrictionEstimates:
    """μ of each subsystem from its main-method f0, and both fusions of the two.

    Friction steps are detected on the fast longitudinal estimate; with the `ct` method the
    lateral fit then restarts from each step (`restart_lateral`) instead of averaging across it.
    """
    n = identification.time_s.size
    hop = float(np.median(np.diff(identification.time_s))) if n > 1 else 1.0
    wheel = identification.subsystems.get("wheel")
    recovered = None
    if wheel is not None and method == RESTART_METHOD:
        recovered = refit_across_gaps(wheel, identification.time_s)
    mu_x, sx, fx = _subsystem_mu(identification, calibration, "wheel", method, recovered)
    steps = detect_steps(
        mu_x,
        step_mu=fusion.step_mu,
        samples=fusion.step_samples,
        noise_factor=fusion.step_noise_factor,
        noise_samples=fusion.step_noise_samples,
        reference_samples=fusion.step_reference_samples,
    )
    steering = identification.subsystems.get("steering")
    restart = None
    if (
        steering is not None
        and method == RESTART_METHOD
        and fusion.restart_s > 0
        and (steps or lateral_gaps(steering))
    ):
        margin = wheel.settings.window_s if wheel else 0.0
        restart = restart_lateral(
            steering,
            identification.time_s,
            steps,
            fusion.restart_s,
            onset_margin_s=margin,
            calibration=calibration.lateral,
        )
    mu_y, sy, fy = _subsystem_mu(identification, calibration, "steering", method, restart)
    paper, paper_mode = complementary(mu_y, mu_x, hop_s=hop, tau0_s=fusion.tau0_s)
    stale_s = steering.settings.window_s if steering else 0.0
    if restart is not None:
        stale_s = fusion.restart_s
    smart = adaptive(
        mu_y, sy, mu_x, sx, hop_s=hop, lateral_window_s=stale_s, settings=fusion, steps=steps
    )
    split = _refuse_disagreement(
        mu_y,
        sy,
        mu_x,
        sx,
        paper=paper,
        paper_mode=paper_mode,
        smart=smart,
        steering=steering,
        hop=hop,
        fusion=fusion,
    )
    chosen_is_paper = fusion.method == "paper"
    return FrictionEstimates(
        lateral=mu_y,
        lateral_std=sy,
        lateral_flags=fy,
        longitudinal=mu_x,
        longitudinal_std=sx,
        longitudinal_flags=fx,
        fused=paper if chosen_is_paper else smart.mu,
        fused_std=np.full(n, np.nan) if chosen_is_paper else smart.std,
        fusion_mode=paper_mode if chosen_is_paper else smart.mode,
        fused_paper=paper,
        fused_adaptive=smart.mu,
        steps_s=identification.time_s[[s.onset for s in steps]],
        steering_track=restart,
        warnings=() if split.warning is None else (split.warning,),
    )


def _refuse_disagreement(
    mu_y: FloatArray,
    sy: FloatArray,
    mu_x: FloatArray,
    sx: FloatArray,
    *,
    paper: FloatArray,
    paper_mode: list[str],
    smart: Fused,
    steering: SubsystemIdentification | None,
    hop: float,
    fusion: FusionSettings,
) -> Disagreement:
    """Empty both fused values where lateral and longitudinal μ disagree (`agreement`)."""
    window_s = steering.settings.window_s if steering else 0.0
    split = disagreement(
        mu_y,
        sy,
        mu_x,
        sx,
        comparable=np.array([m != "after_step" for m in smart.mode], dtype=bool),
        window=round(window_s / hop),
        floor_mu=fusion.floor_mu,
    )
    for values in (paper, smart.mu, smart.std):
        values[split.mask] = np.nan
    for k in np.flatnonzero(split.mask).tolist():
        paper_mode[k] = smart.mode[k] = DISAGREE_MODE
    return split


def _subsystem_mu(
    identification: Identification,
    calibration: Calibration,
    name: str,
    method: str,
    replaced: ModeTrack | None,
) -> tuple[FloatArray, FloatArray, FlagArray]:
    """μ, its uncertainty and flags of one subsystem (f0 track optionally `replaced`)."""
    n = identification.time_s.size
    sub = identification.subsystems.get(name)
    cal = calibration.for_subsystem(name)
    if sub is None or cal is None:
        return (
            np.full(n, np.nan),
            np.full(n, np.nan),
            np.full(n, int(Flag.NO_SIGNAL), dtype=np.int64),
        )
    track = replaced or sub.tracks[method]
    f0, f0_std, flags = track.f0_hz, track.f0_std_hz, track.flags
    mu, std = cal.mu(f0, f0_std)
    flags = flags.copy()
    outside = np.isfinite(mu) & ((mu < MU_RANGE[0]) | (mu > MU_RANGE[1]))
    flags[outside] |= Flag.OUT_OF_RANGE
    mu[flags != 0] = np.nan
    std[flags != 0] = np.nan
    return mu, std, flags


@dataclass(frozen=True)
class _Restart:
    """A point from which the lateral fit starts afresh."""

    onset: int
    """Clock sample from which the new data may be used (a step's onset, a gap's end)."""
    known_s: float
    """Estimate time from which the restart may be used (causal) [s]."""
    held_until: int
    """Clock sample by which the windows lending the other parameters must end."""
    refuse: Flag
    """Flag of the windows that straddle it before `restart_s` of clean data are in."""


def lateral_gaps(steering: SubsystemIdentification) -> list[tuple[int, int]]:
    """[start, stop) clock samples of every gap (missing current or speed) of the steering."""
    missing = ~(np.isfinite(steering.current) & np.isfinite(steering.speed))
    return [(int(lo), int(hi)) for lo, hi in runs(missing)]


def restart_lateral(
    steering: SubsystemIdentification,
    time_s: FloatArray,
    steps: list[Step],
    restart_s: float,
    onset_margin_s: float,
    *,
    calibration: SubsystemCalibration | None = None,
) -> ModeTrack:
    """The steering ct track with windows that straddle a step or a gap refitted after it.

    A restart is a detected friction step (from the estimate at which it is known) or the
    end of a gap (a dropout). Estimates whose window (or the prefilter's memory before it)
    reaches back past the restart are replaced: until `restart_s` of clean data are in they
    are refused (AFTER_STEP after a step; a gap's keep GAP), later ones refit the stiffness
    on the data since the restart with the other parameters held at their values before it
    (`ct.refit_stiffness`; the prefilter's free responses take what came before): the
    median over the clean windows of the `LOOKBACK_S` before it (`_held_parameters`).
    Clean means straight and complete: where the step falls in a curve (or a gap), whose
    windows are refused by design, the fit restarts where the vehicle is straight again
    (`Gates.turning`, the samples IN_CURVE and NOT_STRAIGHT look at), so it gives μ
    `restart_s` after the curve's end instead of a whole window and the prefilter's memory.

    The onset is where the fast estimate first shows the move, so the step itself may lie up
    to `onset_margin_s` (its window) earlier: the parameters come from windows ending
    that much before the onset. A restart less than a window after the previous one reuses
    that one's parameters. With the lateral `calibration`, a refit is given only once its μ
    uncertainty is at most `REFIT_MAX_MU_STD`.
    """
    settings = steering.settings
    track = steering.tracks[RESTART_METHOD]
    f0, std, flags = track.f0_hz.copy(), track.f0_std_hz.copy(), track.flags.copy()
    zeta, quality = track.zeta.copy(), track.quality.copy()
    clock = _Clock(steering.clock_start_s, settings.rate_hz)
    window = round(settings.window_s * clock.rate_hz)  # samples
    margin = math.ceil(onset_margin_s * clock.rate_hz)  # samples
    # a window straddles a restart while it, or the prefilter's memory of the data before
    # its start, reaches back past it
    reach = window + math.ceil(
        SETTLING_TIME_CONSTANTS * clock.rate_hz / (2 * math.pi * settings.ct_prefilter_hz)
    )
    columns = regression_columns(
        steering.current, steering.speed, settings, torque=steering.torque, settling=False
    )
    n = columns.shape[0]
    blocked = ~np.isfinite(columns).all(axis=1)
    turning = steering.gates.turning if steering.gates is not None else None
    if turning is not None and turning.size == n:
        blocked |= turning
    # per sample, the latest blocked sample up to it (-1: none)
    latest_blocked = np.maximum.accumulate(np.where(blocked, np.arange(n), -1))
    ends = clock.samples_until(time_s)  # one past each window's last sample
    n_est = time_s.size
    last = latest_blocked[np.clip(ends, 1, n) - 1]
    events = [
        _Restart(onset, float(time_s[step.known]), onset - margin, Flag.AFTER_STEP)
        for step in steps
        for onset in [clock.first_sample_at(float(time_s[step.onset]))]
    ]
    events += [
        _Restart(hi, clock.start_s + hi / clock.rate_hz, lo, Flag.GAP)
        for lo, hi in lateral_gaps(steering)
        if hi < n
    ]
    held: FloatArray | None = None  # [a1, a0, b1, b0, c(, g1, g0)] from before the restart
    previous_onset: int | None = None
    for event in sorted(events, key=lambda e: e.onset):
        if previous_onset is None or event.held_until - window >= previous_onset:
            held = _held_parameters(
                columns, track.flags, time_s, event.held_until, clock=clock, settings=settings
            )
        previous_onset = event.onset  # a window reaching back past this one would mix two roads
        restart = np.maximum(event.onset, last + 1)  # after a curve or gap since the onset
        candidate = (time_s >= event.known_s) & (ends > event.onset)
        # until the first window that reaches past neither: the sliding fit is clean again
        over = np.flatnonzero(candidate & (ends - reach >= restart))
        straddling = candidate & (np.arange(time_s.size) < (over[0] if over.size else n_est))
        if held is None:
            if event.refuse == Flag.AFTER_STEP:
                # nothing clean to hold the other parameters at: refuse the windows that mix
                # the two roads rather than report what they mix them to
                mixed = np.flatnonzero(straddling)
                flags[mixed] |= Flag.AFTER_STEP
                f0[mixed] = std[mixed] = zeta[mixed] = np.nan
            continue
        clean_s = (ends - restart) / clock.rate_hz
        early = np.flatnonzero(straddling & (clean_s < restart_s))
        flags[early] |= event.refuse
        f0[early] = std[early] = zeta[early] = np.nan
        later = straddling & (clean_s >= restart_s)
        for start in np.unique(restart[later]).tolist():
            rows = np.flatnonzero(later & (restart == start))
            fit = _refit(
                track.flags[rows],
                columns,
                held,
                start=start,
                stop=ends[rows],
                settings=settings,
                calibration=calibration,
            )
            flags[rows], f0[rows], std[rows], zeta[rows], quality[rows] = fit
    return ModeTrack(track.method, f0, std, zeta, quality, flags)


REFIT_MAX_MU_STD = 0.05
"""A refit after a restart is given once its μ uncertainty is at most this (until then it is
AFTER_STEP: too little data since the restart yet): a sliding steering window's is 0.01-0.04
(bench_realistic), a refit on the first fraction of a second after a curve or under the
driver's torque 0.1-0.5, and such a wide number would only be wrong with a flag of valid."""
REFIT_CLEARS = Flag.NO_MODE | Flag.POOR_FIT | Flag.GAP | Flag.IN_CURVE | Flag.NOT_STRAIGHT
"""Flags of a sliding window that a refit on clean data since its restart judges anew."""


def _refit(
    old_flags: FlagArray,
    columns: FloatArray,
    held: FloatArray,
    *,
    start: int,
    stop: NDArray[np.int64],
    settings: SubsystemSettings,
    calibration: SubsystemCalibration | None,
) -> tuple[FlagArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """Flags, f0, its std, ζ and input share of the stiffness refits on [start, stop)."""
    fits = refit_stiffness(columns, held, start, np.minimum(stop, columns.shape[0]), settings)
    new_flags = (old_flags & ~REFIT_CLEARS) | judge(
        fits.f0_hz, fits.input_share, settings, fitted=~fits.spoiled
    )
    new_flags[fits.spoiled] |= Flag.GAP
    if calibration is not None:
        # too little data since the restart to pin μ down yet (right after a curve, or with
        # an unmeasured driver torque): wait for more rather than give a number that wide
        _, mu_std = calibration.mu(fits.f0_hz, fits.f0_std_hz)
        new_flags[(new_flags == 0) & ~(mu_std <= REFIT_MAX_MU_STD)] |= Flag.AFTER_STEP
    ok = new_flags == 0
    return (
        new_flags,
        np.where(ok, fits.f0_hz, np.nan),
        np.where(ok, fits.f0_std_hz, np.nan),
        np.where(ok, fits.zeta, np.nan),
        fits.input_share,
    )


@dataclass(frozen=True)
class _Clock:
    """The analysis clock: times [s] to sample indices."""

    start_s: float
    """Time of sample 0 [s]."""
    rate_hz: float
    """Samples per second [Hz]."""

    def first_sample_at(self, time_s: float) -> int:
        """Index of the first sample at or after `time_s` (round-off forgiven)."""
        return math.ceil((time_s - self.start_s) * self.rate_hz - 1e-9)

    def samples_until(self, time_s: FloatArray) -> NDArray[np.int64]:
        """Index one past the last sample of a window ending at each of `time_s`."""
        return np.round((time_s - self.start_s) * self.rate_hz).astype(np.int64)


LOOKBACK_S = 10.0
"""How far before a step `restart_lateral` looks for clean windows to hold parameters at [s]."""
HELD_STRIDE = 5
"""Of the clean windows of the lookback, every this-many-th lends parameters to the median
(0.25 s apart at the 0.05 s hop: neighbours share 97.5 % of their samples and add nothing
but cost)."""


def _held_parameters(
    columns: FloatArray,
    flags: FlagArray,
    time_s: FloatArray,
    end: int,
    *,
    clock: _Clock,
    settings: SubsystemSettings,
) -> FloatArray | None:
    """[a1, a0, b1, b0, c(, g1, g0)] to hold after a restart: the median over clean windows.

    The clean windows are the valid sliding windows that end by sample `end` and within
    `LOOKBACK_S` before it (a window refused for a reason other than its fit, in a curve, a
    gap, changing speed, must not lend its parameters). Each is refitted on `columns`, and
    the element-wise median of their parameter vectors is held. One window
    alone can pass every gate with parameters far off: its f0 may be right while the damping
    and the input gains, which the closed loop of an EPS makes nearly collinear (the current
    carries -Kd ω), are not (a window ending where a curve begins, before the curve gate sees
    it: a1 1.3 and b0 633 against 15.5 and 20-50 of its neighbours, bench_realistic paper
    vehicle). Holding such a window's numerator biased every refit after the step (μ 0.45-0.65
    for 0.2); the median of the 40-200 windows of the lookback does not move with a few of
    them.

    The windows are fitted without the inputs' F u terms (b0 = g0 = 0, `ct.model_columns`
    with `zero_dc`): exact for the column, whose speed responds to the inputs' derivatives
    only. Fitted, they are nuisance parameters that the data barely fix (g0 of the torque
    from -356 to +6 over the windows of one lookback while the hands are mostly off), and a
    held value of them carries its error into the refitted stiffness; the physical 0 does
    not (`bench_realistic` suv vehicle: the refit 0.58-0.60 for μ 0.5 with the median of the
    fitted ones, 0.50-0.52 with 0). None if there is no clean window.
    """
    window = round(settings.window_s * clock.rate_hz)
    ends = clock.samples_until(time_s)
    ok = (flags == 0) & (ends <= end) & (ends > end - LOOKBACK_S * clock.rate_hz)
    ok &= (ends - window >= 0) & (ends <= columns.shape[0])
    stops = ends[ok][::-HELD_STRIDE][::-1]  # the latest and every HELD_STRIDE-th before it
    if stops.size == 0:
        return None
    lo = int(stops.min()) - window
    rows = columns[lo : int(stops.max())]  # the lookback's rows only: cheaper than the record's
    # the windows were judged clean by the sliding fit: only their parameters are needed here
    regressors = model_columns(rows, zero_dc=True)
    fit = solve_moments(span_moments(rows, stops - window - lo, stops - lo), regressors, TARGET)
    layout = [0, 1, 2, 3, 4, *torque_columns(rows)]  # [a1, a0, b1, b0, c(, g1, g0)]
    theta = np.zeros((stops.size, len(layout)))
    for k, column in enumerate(regressors):
        theta[:, layout.index(column)] = fit.theta[:, k]
    good = np.isfinite(fit.theta).all(axis=1) & (theta[:, 1] > 0)
    if not good.any():
        return None
    return np.asarray(np.median(theta[good], axis=0), dtype=np.float64)
