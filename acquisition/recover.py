"""Rewrite a damaged or truncated recording as a valid, indexed MCAP file.

The input is streamed record by record (``mcap.stream_reader.StreamReader``): schemas,
channels, messages, metadata and attachments are written again with ``mcap.writer.Writer``,
which produces new chunk indexes, statistics and a summary. Reading stops at a torn end (the
recorder was killed); a chunk in the middle that fails its CRC or does not decompress is
skipped and counted, and the blocks it held show up as a gap. For a gearbench recording a
fresh ``gearbench.end`` record describes what was recovered.

The output is written to a temporary file beside ``OUT`` and renamed at the end, so a failed
recovery never leaves a half-written ``OUT``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any

from mcap.data_stream import ReadDataStream
from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from acquisition import mcap_schema as ms
from acquisition.errors import RecordingFormatError
from acquisition.files import StrPath, check_output, replacing
from acquisition.recording import Continuity, Gap, end_record
from acquisition.replay import (
    DAMAGE_ERRORS,
    MESSAGE_HEAD,
    check_mcap_start,
    decompress_chunk,
    iter_chunk_records,
    open_binary,
    read_footer,
    short_error,
)

_OP_MESSAGE, _OP_SCHEMA, _OP_CHANNEL = 0x05, 0x03, 0x04


@dataclass(frozen=True)
class RecoveryReport:
    """What :func:`recover` read and wrote."""

    source: Path
    output: Path
    source_bytes: int
    readable_bytes: int
    had_footer: bool
    n_messages: int
    n_blocks: int
    n_samples: int
    fs_hz: float | None
    chunks_skipped: int
    messages_skipped: int
    gaps: tuple[Gap, ...]
    stop: str
    output_bytes: int
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return self.n_samples / self.fs_hz if self.fs_hz else 0.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "source": str(self.source),
            "output": str(self.output),
            "source_bytes": self.source_bytes,
            "readable_bytes": self.readable_bytes,
            "had_footer": self.had_footer,
            "n_messages": self.n_messages,
            "n_blocks": self.n_blocks,
            "n_samples": self.n_samples,
            "duration_s": self.duration_s,
            "chunks_skipped": self.chunks_skipped,
            "messages_skipped": self.messages_skipped,
            "n_gaps": len(self.gaps),
            "stop": self.stop,
            "output_bytes": self.output_bytes,
        }


class _Copier:
    """Re-registers schemas and channels in the new writer and copies messages."""

    def __init__(self, writer: Writer) -> None:
        self.w = writer
        self.schemas: dict[int, int] = {}
        self.channels: dict[int, int] = {}
        self.schema_names: dict[int, str] = {}
        self.topics: dict[int, str] = {}
        self.n_messages = 0
        self.n_events = 0
        self.messages_skipped = 0
        self.samples_channel: int | None = None
        self.cont: Continuity | None = None
        self.n_blocks = 0
        self.n_samples = 0
        self.first_sample = 0

    def schema(self, s: Schema) -> None:
        if s.id not in self.schemas:
            self.schemas[s.id] = self.w.register_schema(s.name, s.encoding, s.data)
            self.schema_names[s.id] = s.name

    def channel(self, c: Channel) -> None:
        if c.id in self.channels:
            return
        if c.schema_id != 0 and c.schema_id not in self.schemas:
            raise RecordingFormatError(f"channel {c.topic!r} refers to an unknown schema")
        new_schema = self.schemas.get(c.schema_id, 0)
        self.channels[c.id] = self.w.register_channel(
            c.topic, c.message_encoding, new_schema, dict(c.metadata)
        )
        self.topics[c.id] = c.topic
        if (
            c.topic == ms.TOPIC_SAMPLES
            and self.schema_names.get(c.schema_id) == ms.SCHEMA_SAMPLES
            and c.message_encoding == "protobuf"
        ):
            self.samples_channel = c.id

    def message(
        self, channel_id: int, sequence: int, log_time: int, publish: int, data: Any
    ) -> None:
        if channel_id not in self.channels:
            raise RecordingFormatError(
                f"a message is on channel {channel_id}, whose definition was lost (the first "
                "chunk is damaged): nothing after it can be decoded"
            )
        if channel_id == self.samples_channel:
            try:
                blk = ms.decode_sample_block(data)
            except RecordingFormatError:
                self.messages_skipped += 1
                return
            n = blk.data.shape[1]
            if self.cont is None:
                self.cont = Continuity(blk.first_sample, blk.sequence)
                self.first_sample = blk.first_sample
            if self.cont.check(blk.first_sample, blk.sequence, n) != "out_of_order":
                self.n_samples += n
            self.n_blocks += 1
        self.w.add_message(
            self.channels[channel_id],
            log_time=log_time,
            publish_time=publish,
            sequence=sequence,
            data=bytes(data),
        )
        self.n_messages += 1
        if self.topics[channel_id] == ms.TOPIC_EVENTS:
            self.n_events += 1

    def chunk_records(self, raw: bytes) -> None:
        view = memoryview(raw)
        for opcode, body, stop in iter_chunk_records(raw):
            if opcode == _OP_MESSAGE:
                cid, seq, log_time = MESSAGE_HEAD.unpack_from(raw, body)
                publish = int.from_bytes(raw[body + 14 : body + 22], "little")
                self.message(cid, seq, log_time, publish, view[body + 22 : stop])
            elif opcode == _OP_SCHEMA:
                self.schema(Schema.read(ReadDataStream(BytesIO(raw[body:stop]))))
            elif opcode == _OP_CHANNEL:
                self.channel(Channel.read(ReadDataStream(BytesIO(raw[body:stop]))))


def recover(source: StrPath, output: StrPath, *, overwrite: bool = False) -> RecoveryReport:
    """Rewrite ``source`` as a valid indexed MCAP file ``output``; say what was recovered.

    Raises
    ------
    RecordingFormatError
        ``source`` is empty, not MCAP, or holds no readable message.
    RecordingIOError
        ``output`` exists (without ``overwrite``), is ``source`` or a directory, or cannot be
        written.
    """
    src = Path(source)
    out = check_output(output, overwrite=overwrite, inputs=(src,))
    with open_binary(src) as f:
        size = check_mcap_start(src, f, empty="nothing to recover")
        had_footer = read_footer(f, size) is not None
        f.seek(0)
        with replacing(out, "recovering") as tmp:
            with open(tmp, "wb") as fo:
                report = _copy(src, f, size, fo, had_footer)
            if report.n_messages == 0:
                raise RecordingFormatError(f"{src}: no message could be recovered ({report.stop})")
    return dataclasses.replace(report, output=out, output_bytes=out.stat().st_size)


def _copy(src: Path, f: Any, size: int, fo: Any, had_footer: bool) -> RecoveryReport:
    w = Writer(fo, chunk_size=1 << 20, compression=CompressionType.ZSTD)
    copier = _Copier(w)
    started = False
    metadata: list[Metadata] = []
    chunks_skipped = 0
    readable = 0
    stop = "end of file"
    library = "gearbench recover"
    reader = StreamReader(f, emit_chunks=True, record_size_limit=size)
    records = reader.records
    while True:
        try:
            rec = next(records)
        except StopIteration:
            readable = f.tell()
            break
        except DAMAGE_ERRORS as exc:
            stop = f"torn or damaged record after byte {readable} ({short_error(exc)})"
            break
        if isinstance(rec, Header):
            library = f"{rec.library}; rewritten by gearbench recover" if rec.library else library
            w.start(profile=rec.profile, library=library)
            started = True
        elif not started:
            w.start(profile="", library=library)
            started = True
        if isinstance(rec, Chunk):
            try:
                raw = decompress_chunk(rec)
            except DAMAGE_ERRORS:
                chunks_skipped += 1
                readable = f.tell()
                continue
            try:
                copier.chunk_records(raw)
            except DAMAGE_ERRORS:  # framing inside a chunk without CRC; keep what was copied
                chunks_skipped += 1
        elif isinstance(rec, Schema):
            copier.schema(rec)
        elif isinstance(rec, Channel):
            copier.channel(rec)
        elif isinstance(rec, Message):
            copier.message(rec.channel_id, rec.sequence, rec.log_time, rec.publish_time, rec.data)
        elif isinstance(rec, Metadata) and rec.name != ms.META_END:
            metadata.append(rec)
            w.add_metadata(rec.name, dict(rec.metadata))
        elif isinstance(rec, Attachment):
            w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
        readable = f.tell()
    if not started:
        w.start(profile="", library=library)
    fs_hz = _fs_of(metadata)
    cont = copier.cont
    if copier.samples_channel is not None and cont is not None:
        w.add_metadata(
            ms.META_END,
            end_record(
                cont,
                n_blocks=copier.n_blocks,
                n_samples=copier.n_samples,
                first_sample=copier.first_sample,
                n_events=copier.n_events,
                stop_reason=f"recovered by gearbench recover ({stop})",
                recovered_from=str(src),
                recovered_bytes=readable,
                source_bytes=size,
            ),
        )
    w.finish()
    return RecoveryReport(
        source=src,
        output=Path(),
        source_bytes=size,
        readable_bytes=readable,
        had_footer=had_footer,
        n_messages=copier.n_messages,
        n_blocks=copier.n_blocks,
        n_samples=copier.n_samples,
        fs_hz=fs_hz,
        chunks_skipped=chunks_skipped,
        messages_skipped=copier.messages_skipped,
        gaps=tuple(cont.gaps) if cont is not None else (),
        stop=stop,
        output_bytes=0,
    )


def _fs_of(metadata: list[Metadata]) -> float | None:
    for m in metadata:
        if m.name == ms.META_STREAM:
            try:
                return ms.parse_stream_record(dict(m.metadata)).fs_hz
            except RecordingFormatError:
                return None
    return None
