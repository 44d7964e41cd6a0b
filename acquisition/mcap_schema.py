"""What a gearbench recording holds: topics, protobuf schemas, metadata records, and codecs.

The layout is documented in ``docs/recording-format.md``. Messages are protobuf (proto3) so
that Foxglove, Rerun's MCAP loader and the TypeScript MCAP library decode them with the schema
stored in the file (a binary ``FileDescriptorSet`` built here at runtime with
``google.protobuf.descriptor_pb2``).

The sample payload is a packed ``repeated float``; its wire bytes are built from
``ndarray.tobytes()`` and parsed with ``np.frombuffer`` (a per-element ``extend`` is ~70x
slower). ``encode_sample_block`` gives exactly the bytes ``SerializeToString`` would (tested),
and ``decode_sample_block`` accepts any valid encoding of the message (any field order,
unknown fields skipped).

Metadata records map strings to strings; every value here is JSON text, so floats round-trip
exactly (``json`` writes ``repr``) and nested parameter dataclasses keep their structure.
"""

from __future__ import annotations

import functools
import math
import struct
from dataclasses import dataclass
from typing import Any, Final, NamedTuple

import numpy as np
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import DecodeError, Message
from numpy.typing import NDArray

from acquisition.errors import RecordingFormatError
from acquisition.mcap_records import (  # noqa: F401 - re-exported: ms.parse_stream_record etc.
    FORMAT_VERSION,
    META_END,
    META_RECORDER,
    META_RUN,
    META_STREAM,
    READ_VERSIONS,
    dump_record,
    load_record,
    parse_end_record,
    parse_recorder_record,
    parse_run_record,
    parse_stream_record,
    rebuilt_stream,
    run_record,
    stream_record,
)

PROFILE: Final = ""  # no MCAP profile: plain protobuf channels

TOPIC_SAMPLES: Final = "/bench/accel"
TOPIC_SUMMARY: Final = "/bench/summary"
TOPIC_EVENTS: Final = "/events"

SCHEMA_SAMPLES: Final = "gearbench.SampleBlock"
SCHEMA_SUMMARY: Final = "gearbench.BlockSummary"
SCHEMA_EVENT: Final = "gearbench.Event"


EVENT_KINDS: Final = ("overload", "clipping", "gap", "out_of_order", "note", "stop")

_F = descriptor_pb2.FieldDescriptorProto


def _message(
    fdp: descriptor_pb2.FileDescriptorProto, name: str, fields: list[tuple[str, int, int, bool]]
) -> None:
    msg = fdp.message_type.add(name=name)
    for fname, number, ftype, repeated in fields:
        msg.field.add(
            name=fname,
            number=number,
            type=ftype,
            label=_F.LABEL_REPEATED if repeated else _F.LABEL_OPTIONAL,
        )


# Fields 1 and 2 of SampleBlock and BlockSummary: which block a message is about.
_BLOCK_ID_FIELDS = (
    ("first_sample", 1, _F.TYPE_UINT64, False),
    ("sequence", 2, _F.TYPE_UINT64, False),
)


@functools.cache
def file_descriptor_set() -> bytes:
    """Return the binary ``FileDescriptorSet`` of ``gearbench/recording.proto`` (3 messages).

    Equivalent ``.proto`` text (proto3, so repeated scalars are packed)::

        message SampleBlock {
          uint64 first_sample = 1;   // index of the block's first sample since stream start
          uint64 sequence = 2;       // block counter 0, 1, 2, ...
          uint32 n_channels = 3;
          uint32 n_samples = 4;
          double fs_hz = 5;          // sample rate (Hz)
          repeated float samples = 6;  // channel-major: samples[c * n_samples + i], m/s^2
          repeated float tacho = 7;    // tacho samples (V) of the same instants, if any
        }
        message BlockSummary {
          uint64 first_sample = 1; uint64 sequence = 2;
          repeated float rms = 3;    // per channel, m/s^2
          repeated float peak = 4;   // per channel, max |a|, m/s^2
          double speed_rpm = 5; double load_torque_nm = 6;   // nominal operating point
        }
        message Event { int64 time_ns = 1; string kind = 2; string message = 3; }
    """
    fdp = descriptor_pb2.FileDescriptorProto(
        name="gearbench/recording.proto", package="gearbench", syntax="proto3"
    )
    _message(
        fdp,
        "SampleBlock",
        [
            *_BLOCK_ID_FIELDS,
            ("n_channels", 3, _F.TYPE_UINT32, False),
            ("n_samples", 4, _F.TYPE_UINT32, False),
            ("fs_hz", 5, _F.TYPE_DOUBLE, False),
            ("samples", 6, _F.TYPE_FLOAT, True),
            ("tacho", 7, _F.TYPE_FLOAT, True),
        ],
    )
    _message(
        fdp,
        "BlockSummary",
        [
            *_BLOCK_ID_FIELDS,
            ("rms", 3, _F.TYPE_FLOAT, True),
            ("peak", 4, _F.TYPE_FLOAT, True),
            ("speed_rpm", 5, _F.TYPE_DOUBLE, False),
            ("load_torque_nm", 6, _F.TYPE_DOUBLE, False),
        ],
    )
    _message(
        fdp,
        "Event",
        [
            ("time_ns", 1, _F.TYPE_INT64, False),
            ("kind", 2, _F.TYPE_STRING, False),
            ("message", 3, _F.TYPE_STRING, False),
        ],
    )
    return descriptor_pb2.FileDescriptorSet(file=[fdp]).SerializeToString()


@functools.cache
def message_class(full_name: str) -> type[Message]:
    """Return the generated protobuf class of ``full_name`` (a private pool, not global)."""
    pool = descriptor_pool.DescriptorPool()
    for fdp in descriptor_pb2.FileDescriptorSet.FromString(file_descriptor_set()).file:
        pool.Add(fdp)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(full_name))


# --- protobuf wire format, by hand for the hot path ----------------------------------------------


def _varint(value: int) -> bytes:
    if value < 0x80:
        return _SMALL_VARINTS[value]
    if value < 0x4000:
        return bytes(((value & 0x7F) | 0x80, value >> 7))
    if value < 0x200000:
        return bytes(((value & 0x7F) | 0x80, ((value >> 7) & 0x7F) | 0x80, value >> 14))
    # 4 and 5 bytes unrolled: a block's first sample passes 2^21 after 256 s at 8192 Hz and
    # stays below 2^35 for 48 days; the loop below takes ~0.6 us for a 4-byte value, these
    # ~0.24 us (a block writes four: its first sample and sequence, in samples and summary)
    if value < 0x10000000:
        return bytes(
            (
                (value & 0x7F) | 0x80,
                ((value >> 7) & 0x7F) | 0x80,
                ((value >> 14) & 0x7F) | 0x80,
                value >> 21,
            )
        )
    if value < 0x800000000:
        return bytes(
            (
                (value & 0x7F) | 0x80,
                ((value >> 7) & 0x7F) | 0x80,
                ((value >> 14) & 0x7F) | 0x80,
                ((value >> 21) & 0x7F) | 0x80,
                value >> 28,
            )
        )
    out = bytearray()
    while value > 0x7F:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


_SMALL_VARINTS = tuple(bytes((i,)) for i in range(0x80))


def _read_varint(buf: bytes | memoryview, pos: int) -> tuple[int, int]:
    if pos + 3 <= len(buf):  # fast paths: 1..3 bytes (values < 2^21)
        b0 = buf[pos]
        if b0 < 0x80:
            return b0, pos + 1
        b1 = buf[pos + 1]
        if b1 < 0x80:
            return (b0 & 0x7F) | (b1 << 7), pos + 2
        b2 = buf[pos + 2]
        if b2 < 0x80:
            return (b0 & 0x7F) | ((b1 & 0x7F) << 7) | (b2 << 14), pos + 3
    result = 0
    shift = 0
    while True:
        if pos >= len(buf) or shift > 63:
            raise RecordingFormatError("protobuf varint runs past the end of the message")
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if b < 0x80:
            return result, pos
        shift += 7


_DOUBLE = struct.Struct("<d")


def _uint_field(number: int, value: int) -> bytes:
    return _VARINT_TAGS[number] + _varint(value) if value else b""


def _double_field(number: int, value: float) -> bytes:
    # proto3 omits a field equal to its default; -0.0 is not the default (its bits differ)
    if value == 0.0 and math.copysign(1.0, value) > 0:
        return b""
    return _FIXED64_TAGS[number] + _DOUBLE.pack(value)


def _packed_float_header(number: int, n_bytes: int) -> bytes:
    return _LEN_TAGS[number] + _varint(n_bytes) if n_bytes else b""


# one-byte keys (field number << 3 | wire type) of fields 1..15
_VARINT_TAGS = tuple(bytes(((n << 3) | 0,)) for n in range(16))
_FIXED64_TAGS = tuple(bytes(((n << 3) | 1,)) for n in range(16))
_LEN_TAGS = tuple(bytes(((n << 3) | 2,)) for n in range(16))


def encode_sample_block(
    first_sample: int,
    sequence: int,
    data: NDArray[np.float32],
    fs_hz: float,
    tacho: NDArray[np.float32] | None = None,
) -> bytes:
    """Wire bytes of a ``SampleBlock``.

    Parameters
    ----------
    first_sample, sequence : int
        The block's first sample index and sequence number.
    data : ndarray of float32, shape (n_channels, n_samples)
        Samples (m/s^2).
    fs_hz : float
        Sample rate (Hz).
    tacho : ndarray of float32, shape (n_samples,), optional
        Tacho samples (V); field 7, after the samples (absent when None, so a file without a
        tacho is byte-for-byte what the first format wrote).

    Returns
    -------
    bytes
        Exactly what protobuf's ``SerializeToString`` gives for the message (tested).
    """
    return b"".join(sample_block_parts(first_sample, sequence, data, fs_hz, tacho))


def sample_block_parts(
    first_sample: int,
    sequence: int,
    data: NDArray[np.float32],
    fs_hz: float,
    tacho: NDArray[np.float32] | None = None,
) -> tuple[bytes | memoryview, ...]:
    """Split :func:`encode_sample_block`'s bytes into pieces.

    The samples are a view of ``data``: a writer appends them without building the message.
    """
    head = (b"\x08" + _varint(first_sample) if first_sample else b"") + (
        b"\x10" + _varint(sequence) if sequence else b""
    )  # fields 1 and 2 (_uint_field, inlined)
    tail = _sample_block_tail(data.shape[0], data.shape[1], fs_hz)
    samples = np.ascontiguousarray(data, dtype="<f4").data.cast("B")  # len() is in bytes
    if tacho is None:
        return (head + tail, samples)
    return (
        head + tail,
        samples,
        _packed_float_header(7, 4 * tacho.shape[0]),
        np.ascontiguousarray(tacho, dtype="<f4").data.cast("B"),
    )


@functools.lru_cache(maxsize=64)
def _sample_block_tail(n_channels: int, n_samples: int, fs_hz: float) -> bytes:
    """Fields 3..5 and the key and length of field 6: the same for every block of a shape."""
    return b"".join(
        (
            _uint_field(3, n_channels),
            _uint_field(4, n_samples),
            _double_field(5, fs_hz),
            _packed_float_header(6, 4 * n_channels * n_samples),
        )
    )


class DecodedBlock(NamedTuple):
    """A parsed ``SampleBlock``; ``data`` and ``tacho`` are read-only views of the message."""

    first_sample: int
    sequence: int
    fs_hz: float
    data: NDArray[np.float32]
    tacho: NDArray[np.float32] | None = None


def _parse(buf: bytes | memoryview) -> dict[int, int | float | memoryview]:
    """Fields of a flat proto3 message: number -> last varint / fixed64 / bytes value."""
    view = memoryview(buf)
    fields: dict[int, int | float | memoryview] = {}
    pos = 0
    end = len(view)
    while pos < end:
        key, pos = _read_varint(view, pos)
        number, wire = key >> 3, key & 7
        if wire == 0:
            fields[number], pos = _read_varint(view, pos)
        elif wire == 1:
            if pos + 8 > end:
                raise RecordingFormatError("protobuf fixed64 field runs past the end")
            fields[number] = _DOUBLE.unpack_from(view, pos)[0]
            pos += 8
        elif wire == 2:
            length, pos = _read_varint(view, pos)
            if pos + length > end:
                raise RecordingFormatError("protobuf length-delimited field runs past the end")
            fields[number] = view[pos : pos + length]
            pos += length
        elif wire == 5:
            pos += 4
        else:
            raise RecordingFormatError(f"protobuf wire type {wire} is not valid here")
    return fields


def _int(fields: dict[int, int | float | memoryview], number: int) -> int:
    value = fields.get(number, 0)
    if not isinstance(value, int):
        raise RecordingFormatError(f"protobuf field {number} should be an integer (varint)")
    return value


_KNOWN_TAILS: dict[bytes, tuple[int, int, float]] = {}  # see decode_sample_block
_F32 = np.dtype("<f4")


def decode_sample_block(buf: bytes | memoryview) -> DecodedBlock:
    """Parse a ``SampleBlock``; raise :class:`RecordingFormatError` if it is inconsistent.

    Fast path: after the optional fields 1 and 2, the bytes of fields 3..5 and the key and
    length of field 6 are the same in every block of a stream (:func:`_sample_block_tail`).
    When they equal a tail seen before and the samples run exactly to the end of the message,
    that is a complete parse. Anything else takes :func:`_decode_sample_block_fields`.
    """
    view = memoryview(buf)
    end = len(view)
    pos = 0
    first = seq = 0
    if end and view[0] == 0x08:
        first, pos = _read_varint(view, 1)
    if pos < end and view[pos] == 0x10:
        seq, pos = _read_varint(view, pos + 1)
    for tail, (n_ch, n_s, fs_hz) in _KNOWN_TAILS.items():
        stop = pos + len(tail)
        n_bytes = 4 * n_ch * n_s
        rest = end - stop - n_bytes
        if rest == 0 and view[pos:stop] == tail:
            data = np.frombuffer(view, dtype=_F32, offset=stop).reshape(n_ch, n_s)
            return DecodedBlock(first, seq, fs_hz, data)
        if rest > 0 and view[pos:stop] == tail:
            th = _packed_float_header(7, 4 * n_s)
            at = stop + n_bytes
            if rest == len(th) + 4 * n_s and view[at : at + len(th)] == th:
                data = np.frombuffer(view[stop:at], dtype="<f4").reshape(n_ch, n_s)
                tacho = np.frombuffer(view[at + len(th) :], dtype="<f4")
                return DecodedBlock(first, seq, fs_hz, data, tacho)
    block = _decode_sample_block_fields(view)
    n_ch, n_s = block.data.shape
    if len(_KNOWN_TAILS) < 16:
        _KNOWN_TAILS[_sample_block_tail(n_ch, n_s, block.fs_hz)] = (n_ch, n_s, block.fs_hz)
    return block


def _decode_sample_block_fields(view: memoryview) -> DecodedBlock:
    """Parse a ``SampleBlock`` in general: any field order, unknown fields skipped.

    A known field with an unexpected wire type is skipped like an unknown field; one-byte keys
    and values are inlined.
    """
    end = len(view)
    pos = 0
    ints = [0, 0, 0, 0, 0]  # fields 1..4 (index 0 unused)
    fs_hz = 0.0
    samples = tacho = None
    while pos < end:
        key = view[pos]
        if key < 0x80:
            pos += 1
        else:
            key, pos = _read_varint(view, pos)
        number = key >> 3
        wire = key & 7
        if wire == 0:
            value = view[pos] if pos < end else 0x80
            if value < 0x80:
                pos += 1
            else:
                value, pos = _read_varint(view, pos)
            if 1 <= number <= 4:
                ints[number] = value
        elif wire == 2:
            length, pos = _read_varint(view, pos)
            if pos + length > end:
                raise RecordingFormatError("protobuf length-delimited field runs past the end")
            if number == 6:
                samples = view[pos : pos + length]
            elif number == 7:
                tacho = view[pos : pos + length]
            pos += length
        elif wire == 1:
            if pos + 8 > end:
                raise RecordingFormatError("protobuf fixed64 field runs past the end")
            if number == 5:
                fs_hz = _DOUBLE.unpack_from(view, pos)[0]
            pos += 8
        elif wire == 5:
            pos += 4
        else:
            raise RecordingFormatError(f"protobuf wire type {wire} is not valid here")
    n_ch, n_s = ints[3], ints[4]
    size = 0 if samples is None else len(samples)
    if samples is None or size == 0 or size != 4 * n_ch * n_s:
        raise RecordingFormatError(
            f"sample block holds {size} sample bytes, expected 4 * n_channels ({n_ch}) * "
            f"n_samples ({n_s}) > 0"
        )
    data = np.frombuffer(samples, dtype="<f4").reshape(n_ch, n_s)
    if tacho is not None:
        if len(tacho) != 4 * n_s:
            raise RecordingFormatError(
                f"sample block holds {len(tacho)} tacho bytes, expected 4 * n_samples ({n_s})"
            )
        return DecodedBlock(ints[1], ints[2], fs_hz, data, np.frombuffer(tacho, dtype="<f4"))
    return DecodedBlock(ints[1], ints[2], fs_hz, data)


class BlockSummaryEncoder:
    """Wire bytes of ``BlockSummary`` messages of one stream (the constant parts cached).

    ``stats`` is the (2, n_channels) float32 array of RMS (row 0) and peak (row 1).
    """

    def __init__(self, n_channels: int, speed_rpm: float, load_torque_nm: float) -> None:
        self._n = 4 * n_channels
        self._head = _packed_float_header(3, self._n)
        self._mid = _packed_float_header(4, self._n)
        self._tail = _double_field(5, speed_rpm) + _double_field(6, load_torque_nm)

    def __call__(self, first_sample: int, sequence: int, stats: NDArray[np.float32]) -> bytes:
        """Wire bytes of the summary of one block (``stats``: RMS row, peak row)."""
        raw = np.ascontiguousarray(stats, dtype="<f4").tobytes()
        n = self._n
        return b"".join(
            (
                _uint_field(1, first_sample),
                _uint_field(2, sequence),
                self._head,
                raw[:n],
                self._mid,
                raw[n:],
                self._tail,
            )
        )


@dataclass(frozen=True, slots=True)
class DecodedSummary:
    """A parsed ``BlockSummary``: the block it is about, per-channel RMS and peak (m/s^2)."""

    first_sample: int
    sequence: int
    rms: NDArray[np.float32]
    peak: NDArray[np.float32]


def decode_block_summary(buf: bytes | memoryview) -> DecodedSummary:
    """Parse a ``BlockSummary`` (any valid encoding)."""
    f = _parse(buf)
    arrays = []
    for number in (3, 4):
        raw = f.get(number, memoryview(b""))
        if not isinstance(raw, memoryview) or len(raw) % 4:
            raise RecordingFormatError(f"block summary field {number} is not packed floats")
        arrays.append(np.frombuffer(raw, dtype="<f4"))
    return DecodedSummary(
        first_sample=_int(f, 1),
        sequence=_int(f, 2),
        rms=arrays[0],
        peak=arrays[1],
    )


def encode_event(time_ns: int, kind: str, message: str) -> bytes:
    """Wire bytes of an ``Event``."""
    cls = message_class(SCHEMA_EVENT)
    return cls(time_ns=time_ns, kind=kind, message=message).SerializeToString()  # type: ignore[call-arg]


def decode_event(buf: bytes | memoryview) -> tuple[int, str, str]:
    """(time_ns, kind, message) of an ``Event``."""
    cls = message_class(SCHEMA_EVENT)
    try:
        msg: Any = cls.FromString(bytes(buf))
    except DecodeError as exc:
        raise RecordingFormatError(f"event message is not a valid {SCHEMA_EVENT}: {exc}") from None
    return int(msg.time_ns), str(msg.kind), str(msg.message)
