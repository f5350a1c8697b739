"""f0² = c μ + d: the paper's numbers, regressions, files, and where μ comes from."""

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from trfc.cli.app import app
from trfc.cli.arguments import parse_log_spec
from trfc.errors import InputFileError, LogFormatError, UsageError
from trfc.friction.calibration import (
    PAPER_DEFAULT,
    Calibration,
    CalibrationPoint,
    fit,
    load_calibration,
    to_json,
    window_centre,
)
from trfc.pipeline.calibrate import calibrate_logs, surface_mu
from typer.testing import CliRunner

runner = CliRunner()


def _point(mu, f0, spread=0.01, windows=100, log="x.mcap"):
    return CalibrationPoint(
        log=log, mu=mu, mu_source="test", f0_hz=f0, f0_spread_hz=spread, windows=windows
    )


def test_paper_experiment_gives_eq_27():
    """Sec. 6.1: 1.6 Hz on compacted snow (μ 0.2), 2.0 Hz on cement (μ 0.8) → c = 2.4, d = 2.08."""
    cal, warnings = fit([_point(0.2, 1.6), _point(0.8, 2.0)], method="ct")
    assert cal.c == pytest.approx(2.4, abs=1e-12)
    assert cal.d == pytest.approx(2.08, abs=1e-12)
    assert cal.r_squared is None
    assert warnings == []
    mu, _ = cal.mu(np.array([1.6, 2.0]), np.zeros(2))
    np.testing.assert_allclose(mu, [0.2, 0.8], atol=1e-12)


def test_window_centre_of_equal_weights_is_the_plain_median():
    rng = np.random.default_rng(5)
    for n in (7, 8):  # odd and even counts
        f0 = 1.0 + 0.1 * rng.standard_normal(n)
        # equal f0² variances: σ(f0) = k / f0
        centre = window_centre(f0, 0.01 / f0)
        assert centre == pytest.approx(np.median(f0), rel=0.005 if n % 2 == 0 else 1e-12)


def test_window_centre_follows_the_windows_that_know_more():
    """A constant-μ log of 1.0 Hz: 40 windows of little information whose f0 scatter 20 %
    with a low tail (an over-damped mode fitted on the driver's corrections), 30 windows
    with 1 % scatter. The plain median is dragged low; the weighted median stays within
    the precise windows' own scatter (3 standard errors of a median of 30 at 1 %: 0.7 %)."""
    rng = np.random.default_rng(11)
    vague = 1.0 - np.abs(0.2 * rng.standard_normal(40))
    precise = 1.0 + 0.01 * rng.standard_normal(30)
    f0 = np.r_[vague, precise]
    std = np.r_[np.full(40, 0.2), np.full(30, 0.01)]
    assert abs(np.median(f0) - 1.0) > 0.02  # what it corrects
    assert window_centre(f0, std) == pytest.approx(1.0, abs=0.007)
    # one wild window of ordinary weight moves it no further than a plain median would
    wild = window_centre(np.r_[f0, 30.0], np.r_[std, 0.01])
    assert wild == pytest.approx(window_centre(f0, std), abs=0.005)


@pytest.mark.parametrize("bad", [math.nan, 0.0])
def test_window_centre_without_usable_uncertainties_is_the_plain_median(bad):
    """rls gives no uncertainty (NaN); a noise-free fit gives 0 (infinite weight)."""
    f0 = np.array([1.0, 1.1, 0.7, 1.3, 1.05])
    std = np.array([0.1, 0.1, bad, 0.1, 0.1])
    assert window_centre(f0, std) == pytest.approx(1.05, abs=1e-12)


def test_regression_with_standard_errors():
    rng = np.random.default_rng(0)
    mus = np.linspace(0.1, 0.9, 9)
    f0 = np.sqrt(5.0 * mus + 0.1) * (1 + 0.002 * rng.standard_normal(mus.size))
    cal, _ = fit([_point(m, f) for m, f in zip(mus, f0, strict=True)], method="ct")
    # 0.2 % f0 noise is 0.4 % in f0², about 0.01 Hz²: c and d within a few standard errors.
    assert abs(cal.c - 5.0) < 4 * cal.c_std
    assert abs(cal.d - 0.1) < 4 * cal.d_std
    assert 0 < cal.c_std < 0.1
    assert cal.r_squared > 0.999


def test_mu_uncertainty_propagates_f0_and_calibration():
    cal, _ = fit([_point(0.2, 1.0, spread=0.0), _point(0.8, 2.0, spread=0.0)], method="ct")
    mu, std = cal.mu(np.array([2.0]), np.array([0.01]))
    # dμ/df0 = 2 f0 / c = 4 / 5 per Hz; a calibration without spread adds nothing
    assert std[0] == pytest.approx(0.8 * 0.01, rel=1e-9)
    assert mu[0] == pytest.approx(0.8)


def test_one_surface_cannot_be_fitted_and_falling_f0_is_refused():
    with pytest.raises(
        UsageError, match=r"a calibration needs logs of at least two frictions; got μ = 0\.2"
    ):
        fit([_point(0.2, 1.0), _point(0.2, 1.1)], method="ct")
    # swapped μ: an error, not a warning (a c < 0 file would be used by analyze)
    with pytest.raises(
        UsageError,
        match=r"^ct: c = -5 Hz² is not positive: f0 does not rise with μ, which no road does "
        r"\(are the μ of the logs swapped\?\)$",
    ):
        fit([_point(0.2, 2.0), _point(0.8, 1.0)], method="ct")


def test_frictions_too_close_together_are_refused():
    """μ 0.5 and 0.5000001 gave c = 3e7 without a word (issue 12)."""
    with pytest.raises(
        UsageError,
        match=r"^ct: the frictions μ = 0\.5, 0\.5000001 lie closer together than 0\.05: their f0 "
        r"cannot resolve the slope; calibrate on frictions further apart \(e\.g\. snow 0\.2 and "
        r"cement 0\.8\)$",
    ):
        fit([_point(0.5, 1.6), _point(0.5000001, 2.0)], method="ct")


def test_friction_outside_the_range_analyze_accepts_is_refused():
    with pytest.raises(
        UsageError,
        match=r"^ct: ice\.mcap: μ 1\.8 \(test\) is outside \(0, 1\.5\], the range analyze accepts$",
    ):
        fit([_point(0.2, 1.6), _point(1.8, 2.0, log="ice.mcap")], method="ct")
    with pytest.raises(UsageError, match=r"^x\.mcap:1\.8: μ 1\.8 after ':' must be in \(0, 1\.5\]"):
        parse_log_spec("x.mcap:1.8")


def test_slope_below_its_uncertainty_is_refused():
    """f0 1.60 and 1.61 Hz, each scattering ±0.5 Hz over 4 windows: the slope is noise."""
    with pytest.raises(
        UsageError,
        match=r"^ct: c = 0\.0535 Hz² is within 2 standard errors \(\d\.\d+ Hz²\) of 0: the f0 "
        r"change between the frictions is below its uncertainty; calibrate on frictions further "
        r"apart or on longer logs$",
    ):
        fit(
            [_point(0.2, 1.60, spread=0.5, windows=4), _point(0.8, 1.61, spread=0.5, windows=4)],
            method="ct",
        )


def _cal_file(tmp_path, lateral, points=None):
    entry = {"c": 2.4, "d": 2.08, "c_std": 0.1, "d_std": 0.1, "cov_cd": 0.0, **lateral}
    if points is not None:
        entry["points"] = points
    path = tmp_path / "cal.json"
    path.write_text(
        json.dumps({"format": "trfc-calibration", "version": 1, "lateral": entry}).replace(
            '"HUGE"', "1" + "0" * 400
        )
    )
    return path


@pytest.mark.parametrize(
    ("lateral", "message"),
    [
        (
            {"c": "HUGE"},
            r"^cal\.json: lateral\.c = 100000000000\.\.\. \(401 characters\) is not a finite number$",
        ),
        (
            {"c": -2.4},
            r"^cal\.json: lateral: c = -2\.4 Hz² is not positive: f0 does not rise with μ",
        ),
        (
            {"c_std": -0.1},
            r"^cal\.json: lateral: c_std = -0\.1 is negative: a standard error cannot be; recalibrate with trfc calibrate$",
        ),
        (
            {"c_std": 2.0},
            r"^cal\.json: lateral: c = 2\.4 Hz² is within 2 standard errors \(2 Hz²\) of 0",
        ),
        (
            {"r_squared": "HUGE"},
            r"^cal\.json: lateral\.r_squared = 100000000000\.\.\. \(401 characters\) is not a finite number$",
        ),
    ],
)
def test_loaded_calibration_is_checked_as_a_fit_is(tmp_path, lateral, message):
    with pytest.raises(LogFormatError, match=message):
        load_calibration(_cal_file(tmp_path, lateral))


def _file_point(mu, **changes):
    point = {
        "log": "a.mcap",
        "mu": mu,
        "mu_source": "test",
        "f0_hz": 1.6,
        "f0_spread_hz": 0.01,
        "windows": 10,
    }
    return point | changes


@pytest.mark.parametrize(
    ("points", "message"),
    [
        (
            [_file_point(0.2), _file_point(1.8)],
            r"^cal\.json: lateral: a\.mcap: μ 1\.8 \(test\) is outside \(0, 1\.5\]",
        ),
        (
            [_file_point(0.5), _file_point(0.51)],
            r"^cal\.json: lateral: the frictions μ = 0\.5, 0\.51 lie closer together than 0\.05",
        ),
        (
            [_file_point(0.2, windows="many")],
            r"^cal\.json: lateral\.points\[0\]\.windows = 'many' is not a finite number$",
        ),
        ([_file_point(0.2, log=3)], r"^cal\.json: lateral\.points\[0\]\.log = 3 must be text$"),
        (
            [{"mu": 0.2}],
            r"^cal\.json: lateral\.points\[0\] is malformed: it needs exactly log, mu_source, mu, f0_hz, f0_spread_hz, windows$",
        ),
    ],
)
def test_loaded_calibration_points_are_checked(tmp_path, points, message):
    with pytest.raises(LogFormatError, match=message):
        load_calibration(_cal_file(tmp_path, {}, points))


def test_analyze_refuses_a_calibration_built_in_code_with_c_below_zero(tmp_path):
    from trfc.friction.calibration import SubsystemCalibration  # noqa: PLC0415
    from trfc.pipeline.analyze import AnalysisSettings, analyze_log  # noqa: PLC0415

    bad = SubsystemCalibration(
        c=-2.4, d=2.08, c_std=0, d_std=0, cov_cd=0, r_squared=None, method="x"
    )
    settings = AnalysisSettings(calibration=Calibration(bad, None, "mine.json"))
    with pytest.raises(
        LogFormatError, match=r"^mine\.json: lateral: c = -2\.4 Hz² is not positive"
    ):
        analyze_log(tmp_path / "never-read.csv", settings=settings)


def test_file_round_trip(tmp_path):
    cal, _ = fit([_point(0.2, 1.6), _point(0.8, 2.0)], method="ct")
    path = tmp_path / "cal.json"
    path.write_text(json.dumps(to_json(Calibration(cal, None, "fitted"))))
    back = load_calibration(path)
    assert back.lateral == cal
    assert back.longitudinal is None
    assert json.loads(path.read_text())["lateral"]["model"] == "f0² [Hz²] = c μ + d"


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("{nope", r"^cal\.json: not a JSON calibration file"),
        (
            '{"lateral": {"c": 1, "d": 0}}',
            r'^cal\.json: not a trfc calibration \(no "format": "trfc-calibration"\); make one with trfc calibrate$',
        ),
        (
            '{"format": "trfc-calibration", "version": 2}',
            r"^cal\.json: calibration format version 2, this trfc reads version 1; recalibrate with this trfc$",
        ),
        (
            '{"format": "trfc-calibration", "version": 1, "lateral": {"c": "big", "d": 0}}',
            r"^cal\.json: lateral\.c = 'big' is not a finite number$",
        ),
        (
            '{"format": "trfc-calibration", "version": 1, "lateral": {"c": 0, "d": 0}}',
            r"^cal\.json: lateral\.c is 0",
        ),
        (
            '{"format": "trfc-calibration", "version": 1}',
            r"^cal\.json: holds neither a lateral nor a longitudinal calibration$",
        ),
    ],
)
def test_bad_calibration_files(tmp_path, content, message):
    path = tmp_path / "cal.json"
    path.write_text(content)
    with pytest.raises(LogFormatError, match=message):
        load_calibration(path)


def test_missing_calibration_file(tmp_path):
    with pytest.raises(
        InputFileError, match=r"nope\.json: no such calibration file; make one with trfc calibrate"
    ):
        load_calibration(tmp_path / "nope.json")


def test_paper_default_is_eq_27():
    assert (PAPER_DEFAULT.lateral.c, PAPER_DEFAULT.lateral.d) == (2.4, 2.08)


def test_log_specs_and_surfaces():
    assert parse_log_spec("snow.csv:0.2") == (Path("snow.csv"), 0.2)
    assert parse_log_spec("C:/logs/drive.mcap")[1] is None  # a drive letter is not a μ
    assert parse_log_spec("drive.mcap") == (Path("drive.mcap"), None)
    with pytest.raises(
        UsageError,
        match=r"drive\.mcap:3: μ 3 after ':' must be in \(0, 1\.5\], the range analyze accepts",
    ):
        parse_log_spec("drive.mcap:3")
    assert surface_mu("2026-03_wet_asphalt_run2.csv") == (
        0.6,
        "surface 'wet-asphalt' in the file name",
    )
    assert surface_mu("dry-asphalt.mcap")[0] == 0.9
    assert surface_mu("snowy-road.csv") is None  # 'snowy' is not 'snow'
    assert surface_mu("cement2.csv")[0] == 0.8


@pytest.fixture(scope="module")
def calibration_logs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cal")
    for scenario in ("snow", "cement"):
        result = runner.invoke(
            app,
            [
                "simulate",
                "--scenario",
                scenario,
                "--duration",
                "8",
                str(folder / f"{scenario}.csv"),
            ],
        )
        assert result.exit_code == 0, result.stderr
    return folder


def test_trfc_calibrate_snow_cement_as_typed(calibration_logs, monkeypatch):
    monkeypatch.chdir(calibration_logs)
    result = runner.invoke(app, ["calibrate", "snow.csv", "cement.csv"])
    assert result.exit_code == 0, result.stderr
    cal = load_calibration(calibration_logs / "calibration.json")
    # The paper preset: f0² = 5.01 μ + 0 (steering), 570 μ + 0.08 (wheel); windows of 2 s and
    # 0.25 s at 2 % noise measure f0 within 0.5 %, f0² within 1 %.
    assert cal.lateral.c == pytest.approx(5.01, rel=0.02)
    assert cal.longitudinal.c == pytest.approx(570.0, rel=0.02)
    assert [p.mu_source for p in cal.lateral.points] == ["log metadata", "log metadata"]
    assert result.stdout.startswith("wrote calibration.json\n  lateral: f0² = ")
    again = runner.invoke(app, ["calibrate", "snow.csv", "cement.csv"])
    assert again.exit_code == 1
    assert (
        again.stderr
        == "trfc: error: calibration.json exists; pass --force to replace it or choose another name\n"
    )


def test_mu_from_file_name_and_suffix(calibration_logs, tmp_path):
    # Without the sidecar metadata and mu_ref column, μ must come from the name or a suffix.
    for scenario, name in (("snow", "run1_compacted_snow.csv"), ("cement", "run2.csv")):
        frame = pd.read_csv(calibration_logs / f"{scenario}.csv").drop(columns=["mu_ref [1]"])
        frame.to_csv(tmp_path / name, index=False)
    cal = calibrate_logs(
        [(tmp_path / "run1_compacted_snow.csv", None), (str(tmp_path / "run2.csv"), 0.8)]
    )
    assert [p.mu_source for p in cal.lateral.points] == [
        "surface 'compacted-snow' in the file name",
        "given",
    ]
    with pytest.raises(
        UsageError,
        match=r"^run2\.csv: cannot tell this log's friction; append it \(run2\.csv:0\.2\), log a mu_ref signal",
    ):
        calibrate_logs(
            [(tmp_path / "run1_compacted_snow.csv", None), (tmp_path / "run2.csv", None)]
        )


def test_mu_ref_splits_a_log_into_points(tmp_path):
    result = runner.invoke(
        app,
        ["simulate", "--mu", "0.3", "--mu", "0.9@6", "--duration", "12", str(tmp_path / "two.csv")],
    )
    assert result.exit_code == 0
    (tmp_path / "two.meta.json").unlink()  # only the mu_ref column tells the frictions now
    cal = calibrate_logs([(tmp_path / "two.csv", None)])
    assert sorted(p.mu for p in cal.lateral.points) == [0.3, 0.9]
    assert {p.mu_source for p in cal.lateral.points} == {"mu_ref signal"}
    assert math.isfinite(cal.lateral.c)


def test_trfc_calibrate_with_swapped_mu_is_an_error_not_a_warning(calibration_logs, monkeypatch):
    """Snow called 0.8 and cement 0.2: f0 falls with μ; nothing is written (issue 12)."""
    monkeypatch.chdir(calibration_logs)
    result = runner.invoke(
        app, ["calibrate", "snow.csv:0.8", "cement.csv:0.2", "-o", "swapped.json"]
    )
    assert result.exit_code == 2
    assert result.stderr.startswith("trfc: error: lateral: ct: c = -")
    assert result.stderr.endswith(
        "Hz² is not positive: f0 does not rise with μ, which no road does (are the μ of the logs swapped?)\n"
    )
    assert not (calibration_logs / "swapped.json").exists()
