"""What readers deliver: time series in canonical names and SI units, and a log inventory."""

from __future__ import annotations

import functools
from dataclasses import InitVar, dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ClockStats:
    """How one signal was sampled, from its timestamps: worked out once, used by each stage.

    The sources' inventory, the far-stamp screen, the resampler and the sample-rate gate all
    need the median interval of the same timestamps (a partition of every interval: about
    0.1 s per hour of a 1 kHz signal). A series carries its `ClockStats` (`TimeSeries.clock`),
    so it is computed once. The numbers are those of the timestamps as they are; a stage
    that would first sort, deduplicate or drop samples uses them only when `increasing`
    (then its cleaned timestamps are these) and otherwise works them out itself.
    """

    increasing: bool
    """The timestamps are strictly increasing (so finite, sorted, without repeats)."""
    median_step_s: float
    """Median interval between consecutive timestamps [s] (NaN unless `increasing` and
    there are two samples at least)."""
    longest_step_s: float
    """Longest interval [s] (NaN unless `increasing` and two samples at least)."""
    gaps: int
    """Intervals longer than `GAP_PERIODS` median intervals (0 unless `increasing`)."""


def clock_stats(time_s: FloatArray) -> ClockStats:
    """The `ClockStats` of timestamps `time_s` [s]; only the order is checked if not increasing."""
    t = np.asarray(time_s, dtype=np.float64)
    if t.size < 2 or not bool(np.all(t[1:] > t[:-1])):  # noqa: PLR2004 - an interval needs two
        increasing = t.size == 1 and bool(np.isfinite(t[0]))
        return ClockStats(increasing, np.nan, np.nan, 0)
    dt = np.diff(t)
    longest = float(dt.max())
    period = float(np.median(dt, overwrite_input=True))  # dt reordered: the count below holds
    return ClockStats(
        increasing=True,
        median_step_s=period,
        longest_step_s=longest,
        gaps=int(np.count_nonzero(dt > GAP_PERIODS * period)) if period > 0 else 0,
    )


@dataclass(frozen=True)
class TimeSeries:
    """One signal as logged: its own timestamps, values in SI units after scaling.

    `clock` (its `ClockStats`) is worked out on first use, or given by the reader that
    already has it (`known_clock`). A series made with other timestamps (`dataclasses.replace`
    included) works out its own: `known_clock` is not carried over.
    """

    name: str
    """Canonical name (docs/contracts.md)."""
    unit: str
    """SI unit of `values`."""
    time_s: FloatArray
    """Timestamps from the start of the log [s], increasing."""
    values: FloatArray
    """Values [unit]."""
    source: str
    """Where the signal came from, e.g. ``/eps/column velocity[0] × 0.0174533``."""
    known_clock: InitVar[ClockStats | None] = None
    """The `ClockStats` of `time_s` when the reader has them (None: worked out on first use)."""

    def __post_init__(self, known_clock: ClockStats | None) -> None:
        """Keep `known_clock` as the value of `clock`."""
        if known_clock is not None:
            self.__dict__["clock"] = known_clock  # the cache of the cached_property below

    @functools.cached_property
    def clock(self) -> ClockStats:
        """How the signal was sampled (`ClockStats` of `time_s`)."""
        return clock_stats(self.time_s)


@dataclass(frozen=True)
class SourceStats:
    """One topic or column of a log, as `trfc inspect` lists it."""

    name: str
    """Topic (MCAP) or column (CSV)."""
    kind: str
    """Schema and encoding (MCAP) or dtype (CSV)."""
    count: int
    """Number of messages or non-empty cells."""
    start_s: float
    """First timestamp from the start of the log [s]."""
    end_s: float
    """Last timestamp from the start of the log [s]."""
    rate_hz: float
    """Median sample rate [Hz] (NaN with fewer than two samples)."""
    gaps: int
    """Number of intervals longer than `GAP_PERIODS` median periods."""
    longest_gap_s: float
    """Longest interval between samples [s]."""
    fields: tuple[str, ...] = ()
    """Signals it carries with their units, e.g. ``EngineSpeed [rpm]`` (CAN messages, MDF4)."""


GAP_PERIODS = 3.0
"""An interval longer than this many median sample periods is a gap."""


@dataclass(frozen=True)
class PartialRead:
    """Identity of a log read in part (an MCAP whose unneeded chunks were skipped)."""

    sha256: str
    """SHA-256 of the bytes in `ranges`, concatenated in the order listed."""
    ranges: tuple[tuple[int, int], ...]
    """Byte ranges in the order read, [start, end) offsets in the file, merged when adjacent."""
    bytes_read: int
    """Total bytes in `ranges`."""
    file_size: int
    """Size of the file [bytes]."""
    data_section_crc: int
    """CRC-32 of the whole data section as the writer recorded it in DataEnd (0: none)."""
    skipped_topics: tuple[str, ...]
    """Topics whose chunks were not read."""
    partly_read_chunks: int = 0
    """Chunks read only up to their last needed message (their CRC, over all of a chunk's
    data, could not be checked)."""
    picked_chunks: int = 0
    """Chunks decompressed whole and checked against their CRC, of which only the needed
    messages' records were used: their compressed data is not in `ranges`."""
    picked_bytes: int = 0
    """Compressed data of the picked chunks, read and decompressed but not hashed [bytes]."""
    picked_sha256: str = ""
    """SHA-256 of the records used from the picked chunks, decompressed, in file order."""


@dataclass(frozen=True)
class LogData:
    """Signals read from one log, with what was noticed on the way."""

    path: Path | None
    """The log file (None for a log made in memory, `trfc.parsers.memory`)."""
    format: str
    """``mcap``, ``csv``, ``mdf``, ``can``, or ``memory``."""
    start_time_ns: int
    """Absolute time of t = 0 as the log states it [ns] (0 if the log has no epoch)."""
    signals: dict[str, TimeSeries]
    """Canonical signals found, by name."""
    sources: tuple[SourceStats, ...]
    """Every topic or column of the log."""
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    """Metadata records by name (MCAP) or the sidecar ``.meta.json`` flattened (CSV)."""
    warnings: tuple[str, ...] = ()
    """Problems that did not stop the read (salvaged truncation, skipped chunks, ...)."""
    partial_read: PartialRead | None = None
    """What was read when not the whole file (None: the whole file was read)."""
    label: str = ""
    """Name of a log made in memory (a file's log is named by its file)."""

    @property
    def name(self) -> str:
        """What messages and summaries call the log: its file name, else its label."""
        if self.path is not None:
            return self.path.name
        return self.label or "in-memory log"

    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample of any source [s]."""
        if not self.sources:
            return 0.0
        return max(s.end_s for s in self.sources) - min(s.start_s for s in self.sources)


def source_stats(
    name: str, kind: str, time_s: FloatArray, *, clock: ClockStats | None = None
) -> SourceStats:
    """Counts, rate and gaps of one topic or column from its timestamps [s].

    `clock` is `clock_stats(time_s)` when the caller has it; timestamps in order are then
    not sorted again.
    """
    if clock is not None and clock.increasing and len(time_s) > 1:
        rate = 1.0 / clock.median_step_s if clock.median_step_s > 0 else np.inf
        first, last = float(time_s[0]), float(time_s[-1])
        return SourceStats(
            name, kind, len(time_s), first, last, rate, clock.gaps, clock.longest_step_s
        )
    t = np.sort(np.asarray(time_s, dtype=float))
    if t.size == 0:
        return SourceStats(name, kind, 0, np.nan, np.nan, np.nan, 0, np.nan)
    if t.size == 1:
        return SourceStats(name, kind, 1, float(t[0]), float(t[0]), np.nan, 0, 0.0)
    dt = np.diff(t)
    period = float(np.median(dt))
    gaps = int(np.count_nonzero(dt > GAP_PERIODS * period)) if period > 0 else 0
    rate = 1.0 / period if period > 0 else np.inf
    return SourceStats(name, kind, t.size, float(t[0]), float(t[-1]), rate, gaps, float(dt.max()))
