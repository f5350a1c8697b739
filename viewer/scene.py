"""The 3D waterfall: |H1| over time and frequency as a colour-mapped surface with axes.

Each subsystem's surface lies in a box of `SIZE` scene units (time along x, frequency along
y, level in dB along z). viser meshes take one colour each, so the colour map is drawn as
`LEVELS` meshes, one per colour band (faces by their mean level), like a filled contour
plot, with its colour bar (the level scale in dB) beside it. Axes carry ticks with values
and titles with units; the f0 track of the main method runs on the surface; the selected
window is drawn on it per client (`selection_points`). `waterfall` computes a subsystem's
once; `draw` adds it to a client's scene (after that client's panels: see the dashboard).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from trfc.reports.spectra import Spectra
from viser import SceneApi

FloatArray = NDArray[np.float64]

SIZE = (10.0, 4.0, 2.0)
"""Extent of each waterfall: time, frequency, level [scene units]."""
GAP = 3.4
"""Space between the subsystems' waterfalls along y, for the labels (at 1280 x 800 a
smaller gap let one's time title run into the next one's colour-bar title) [scene units]."""
ROWS = 60
"""Windows drawn per surface (an overview: the charts show every window, one a minute of a
1-hour log). With software WebGL (SwiftShader) a frame costs by the triangles' edges more
than by their pixels, and each blocks the page: 300 rows x 48 frequencies took 500 ms a
frame; at 1600 x 1000 on a loaded machine, 120 x 24 cost the GPU process 63 ms of CPU a frame
for the surfaces, 60 x 24 28 ms (40 rows: 23; the rest of the scene 47 ms). A click on the
view draws a frame while its window is on its way (`benchmarks/bench_viewer.py`)."""
FREQUENCIES = 24
"""Points across the band (the spectra's bins, interpolated in dB)."""
TIME_FROM_ZERO = 0.25
"""A time axis whose first window ends within this share of the span starts at 0 s."""
LEVELS = 10
"""Colour bands of the surface."""
TRACK_POINTS = 200
"""Bins of the f0 track (each drawn at its windows' median f0)."""
TRACK_COLOUR = (230, 30, 30)
"""The f0 track's colour (the selected window's is alike: the legend names both)."""
BAR_X = (SIZE[0] + 0.35, SIZE[0] + 0.65)
"""The colour bar's x span, right of each surface, on the box's top (z = SIZE[2]: no relief
hides it) [scene units]."""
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
    """Level span mapped to z ∈ [0, SIZE[2]] [dB re 1 rad/s per A]."""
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

    def z(self, db: FloatArray) -> FloatArray:
        """Scene z of a level."""
        lo, hi = self.db
        return np.asarray(np.clip((db - lo) / max(hi - lo, 1e-9), 0, 1) * SIZE[2], dtype=np.float64)

    def time_at(self, x: float) -> float:
        """The time at scene x (clipped to the span)."""
        lo, hi = self.time_s
        return lo + float(np.clip(x / SIZE[0], 0, 1)) * (hi - lo)


def level_db(magnitude: FloatArray) -> FloatArray:
    """|H1| in dB re 1 rad/s per A."""
    return np.asarray(20 * np.log10(np.maximum(magnitude, 1e-12)), dtype=np.float64)


def resampled_db(spec: Spectra, rows: NDArray[np.int64], grid_hz: FloatArray) -> FloatArray:
    """Rows of |H1| in dB, interpolated from the bins onto `grid_hz` (log frequency)."""
    db = level_db(spec.magnitude[rows].astype(np.float64))
    x = np.log(spec.frequency_hz)
    return np.stack([np.interp(np.log(grid_hz), x, r) for r in db])


def surface_mesh(
    surface: Surface, time_s: FloatArray, db: FloatArray
) -> tuple[FloatArray, list[NDArray[np.int64]]]:
    """Vertices of the surface grid and the faces of each colour band (pure)."""
    tt, ff = np.meshgrid(time_s, surface.grid_hz, indexing="ij")
    vertices = np.stack(
        [surface.x(tt).ravel(), surface.y(ff).ravel(), surface.z(db).ravel()], axis=1
    )
    n_t, n_f = tt.shape
    k = np.arange(n_t * n_f).reshape(n_t, n_f)
    a, b, c, d = k[:-1, :-1].ravel(), k[1:, :-1].ravel(), k[1:, 1:].ravel(), k[:-1, 1:].ravel()
    quad_level = (db[:-1, :-1] + db[1:, :-1] + db[1:, 1:] + db[:-1, 1:]).ravel() / 4
    lo, hi = surface.db
    band = np.clip(((quad_level - lo) / max(hi - lo, 1e-9) * LEVELS).astype(int), 0, LEVELS - 1)
    faces = []
    for level in range(LEVELS):
        q = band == level
        faces.append(
            np.concatenate([np.stack([a[q], b[q], c[q]], 1), np.stack([a[q], c[q], d[q]], 1)])
        )
    return vertices, faces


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
    """One subsystem's waterfall, computed once and drawn in each client's scene (`draw`)."""

    surface: Surface
    """Where it lies and what its axes mean."""
    bands: tuple[tuple[NDArray[np.float32], NDArray[np.uint32], tuple[int, int, int]], ...]
    """Per colour band: vertices, faces and colour (its square of the colour bar included)."""
    track: NDArray[np.float32] | None
    """The f0 track as line segments (None without one)."""


def waterfall(spec: Spectra, k: int, f0: tuple[FloatArray, FloatArray] | None) -> Waterfall:
    """Subsystem `spec`'s waterfall (the `k`-th, along -y) with its f0 track (pure)."""
    rows = np.unique(
        np.linspace(0, spec.time_s.size - 1, min(spec.time_s.size, ROWS)).astype(np.int64)
    )
    grid = np.geomspace(spec.frequency_hz[0], spec.frequency_hz[-1], FREQUENCIES)
    db = resampled_db(spec, rows, grid)
    lo, hi = (float(v) for v in np.nanpercentile(db, [2, 99.5]))
    t_lo, t_hi = float(spec.time_s[0]), float(max(spec.time_s[-1], spec.time_s[0] + 1e-6))
    if 0 <= t_lo <= TIME_FROM_ZERO * (t_hi - t_lo):
        t_lo = 0.0  # the axis starts at the log's start (its first window ends just after)
    surface = Surface(
        spec.subsystem,
        -k * (SIZE[1] + GAP),
        (t_lo, t_hi),
        (float(grid[0]), float(grid[-1])),
        (lo, hi),
        grid,
    )
    vertices, faces = surface_mesh(surface, spec.time_s[rows], db)
    bands = []
    for level, f in enumerate(faces):
        used, local = np.unique(f, return_inverse=True)  # each band only its vertices
        v, tri = vertices[used], local.reshape(f.shape)
        y_lo = surface.y0 + level / LEVELS * SIZE[1]  # the band's square of the colour bar
        y_hi = surface.y0 + (level + 1) / LEVELS * SIZE[1]
        square = np.array([[BAR_X[0], y_lo, SIZE[2]], [BAR_X[1], y_lo, SIZE[2]],
                           [BAR_X[1], y_hi, SIZE[2]], [BAR_X[0], y_hi, SIZE[2]]])  # fmt: skip
        n = v.shape[0]
        tri = np.concatenate([tri, np.array([[n, n + 1, n + 2], [n, n + 2, n + 3]])])
        r, g, b = (int(c) for c in _VIRIDIS[level])
        bands.append(
            (np.concatenate([v, square]).astype(np.float32), tri.astype(np.uint32), (r, g, b))
        )
    track = None if f0 is None else track_segments(surface, spec, f0)
    return Waterfall(surface, tuple(bands), track)


def draw(scene: SceneApi, w: Waterfall, *, legend: bool) -> None:
    """Add waterfall `w` to `scene` (a client's): surface, colour bar, axes, f0 track.

    `legend`: name the red lines below it (said once, under the last waterfall: a legend
    under each would crowd the labels of the next at 1280 x 800).
    """
    name = f"/{w.surface.name}"
    for level, (vertices, faces, colour) in enumerate(w.bands):
        scene.add_mesh_simple(
            f"{name}/surface/{level}", vertices, faces, color=colour, side="double",
            material="toon3", cast_shadow=False, receive_shadow=False,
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
    frequency left of it, the level (dB) on the colour bar right of it (a z axis would
    project to one point from above: its ticks would overlap).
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
        y = s.y0 + float(s.z(np.array(level))) / SIZE[2] * SIZE[1]
        segments.append([[BAR_X[1], y, SIZE[2]], [BAR_X[1] + tick, y, SIZE[2]]])
        scene.add_label(
            f"{name}/axes/db{level:g}",
            f"{level:g}",
            position=(BAR_X[1] + 0.2, y, SIZE[2]),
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
        z = SIZE[2] if key == "level" else 0.0  # the colour bar lies on the box's top
        scene.add_label(f"{name}/axes/{key}", text, position=(x, y, z), anchor=anchor)  # type: ignore[arg-type]  # a Literal from the table


def track_segments(
    s: Surface, spec: Spectra, f0: tuple[FloatArray, FloatArray]
) -> NDArray[np.float32] | None:
    """The f0 track on the surface (a little above it), as line segments (pure).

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
    rows = np.clip(np.searchsorted(spec.time_s, t[have]), 0, spec.time_s.size - 1)
    db = resampled_db(spec, rows, s.grid_hz)
    level = np.array(
        [np.interp(np.log(fi), np.log(s.grid_hz), r) for fi, r in zip(f[have], db, strict=True)]
    )
    x_lo, x_hi = s.x(edges[:-1][have]), s.x(edges[1:][have])
    y, z = s.y(f[have]), s.z(level) + 0.06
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
    """The selected window's spectrum on the surface, as line segments (pure)."""
    row = int(np.argmin(np.abs(spec.time_s - time_s)))
    db = resampled_db(spec, np.array([row]), s.grid_hz)[0]
    x = float(s.x(float(spec.time_s[row])))
    points = np.stack([np.full(s.grid_hz.size, x), s.y(s.grid_hz), s.z(db) + 0.04], axis=1)
    profile = np.stack([points[:-1], points[1:]], axis=1)
    post = np.array([[[x, s.y0, 0.0], [x, s.y0, SIZE[2]]]])
    return np.concatenate([profile, post]).astype(np.float64)


VIEW_DIRECTION = (0.0, -0.3, 1.0)
"""From the scene's centre towards the camera: from above, a little in front (reads as a
spectrogram; drag to tilt and see the relief)."""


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
    return ((left + right) / 2, (top + bottom) / 2, 0.5), (right - left, top - bottom)
