"""The 3D waterfall: |H1| over time and frequency as a colour-mapped surface with axes.

Each subsystem's surface lies in a box of `SIZE` scene units (time along x, frequency along
y, level in dB along z). viser meshes take one colour each, so the colour map is drawn as
`LEVELS` meshes, one per colour band (faces by their mean level), like a filled contour
plot. Axes carry ticks with values and titles with units; the f0 track of the main method
runs on the surface; the selected window is drawn on it per client (`selection_line`).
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
GAP = 2.0
"""Space between the subsystems' waterfalls along y [scene units]."""
ROWS = 120
"""Windows drawn per surface (an overview: the charts show every window). viser draws the
scene every frame; with software WebGL 300 rows x 48 frequencies took 500 ms a frame, this
(and the toon material) 25 ms."""
FREQUENCIES = 24
"""Points across the band (the spectra's bins, interpolated in dB)."""
LEVELS = 10
"""Colour bands of the surface."""
TRACK_POINTS = 400
"""Points of the f0 track."""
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


def add_waterfall(
    scene: SceneApi, spec: Spectra, k: int, f0: tuple[FloatArray, FloatArray] | None
) -> Surface:
    """Draw subsystem `spec`'s waterfall (the `k`-th, along -y) with axes and its f0 track."""
    rows = np.unique(
        np.linspace(0, spec.time_s.size - 1, min(spec.time_s.size, ROWS)).astype(np.int64)
    )
    grid = np.geomspace(spec.frequency_hz[0], spec.frequency_hz[-1], FREQUENCIES)
    db = resampled_db(spec, rows, grid)
    lo, hi = (float(v) for v in np.nanpercentile(db, [2, 99.5]))
    t_lo, t_hi = float(spec.time_s[0]), float(max(spec.time_s[-1], spec.time_s[0] + 1e-6))
    surface = Surface(
        spec.subsystem,
        -k * (SIZE[1] + GAP),
        (t_lo, t_hi),
        (float(grid[0]), float(grid[-1])),
        (lo, hi),
        grid,
    )
    name = f"/{spec.subsystem}"
    vertices, faces = surface_mesh(surface, spec.time_s[rows], db)
    for level, f in enumerate(faces):
        if f.size:
            used, local = np.unique(f, return_inverse=True)  # send each band only its vertices
            r, g, b = (int(v) for v in _VIRIDIS[level])
            scene.add_mesh_simple(
                f"{name}/surface/{level}", vertices[used].astype(np.float32),
                local.reshape(f.shape).astype(np.uint32), color=(r, g, b), side="double", material="toon3",
                cast_shadow=False, receive_shadow=False,
            )  # fmt: skip
    _axes(scene, surface, name)
    if f0 is not None:
        _track(scene, surface, spec, f0, name)
    return surface


def _axes(scene: SceneApi, s: Surface, name: str) -> None:
    """Axis lines, ticks with values and titles with units along the box's edges."""
    x0, y0, y1 = 0.0, s.y0, s.y0 + SIZE[1]
    segments: list[list[list[float]]] = [
        [[x0, y0, 0.0], [SIZE[0], y0, 0.0]],
        [[x0, y0, 0.0], [x0, y1, 0.0]],
        [[x0, y1, 0.0], [x0, y1, SIZE[2]]],
    ]
    tick = 0.12
    for t in nice_ticks(*s.time_s):
        x = float(s.x(t))
        segments.append([[x, y0, 0.0], [x, y0 - tick, 0.0]])
        scene.add_label(f"{name}/axes/t{t:g}", f"{t:g}", position=(x, y0 - 0.45, 0.0))
    for f in log_ticks(*s.band_hz):
        y = float(s.y(f))
        segments.append([[x0, y, 0.0], [x0 - tick, y, 0.0]])
        scene.add_label(f"{name}/axes/f{f:g}", f"{f:g}", position=(x0 - 0.45, y, 0.0))
    for level in nice_ticks(*s.db, count=4):
        z = float(s.z(np.array(level)))
        segments.append([[x0, y1, z], [x0 - tick, y1, z]])
        scene.add_label(f"{name}/axes/db{level:g}", f"{level:g}", position=(x0 - 0.5, y1, z))
    scene.add_line_segments(
        f"{name}/axes/lines",
        points=np.array(segments, dtype=np.float32),
        colors=(60, 60, 60),
        thickness=1.5,
        thickness_units="screen",
    )
    scene.add_label(
        f"{name}/axes/time", f"{s.name}: time [s]", position=(SIZE[0] / 2, y0 - 1.0, 0.0)
    )
    scene.add_label(
        f"{name}/axes/frequency", "frequency [Hz]", position=(x0 - 1.3, (y0 + y1) / 2, 0.0)
    )
    scene.add_label(
        f"{name}/axes/level", "|H1| [dB re 1 rad/s per A]", position=(x0 - 0.6, y1, SIZE[2] + 0.5)
    )


def _track(
    scene: SceneApi, s: Surface, spec: Spectra, f0: tuple[FloatArray, FloatArray], name: str
) -> None:
    """The f0 track on the surface (a little above it), an overview of `TRACK_POINTS` points."""
    time_s, f0_hz = f0
    pick = np.unique(
        np.linspace(0, time_s.size - 1, min(time_s.size, TRACK_POINTS)).astype(np.int64)
    )
    t, f = time_s[pick], f0_hz[pick]
    ok = (
        np.isfinite(f)
        & (t >= s.time_s[0])
        & (t <= s.time_s[1])
        & (f >= s.band_hz[0])
        & (f <= s.band_hz[1])
    )
    if ok.sum() < 2:  # noqa: PLR2004 - a line needs two points
        return
    t, f = t[ok], f[ok]
    rows = np.clip(np.searchsorted(spec.time_s, t), 0, spec.time_s.size - 1)
    db = resampled_db(spec, rows, s.grid_hz)
    level = np.array(
        [np.interp(np.log(fi), np.log(s.grid_hz), r) for fi, r in zip(f, db, strict=True)]
    )
    points = np.stack([s.x(t), s.y(f), s.z(level) + 0.06], axis=1)
    breaks = np.diff(t) > 4 * np.median(np.diff(t))  # refused stretches: no line across them
    segments = np.stack([points[:-1], points[1:]], axis=1)[~breaks]
    scene.add_line_segments(
        f"{name}/f0",
        points=segments.astype(np.float32),
        colors=(230, 30, 30),
        thickness=3.0,
        thickness_units="screen",
    )
    scene.add_label(
        f"{name}/f0_label", "f0 (main method)", position=tuple(points[-1] + [0.3, 0.0, 0.3])
    )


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
