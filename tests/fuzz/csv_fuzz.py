"""CSV seeds (trfc's simulator, measurement-tool shapes) and text-aware mutators.

Mutators work on the table's cells: delimiters and decimal commas, times (far-off, inf,
backwards, other units), values (NaN, inf, huge, text), headers (units, duplicates, BOM,
comments), besides the generic byte mutations.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from tests.fuzz.formats import FuzzFormat, register


def seeds(scratch: Path) -> list[bytes]:
    """Valid CSV exports: the simulator's, and small hand-made ones in other dialects."""
    from trfc.simulation.scenarios import MuStep  # noqa: PLC0415
    from trfc.simulation.simulate import (  # noqa: PLC0415
        SensorSettings,
        SimulationSettings,
        simulate_drive,
    )
    from trfc.simulation.vehicle import PRESETS  # noqa: PLC0415
    from trfc.simulation.writers import write_drive  # noqa: PLC0415

    settings = SimulationSettings(
        profile=(MuStep(0.0, 0.8),),
        duration_s=0.8,
        seed=2,
        sensors=SensorSettings(common_clock_hz=250.0),
        grid_rate_hz=4000.0,
    )
    path = scratch / "sim.csv"
    write_drive(simulate_drive(PRESETS["paper"], settings), path, force=True)
    out = [path.read_bytes()]
    rng = np.random.default_rng(1)
    t = np.arange(200) * 0.004
    u, y = rng.standard_normal(200), rng.standard_normal(200)
    out.append(_table(["time [s]", "steer_current [A]", "steer_speed [rad/s]"], [t, u, y], ","))
    out.append(
        _table(["Zeit [s]", "steer_current [A]", "steer_speed [deg/s]"], [t, u, y], ";", ",")
    )
    ns = (1_700_000_000 * 10**9 + np.arange(200) * 4_000_000).astype(np.int64)
    out.append(_table(["timestamp_ns", "wheel_current", "wheel_speed"], [ns, u, y], "\t"))
    ms = np.arange(200) * 4
    out.append(_table(["time_ms", "steer_current", "steer_speed"], [ms, u, y], "|"))
    return out


def _table(header: list[str], columns: list[np.ndarray], sep: str, decimal: str = ".") -> bytes:
    rows = [sep.join(header)]
    for k in range(columns[0].size):
        cells = [repr(c[k].item()) for c in columns]
        rows.append(sep.join(c.replace(".", decimal) for c in cells))
    return ("\n".join(rows) + "\n").encode()


def _rows(data: bytes) -> tuple[list[str], str] | None:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return None
    lines = text.split("\n")
    sep = next((s for s in (",", ";", "\t", "|") if s in lines[0]), ",")
    return lines, sep


def _join(lines: list[str]) -> bytes:
    return "\n".join(lines).encode("utf-8", "replace")


CELLS = (
    "nan",
    "NaN",
    "inf",
    "-inf",
    "",
    " ",
    "1e308",
    "1e400",
    "-1e400",
    "9" * 400,
    "-0",
    "abc",
    "0x10",
    " 1 ",
    "1,5",
    "1.5.5",
    "TRUE",
    '"1"',
)
TIMES = ("1e5", "1e8", "2.5e11", "3e11", "1e19", "inf", "-inf", "nan", "-1", "0", "1e-300")


def replace_cells(data: bytes, rng: np.random.Generator) -> bytes:
    """Put hostile values into 1-20 random cells."""
    parsed = _rows(data)
    if parsed is None:
        return data
    lines, sep = parsed
    for _ in range(int(rng.integers(1, 21))):
        r = int(rng.integers(1, max(len(lines), 2)))
        if r >= len(lines):
            continue
        cells = lines[r].split(sep)
        cells[int(rng.integers(0, len(cells)))] = CELLS[int(rng.integers(0, len(CELLS)))]
        lines[r] = sep.join(cells)
    return _join(lines)


def corrupt_times(data: bytes, rng: np.random.Generator) -> bytes:
    """Lie in the time column: one far-off stamp, a block reversed, all scaled, or repeated."""
    parsed = _rows(data)
    if parsed is None or len(lines := parsed[0]) < 3:
        return data
    sep = parsed[1]
    body = [line.split(sep) for line in lines[1:] if line]
    if not body:
        return data
    what = int(rng.integers(0, 4))
    if what == 0:
        body[int(rng.integers(0, len(body)))][0] = TIMES[int(rng.integers(0, len(TIMES)))]
    elif what == 1:
        a = int(rng.integers(0, len(body)))
        b = min(len(body), a + int(rng.integers(2, 50)))
        body[a:b] = body[a:b][::-1]
    elif what == 2:
        factor = [1e3, 1e6, 1e9, 1e-6, -1.0][int(rng.integers(0, 5))]
        for row in body:
            try:
                row[0] = repr(float(row[0].replace(",", ".")) * factor)
            except ValueError:
                continue
    else:
        for row in body[int(rng.integers(0, len(body))) :]:
            row[0] = body[0][0]
    return _join([lines[0], *(sep.join(r) for r in body)])


HEADERS = (
    "time [s]",
    "time [furlong]",
    "time (ms)",
    "steer_speed [deg/s]",
    "steer_speed [rad/s] [x]",
    "steer_current",
    "steer_current [mA]",
    "wheel_speed [rpm]",
    "",
    "time",
    "t",
    "µ",
)


def corrupt_header(data: bytes, rng: np.random.Generator) -> bytes:
    """Rename a column, duplicate one, drop the header, add a BOM or comment lines."""
    parsed = _rows(data)
    if parsed is None:
        return data
    lines, sep = parsed
    names = lines[0].split(sep)
    what = int(rng.integers(0, 5))
    if what == 0:
        names[int(rng.integers(0, len(names)))] = HEADERS[int(rng.integers(0, len(HEADERS)))]
        lines[0] = sep.join(names)
    elif what == 1:
        lines[0] = sep.join([*names, names[int(rng.integers(0, len(names)))]])
    elif what == 2:
        lines = lines[1:]
    elif what == 3:
        lines[0] = "\ufeff" + lines[0]
    else:
        at = int(rng.integers(0, len(lines) + 1))
        lines[at:at] = ["# exported by a tool", "", "#"]
    return _join(lines)


def change_delimiter(data: bytes, rng: np.random.Generator) -> bytes:
    """Swap the delimiter (and sometimes the decimal point) throughout."""
    parsed = _rows(data)
    if parsed is None:
        return data
    lines, sep = parsed
    new = [",", ";", "\t", "|", " "][int(rng.integers(0, 5))]
    text = "\n".join(lines)
    if rng.random() < 0.3:
        text = text.replace(".", ",")
    return text.replace(sep, new).encode()


register(
    FuzzFormat(
        name="csv",
        suffix=".csv",
        seeds=seeds,
        mutators=(replace_cells, corrupt_times, corrupt_header, change_delimiter),
    )
)
