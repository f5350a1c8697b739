"""The 3D view: |H1| over time and frequency as a spectrogram image, with axes and f0 track.

Each subsystem's spectrogram lies flat (z = 0) in a box of `SIZE` scene units (time along x,
frequency along y, log axis), as one image: each pixel the mean level in dB of the windows
of its time column, coloured by a continuous colour map (viridis), with its colour bar (the
level scale in dB) beside it. Axes carry ticks with values and titles with units; the f0
track of the main method runs on it; the selected window is a line across it per client
(`selection_points`). `waterfall` computes a subsystem's once; `draw` adds it to a
client's scene (after that client's panels: see the dashboard).

Why an image, not the relief mesh of earlier versions (10 lit meshes, one per colour band,
of 60 windows x 24 frequencies): (1) reading, the colour is the level, unlit (the mesh's
lighting shaded the colour map, so one level read as two colours), with straight edges
(the relief cut them into a sawtooth in perspective) and no relief to hide the f0 track;
levels are read on the colour bar and, for the selected window, on its |H1| chart; at a
finer resolution (`COLUMNS` x `FREQUENCIES`); (2) speed, with software WebGL (SwiftShader)
viser draws frames for 250 ms after every pointer event on the view, and a click on it
waits behind one: the browser's GPU process spent 96-108 ms of CPU a frame with the meshes,
60 ms with the images in the same view, 29 ms with nothing drawn (1600 x 1000, loaded
machine, same run; `benchmarks/bench_viewer.py`). The camera still pans, zooms and tilts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from trfc.reports.spectra import Spectra
from viser import SceneApi

FloatArray = NDArray[np.float64]

SIZE = (10.0, 4.0)
"""Extent of each spectrogram: time, frequency [scene units]."""
GAP = 3.4
"""Space between the subsystems' spectrograms along y, for the labels (at 1280 x 800 a
smaller gap let one's time title run into the next one's colour-bar title) [scene units]."""
COLUMNS = 480
"""Time columns of each image (each the mean of its windows: about 150 windows of a 1-hour
log's 72,000; about the pixels the view gives it at 1600 x 1000)."""
FREQUENCIES = 96
"""Rows of each image, log-spaced across the band (the spectra's bins interpolated in dB)."""
BAR_PIXELS = 128
"""Rows of the colour bar's image."""
TIME_FROM_ZERO = 0.25
"""A time axis whose first window ends within this share of the span starts at 0 s."""
TRACK_POINTS = 200
"""Bins of the f0 track (each drawn at its windows' median f0)."""
TRACK_COLOUR = (230, 30, 30)
"""The f0 track's colour (the selected window's is alike: the legend names both)."""
LIFT = (0.02, 0.03)
"""Height of the f0 track and of the selection line above the image (drawn over it) [scene
units]."""
BAR_X = (SIZE[0] + 0.35, SIZE[0] + 0.65)
"""The colour bar's x span, right of each spectrogram [scene units]."""
_VIRIDIS = np.array(
    [[68, 1, 84], [72, 40, 120], [62, 74, 137], [49, 104, 142], [38, 130, 142],
     [31, 158, 137], [53, 183, 121], [109, 205, 89], [180, 222, 44], [253, 231, 37]],
    dtype=np.float64,
)  # fmt: skip


@dataclass(frozen=True)
class Surface:
    """Where one subsystem's waterfall is in the scene and what its axes mean."""

    name: str
    """Subsystem."""
    y0: float
    """Scene y of the band's lower edge."""
    time_s: tuple[float, float]
    """Time span [s]."""
    band_hz: tuple[float, float]
    """Frequency span [Hz]."""
    db: tuple[float, float]
    """Level span of the colour map, its first colour to its last [dB re 1 rad/s per A]."""
    grid_hz: FloatArray
    """Frequencies across the surface [Hz]."""

    def x(self, time_s: FloatArray | float) -> FloatArray:
        """Scene x of a time."""
        lo, hi = self.time_s
        return np.asarray(
            (np.asarray(time_s) - lo) / max(hi - lo, 1e-9) * SIZE[0], dtype=np.float64
        )

    def y(self, f_hz: FloatArray | float) -> FloatArray:
        """Scene y of a frequency (log axis)."""
        lo, hi = (math.log(f) for f in self.band_hz)
        return np.asarray(
            self.y0 + (np.log(f_hz) - lo) / max(hi - lo, 1e-9) * SIZE[1], dtype=np.float64
        )

    def level(self, db: FloatArray | float) -> FloatArray:
        """Where a level lies on the colour map, 0 (first colour) to 1 (last), clipped."""
        lo, hi = self.db
        return np.asarray(np.clip((np.asarray(db) - lo) / max(hi - lo, 1e-9), 0, 1))

    def time_at(self, x: float) -> float:
        """The time at scene x (clipped to the span)."""
        lo, hi = self.time_s
        return lo + float(np.clip(x / SIZE[0], 0, 1)) * (hi - lo)


def level_db(magnitude: FloatArray) -> FloatArray:
    """|H1| in dB re 1 rad/s per A."""
    return np.asarray(20 * np.log10(np.maximum(magnitude, 1e-12)), dtype=np.float64)


def resampled_db(spec: Spectra, grid_hz: FloatArray) -> NDArray[np.float32]:
    """|H1| of every window in dB, interpolated from the bins onto `grid_hz` (log frequency)."""
    x, at = np.log(spec.frequency_hz), np.log(grid_hz)
    right = np.clip(np.searchsorted(x, at), 1, x.size - 1)
    w = np.clip((at - x[right - 1]) / (x[right] - x[right - 1]), 0, 1).astype(np.float32)
    db = level_db(spec.magnitude.astype(np.float64)).astype(np.float32)
    return np.asarray(db[:, right - 1] * (1 - w) + db[:, right] * w, dtype=np.float32)


def column_means(
    time_s: FloatArray, db: NDArray[np.float32], span: tuple[float, float], columns: int
) -> FloatArray:
    """The mean level of the windows in each of `columns` equal spans of time (pure).

    A column holding no window takes the nearest window's level if that is at most one
    spacing of the windows away (columns narrower than the spacing), else NaN (a gap in
    the log). Returns (columns, frequencies).
    """
    edges = np.linspace(span[0], span[1], columns + 1)
    which = np.clip(np.searchsorted(edges, time_s, side="right") - 1, 0, columns - 1)
    order = np.argsort(which, kind="stable")
    present, starts = np.unique(which[order], return_index=True)
    finite = np.isfinite(db[order])
    sums = np.full((columns, db.shape[1]), np.nan)
    counts = np.zeros((columns, db.shape[1]))
    if present.size:
        sums[present] = np.add.reduceat(np.where(finite, db[order], 0.0), starts, axis=0)
        counts[present] = np.add.reduceat(finite, starts, axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        means = np.asarray(sums / counts, dtype=np.float64)
    empty = np.flatnonzero(~np.isfinite(means).any(axis=1))
    if empty.size and time_s.size > 1:
        centres = (edges[empty] + edges[empty + 1]) / 2
        nearest = np.clip(np.searchsorted(time_s, centres), 1, time_s.size - 1)
        nearest -= centres - time_s[nearest - 1] < time_s[nearest] - centres
        near = np.abs(time_s[nearest] - centres) <= float(np.median(np.diff(time_s)))
        means[empty[near]] = db[nearest[near]]
    return means


def colours(level: FloatArray) -> NDArray[np.uint8]:
    """RGB of levels in [0, 1] on the viridis colour map (its 10 anchors, interpolated)."""
    at = np.clip(level, 0, 1) * (len(_VIRIDIS) - 1)
    anchors = np.arange(len(_VIRIDIS))
    rgb = [np.interp(at, anchors, _VIRIDIS[:, c]) for c in range(3)]
    return np.rint(np.stack(rgb, axis=-1)).astype(np.uint8)


def spectrogram_image(surface: Surface, means: FloatArray) -> NDArray[np.uint8]:
    """RGBA image of the column means (pure).

    Row r is the r-th frequency from the lowest, column c the c-th time column;
    transparent where a column has no window.

    (viser draws an image's row 0 at its lower edge, -y, and column 0 at -x.)
    """
    rgba = np.zeros((*means.T.shape, 4), dtype=np.uint8)
    rgba[..., :3] = colours(surface.level(np.nan_to_num(means.T, nan=surface.db[0])))
    rgba[..., 3] = np.where(np.isfinite(means.T), 255, 0)
    return rgba


def nice_ticks(lo: float, hi: float, count: int = 6) -> FloatArray:
    """Round tick values in [lo, hi], about `count` of them."""
    span = max(hi - lo, 1e-12)
    raw = span / count
    step = 10 ** math.floor(math.log10(raw))
    step *= next(m for m in (1, 2, 5, 10) if m * step >= raw)
    return np.arange(math.ceil(lo / step) * step, hi + 1e-9 * span, step)


def log_ticks(lo: float, hi: float) -> FloatArray:
    """1-2-5 ticks in [lo, hi] for a log axis."""
    out = [
        m * 10.0**e
        for e in range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1)
        for m in (1, 2, 5)
    ]
    return np.array([v for v in out if lo * (1 - 1e-9) <= v <= hi * (1 + 1e-9)], dtype=np.float64)


@dataclass(frozen=True)
class Waterfall:
    """One subsystem's spectrogram, computed once and drawn in each client's scene (`draw`)."""

    surface: Surface
    """Where it lies and what its axes mean."""
    image: NDArray[np.uint8]
    """The spectrogram, RGBA (`spectrogram_image`)."""
    track: NDArray[np.float32] | None
    """The f0 track as line segments (None without one)."""


def waterfall(spec: Spectra, k: int, f0: tuple[FloatArray, FloatArray] | None) -> Waterfall:
    """Subsystem `spec`'s spectrogram (the `k`-th, along -y) with its f0 track (pure)."""
    grid = np.geomspace(spec.frequency_hz[0], spec.frequency_hz[-1], FREQUENCIES)
    db = resampled_db(spec, grid)
    finite = db[np.isfinite(db)]
    lo, hi = (float(v) for v in np.percentile(finite, [2, 99.5])) if finite.size else (0.0, 1.0)
    t_lo, t_hi = float(spec.time_s[0]), float(max(spec.time_s[-1], spec.time_s[0] + 1e-6))
    if 0 <= t_lo <= TIME_FROM_ZERO * (t_hi - t_lo):
        t_lo = 0.0  # the axis starts at the log's start (its first window ends just after)
    surface = Surface(
        spec.subsystem,
        -k * (SIZE[1] + GAP),
        (t_lo, t_hi),
        (float(grid[0]), float(grid[-1])),
        (lo, max(hi, lo + 1e-6)),
        grid,
    )
    # each window's column holds the time it ends at; a column's width is the span / COLUMNS
    means = column_means(spec.time_s.astype(np.float64), db, surface.time_s, COLUMNS)
    track = None if f0 is None else track_segments(surface, f0)
    return Waterfall(surface, spectrogram_image(surface, means), track)


def colour_bar() -> NDArray[np.uint8]:
    """The colour bar's image: the colour map from its first colour (row 0, below) up."""
    return colours(np.linspace(0, 1, BAR_PIXELS))[:, None, :]


def draw(scene: SceneApi, w: Waterfall, *, legend: bool) -> None:
    """Add spectrogram `w` to `scene` (a client's): image, colour bar, axes, f0 track.

    `legend`: name the red lines below it (said once, under the last spectrogram: a legend
    under each would crowd the labels of the next at 1280 x 800).
    """
    name = f"/{w.surface.name}"
    middle = w.surface.y0 + SIZE[1] / 2
    scene.add_image(
        f"{name}/spectrogram", w.image, SIZE[0], SIZE[1], format="png",
        position=(SIZE[0] / 2, middle, 0.0), cast_shadow=False, receive_shadow=False,
    )  # fmt: skip
    scene.add_image(
        f"{name}/colour bar", colour_bar(), BAR_X[1] - BAR_X[0], SIZE[1], format="png",
        position=(sum(BAR_X) / 2, middle, 0.0), cast_shadow=False, receive_shadow=False,
    )  # fmt: skip
    _axes(scene, w.surface, name)
    if legend:
        scene.add_label(
            f"{name}/axes/legend", "red: f0 (main method), selected window",
            position=(SIZE[0] / 2, w.surface.y0 - 1.5, 0.0), anchor="top-center",
        )  # fmt: skip
    if w.track is not None:
        scene.add_line_segments(
            f"{name}/f0", points=w.track, colors=TRACK_COLOUR, thickness=3.0,
            thickness_units="screen",
        )  # fmt: skip


def _axes(scene: SceneApi, s: Surface, name: str) -> None:
    """Axis lines, ticks with values, titles with units, the colour bar's scale.

    Seen from above every label lies flat beside its edge: the time axis below the surface,
    frequency left of it, the level (dB) on the colour bar right of it.
    """
    x0, y0, y1 = 0.0, s.y0, s.y0 + SIZE[1]
    segments: list[list[list[float]]] = [
        [[x0, y0, 0.0], [SIZE[0], y0, 0.0]],
        [[x0, y0, 0.0], [x0, y1, 0.0]],
    ]
    tick = 0.12
    for t in nice_ticks(*s.time_s):
        x = float(s.x(t))
        segments.append([[x, y0, 0.0], [x, y0 - tick, 0.0]])
        scene.add_label(
            f"{name}/axes/t{t:g}", f"{t:g}", position=(x, y0 - 0.2, 0.0), anchor="top-center"
        )
    for f in log_ticks(*s.band_hz):
        y = float(s.y(f))
        segments.append([[x0, y, 0.0], [x0 - tick, y, 0.0]])
        scene.add_label(
            f"{name}/axes/f{f:g}", f"{f:g}", position=(x0 - 0.2, y, 0.0), anchor="center-right"
        )
    for level in nice_ticks(*s.db, count=3):
        y = s.y0 + float(s.level(level)) * SIZE[1]
        segments.append([[BAR_X[1], y, 0.0], [BAR_X[1] + tick, y, 0.0]])
        scene.add_label(
            f"{name}/axes/db{level:g}",
            f"{level:g}",
            position=(BAR_X[1] + 0.2, y, 0.0),
            anchor="center-left",
        )
    scene.add_line_segments(
        f"{name}/axes/lines",
        points=np.array(segments, dtype=np.float32),
        colors=(60, 60, 60),
        thickness=1.5,
        thickness_units="screen",
    )
    labels = (
        ("time", f"{s.name}: time [s]", (SIZE[0] / 2, y0 - 0.85), "top-center"),
        ("frequency", "frequency [Hz]", (x0 - 0.2, y1 + 0.15), "bottom-left"),
        ("level", "|H1| [dB re 1 rad/s/A]", (BAR_X[1] + 0.6, y1 + 0.15), "bottom-right"),
    )
    for key, text, (x, y), anchor in labels:
        scene.add_label(f"{name}/axes/{key}", text, position=(x, y, 0.0), anchor=anchor)  # type: ignore[arg-type]  # a Literal from the table


def track_segments(s: Surface, f0: tuple[FloatArray, FloatArray]) -> NDArray[np.float32] | None:
    """The f0 track on the spectrogram (a little above it), as line segments (pure).

    One dash per `TRACK_POINTS`-th of the time span, at the median f0 of its windows: a
    1-hour log has 72,000 windows, and friction may change every few bins; a line joining
    them draws every change as a stroke across the band (a scribble), dashes show the
    levels. A bin without a finite f0 (refused) has none. None if no bin has one.
    """
    time_s, f0_hz = f0
    ok = np.isfinite(f0_hz) & (f0_hz >= s.band_hz[0]) & (f0_hz <= s.band_hz[1])
    ok &= (time_s >= s.time_s[0]) & (time_s <= s.time_s[1])
    edges = np.linspace(s.time_s[0], s.time_s[1], TRACK_POINTS + 1)
    which = np.clip(np.searchsorted(edges, time_s[ok], side="right") - 1, 0, TRACK_POINTS - 1)
    t = np.full(TRACK_POINTS, np.nan)
    f = np.full(TRACK_POINTS, np.nan)
    for b, idx in _groups(which):
        t[b], f[b] = float(np.median(time_s[ok][idx])), float(np.median(f0_hz[ok][idx]))
    have = np.isfinite(f)
    if not have.any():
        return None
    x_lo, x_hi = s.x(edges[:-1][have]), s.x(edges[1:][have])
    y, z = s.y(f[have]), np.full(int(have.sum()), LIFT[0])
    ends = np.stack([np.stack([x_lo, y, z], 1), np.stack([x_hi, y, z], 1)], axis=1)
    return np.asarray(ends, dtype=np.float32)


def _groups(labels: NDArray[np.int64]) -> list[tuple[int, NDArray[np.int64]]]:
    """Positions of each distinct value of `labels`, by value."""
    if labels.size == 0:
        return []  # np.split would give one empty group
    order = np.argsort(labels, kind="stable")
    values, starts = np.unique(labels[order], return_index=True)
    return [(int(v), idx) for v, idx in zip(values, np.split(order, starts[1:]), strict=True)]


def selection_points(s: Surface, spec: Spectra, time_s: float) -> FloatArray:
    """The selected window as a line across the spectrogram at its time (pure).

    Its ends stand out beyond the band's edges, where the f0 track does not hide it.
    """
    row = int(np.argmin(np.abs(spec.time_s - time_s)))
    x = float(s.x(float(spec.time_s[row])))
    over = 0.25
    return np.array(
        [[[x, s.y0 - over, LIFT[1]], [x, s.y0 + SIZE[1] + over, LIFT[1]]]], dtype=np.float64
    )


VIEW_DIRECTION = (0.0, -0.05, 1.0)
"""From the scene's centre towards the camera: from above (the spectrograms read as flat
charts), a little in front so that the camera's up (+z) is not its view direction."""


def camera_position(
    centre: tuple[float, float, float], extent: tuple[float, float], fov_rad: float, aspect: float
) -> tuple[float, float, float]:
    """Where the camera looks at `centre` from so that `extent` (x, y) fills the view (pure)."""
    half_v = fov_rad / 2
    half_h = math.atan(math.tan(half_v) * max(aspect, 0.2))
    distance = max(extent[0] / 2 / math.tan(half_h), extent[1] / 2 / math.tan(half_v))
    d = np.asarray(VIEW_DIRECTION) / np.linalg.norm(VIEW_DIRECTION)
    x, y, z = (np.asarray(centre) + d * distance).tolist()
    return (x, y, z)


def framing(count: int) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """Centre and (x, y) extent of `count` waterfalls with their labels [scene units]."""
    top = SIZE[1] + 0.9  # the titles above the first surface
    bottom = -(count - 1) * (SIZE[1] + GAP) - 2.2  # the legend below the last
    left, right = -1.7, BAR_X[1] + 1.4  # frequency ticks; the colour bar's values
    return ((left + right) / 2, (top + bottom) / 2, 0.0), (right - left, top - bottom)
