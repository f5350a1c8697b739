"""Natural-frequency identification: accuracy, latency after a friction step, speed, peers.

    python benchmarks/bench_identify.py [--quick]

1. Accuracy: median |f0 error| against the simulator's truth per method and window length,
   both presets, μ 0.2 and 0.8, output noise 0 / 10 / 20 %.
2. Peers on the same windows (default lengths, 10 % noise): a scipy csd/welch loop, sippy-unipi
   ARX (same decimated data and order as ours, our mode choice), pyOMA2 SSI-IOcov (the in-band
   pole closest to the truth: the most favourable reading of it).
3. Latency: time after a μ step until the estimate stays within 3 % of the new f0.
4. Speed: a 1-hour log, both subsystems, per method, against its duration (targets 1/1000 for
   windowed identification, 1/100 for RLS) and against the scipy loop on the same windows.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import pandas as pd
from scipy import signal
from trfc.defaults import METHODS
from trfc.identification.arx import decimate
from trfc.identification.identify import identify
from trfc.identification.modes import dominant_discrete_mode
from trfc.identification.settings import STEERING, WHEEL

from benchmarks.common import median_time, pct, simulated, tiled

TRUTH = {"steering": "f0_steer_hz", "wheel": "f0_wheel_hz"}
STEER_WINDOWS = (1.0, 1.5, 2.0, 3.0)
WHEEL_WINDOWS = (0.15, 0.25, 0.5)


def _errors(result, drive, name, method, *, after_s=3.0):
    sub = result.subsystems[name]
    track = sub.tracks[method]
    keep = track.valid & (result.time_s - sub.settings.window_s >= after_s)
    truth = getattr(drive.segments[0], TRUTH[name])
    return np.abs(track.f0_hz[keep] / truth - 1), float(track.valid.mean())


def accuracy(quick: bool) -> dict:
    noises = (0.1,) if quick else (0.0, 0.1, 0.2)
    print("## 1. Accuracy: median |f0 error| [%] (valid windows [%]), 40 s at constant μ\n")
    print("| preset | μ | noise | subsystem | window [s] | " + " | ".join(METHODS) + " |")
    print("|---|---|---|---|---|" + "---|" * len(METHODS))
    best: dict = {}
    for preset in ("light-damping", "paper"):
        for mu in (0.2, 0.8):
            for noise in noises:
                log, drive = simulated(preset, ((0.0, mu),), duration_s=40.0, noise=noise, seed=11)
                for ws, ww in zip(STEER_WINDOWS, (*WHEEL_WINDOWS, None), strict=True):
                    subsystems = [STEERING.with_changes(window_s=ws)]
                    if ww is not None:
                        subsystems.append(WHEEL.with_changes(window_s=ww))
                    result = identify(log, subsystems=subsystems, methods=METHODS)
                    for name, window in (("steering", ws), ("wheel", ww)):
                        if name not in result.subsystems:
                            continue
                        cells = []
                        for method in METHODS:
                            err, valid = _errors(result, drive, name, method)
                            med = float(np.median(err)) if err.size else np.nan
                            best[(preset, mu, noise, name, window, method)] = med
                            cells.append(f"{pct(med)} ({100 * valid:.0f})")
                        print(
                            f"| {preset} | {mu} | {noise:.0%} | {name} | {window} | "
                            + " | ".join(cells)
                            + " |"
                        )
    return best


def _welch_peak(u, y, fs, nperseg, band):
    f, pxy = signal.csd(u, y, fs=fs, nperseg=nperseg)
    _, pxx = signal.welch(u, fs=fs, nperseg=nperseg)
    h = np.abs(pxy / pxx)
    inside = np.flatnonzero((f >= band[0]) & (f <= band[1]))
    k = inside[np.argmax(h[inside])]
    if 0 < k < f.size - 1:
        a, b, c = np.log(h[k - 1 : k + 2])
        denom = a - 2 * b + c
        offset = 0.5 * (a - c) / denom if denom < 0 else 0.0
        return f[k] + np.clip(offset, -1, 1) * (f[1] - f[0])
    return f[k]


def _sippy_arx(u, y, order, rate, band):
    from sippy_unipi.arx import ARX_id

    num, den, *_ = ARX_id(y - y.mean(), u - u.mean(), order, order + 1, 0)
    grid = np.geomspace(band[0], band[1], 160)
    zinv = np.exp(-2j * np.pi * grid / rate)
    gain = np.abs(np.polyval(num[::-1], zinv) / np.polyval(den[::-1], zinv))
    peak = grid[np.argmax(gain)]
    return dominant_discrete_mode(np.roots(den), rate, band, peak)[0]


def _ssi_iocov(u, y, rate, band, truth, order=4, block_rows=12):
    import logging

    from pyoma2.functions.ssi import SSI_fast, build_hank

    for name in list(logging.root.manager.loggerDict):
        if name.startswith("pyoma2"):
            logging.getLogger(name).setLevel(logging.ERROR)
    yc, uc = y - y.mean(), u - u.mean()
    try:
        hank, _ = build_hank(yc[None, :], yc[None, :], block_rows, "IOcov", U=uc[None, :])
        _, a_list, *_ = SSI_fast(hank, block_rows, order, step=1)
        poles = np.linalg.eigvals(a_list[order])
    except (np.linalg.LinAlgError, ValueError, IndexError):
        return np.nan
    lam = np.log(poles.astype(complex)) * rate
    f = np.abs(lam) / (2 * np.pi)
    f = f[(lam.imag > 0) & (f >= band[0]) & (f <= band[1])]
    return f[np.argmin(np.abs(f - truth))] if f.size else np.nan


def peers(quick: bool) -> None:
    print("\n## 2. Peers on the same windows: median |f0 error| [%], 10 % noise, default windows\n")
    try:
        import pyoma2  # noqa: F401
        import sippy_unipi  # noqa: F401
    except ImportError:
        print("peers not installed: pip install -e '.[bench]' (sippy-unipi, pyoma-2)")
        return
    n_windows = 20 if quick else 60
    print(
        "| preset | μ | subsystem | trfc ct | trfc arx | trfc spectral | scipy welch peak | sippy ARX | pyOMA2 SSI-IOcov (oracle pick) |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    import contextlib
    import io

    for preset in ("light-damping", "paper"):
        for mu in (0.2, 0.8):
            log, drive = simulated(preset, ((0.0, mu),), duration_s=40.0, noise=0.1, seed=12)
            result = identify(log, methods=("ct", "arx", "spectral"))
            for name, settings in (("steering", STEERING), ("wheel", WHEEL)):
                from trfc.parsers.resample import to_uniform_clock

                truth = getattr(drive.segments[0], TRUTH[name])
                clock = to_uniform_clock(
                    [log.signals[settings.input_signal], log.signals[settings.output_signal]],
                    settings.rate_hz,
                )
                u, y = clock.values[settings.input_signal], clock.values[settings.output_signal]
                sub = result.subsystems[name]
                ok = np.flatnonzero(
                    sub.tracks["ct"].valid & (result.time_s - settings.window_s > 3)
                )
                pick = ok[np.linspace(0, ok.size - 1, n_windows).astype(int)]
                length = round(settings.window_s * settings.rate_hz)
                factor = max(round(settings.rate_hz / settings.arx_rate_hz), 1)
                ud, yd = (
                    decimate(u, factor, rate_hz=settings.rate_hz),
                    decimate(y, factor, rate_hz=settings.rate_hz),
                )
                rate_d = settings.rate_hz / factor
                nperseg = 2 * length // (settings.welch_segments + 1)
                ours = {
                    m: np.abs(sub.tracks[m].f0_hz[pick] / truth - 1)
                    for m in ("ct", "arx", "spectral")
                }
                welch_err, sippy_err, ssi_err = [], [], []
                for j in pick:
                    stop = round((result.time_s[j] - clock.start_s) * settings.rate_hz)
                    uw, yw = u[stop - length : stop], y[stop - length : stop]
                    welch_err.append(
                        abs(
                            _welch_peak(uw, yw, settings.rate_hz, nperseg, settings.band_hz) / truth
                            - 1
                        )
                    )
                    stop_d = round((result.time_s[j] - clock.start_s) * rate_d)
                    ld = round(settings.window_s * rate_d)
                    ud_w, yd_w = ud[stop_d - ld : stop_d], yd[stop_d - ld : stop_d]
                    sippy_err.append(
                        abs(
                            _sippy_arx(ud_w, yd_w, sub.arx_order, rate_d, settings.band_hz) / truth
                            - 1
                        )
                    )
                    with (
                        contextlib.redirect_stderr(io.StringIO()),
                        contextlib.redirect_stdout(io.StringIO()),
                    ):
                        ssi_err.append(
                            abs(_ssi_iocov(ud_w, yd_w, rate_d, settings.band_hz, truth) / truth - 1)
                        )
                cells = [pct(float(np.nanmedian(ours[m]))) for m in ("ct", "arx", "spectral")]
                cells += [pct(float(np.nanmedian(e))) for e in (welch_err, sippy_err, ssi_err)]
                print(f"| {preset} | {mu} | {name} | " + " | ".join(cells) + " |")


def latency(quick: bool) -> None:
    print(
        "\n## 3. Latency: seconds after a μ step until the trailing 0.5 s median of f0 stays within 3 % of the new value, 10 % noise\n"
    )
    print("| preset | step | subsystem | window [s] | " + " | ".join(METHODS) + " |")
    print("|---|---|---|---|" + "---|" * len(METHODS))
    steps = (((0.0, 0.8), (15.0, 0.2)), ((0.0, 0.2), (15.0, 0.8)))
    for preset in ("light-damping",) if quick else ("light-damping", "paper"):
        for profile in steps:
            log, drive = simulated(preset, profile, duration_s=30.0, noise=0.1, seed=13)
            for ws, ww in ((1.0, 0.15), (2.0, 0.25), (3.0, 0.5)):
                result = identify(
                    log,
                    subsystems=(
                        STEERING.with_changes(window_s=ws),
                        WHEEL.with_changes(window_s=ww),
                    ),
                    methods=METHODS,
                )
                for name, window in (("steering", ws), ("wheel", ww)):
                    truth = getattr(drive.segments[1], TRUTH[name])
                    cells = []
                    for method in METHODS:
                        track = result.subsystems[name].tracks[method]
                        t = result.time_s
                        after = t > 15.0
                        # the trailing 0.5 s median of the estimates (refused windows left out)
                        smooth = (
                            pd.Series(track.f0_hz).rolling(10, min_periods=3).median().to_numpy()
                        )
                        off = after & ~(np.abs(smooth / truth - 1) <= 0.03)
                        last_off = t[off].max() if off.any() else 15.0
                        settled = last_off < t[after].max() - 2.0
                        cells.append(f"{last_off - 15.0:.2f}" if settled else "never")
                    label = f"{profile[0][1]}→{profile[1][1]}"
                    print(f"| {preset} | {label} | {name} | {window} | " + " | ".join(cells) + " |")


def speed(quick: bool) -> None:
    minutes = 10 if quick else 60
    print(f"\n## 4. Speed: a {minutes}-minute log, both subsystems (median of 3 runs)\n")
    base, _ = simulated("paper", ((0.0, 0.8), (30.0, 0.2)), duration_s=60.0, noise=0.1, seed=14)
    log = tiled(base, minutes, 60.0)
    duration = minutes * 60.0
    print("| method | time [s] | log duration / time | target |")
    print("|---|---|---|---|")
    for method in METHODS:
        elapsed = median_time(lambda m=method: identify(log, methods=(m,)), 3)
        target = 100 if method == "rls" else 1000
        print(
            f"| {method} | {elapsed:.2f} | {duration / elapsed:,.0f} | ≥ {target} {'met' if duration / elapsed >= target else 'NOT met'} |"
        )
    # the scipy loop on the same steering windows, timed on 2000 of them and scaled
    from trfc.parsers.resample import to_uniform_clock

    clock = to_uniform_clock(
        [log.signals["steer_current"], log.signals["steer_speed"]], STEERING.rate_hz
    )
    u, y = clock.values["steer_current"], clock.values["steer_speed"]
    length = round(STEERING.window_s * STEERING.rate_hz)
    hop = STEERING.hop_s * STEERING.rate_hz
    starts = (np.arange(2000) * hop).astype(int)
    nperseg = 2 * length // 4
    start = time.perf_counter()
    for s in starts:
        _welch_peak(
            u[s : s + length], y[s : s + length], STEERING.rate_hz, nperseg, STEERING.band_hz
        )
    per_window = (time.perf_counter() - start) / starts.size
    n_windows = int(duration / STEERING.hop_s)
    scipy_total = per_window * n_windows * 2  # both subsystems
    ours = median_time(lambda: identify(log, methods=("spectral",)), 1)
    print(
        f"\nscipy csd/welch loop, same windows: {per_window * 1e6:.0f} µs per window, about {scipy_total:.0f} s "
        f"for the log (extrapolated from 2000 windows); trfc spectral (also fits the FRF): {ours:.2f} s, "
        f"{scipy_total / ours:.0f}x faster"
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer cases, a 10-minute speed log")
    args = parser.parse_args(argv)
    accuracy(args.quick)
    peers(args.quick)
    latency(args.quick)
    speed(args.quick)
    return 0


if __name__ == "__main__":
    sys.exit(main())
