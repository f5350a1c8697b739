"""Per-channel decoding plans for MCAP: which signals a channel carries and how to read them.

A plan is made when a channel's first message arrives (its schema and one payload are then
known). Numeric ROS 2 fields at a fixed CDR offset are read in bulk (`FixedField`); every
other field goes through the message's own decoder (mcap_ros2, mcap_protobuf or JSON) one
message at a time.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from mcap.records import Channel, Schema
from numpy.typing import NDArray
from trfc.errors import ChannelError, LogFormatError
from trfc.parsers.channels import ChannelMap, ChannelSpec
from trfc.parsers.fieldpath import FieldPath, extract, field_names, format_field_path
from trfc.parsers.mcap_json import chunk_columns, json_columns, json_columns_in
from trfc.parsers.mcap_records import MESSAGE_DATA, ByteArray, Fields, IntArray
from trfc.parsers.ros2_layout import NUMERIC, Definitions, FixedField, RecursiveSchemaError
from trfc.parsers.signals import CANONICAL_SIGNALS
from trfc.parsers.units import factor_to_si

Decoder = Callable[[bytes], Any]
DECODABLE = ("json", "cdr", "protobuf")
"""Message encodings trfc reads."""
SCALAR_NAMES = ("data", "value")
"""Field names taken as the value of a topic named after a canonical signal."""


class DecoderCache:
    """Generic decoders of one file, keyed by what decides them: the schema's content.

    A schema id names a schema only inside one file (and a hostile file may even reuse it),
    so decoders are never shared between files or looked up by id: each read makes its own
    cache, and each distinct (encoding, schema encoding, name, text) gets its own decoder.
    """

    def __init__(self) -> None:
        """An empty cache."""
        self._decoders: dict[tuple[str, str, str, bytes], Decoder] = {}

    def get(self, encoding: str, schema: Schema | None) -> Decoder:
        """The decoder of `encoding` messages with `schema`, made on first use.

        Raises:
            ValueError: the schema is missing or of the wrong kind for the encoding.
            Exception: whatever the schema library raises on a malformed schema.
        """
        if encoding == "json":
            return json.loads
        key = (
            encoding,
            schema.encoding if schema else "",
            schema.name if schema else "",
            bytes(schema.data) if schema else b"",
        )
        decoder = self._decoders.get(key)
        if decoder is None:
            decoder = _new_decoder(encoding, schema)
            self._decoders[key] = decoder
        return decoder


@dataclass
class Target:
    """One canonical signal read from a channel."""

    name: str
    """Canonical name."""
    path: FieldPath
    """Field path in the decoded message."""
    scale: float
    """Factor to SI units."""
    fixed: FixedField | None
    """Bulk CDR location, when the field has one."""
    values: list[np.ndarray[Any, np.dtype[np.float64]]] = field(default_factory=list)
    """Decoded values, in arrival order, one array per chunk."""

    def describe(self, topic: str) -> str:
        """Source text for the signal."""
        scale = f" × {self.scale:g}" if self.scale != 1.0 else ""
        return f"{topic} {format_field_path(self.path)}{scale}"


@dataclass
class ChannelPlan:
    """What is read from one channel, and what has been read so far."""

    channel: Channel
    """The channel record."""
    schema: Schema | None
    """Its schema, if any."""
    targets: list[Target]
    """Signals taken from it (empty for channels only counted)."""
    decoder: Decoder | None
    """Generic decoder for targets without a fixed location."""
    times: list[np.ndarray[Any, np.dtype[np.int64]]] = field(default_factory=list)
    """Log times [ns], in arrival order, one array per chunk."""
    chunk_misses: int = 0
    """Chunks that `json_chunk` could not decode whole with this channel in them."""

    @property
    def kind(self) -> str:
        """Schema and message encoding, for the inventory."""
        name = self.schema.name if self.schema and self.schema.name else "no schema"
        return f"{name} ({self.channel.message_encoding or 'no encoding'})"

    def add(self, buf: ByteArray, record_offsets: IntArray, log_times: IntArray, log: str) -> None:
        """Decode the messages at `record_offsets` in `buf` (a decompressed chunk).

        All targets are decoded before anything is kept, so an error leaves the plan as it was.
        """
        fields = Fields(buf, record_offsets)  # the records' spacing found once
        # every length below the chunk's size (`record_offsets` checked them)
        record_lengths = np.asarray(fields.at(1, "<u8"), dtype=np.uint64)
        if self._json_paths():  # JSON in bulk (mcap_json); None: the generic loop below
            data_offsets, lengths = _payloads(record_offsets, record_lengths)
            bulk = json_columns_in(buf, data_offsets, lengths, self._json_paths())
            if bulk is not None:
                self._keep(log_times, self._scaled(bulk))
                return
        decoded = []
        little: bool | None = None
        for target in self.targets:
            if target.fixed is not None:
                need = target.fixed.offset + np.dtype(target.fixed.dtype).itemsize
                # every payload long enough for the field (and so for the CDR header) first
                if np.all(record_lengths >= need + MESSAGE_DATA - 9):
                    if little is None:
                        little = _all_little_endian(fields)
                    if little:
                        raw = fields.at(
                            MESSAGE_DATA + target.fixed.offset, "<" + target.fixed.dtype
                        )
                        # one pass from the chunk: as raw.astype(float64) * scale, bit for bit
                        decoded.append(np.multiply(raw, target.scale, dtype=np.float64))
                        continue
            data_offsets, lengths = _payloads(record_offsets, record_lengths)
            payloads = [
                buf[o : o + n].tobytes()
                for o, n in zip(data_offsets.tolist(), lengths.tolist(), strict=True)
            ]
            decoded.append(self._decode(target, payloads, log))
        self._keep(log_times, decoded)

    def add_payloads(self, payloads: list[bytes], log_times: IntArray, log: str) -> None:
        """Decode messages given one by one (outside chunks)."""
        bulk = json_columns(payloads, self._json_paths()) if self._json_paths() else None
        if bulk is not None:
            self._keep(log_times, self._scaled(bulk))
            return
        self._keep(log_times, [self._decode(t, payloads, log) for t in self.targets])

    def keep(
        self, log_times: IntArray, columns: list[np.ndarray[Any, np.dtype[np.float64]]]
    ) -> None:
        """Keep the targets' values decoded elsewhere (`json_chunk`), before scaling."""
        self._keep(log_times, self._scaled(columns))

    def _keep(
        self, log_times: IntArray, decoded: list[np.ndarray[Any, np.dtype[np.float64]]]
    ) -> None:
        self.times.append(log_times)
        for target, values in zip(self.targets, decoded, strict=True):
            target.values.append(values)

    def _json_paths(self) -> list[FieldPath]:
        """The targets' paths when the channel is JSON (read in bulk by `mcap_json`)."""
        if self.channel.message_encoding != "json":
            return []
        return [t.path for t in self.targets]

    def _scaled(
        self, columns: list[np.ndarray[Any, np.dtype[np.float64]]]
    ) -> list[np.ndarray[Any, np.dtype[np.float64]]]:
        return [values * t.scale for t, values in zip(self.targets, columns, strict=True)]

    def _decode(
        self, target: Target, payloads: list[bytes], log: str
    ) -> np.ndarray[Any, np.dtype[np.float64]]:
        decoder = self.decoder
        if decoder is None:  # pragma: no cover - plans with targets always have one
            raise LogFormatError(f"{log}: {self.channel.topic} cannot be decoded")
        out = np.empty(len(payloads))
        topic = self.channel.topic
        for k, payload in enumerate(payloads):
            try:
                value = extract(decoder(payload), target.path)
            except (KeyError, IndexError) as err:
                reason = err.args[0] if err.args else str(err)
                raise ChannelError(
                    f"{log}: field {format_field_path(target.path)!r} not in a message of "
                    f"{topic} ({self.kind}): {reason}"
                ) from None
            except Exception as err:  # decoders raise anything on a malformed payload
                raise LogFormatError(
                    f"{log}: a message of {topic} cannot be decoded as {self.kind}: {_reason(err)}"
                ) from err
            out[k] = _number(value, topic=topic, path=target.path, log=log)
        return out * target.scale


MAX_CHUNK_MISSES = 2
"""Chunks a channel may fail to be decoded whole in before `json_chunk` stops trying."""


def json_chunk(
    buf: ByteArray,
    messages: IntArray,
    channels: list[tuple[int, IntArray]],
    plans: dict[int, ChannelPlan],
) -> dict[int, list[np.ndarray[Any, np.dtype[np.float64]]]]:
    """The JSON channels of a chunk decoded in one call (`mcap_json.chunk_columns`).

    `buf` holds message records only, at `messages`; `channels` lists each channel id with
    its records' offsets. Tried only when every channel has a plan already and is JSON.
    Returns per channel with targets its values [SI]; a channel left out (or all, when
    the chunk cannot be decoded whole) takes `ChannelPlan.add`, which gives the values
    or the error of today's path.
    """
    mine = [plans.get(cid) for cid, _ in channels]
    if not all(
        p is not None and p.channel.message_encoding == "json" and p.chunk_misses < MAX_CHUNK_MISSES
        for p in mine
    ):
        return {}
    known = [p for p in mine if p is not None]
    if not any(p.targets for p in known):
        return {}
    columns = chunk_columns(
        buf,
        messages,
        [(rec, [t.path for t in p.targets]) for (_, rec), p in zip(channels, known, strict=True)],
    )
    if columns is None:
        for plan in known:
            plan.chunk_misses += 1
        return {}
    return {
        cid: got
        for (cid, _), plan, got in zip(channels, known, columns, strict=True)
        if got is not None and plan.targets
    }


def make_plan(
    channel: Channel,
    schema: Schema | None,
    first_payload: bytes,
    *,
    channel_map: ChannelMap | None,
    log: str,
    decoders: DecoderCache | None = None,
) -> ChannelPlan:
    """Decide which canonical signals `channel` carries, from its schema and first message.

    `decoders` is the file's decoder cache (a fresh one when not given).

    Raises:
        LogFormatError: a mapped topic uses an encoding trfc cannot decode, or its schema is bad.
        ChannelError: a mapped field is not in the message.
    """
    topic = channel.topic
    specs = [s for s in (channel_map or {}).values() if s.topic == topic]
    encoding = channel.message_encoding
    if encoding not in DECODABLE:
        if specs:
            raise LogFormatError(
                f"{log}: {topic}{_entries(specs)} uses message encoding {encoding!r}, which trfc "
                f"cannot decode (it reads {', '.join(DECODABLE)}); map the signal to another topic"
            )
        return ChannelPlan(channel, schema, [], None)
    try:
        definitions = _ros2_definitions(encoding, schema)
        # mcap_ros2 prints the schemas it cannot parse (service events: "Error with: ... ---")
        with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
            decoder = (decoders or DecoderCache()).get(encoding, schema)
            sample = decoder(first_payload)
        if encoding == "json" and not isinstance(sample, dict):
            msg = f"it is JSON {type(sample).__name__} {first_payload[:20]!r}, not an object"
            raise ValueError(msg)  # noqa: TRY301 - one report for every undecodable first message
    except Exception as err:  # decoders and schema parsers raise anything on bad input
        if specs:
            raise LogFormatError(
                f"{log}: the first message of {topic}{_entries(specs)} cannot be decoded: "
                f"{_reason(err)}"
            ) from err
        return ChannelPlan(channel, schema, [], None)  # not needed: only counted
    numeric = _numeric_fields(sample, definitions)
    if channel_map is not None:
        wanted = [(s, s.field or _sole_field(s, numeric, topic=topic, log=log)) for s in specs]
        targets = [_target(s.name, path, s.scale, definitions) for s, path in wanted]
    else:
        targets = _discover(topic, numeric, channel.metadata, definitions, log=log)
    for target in targets:  # fail now, with the reason, rather than on every message
        try:
            extract(sample, target.path)
        except (KeyError, IndexError) as err:
            mapped = [s for s in specs if s.name == target.name]
            raise ChannelError(
                f"{log}: field {format_field_path(target.path)!r} not in {topic} "
                f"({schema.name if schema else 'no schema'}){_entries(mapped)}: {err.args[0]}"
            ) from None
    return ChannelPlan(channel, schema, targets, decoder)


def _entries(specs: list[ChannelSpec]) -> str:
    """`` (channel map x.toml, entry steer_speed)`` for the map entries that asked, or ``""``."""
    return "".join(f" ({s.entry()})" for s in specs)


def _reason(err: BaseException) -> str:
    if isinstance(err, RecursionError):
        return "its schema nests a type in itself without end"
    return str(err) or type(err).__name__


def _new_decoder(encoding: str, schema: Schema | None) -> Decoder:
    """A decoder from a fresh factory: the libraries' factories cache by schema id."""
    # imported here: protobuf and mcap_ros2 cost start-up time a JSON or CSV log never needs
    if encoding == "cdr":
        from mcap_ros2.decoder import DecoderFactory as Ros2DecoderFactory  # noqa: PLC0415

        factory: Ros2DecoderFactory | ProtobufDecoderFactory = Ros2DecoderFactory()
    else:
        from mcap_protobuf.decoder import DecoderFactory as ProtobufDecoderFactory  # noqa: PLC0415

        factory = ProtobufDecoderFactory()
    with contextlib.redirect_stderr(io.StringIO()):  # mcap_ros2 prints, then raises: one line
        decoder = factory.decoder_for(encoding, schema)
    if decoder is None:
        expected = "ros2msg" if encoding == "cdr" else "protobuf"
        found = schema.encoding if schema else "none"
        msg = f"needs a {expected} schema, found {found!r}"
        raise ValueError(msg)
    return decoder


def _ros2_definitions(encoding: str, schema: Schema | None) -> Definitions | None:
    if encoding != "cdr" or schema is None or schema.encoding != "ros2msg":
        return None
    try:
        return Definitions(schema.name, schema.data.decode("utf-8"))
    except RecursiveSchemaError:
        raise  # no decoder can read it either
    except (ValueError, UnicodeDecodeError):
        return None  # the generic decoder still works


def _numeric_fields(sample: object, definitions: Definitions | None) -> list[str]:
    if definitions is not None:
        return [f.name for f in definitions.fields() if f.base in NUMERIC and f.array is None]
    names = field_names(sample)
    out = []
    for name in names:
        try:
            value = extract(sample, (name,))
        except (KeyError, IndexError):
            continue
        if isinstance(value, int | float) and not isinstance(value, bool):
            out.append(name)
    return out


def _sole_field(spec: ChannelSpec, numeric: list[str], *, topic: str, log: str) -> FieldPath:
    for name in SCALAR_NAMES:
        if name in numeric:
            return (name,)
    if len(numeric) == 1:
        return (numeric[0],)
    raise ChannelError(
        f"{log}: {spec.name} maps to {topic} without a field ({spec.entry()}), and its messages "
        f'have {len(numeric)} numeric fields ({", ".join(numeric) or "none"}); add field = "..."'
    )


def _discover(
    topic: str,
    numeric: list[str],
    metadata: dict[str, str],
    definitions: Definitions | None,
    *,
    log: str,
) -> list[Target]:
    """Canonical signals by name: a topic ending in the name, or a field with the name."""
    found: list[Target] = []
    leaf = topic.rstrip("/").rsplit("/", 1)[-1]
    for name, signal in CANONICAL_SIGNALS.items():
        if leaf == name and (set(SCALAR_NAMES) & set(numeric) or len(numeric) == 1):
            path = next(((n,) for n in SCALAR_NAMES if n in numeric), (numeric[0],))
            unit = metadata.get("unit")
            what = f"{log}: {topic}"
            scale = factor_to_si(unit, signal.unit, what=what)
            found.append(_target(name, path, scale, definitions))
        elif name in numeric:
            found.append(_target(name, (name,), 1.0, definitions))
    return found


def _target(name: str, path: FieldPath, scale: float, definitions: Definitions | None) -> Target:
    fixed = None
    if definitions is not None:
        try:
            fixed = definitions.fixed_field(path)
        except KeyError:
            fixed = None  # the generic check in make_plan reports the missing field
    return Target(name=name, path=path, scale=scale, fixed=fixed)


_CDR_LITTLE_ENDIAN = 0x0100
"""The encapsulation header's first two bytes, 00 01, read as one little-endian uint16."""


def _all_little_endian(messages: Fields) -> bool:
    """Every payload starts with the plain little-endian CDR header 00 01."""
    return bool(np.all(messages.at(MESSAGE_DATA, "<u2") == _CDR_LITTLE_ENDIAN))


def _payloads(
    record_offsets: IntArray, record_lengths: NDArray[np.generic]
) -> tuple[IntArray, IntArray]:
    """Where each message's payload starts in the chunk, and its length [bytes]."""
    lengths = record_lengths.astype(np.int64) - (MESSAGE_DATA - 9)
    return record_offsets + MESSAGE_DATA, lengths


def _number(value: object, *, topic: str, path: FieldPath, log: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        raise ChannelError(
            f"{log}: field {format_field_path(path)!r} of {topic} is {type(value).__name__} "
            f"{value!r:.40}, not a number"
        )
    try:
        return float(value)
    except OverflowError:  # an integer of hundreds of digits: beyond any float, like 1e999
        return math.inf if value > 0 else -math.inf
