"""The dashboard's pure data preparation: model responses, the H1 band, ζ's uncertainty,
gates against thresholds, chart data, the scene's geometry."""

import math
import shutil

import numpy as np
import pytest
from scipy import signal
from trfc.errors import InputFileError, TrfcError
from trfc.identification.modes import Flag, TransferModel
from trfc.reports.spectra import MethodWindows, Spectra, Thresholds, WindowTable
from trfc.viewer import charts, scene
from trfc.viewer.dashboard import scene_click_time
from trfc.viewer.folder import load_results
from trfc.viewer.window import gates, h1_band, model_f0, model_response, zeta_std

F0, ZETA = 2.0, 0.1
W0 = 2 * math.pi * F0


def _second_order(domain="s", rate=None):
    """H = b0 / (s² + 2ζω0 s + ω0²), continuous, or its exact-at-the-samples ZOH discretisation."""
    if domain == "s":
        return TransferModel("s", np.array([[0.0, W0**2]]), np.array([[1.0, 2 * ZETA * W0, W0**2]]),
                             denominator_cov=np.array([[[0.04, 0.0], [0.0, 1.0]]]))  # fmt: skip
    num, den, _ = signal.cont2discrete(
        ([W0**2], [1.0, 2 * ZETA * W0, W0**2]), 1 / rate, method="bilinear"
    )
    return TransferModel("z", np.atleast_2d(num[0]), np.atleast_2d(den), rate_hz=rate)


def test_continuous_model_response_is_the_textbook_one():
    f = np.array([0.0, F0, 20 * F0])
    h = model_response(_second_order(), 0, f)
    assert h[0] == pytest.approx(1.0)  # static gain b0 / a0
    assert abs(h[1]) == pytest.approx(1 / (2 * ZETA))  # resonance: 1 / 2ζ
    assert np.angle(h[1]) == pytest.approx(-math.pi / 2)
    assert abs(h[2]) == pytest.approx(1 / 400, rel=0.01)  # -40 dB/decade
    assert model_f0(_second_order(), 0) == pytest.approx(F0)


def test_discrete_model_response_matches_the_continuous_one_in_the_band():
    # the bilinear map warps frequency by (π f / fs)² / 3: 0.005 % at 2 Hz and 500 Hz, which
    # the resonance (Q = 5) magnifies to about 0.05 % in |H|
    f = np.geomspace(0.3, 5.0, 50)
    hz = model_response(_second_order("z", 500.0), 0, f)
    hs = model_response(_second_order(), 0, f)
    np.testing.assert_allclose(np.abs(hz), np.abs(hs), rtol=0.002)


def test_unfitted_window_gives_nan():
    model = TransferModel("s", np.full((1, 2), np.nan), np.full((1, 3), np.nan))
    assert np.isnan(model_response(model, 0, np.array([1.0]))).all()
    assert math.isnan(zeta_std(model, 0)) and math.isnan(model_f0(model, 0))


def test_h1_band_is_bendat_and_piersol():
    mag, coh = np.array([2.0, 2.0, 2.0]), np.array([0.999999, 0.5, 0.1])
    lower, upper = h1_band(mag, coh, segments=3)
    eps = np.sqrt((1 - coh) / (2 * 3 * coh))
    np.testing.assert_allclose(upper, 2.0 * np.exp(2 * eps))
    np.testing.assert_allclose(lower * upper, 4.0)  # symmetric on a log axis
    assert upper[0] == pytest.approx(2.0, rel=1e-3)  # perfect coherence: no band
    assert (np.diff(upper) > 0).all()  # widens as coherence falls


def test_zeta_std_propagates_the_covariance():
    # ζ = a1 / (2√a0); with var(a0) only, σζ = a1 σa0 / (4 a0^1.5)
    model = _second_order()
    a1, a0 = 2 * ZETA * W0, W0**2
    expected = math.hypot(0.2 / (2 * math.sqrt(a0)), a1 * 1.0 / (4 * a0**1.5))
    assert zeta_std(model, 0) == pytest.approx(expected)


def _table(flags, quality, input_std, threshold=0.1):
    n = len(flags)
    track = MethodWindows(np.full(n, 2.0), np.full(n, 0.01), np.full(n, 0.1), np.array(quality),
                          np.array(flags, dtype=np.int64), None)  # fmt: skip
    return WindowTable(
        "steering", np.arange(n, dtype=float),
        {"input_std_a": np.array(input_std), "yaw_rate_max": np.full(n, np.nan),
         "speed_mean_mps": np.full(n, np.nan), "acceleration_mps2": np.full(n, np.nan)},
        {"ct": track},
        Thresholds(threshold, 0.1, 2.0, 1.0, 0.5, 0.2, (0.3, 5.0)),
    )  # fmt: skip


def test_gates_report_value_rule_and_verdict():
    table = _table([0, int(Flag.LOW_EXCITATION | Flag.POOR_FIT)], [0.9, 0.05], [0.3, 0.05])
    ok, bad = gates(table, 0, "ct"), gates(table, 1, "ct")
    assert [g.what for g in ok] == [
        "current std [A]",
        "input share [1]",
        "model f0 [Hz]",
    ]  # no speed signal
    assert not any(g.raised for g in ok)
    raised = {g.flag: g for g in bad if g.raised}
    assert set(raised) == {"low_excitation", "poor_fit"}
    assert raised["low_excitation"].value == 0.05 and raised["low_excitation"].threshold == "≥ 0.1"
    assert raised["poor_fit"].value == 0.05 and raised["poor_fit"].threshold == "≥ 0.2"


def test_scene_geometry():
    assert list(scene.nice_ticks(0.0, 18.0)) == [0.0, 5.0, 10.0, 15.0]
    assert list(scene.log_ticks(0.3, 5.0)) == [0.5, 1.0, 2.0, 5.0]
    s = scene.Surface(
        "steering", -6.0, (0.0, 100.0), (0.3, 5.0), (-10.0, 10.0), np.geomspace(0.3, 5, 4)
    )
    assert float(s.x(50.0)) == pytest.approx(scene.SIZE[0] / 2)
    assert float(s.y(0.3)) == pytest.approx(-6.0) and float(s.y(5.0)) == pytest.approx(
        -6.0 + scene.SIZE[1]
    )
    assert s.time_at(-3.0) == 0.0 and s.time_at(99.0) == 100.0  # clipped to the span
    surfaces = {"steering": s}
    assert scene_click_time(surfaces, (5.0, -4.0, 3.0), (0.0, 0.0, -1.0)) == pytest.approx(50.0)
    for origin, direction in (((5.0, -4.0, 3.0), (1.0, 0.0, 0.0)), ((5.0, -4.0, 3.0), (0.0, 0.0, 1.0)),
                              ((math.nan, 0.0, 3.0), (0.0, 0.0, -1.0))):  # fmt: skip
        assert scene_click_time(surfaces, origin, direction) is None  # parallel, away, not a number


def test_spectrogram_image_puts_a_moving_peak_where_its_axes_say():
    # a resonance sweeping 1 -> 4 Hz over 100 s: in each column of the image the brightest
    # row must be the one the frequency axis puts at that column's f0 (one row of 96 over a
    # 0.3-10 Hz log band is 3.7 %: the tolerance is 1.5 rows, the interpolation's smear)
    time_s = np.linspace(10.0, 100.0, 400)  # the first window ends at 10 s: no data before
    f = np.geomspace(0.3, 10.0, 40)
    peak = np.geomspace(1.0, 4.0, time_s.size)
    magnitude = np.exp(-(np.log(f[None, :] / peak[:, None]) ** 2) / 0.02).astype(np.float32)
    spec = Spectra("steering", f, time_s, magnitude + 1e-3, magnitude, magnitude)
    w = scene.waterfall(spec, 0, None)
    s, image = w.surface, w.image
    assert s.time_s == (0.0, 100.0)  # the first window ends within a quarter: axis from 0 s
    assert image.shape == (scene.FREQUENCIES, scene.COLUMNS, 4)
    edges = np.linspace(0.0, 100.0, scene.COLUMNS + 1)
    centres = (edges[:-1] + edges[1:]) / 2
    filled = image[..., 3].max(axis=0) == 255
    # columns before the first window are transparent, every later one is filled
    np.testing.assert_array_equal(filled, centres >= 10.0 - 100.0 / scene.COLUMNS / 2)
    rows = np.argmax(image[..., :3].astype(int).sum(axis=2), axis=0)  # viridis: bright = high
    expected = np.interp(centres, time_s, np.log(peak))
    row_of = (expected - np.log(s.band_hz[0])) / np.log(s.band_hz[1] / s.band_hz[0])
    row_of *= scene.FREQUENCIES - 1
    inner = filled & (centres > 12.0)  # away from the first, partly filled columns
    assert np.max(np.abs(rows[inner] - row_of[inner])) <= 1.5
    # the frequency axis: row r at y of the r-th grid frequency (row 0 drawn at y0)
    assert float(s.y(s.grid_hz[0])) == pytest.approx(s.y0)
    assert float(s.y(s.grid_hz[-1])) == pytest.approx(s.y0 + scene.SIZE[1])


def test_column_means_average_their_windows_and_fill_narrow_gaps_only():
    time_s = np.array([0.5, 1.5, 2.5, 3.5, 8.5])  # a gap of 5 s after 3.5 s
    db = np.arange(5, dtype=np.float32)[:, None] * np.ones((1, 2), dtype=np.float32)
    means = scene.column_means(time_s, db, (0.0, 10.0), 5)  # 2 s columns: 2 windows each
    np.testing.assert_allclose(means[:, 0], [0.5, 2.5, np.nan, np.nan, 4.0])  # the gap stays
    fine = scene.column_means(time_s[:4], db[:4], (0.0, 4.0), 8)  # columns of 0.5 s
    # a column without a window takes the nearest one's level (one spacing of 1 s at most)
    assert np.isfinite(fine).all()


def test_charts_of_the_demo(demo):
    results = load_results(demo.folder / "paper")
    index = len(results.table) // 2
    mag, phase, coh = charts.frf_charts(results, "steering", index, None)
    assert mag.data[0].size == phase.data[0].size == coh.data[0].size  # one frequency axis
    assert [s["label"] for s in mag.series][5:] == [
        "ct model",
        "arx model",
        "spectral (SK fit) model",
    ]
    bins = np.isfinite(mag.data[1])
    assert (mag.data[3][bins] >= mag.data[1][bins] * (1 - 1e-6)).all()  # the band holds the data
    cal = charts.calibration_chart(results, "steering", index)
    assert np.isfinite(cal.data[1]).sum() == 2  # snow and cement
    line = cal.data[2]
    np.testing.assert_allclose(
        line, 4.991 * cal.data[0] + 0.004, rtol=0.01, atol=0.01
    )  # demo's fit


def test_a_folder_that_is_not_results_is_one_error(tmp_path, demo):
    with pytest.raises(InputFileError, match=r"no results\.parquet and summary\.json"):
        load_results(tmp_path)
    (tmp_path / "results.parquet").write_bytes(b"not parquet")
    (tmp_path / "summary.json").write_text("{}")
    with pytest.raises(TrfcError, match=r"not a summary\.json this trfc reads"):
        load_results(tmp_path)
    shutil.copy(demo.folder / "paper" / "summary.json", tmp_path / "summary.json")
    with pytest.raises(InputFileError, match="not readable as trfc analyze results"):
        load_results(tmp_path)


def test_time_chart_bins_keep_every_spike_and_the_selection():
    rng = np.random.default_rng(3)
    n = 10_000
    time_s = np.arange(n) * 0.05
    values = rng.normal(0.5, 0.01, n)
    values[4321] = 0.9  # one window's spike: every-n-th thinning would drop it
    values[100:200] = np.nan  # a refused stretch stays a gap
    rows = charts.Columns.of(n, columns=50)
    x, y = rows.times(time_s), rows.values(values)
    assert x.size == y.size == 100  # two points per bin
    assert (np.diff(x) >= 0).all()  # uPlot needs x in order
    assert np.nanmax(y) == 0.9 and np.nanmin(y) == np.nanmin(values)
    assert x[0] == 0.0 and x[-1] == time_s[-1]  # the span is the log's
    gap = rows.values(np.where(np.arange(n) < 200, np.nan, 1.0))
    assert np.isnan(gap[:2]).all()  # bin 0 (rows 0-199) is all NaN: drawn as a gap
    cursor = rows.cursor(4321, values)
    assert np.isfinite(cursor).sum() == 1
    k = int(np.flatnonzero(np.isfinite(cursor))[0])
    assert cursor[k] == 0.9 and x[k] <= time_s[4321] <= x[k + 1]  # in the spike's bin
    short = charts.Columns.of(80, columns=50)  # short tables are drawn row by row
    np.testing.assert_array_equal(short.values(values[:80]), values[:80])
    assert short.cursor(7, values[:80])[7] == values[7]


class _Recorder:
    """A scene API that records what the waterfall adds (name, kind, arguments)."""

    def __init__(self):
        self.labels, self.images, self.lines = {}, {}, {}

    def add_label(self, name, text, *, position, anchor):
        self.labels[name] = (text, np.asarray(position, dtype=float), anchor)

    def add_image(self, name, image, width, height, *, format, position, **_):  # noqa: A002
        self.images[name] = {"image": image, "size": (width, height), "format": format,
                             "position": tuple(float(v) for v in position)}  # fmt: skip

    def add_line_segments(self, name, points, **_):
        self.lines[name] = points


def test_waterfall_labels_lie_beside_their_edges_and_inside_the_framing(demo):
    results = load_results(demo.folder / "paper")
    table = results.table
    recorder = _Recorder()
    waterfalls = {}
    for k, (name, spec) in enumerate(results.spectra.items()):
        column = f"f0_{charts.STEMS[name]}_hz"
        w = scene.waterfall(
            spec, k, (table["time_s"].to_numpy(float), table[column].to_numpy(float))
        )
        scene.draw(recorder, w, legend=k == len(results.spectra) - 1)
        waterfalls[name] = w
    centre, extent = scene.framing(len(waterfalls))
    for text, (x, y, _), anchor in recorder.labels.values():
        # every label's anchor point is inside the framed extent, so none is cut at the
        # view's edge (the 1280 x 800 defect: "f0 (main method)" ran off the right edge)
        assert abs(x - centre[0]) < extent[0] / 2 and abs(y - centre[1]) < extent[1] / 2, text
        assert anchor != "top-left" or text.startswith("frequency")  # none hangs to the right
    for name, w in waterfalls.items():
        # the level scale: values on the colour bar, spread along y (a z axis seen from above
        # stacks its ticks on one point: the overlapping dB labels)
        db = [v for key, v in recorder.labels.items() if key.startswith(f"/{name}/axes/db")]
        assert len(db) >= 2
        ys = sorted(float(position[1]) for _, position, _ in db)
        assert min(np.diff(ys)) > 0.5 and all(
            w.surface.y0 <= y <= w.surface.y0 + scene.SIZE[1] for y in ys
        )
        # the image fills the band and the colour bar its x span, both flat at z = 0
        image = recorder.images[f"/{name}/spectrogram"]
        assert image["size"] == scene.SIZE and image["position"][2] == 0.0
        assert image["position"][:2] == (scene.SIZE[0] / 2, w.surface.y0 + scene.SIZE[1] / 2)
        bar = recorder.images[f"/{name}/colour bar"]
        assert bar["size"] == pytest.approx((scene.BAR_X[1] - scene.BAR_X[0], scene.SIZE[1]))
        assert bar["format"] == image["format"] == "png"  # no JPEG ringing on the colour map
    assert sum(1 for key in recorder.labels if key.endswith("/legend")) == 1  # said once


def test_f0_track_is_one_dash_per_bin_at_its_median(demo):
    spec = load_results(demo.folder / "paper").spectra["steering"]
    s = scene.waterfall(spec, 0, None).surface
    rng = np.random.default_rng(7)
    n = 20 * scene.TRACK_POINTS
    time_s = np.linspace(s.time_s[0], s.time_s[1], n)
    bins = np.minimum((np.arange(n) * scene.TRACK_POINTS) // n, scene.TRACK_POINTS - 1)
    level = np.where(bins % 2 == 0, 1.0, 2.0)  # friction changing every bin: two levels
    f0 = level * (1 + rng.normal(0, 0.02, n))
    refused = (bins >= 50) & (bins < 60)
    f0[refused] = np.nan
    segments = scene.track_segments(s, (time_s, f0))
    assert segments.shape == (scene.TRACK_POINTS - 10, 2, 3)  # no dash where all were refused
    # flat dashes, no stroke from one level to the other (the 1-hour scribble)
    np.testing.assert_array_equal(segments[:, 0, 1], segments[:, 1, 1])
    drawn_hz = np.exp(
        (segments[:, 0, 1] - s.y0) / scene.SIZE[1] * np.log(s.band_hz[1] / s.band_hz[0])
        + np.log(s.band_hz[0])
    )
    kept = np.flatnonzero(~np.isin(np.arange(scene.TRACK_POINTS), np.arange(50, 60)))
    # the median of 20 windows with 2 % scatter has a std of about 1.25 · 2 % / √20 = 0.56 %:
    # 2.5 % is 4.5 of them (190 bins); the level of the neighbouring bin is 50-100 % away
    np.testing.assert_allclose(drawn_hz, np.where(kept % 2 == 0, 1.0, 2.0), rtol=0.025)
    assert scene.track_segments(s, (time_s, np.full(n, np.nan))) is None


def test_phase_axis_has_ticks_between_the_limits(demo):
    results = load_results(demo.folder / "paper")
    _, phase, _ = charts.frf_charts(results, "steering", 10, None)
    steps = phase.axes[1]["incrs"]
    lo, hi = phase.scales["y"]["range"]
    # uPlot takes the smallest step whose ticks are far enough apart; each gives ≥ 3 ticks
    assert all(len(np.arange(math.ceil(lo / d) * d, hi + 1e-9, d)) >= 3 for d in steps)


def test_time_axes_start_at_the_logs_start(demo):
    # the first window ends at 2 s (its length): uPlot's own range would start there, so
    # the axes had no 0 tick; both charts over time must span 0 s to the last window
    results = load_results(demo.folder / "paper")
    rows = charts.Columns.of(len(results.table))
    last = float(results.table["time_s"].max())
    assert float(results.table["time_s"].min()) > 0
    mu = charts.mu_chart(results, rows, 0, None)
    f0 = charts.f0_chart(results, "steering", rows, 0)
    assert f0 is not None
    for chart in (mu, f0):
        assert chart.scales["x"]["range"] == (0.0, last)
