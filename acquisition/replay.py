"""Reading recordings back: :class:`ReplaySource` (a Source), :func:`inspect`, and the reader.

A complete recording is read through its summary: the ``mcap`` library parses the footer,
summary and chunk indexes; chunks are then read in file order, CRC-checked and split into
records here (the library's per-record objects made replay ~2000x real time, below the 2500x
target; this loop gives ~4000x, see ``docs/recording-format.md``). Memory holds one chunk at a
time, so an hour-long file replays in bounded memory.

A file without a footer (the recorder was killed) is streamed from the start with
``mcap.stream_reader.StreamReader``; reading stops at the torn end and :class:`ScanStats` says
how much was readable. ``gearbench recover`` (:mod:`acquisition.recover`) rewrites such a file
as a valid indexed one.

Damage is reported as :class:`RecordingFormatError` with a one-line message: empty file, not
MCAP, not a gearbench recording (wrong schema), corrupt summary (CRC), corrupt chunk (CRC or
decompression), inconsistent sample block.
"""

from __future__ import annotations

import io
import math
import struct
import threading
import zlib
from collections import Counter
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, NamedTuple

import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.summary import Summary
from numpy.typing import NDArray

from acquisition import mcap_schema as ms
from acquisition.contracts import Block, RunMetadata, StreamDescription
from acquisition.errors import ConfigurationError, RecordingFormatError, RecordingIOError
from acquisition.pacing import Pacer
from acquisition.recording import Continuity, Gap, RecordedEvent, SampleClock, StrPath
from acquisition.source import SourceBase

MAGIC = b"\x89MCAP0\r\n"
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary_start, summary_offset_start, crc
_RECORD_HEAD = struct.Struct("<BQ")
MESSAGE_HEAD = struct.Struct("<HIQ")  # channel id, sequence, log time (publish time follows)
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_FOOTER = 0x03, 0x04, 0x05, 0x02

# Anything a damaged file can make the parsers raise. Converted to RecordingFormatError.
DAMAGE_ERRORS = (
    McapError,
    struct.error,
    ValueError,
    KeyError,
    IndexError,
    UnicodeDecodeError,
    zstandard.ZstdError,
    EOFError,
    OverflowError,
    MemoryError,
)


@dataclass
class ScanStats:
    """How far a streamed (footer-less) file could be read."""

    bytes_total: int = 0
    bytes_read: int = 0
    torn: bool = False
    reason: str = ""


@dataclass(frozen=True)
class RecordingFile:
    """The parsed head of a recording: metadata, channels and (when indexed) the summary.

    Built by :func:`open_recording`; holds no open file.
    """

    path: Path
    size_bytes: int
    status: str  # "ok" (indexed), "unindexed" (footer, no summary), "truncated" (no footer)
    header: Header
    stream: StreamDescription
    run: RunMetadata
    metadata: dict[str, dict[str, str]]
    channels: dict[int, Channel]
    schemas: dict[int, Schema]
    summary: Summary | None
    samples_channel: int
    summary_channel: int | None
    events_channel: int | None
    attachments: tuple[str, ...] = ()

    @property
    def indexed(self) -> bool:
        return self.summary is not None

    def channel_ids(self, *topics: str) -> set[int]:
        return {cid for cid, ch in self.channels.items() if ch.topic in topics}


def short_error(exc: BaseException) -> str:
    """``Type: message`` of an exception on one line, at most 120 characters."""
    text = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    return " ".join(text.split())[:120]


def _damaged(path: Path, what: str, exc: BaseException | str) -> RecordingFormatError:
    detail = exc if isinstance(exc, str) else short_error(exc)
    return RecordingFormatError(f"{path}: {what} ({detail})")


def open_binary(path: Path) -> IO[bytes]:
    try:
        return open(path, "rb")
    except IsADirectoryError:
        raise RecordingIOError(f"{path} is a directory, not a recording") from None
    except FileNotFoundError:
        raise RecordingIOError(f"no such recording: {path}") from None
    except OSError as exc:
        raise RecordingIOError(f"cannot read {path}: {exc.strerror or exc}") from None


def read_footer(f: IO[bytes], size: int) -> tuple[int, int, int] | None:
    """(footer offset, summary_start, summary_crc), or None when the file has no footer."""
    tail = _FOOTER.size + len(MAGIC)
    if size < len(MAGIC) + tail:
        return None
    f.seek(size - tail)
    buf = f.read(tail)
    if buf[-len(MAGIC) :] != MAGIC:
        return None
    opcode, length, summary_start, _, crc = _FOOTER.unpack_from(buf)
    if opcode != _OP_FOOTER or length != _FOOTER.size - 9:
        return None
    return size - tail, summary_start, crc


def check_mcap_start(p: Path, f: IO[bytes], empty: str = "not a recording") -> int:
    """Size of the open file ``f`` (``p``) in bytes, after checking that it starts with the
    MCAP magic; an empty file is a :class:`RecordingFormatError` that ends with ``empty``.
    """
    size = f.seek(0, io.SEEK_END)
    if size == 0:
        raise RecordingFormatError(f"{p} is empty (0 bytes): {empty}")
    f.seek(0)
    if f.read(len(MAGIC)) != MAGIC:
        raise RecordingFormatError(
            f"{p} is not an MCAP file (it does not start with the MCAP magic bytes)"
        )
    return size


def open_recording(path: StrPath) -> RecordingFile:
    """Read the head of a recording; raise :class:`RecordingFormatError` if it is not one."""
    p = Path(path)
    with open_binary(p) as f:
        size = check_mcap_start(p, f)
        try:
            footer = read_footer(f, size)
            if footer is not None and footer[1] != 0:
                return _open_indexed(p, f, size, footer)
            return _open_streamed(p, f, size, "unindexed" if footer else "truncated")
        except RecordingFormatError:
            raise
        except DAMAGE_ERRORS as exc:
            what = "damaged MCAP file; 'gearbench recover' may salvage it"
            raise _damaged(p, what, exc) from None


def _open_indexed(p: Path, f: IO[bytes], size: int, footer: tuple[int, int, int]) -> RecordingFile:
    footer_at, summary_start, crc = footer
    if not 0 < summary_start < footer_at:
        raise _damaged(p, "damaged footer", f"summary start {summary_start} outside the file")
    if crc != 0:
        f.seek(summary_start)
        covered = f.read(footer_at - summary_start + 1 + 8 + 8 + 8)
        if zlib.crc32(covered) != crc:
            raise RecordingFormatError(
                f"{p}: the summary section is damaged (CRC mismatch); "
                f"'gearbench recover' rebuilds it from the data"
            )
    f.seek(0)
    reader = SeekingReader(f, record_size_limit=size)
    summary = reader.get_summary()
    if summary is None:
        raise _damaged(p, "damaged footer", "no summary")
    header = reader.get_header()
    metadata: dict[str, dict[str, str]] = {}
    for rec in reader.iter_metadata():
        metadata.setdefault(rec.name, dict(rec.metadata))
    attachments = tuple(a.name for a in summary.attachment_indexes)
    return _build(
        p, size, "ok", header, metadata, summary.channels, summary.schemas, summary, attachments
    )


def _open_streamed(p: Path, f: IO[bytes], size: int, status: str) -> RecordingFile:
    f.seek(0)
    header: Header | None = None
    metadata: dict[str, dict[str, str]] = {}
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    attachments: list[str] = []

    def done() -> bool:
        have_samples = any(c.topic == ms.TOPIC_SAMPLES for c in channels.values())
        return ms.META_STREAM in metadata and ms.META_RUN in metadata and have_samples

    reader = StreamReader(f, emit_chunks=True, record_size_limit=size)
    try:
        for rec in reader.records:
            if isinstance(rec, Header):
                header = rec
            elif isinstance(rec, Metadata):
                metadata.setdefault(rec.name, dict(rec.metadata))
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
            elif isinstance(rec, Chunk):
                for sub in _chunk_records(rec):
                    if isinstance(sub, Schema):
                        schemas[sub.id] = sub
                    elif isinstance(sub, Channel):
                        channels[sub.id] = sub
            elif isinstance(rec, Attachment):
                attachments.append(rec.name)
            if done():
                break
    except DAMAGE_ERRORS:
        pass  # the torn end of a crashed file: use what was read
    if header is None:
        raise RecordingFormatError(f"{p} is truncated before the end of its MCAP header")
    return _build(p, size, status, header, metadata, channels, schemas, None, tuple(attachments))


def _build(
    p: Path,
    size: int,
    status: str,
    header: Header,
    metadata: dict[str, dict[str, str]],
    channels: dict[int, Channel],
    schemas: dict[int, Schema],
    summary: Summary | None,
    attachments: tuple[str, ...],
) -> RecordingFile:
    def find(topic: str, schema_name: str) -> int | None:
        for cid, ch in channels.items():
            sch = schemas.get(ch.schema_id)
            if (
                ch.topic == topic
                and ch.message_encoding == "protobuf"
                and sch is not None
                and sch.name == schema_name
            ):
                return cid
        return None

    samples = find(ms.TOPIC_SAMPLES, ms.SCHEMA_SAMPLES)
    if samples is None or ms.META_STREAM not in metadata:
        found = (
            ", ".join(
                f"{c.topic} [{schemas[c.schema_id].name if c.schema_id in schemas else '-'}]"
                for c in channels.values()
            )
            or "no channels"
        )
        if status == "truncated" and not channels:
            raise RecordingFormatError(
                f"{p} is truncated before its first data chunk: nothing to read"
            )
        raise RecordingFormatError(
            f"{p} is an MCAP file but not a gearbench recording: it needs a channel "
            f"{ms.TOPIC_SAMPLES!r} with protobuf schema {ms.SCHEMA_SAMPLES!r} and a "
            f"{ms.META_STREAM!r} metadata record (found: {found})"
        )
    stream = ms.parse_stream_record(metadata[ms.META_STREAM])
    run = ms.parse_run_record(metadata[ms.META_RUN]) if ms.META_RUN in metadata else RunMetadata()
    return RecordingFile(
        path=p,
        size_bytes=size,
        status=status,
        header=header,
        stream=stream,
        run=run,
        metadata=metadata,
        channels=dict(channels),
        schemas=dict(schemas),
        summary=summary,
        samples_channel=samples,
        summary_channel=find(ms.TOPIC_SUMMARY, ms.SCHEMA_SUMMARY),
        events_channel=find(ms.TOPIC_EVENTS, ms.SCHEMA_EVENT),
        attachments=attachments,
    )


# --- chunks and messages ------------------------------------------------------------------------

_LOCAL = threading.local()  # a ZstdDecompressor is not safe for simultaneous use


def _zstd() -> zstandard.ZstdDecompressor:
    d = getattr(_LOCAL, "zstd", None)
    if d is None:
        d = _LOCAL.zstd = zstandard.ZstdDecompressor()
    return d


def decompress_chunk(chunk: Chunk) -> bytes:
    """The uncompressed records of ``chunk``, CRC-checked (raises on damage)."""
    return _decompress(
        chunk.compression, chunk.data, chunk.uncompressed_size, chunk.uncompressed_crc
    )


def _decompress(compression: str, data: bytes | memoryview, size: int, crc: int) -> bytes:
    if compression == "zstd":
        raw = _zstd().decompress(data, max_output_size=size)
    elif compression == "lz4":
        import lz4.frame

        raw = lz4.frame.decompress(data)
    elif compression == "":
        raw = bytes(data)
    else:
        raise McapError(f"unsupported chunk compression {compression!r}")
    if len(raw) != size:
        raise McapError(f"chunk holds {len(raw)} bytes, its header says {size}")
    if crc != 0 and zlib.crc32(raw) != crc:
        raise McapError("chunk CRC mismatch")
    return raw


# opcode, record length, message start/end time, uncompressed size, CRC, compression length
_CHUNK_HEAD = struct.Struct("<BQQQQII")
_U64 = struct.Struct("<Q")


def _read_chunk_at(f: IO[bytes], offset: int, length: int) -> bytes:
    """The uncompressed records of the chunk record at ``offset`` (one read; CRC-checked).

    Same fields as ``mcap.records.Chunk.read``, parsed from one buffer: the library's
    field-by-field reads cost ~25 small reads per chunk on the replay hot path.
    """
    f.seek(offset)
    buf = f.read(length)
    if len(buf) != length or length < _CHUNK_HEAD.size + 8:
        raise McapError(f"chunk record of {length} bytes runs past the end of the file")
    opcode, _, _, _, size, crc, clen = _CHUNK_HEAD.unpack_from(buf)
    if opcode != Opcode.CHUNK:
        raise McapError(f"expected a chunk record, found opcode {opcode}")
    pos = _CHUNK_HEAD.size
    compression = buf[pos : pos + clen].decode()
    pos += clen
    (n,) = _U64.unpack_from(buf, pos)
    pos += 8
    if pos + n > length:
        raise McapError(f"chunk data of {n} bytes runs past its record")
    return _decompress(compression, memoryview(buf)[pos : pos + n], size, crc)


def iter_chunk_records(raw: bytes) -> Iterator[tuple[int, int, int]]:
    """(opcode, body start, body end) of each record in an uncompressed chunk."""
    off = 0
    end = len(raw)
    while off < end:
        opcode, length = _RECORD_HEAD.unpack_from(raw, off)
        body = off + 9
        stop = body + length
        if stop > end:
            raise McapError(f"record of {length} bytes runs past the end of its chunk")
        yield opcode, body, stop
        off = stop


def _chunk_records(chunk: Chunk) -> Iterator[Schema | Channel]:
    raw = decompress_chunk(chunk)
    for opcode, body, stop in iter_chunk_records(raw):
        if opcode in (_OP_SCHEMA, _OP_CHANNEL):
            rds = ReadDataStream(io.BytesIO(raw[body:stop]))
            yield Schema.read(rds) if opcode == _OP_SCHEMA else Channel.read(rds)


def _chunk_messages(
    raw: bytes, ids: set[int], channels: dict[int, Channel] | None
) -> Iterator[tuple[int, int, memoryview]]:
    """(channel id, log time, payload) of the messages of ``ids`` in an uncompressed chunk.

    When ``channels`` is given, schema and channel records found in the chunk are added.
    """
    view = memoryview(raw)
    for opcode, body, stop in iter_chunk_records(raw):
        if opcode == _OP_MESSAGE:
            cid, _, log_time = MESSAGE_HEAD.unpack_from(raw, body)
            if cid in ids:
                yield cid, log_time, view[body + 22 : stop]
        elif opcode == _OP_CHANNEL and channels is not None:
            ch = Channel.read(ReadDataStream(io.BytesIO(raw[body:stop])))
            channels[ch.id] = ch


Batch = list[tuple[int, int, memoryview]]  # (channel id, log time, payload) of one chunk


def iter_messages(
    rec: RecordingFile,
    ids: set[int],
    *,
    start_ns: int | None = None,
    end_ns: int | None = None,
    stats: ScanStats | None = None,
) -> Iterator[tuple[int, int, memoryview]]:
    """(channel id, log time, payload) of the messages on channels ``ids``, in file order.

    ``start_ns`` / ``end_ns`` select chunks by their time range (indexed files); the chunk just
    before the first selected one is read too, since a block that starts before ``start_ns``
    can reach into the range. Message-level filtering is the caller's. Streamed files are read
    from the start; ``stats`` receives how far (a torn end stops the scan quietly, damage
    before the end raises :class:`RecordingFormatError`).
    """
    for batch in iter_message_batches(rec, ids, start_ns=start_ns, end_ns=end_ns, stats=stats):
        yield from batch


def iter_message_batches(
    rec: RecordingFile,
    ids: set[int],
    *,
    start_ns: int | None = None,
    end_ns: int | None = None,
    stats: ScanStats | None = None,
) -> Iterator[Batch]:
    """:func:`iter_messages`, one list per chunk (the replay hot path)."""
    with open_binary(rec.path) as f:
        if rec.summary is not None:
            yield from _iter_indexed(rec, f, ids, start_ns, end_ns)
        else:
            yield from _iter_streamed(rec, f, ids, stats or ScanStats())


def _iter_indexed(
    rec: RecordingFile, f: IO[bytes], ids: set[int], start_ns: int | None, end_ns: int | None
) -> Iterator[Batch]:
    assert rec.summary is not None
    chunks = [
        ci
        for ci in rec.summary.chunk_indexes
        if not ci.message_index_offsets or ids & ci.message_index_offsets.keys()
    ]
    chunks.sort(key=lambda ci: ci.chunk_start_offset)
    first = 0
    if start_ns is not None:
        first = next((i for i, ci in enumerate(chunks) if ci.message_end_time >= start_ns), 0)
        first = max(first - 1, 0)
    for ci in chunks[first:]:
        if end_ns is not None and ci.message_start_time >= end_ns:
            break
        try:
            raw = _read_chunk_at(f, ci.chunk_start_offset, ci.chunk_length)
            batch = list(_chunk_messages(raw, ids, None))
        except DAMAGE_ERRORS as exc:
            raise _damaged(
                rec.path,
                f"damaged chunk at byte {ci.chunk_start_offset}; 'gearbench recover' keeps "
                f"the readable chunks",
                exc,
            ) from None
        yield batch


def _iter_streamed(
    rec: RecordingFile, f: IO[bytes], ids: set[int], stats: ScanStats
) -> Iterator[Batch]:
    f.seek(0)
    stats.bytes_total = rec.size_bytes
    channels = dict(rec.channels)
    reader = StreamReader(f, emit_chunks=True, record_size_limit=rec.size_bytes)
    records = reader.records
    while True:
        try:
            item = next(records)
        except StopIteration:
            stats.bytes_read = f.tell()
            return
        except DAMAGE_ERRORS as exc:
            stats.torn = True
            stats.reason = f"torn record after byte {stats.bytes_read} ({short_error(exc)})"
            return
        if isinstance(item, Chunk):
            try:
                raw = decompress_chunk(item)
                batch = list(_chunk_messages(raw, ids, channels))
            except DAMAGE_ERRORS as exc:
                if f.tell() >= rec.size_bytes:  # the last chunk was being written
                    stats.torn = True
                    stats.reason = f"incomplete last chunk ({short_error(exc)})"
                    return
                raise _damaged(
                    rec.path,
                    f"damaged chunk after byte {stats.bytes_read}; 'gearbench recover' keeps "
                    "the readable chunks",
                    exc,
                ) from None
            stats.bytes_read = f.tell()
            yield batch
        else:
            stats.bytes_read = f.tell()
            if isinstance(item, Message) and item.channel_id in ids:
                yield [(item.channel_id, item.log_time, memoryview(item.data))]


# --- blocks ------------------------------------------------------------------------------------


class RawBlock(NamedTuple):
    """A recorded block as stored: its own first sample, sequence and samples."""

    first_sample: int
    sequence: int
    data: NDArray[np.float32]

    @property
    def end_sample(self) -> int:
        return self.first_sample + int(self.data.shape[1])


def iter_raw_blocks(
    rec: RecordingFile,
    *,
    start_ns: int | None = None,
    end_ns: int | None = None,
    stats: ScanStats | None = None,
) -> Iterator[RawBlock]:
    """The sample blocks as recorded, validated against the stream description."""
    stream = rec.stream
    clock = SampleClock(stream)
    n_ch = stream.n_channels
    fs = stream.fs_hz
    decode = ms.decode_sample_block
    for batch in iter_message_batches(
        rec, {rec.samples_channel}, start_ns=start_ns, end_ns=end_ns, stats=stats
    ):
        for _, log_time, payload in batch:
            first, seq, fs_hz, data = decode(payload)
            if data.shape[0] != n_ch or fs_hz != fs:
                raise RecordingFormatError(
                    f"{rec.path}: block {seq} has {data.shape[0]} channels at {fs_hz} Hz, "
                    f"the stream describes {n_ch} at {fs} Hz"
                )
            if log_time != clock(first):
                raise RecordingFormatError(
                    f"{rec.path}: block {seq} is logged at {log_time} ns, but its first "
                    f"sample {first} is at {clock(first)} ns"
                )
            yield RawBlock(first, seq, data)


def read_events(rec: RecordingFile, stats: ScanStats | None = None) -> tuple[RecordedEvent, ...]:
    """Every event of the recording, in file order."""
    if rec.events_channel is None:
        return ()
    out = []
    for _, _, payload in iter_messages(rec, {rec.events_channel}, stats=stats):
        time_ns, kind, message = ms.decode_event(payload)
        out.append(RecordedEvent(kind=kind, message=message, time_ns=time_ns))
    return tuple(out)


def _frozen(a: NDArray[np.float32]) -> NDArray[np.float32]:
    a.flags.writeable = False
    return a


def _reblock(
    pieces: Iterable[tuple[int, NDArray[np.float32]]], block_size: int
) -> Iterator[tuple[int, NDArray[np.float32]]]:
    """Cut a sample stream (pieces of (first_sample, data)) at multiples of ``block_size``.

    A discontinuity (gap) ends the current block early; a block that fits one piece is a view.
    """
    buf: list[NDArray[np.float32]] = []
    buf_start = 0
    buf_len = 0

    def emit() -> tuple[int, NDArray[np.float32]]:
        data = buf[0] if len(buf) == 1 else _frozen(np.concatenate(buf, axis=1))
        return buf_start, data

    for first, data in pieces:
        if buf and first != buf_start + buf_len:
            yield emit()
            buf, buf_len = [], 0
        n = data.shape[1]
        pos = 0
        while pos < n:
            if not buf:
                buf_start = first + pos
            boundary = (buf_start // block_size + 1) * block_size
            take = min(n - pos, boundary - (buf_start + buf_len))
            buf.append(data[:, pos : pos + take])
            buf_len += take
            pos += take
            if buf_start + buf_len == boundary:
                yield emit()
                buf, buf_len = [], 0
    if buf:
        yield emit()


class ReplaySource(SourceBase):
    """A recording read back as a :class:`~acquisition.source.Source`.

    Parameters
    ----------
    path : str or PathLike
        The recording (``.mcap``).
    block_size : int, optional
        Re-cut the samples into blocks that end at multiples of ``block_size`` samples
        (sequence = first_sample // block_size). ``None`` keeps the recorded blocks and their
        sequence numbers.
    start_s, end_s : float, optional
        Time range (s from the first sample of the stream), half-open ``[start, end)``;
        blocks are trimmed to it.
    realtime : bool
        Pace delivery to the wall clock (:class:`~acquisition.pacing.Pacer`).

    Attributes
    ----------
    gaps, out_of_order
        Filled while :meth:`blocks` runs: missing blocks found by sequence number and sample
        index, and the sequence numbers of blocks that started before the end of the previous
        one (duplicates or reordered blocks; they are reported and skipped, so the blocks that
        come out always move forward).
    scan
        For a truncated file (no footer), how much of it was readable (:class:`ScanStats`).
    """

    def __init__(
        self,
        path: StrPath,
        *,
        block_size: int | None = None,
        start_s: float | None = None,
        end_s: float | None = None,
        realtime: bool = False,
    ) -> None:
        if block_size is not None and (isinstance(block_size, bool) or block_size <= 0):
            raise ConfigurationError(f"block_size must be a positive integer, got {block_size!r}")
        self._rec = open_recording(path)
        stream = self._stream = self._rec.stream
        self._metadata = self._rec.run
        for name, value in (("start_s", start_s), ("end_s", end_s)):
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise ConfigurationError(f"{name} must be a number of seconds >= 0, got {value!r}")
        self._start_sample = 0 if start_s is None else stream.sample_index_at(self._ns_at(start_s))
        self._end_sample = None if end_s is None else stream.sample_index_at(self._ns_at(end_s))
        if self._end_sample is not None and self._end_sample <= self._start_sample:
            raise ConfigurationError(
                f"end_s must be after start_s, got start_s={start_s!r}, end_s={end_s!r}"
            )
        stats = self._rec.summary.statistics if self._rec.summary is not None else None
        if start_s is not None and stats is not None and stats.message_count:
            last = stats.message_end_time
            if self._ns_at(start_s) > last:
                raise ConfigurationError(
                    f"start_s={start_s!r} is after the last block of {path} "
                    f"(which starts at {(last - stream.start_time_ns) / 1e9:.6g} s)"
                )
        self._block_size = block_size
        self._realtime = realtime
        self._events: tuple[RecordedEvent, ...] | None = None
        self.gaps: tuple[Gap, ...] = ()
        self.out_of_order: tuple[int, ...] = ()
        self.scan = ScanStats()

    def _ns_at(self, seconds: float) -> int:
        return self._rec.stream.start_time_ns + round(seconds * 1e9)

    @property
    def sample_range(self) -> tuple[int, int | None]:
        """The requested range as sample indices [start, end) (end None: to the end)."""
        return self._start_sample, self._end_sample

    @property
    def recording(self) -> RecordingFile:
        return self._rec

    @property
    def truncated(self) -> bool:
        return self._rec.status == "truncated"

    @property
    def events(self) -> tuple[RecordedEvent, ...]:
        """Every event recorded in the file (read on first access)."""
        if self._events is None:
            self._events = read_events(self._rec)
        return self._events

    def _pieces(self) -> Iterator[tuple[int, NDArray[np.float32], int]]:
        """(first_sample, data, sequence) in the time range, continuity checked."""
        start, end = self._start_sample, self._end_sample
        clock = SampleClock(self._rec.stream)
        cont: Continuity | None = None
        self.scan = ScanStats()
        try:
            for raw in iter_raw_blocks(
                self._rec,
                start_ns=clock(start) if start else None,
                end_ns=clock(end) if end is not None else None,
                stats=self.scan,
            ):
                if raw.end_sample <= start:
                    continue
                if end is not None and raw.first_sample >= end:
                    continue  # later messages of the last chunk
                if cont is None:
                    cont = Continuity(min(start, raw.first_sample), raw.sequence)
                if cont.check(raw.first_sample, raw.sequence, raw.data.shape[1]) == "out_of_order":
                    continue
                lo = max(start - raw.first_sample, 0)
                n = raw.data.shape[1]
                hi = n if end is None else min(end - raw.first_sample, n)
                data = raw.data if (lo, hi) == (0, n) else raw.data[:, lo:hi]
                yield raw.first_sample + lo, data, raw.sequence
        finally:
            if cont is not None:
                self.gaps = tuple(cont.gaps)
                self.out_of_order = tuple(cont.out_of_order)

    def blocks(self) -> Iterator[Block]:
        stream = self._rec.stream
        clock = SampleClock(stream)
        pacer = Pacer(stream.fs_hz) if self._realtime else None
        origin = self._start_sample
        if self._block_size is None:
            out: Iterable[tuple[int, NDArray[np.float32], int]] = self._pieces()
        else:
            bs = self._block_size
            out = (
                (first, data, first // bs)
                for first, data in _reblock(((f, d) for f, d, _ in self._pieces()), bs)
            )
        for first, data, seq in out:
            if pacer is not None:
                pacer.wait_until_sample(first + data.shape[1] - origin)
            yield Block(data=data, first_sample=first, start_time_ns=clock(first), sequence=seq)


# --- inspect -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RecordingInfo:
    """What ``gearbench info`` shows about a recording (see ``to_dict`` for the JSON).

    ``from_end_record`` is True when block counts and gaps come from the recorder's
    ``gearbench.end`` record (consistent with the MCAP statistics); otherwise every block
    was read (and CRC-checked).
    """

    path: Path
    size_bytes: int
    status: str
    library: str
    stream: StreamDescription
    run: RunMetadata
    recorder: dict[str, Any]
    end: dict[str, Any] | None
    n_blocks: int
    n_samples: int
    first_sample: int
    end_sample: int
    gaps: tuple[Gap, ...]
    out_of_order: tuple[int, ...]
    events_by_kind: dict[str, int]
    topics: dict[str, int]
    n_chunks: int | None
    attachments: tuple[str, ...]
    from_end_record: bool
    scan: ScanStats | None = field(default=None)

    @property
    def duration_s(self) -> float:
        """Samples present / fs (s); gaps are not counted."""
        return self.n_samples / self.stream.fs_hz

    @property
    def span_s(self) -> float:
        """From the first recorded sample to the end of the last block (s)."""
        return (self.end_sample - self.first_sample) / self.stream.fs_hz

    @property
    def n_events(self) -> int:
        return sum(self.events_by_kind.values())

    @property
    def bytes_per_raw_byte(self) -> float:
        """File size over the size of the samples as raw float32."""
        raw = 4 * self.n_samples * self.stream.n_channels
        return self.size_bytes / raw if raw else math.inf

    def to_dict(self) -> dict[str, Any]:
        from models.serde import to_dict

        s = self.stream
        return {
            "path": str(self.path),
            "size_bytes": self.size_bytes,
            "status": self.status,
            "library": self.library,
            "fs_hz": s.fs_hz,
            "requested_fs_hz": s.requested_fs_hz,
            "channels": [to_dict(c) for c in s.channels],
            "device": to_dict(s.device),
            "start_time_ns": s.start_time_ns,
            "n_blocks": self.n_blocks,
            "n_samples": self.n_samples,
            "duration_s": self.duration_s,
            "span_s": self.span_s,
            "first_sample": self.first_sample,
            "end_sample": self.end_sample,
            "gaps": [
                {
                    "start_sample": g.start_sample,
                    "start_s": g.start_sample / s.fs_hz,
                    "n_samples": g.n_samples,
                    "after_sequence": g.after_sequence,
                    "n_blocks": g.n_blocks,
                }
                for g in self.gaps
            ],
            "out_of_order": list(self.out_of_order),
            "n_events": self.n_events,
            "events_by_kind": dict(self.events_by_kind),
            "topics": dict(self.topics),
            "n_chunks": self.n_chunks,
            "bytes_per_raw_float32_byte": self.bytes_per_raw_byte,
            "attachments": list(self.attachments),
            "run": to_dict(self.run),
            "recorder": self.recorder,
            "stop_reason": (self.end or {}).get("stop_reason"),
            "from_end_record": self.from_end_record,
            "readable_bytes": self.scan.bytes_read if self.scan is not None else self.size_bytes,
        }


def inspect(path: StrPath, *, verify: bool = False) -> RecordingInfo:
    """Describe a recording without holding it in memory.

    A complete file is described from its summary and the recorder's end record; ``verify``
    (or a file without them) reads every block instead: one chunk at a time, CRC-checked.
    A truncated file is streamed to its torn end and ``scan`` says how much was readable.
    """
    rec = open_recording(path)
    recorder = ms.load_record(ms.META_RECORDER, rec.metadata.get(ms.META_RECORDER, {}))
    end = (
        ms.load_record(ms.META_END, rec.metadata[ms.META_END])
        if ms.META_END in rec.metadata
        else None
    )
    stats = rec.summary.statistics if rec.summary is not None else None
    topics: Counter[str] = Counter()
    if stats is not None:
        for cid, n in stats.channel_message_counts.items():
            if cid in rec.channels:
                topics[rec.channels[cid].topic] += n
    n_recorded = stats.channel_message_counts.get(rec.samples_channel, 0) if stats else None
    scan: ScanStats | None = None
    use_end = (
        not verify and end is not None and n_recorded is not None and end["n_blocks"] == n_recorded
    )
    first_sample = 0
    if use_end and end is not None:
        n_blocks, n_samples = end["n_blocks"], end["n_samples"]
        first_sample, end_sample = end["first_sample"], end["end_sample"]
        gaps = tuple(Gap(*g) for g in end["gaps"])
        out_of_order = tuple(end["out_of_order"])
    else:
        scan = ScanStats() if rec.summary is None else None
        cont: Continuity | None = None
        n_blocks = n_samples = 0
        for raw in iter_raw_blocks(rec, stats=scan):
            if cont is None:
                cont = Continuity(raw.first_sample, raw.sequence)
                first_sample = raw.first_sample
            if cont.check(raw.first_sample, raw.sequence, raw.data.shape[1]) != "out_of_order":
                n_samples += raw.data.shape[1]
            n_blocks += 1
        gaps = tuple(cont.gaps) if cont else ()
        out_of_order = tuple(cont.out_of_order) if cont else ()
        end_sample = cont.expected_sample if cont else 0
        if stats is None:
            topics[ms.TOPIC_SAMPLES] = n_blocks
    events = read_events(rec)
    if stats is None:
        topics[ms.TOPIC_EVENTS] = len(events)
    return RecordingInfo(
        path=rec.path,
        size_bytes=rec.size_bytes,
        status=rec.status,
        library=rec.header.library,
        stream=rec.stream,
        run=rec.run,
        recorder=recorder,
        end=end,
        n_blocks=n_blocks,
        n_samples=n_samples,
        first_sample=first_sample,
        end_sample=end_sample,
        gaps=gaps,
        out_of_order=out_of_order,
        events_by_kind=dict(Counter(e.kind for e in events)),
        topics=dict(topics),
        n_chunks=len(rec.summary.chunk_indexes) if rec.summary is not None else None,
        attachments=rec.attachments,
        from_end_record=use_end,
        scan=scan,
    )
