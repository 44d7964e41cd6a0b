"""MCAP recordings: record -> replay round trips, schema, summary and events, gaps, ranges.

Exactness: samples are float32 on both sides, so every sample comparison is bit-exact
(``array_equal`` on the uint32 views), and metadata compares with ``==`` (JSON keeps floats
exactly). Tolerances appear only where a value is recomputed in another precision.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from acquisition import (
    ChannelInfo,
    ConfigurationError,
    DeviceInfo,
    RecordingIOError,
    RunMetadata,
    StreamDescription,
    make_block,
)
from acquisition import mcap_schema as ms
from acquisition.array_source import ArraySource
from acquisition.recording import Recorder, SampleClock, record
from acquisition.replay import ReplaySource, inspect, open_recording
from models.geometry import GearPair, OperatingPoint
from tests.source_contract import check_source_contract, collect

FS = 8192.0
STREAM = StreamDescription(
    fs_hz=FS,
    channels=(
        ChannelInfo("pinion_x", "pinion bearing housing", "x"),
        ChannelInfo("pinion_y", "pinion bearing housing", "y", sensitivity_mv_per_g=98.7),
        ChannelInfo("gear_x", "gear bearing housing", "x", range_v=2.5),
        ChannelInfo("gear_y", "gear bearing housing", "y"),
    ),
    device=DeviceInfo(serial="SIM-0042"),
    start_time_ns=1_765_000_000_123_456_789,
    requested_fs_hz=8000.0,
)
META = RunMetadata(
    operating_point=OperatingPoint(speed_rpm=812.5, load_torque_nm=150.25),
    gear_pair=GearPair(teeth_pinion=53, teeth_gear=77),
    fault="tooth_crack",
    seed=7,
    software_version="9.9.9",
    run_id="run-1",
    operator_note='a note with ünïcode, commas, and "quotes"',
    source="array",
)


STREAM_1 = StreamDescription(fs_hz=FS, channels=(ChannelInfo("a"),))


def bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)


@pytest.fixture
def data(rng: np.random.Generator) -> np.ndarray:
    # 3 s of noise spanning the full float32 exponent range, plus exact specials
    d = (rng.standard_normal((4, 3 * 8192)) * 10.0 ** rng.uniform(-30, 30, (4, 1))).astype(
        np.float32
    )
    d[0, :4] = [0.0, -0.0, np.finfo(np.float32).tiny, np.finfo(np.float32).max]
    return d


@pytest.fixture
def plausible(data: np.ndarray) -> np.ndarray:
    """``data`` within the channels' input ranges (readers refuse impossible values)."""
    return np.clip(data, -100.0, 100.0)


@pytest.fixture
def rec_path(tmp_path: Path, data: np.ndarray) -> Path:
    """A recording of ``data``: read with ``check_values=False`` (the values are extreme on
    purpose, to show the codec is bit-exact over the whole float32 range)."""
    path = tmp_path / "run.mcap"
    record(ArraySource(data, STREAM, META, block_size=1000), path)
    return path


def test_round_trip_is_bit_identical_with_metadata(rec_path: Path, data: np.ndarray) -> None:
    src = ReplaySource(rec_path, check_values=False)
    assert src.stream == STREAM
    assert src.metadata == META
    blocks, out = collect(src)
    assert bits(out).tobytes() == bits(data).tobytes()
    # the recorded blocks come back as they were: sizes, sequence numbers, times
    assert [b.n_samples for b in blocks] == [1000] * 24 + [576]
    assert [b.sequence for b in blocks] == list(range(25))
    assert all(b.start_time_ns == STREAM.sample_time_ns(b.first_sample) for b in blocks)
    assert src.gaps == () and src.out_of_order == ()


def test_replay_meets_the_source_contract(rec_path: Path, data: np.ndarray) -> None:
    out = check_source_contract(
        lambda block_size: ReplaySource(rec_path, check_values=False, block_size=block_size),
        block_sizes=(1024, 333, 1000, 5000),
        expect_samples=data.shape[1],
    )
    assert bits(out).tobytes() == bits(data).tobytes()


def test_synthetic_round_trip_is_bit_identical(tmp_path: Path) -> None:
    from acquisition.synthetic import SyntheticConfig, SyntheticNI9234

    cfg = SyntheticConfig(duration_s=1.5, fault="tooth_chip", seed=3, start_time_ns=10**18)
    source = SyntheticNI9234(cfg, block_size=1024)
    path = tmp_path / "syn.mcap"
    summary = record(source, path)
    blocks, data = collect(SyntheticNI9234(cfg, block_size=1024))
    replay = ReplaySource(path)
    rblocks, rdata = collect(replay)
    assert replay.stream == source.stream and replay.metadata == source.metadata
    assert rblocks == blocks  # Block.__eq__ compares indices, times and the sample bits
    assert bits(rdata).tobytes() == bits(data).tobytes()
    assert summary.n_samples == data.shape[1] == round(1.5 * cfg.fs_hz)


def test_file_is_standard_indexed_mcap_readable_by_the_library(rec_path: Path) -> None:
    from acquisition.mcap_schema import message_class

    with open(rec_path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {ms.TOPIC_SAMPLES, ms.TOPIC_SUMMARY, ms.TOPIC_EVENTS}
        assert all(c.message_encoding == "protobuf" for c in topics.values())
        assert {s.name for s in summary.schemas.values()} == {
            ms.SCHEMA_SAMPLES,
            ms.SCHEMA_SUMMARY,
            ms.SCHEMA_EVENT,
        }
        assert {ci.compression for ci in summary.chunk_indexes} <= {"", "zstd"}  # per chunk
        assert len(summary.chunk_indexes) >= 3  # flushed every 0.5 s of signal
        counts = summary.statistics.channel_message_counts
        samples_id = next(i for i, c in summary.channels.items() if c.topic == ms.TOPIC_SAMPLES)
        assert counts[samples_id] == 25
        # decode one message with protobuf itself (upb), from the schema stored in the file
        cls = message_class(ms.SCHEMA_SAMPLES)
        _, _, msg = next(iter(reader.iter_messages(topics=[ms.TOPIC_SAMPLES])))
        pb = cls.FromString(msg.data)
        fields = (pb.first_sample, pb.sequence, pb.n_channels, pb.n_samples, pb.fs_hz)  # type: ignore[attr-defined]
        assert fields == (0, 0, 4, 1000, FS)
        assert msg.log_time == STREAM.start_time_ns


# the varint lengths' edges (1..5 bytes unrolled, the loop beyond)
VARINT_EDGES = [0, 1, 127, 128, 2**14 - 1, 2**14, 2**21 - 1, 2**21, 2**28 - 1, 2**28]
VARINT_EDGES += [2**35 - 1, 2**35, 2**40 + 3, 2**63 - 1]


@pytest.mark.parametrize("first", VARINT_EDGES)
def test_hand_built_protobuf_equals_protobuf_serialization(
    rng: np.random.Generator, first: int
) -> None:
    d = rng.standard_normal((3, 17)).astype(np.float32)
    cls = ms.message_class(ms.SCHEMA_SAMPLES)
    expected = cls(  # type: ignore[call-arg]
        first_sample=first,
        sequence=first // 3,
        n_channels=3,
        n_samples=17,
        fs_hz=FS,
        samples=d.ravel().tolist(),
    ).SerializeToString()
    assert ms.encode_sample_block(first, first // 3, d, FS) == expected
    back = ms.decode_sample_block(expected)
    assert (back.first_sample, back.sequence, back.fs_hz) == (first, first // 3, FS)
    assert bits(back.data).tobytes() == bits(d).tobytes()
    # any valid encoding decodes: fields reversed and an unknown field added
    pb = cls.FromString(expected)
    shuffled = b"".join(
        cls(**{name: getattr(pb, name)}).SerializeToString()  # type: ignore[call-arg]
        for name in ("samples", "fs_hz", "n_samples", "n_channels", "sequence", "first_sample")
    ) + bytes([0x78, 0x05])  # field 15, varint 5
    again = ms.decode_sample_block(shuffled)
    assert again.first_sample == first and bits(again.data).tobytes() == bits(d).tobytes()


@pytest.mark.parametrize("first", VARINT_EDGES)
def test_block_summary_encoder_equals_protobuf_serialization(
    rng: np.random.Generator, first: int
) -> None:
    stats = rng.standard_normal((2, 3)).astype(np.float32)
    enc = ms.BlockSummaryEncoder(3, 812.5, 150.25)
    expected = ms.message_class(ms.SCHEMA_SUMMARY)(  # type: ignore[call-arg]
        first_sample=first,
        sequence=first // 5,
        rms=stats[0].tolist(),
        peak=stats[1].tolist(),
        speed_rpm=812.5,
        load_torque_nm=150.25,
    ).SerializeToString()
    assert enc(first, first // 5, stats) == expected


def test_summary_channel_holds_block_rms_and_peak(rec_path: Path, data: np.ndarray) -> None:
    rec = open_recording(rec_path)
    assert rec.summary_channel is not None
    from acquisition.replay import iter_messages

    rows = [ms.decode_block_summary(p) for _, _, p in iter_messages(rec, {rec.summary_channel})]
    assert [r.sequence for r in rows] == list(range(25))
    for r in rows:
        block = data[:, r.first_sample : r.first_sample + 1000].astype(np.float64)
        # float32 accumulation of <= 1000 squares: relative error < 1e-5 (n * eps/2 bound 6e-5,
        # typical sqrt(n) * eps ~ 2e-6); the peak is exact (max of |x| picks a sample)
        np.testing.assert_allclose(r.rms, np.sqrt(np.mean(block**2, axis=1)), rtol=1e-5)
        assert np.array_equal(r.peak, np.abs(block).max(axis=1).astype(np.float32))
    cls = ms.message_class(ms.SCHEMA_SUMMARY)
    _, _, payload = next(iter_messages(rec, {rec.summary_channel}))
    pb = cls.FromString(bytes(payload))
    assert pb.speed_rpm == 812.5 and pb.load_torque_nm == 150.25  # type: ignore[attr-defined]


def test_sample_clock_is_the_one_of_the_contract(rng: np.random.Generator) -> None:
    from fractions import Fraction

    from gearbench_core import stream as core_stream

    assert SampleClock is core_stream.SampleClock  # one clock, still importable from here
    for fs in (8192.0, 51200.0 / 3, 1000.0 / 7, 12.8e3, 44100.0):
        s = StreamDescription(fs, (ChannelInfo("a"),), start_time_ns=123_456_789)
        clock = SampleClock(s.fs_hz, s.start_time_ns)
        rate = Fraction(fs).limit_denominator(10**9)
        for i in [0, 1, 2, 3, *rng.integers(0, 2**40, 50).tolist()]:
            exact = 123_456_789 + math.floor(Fraction(i) * 10**9 / rate + Fraction(1, 2))
            assert clock(i) == s.sample_time_ns(i) == exact  # round half up, in integers


def test_events_are_recorded_and_read_back(tmp_path: Path, plausible: np.ndarray) -> None:
    data = plausible
    path = tmp_path / "ev.mcap"
    with Recorder(path, STREAM, META) as rec:
        for seq, start in enumerate(range(0, 4096, 1024)):
            rec.write(make_block(STREAM, data[:, start : start + 1024], start, seq))
        rec.event("clipping", "clipping on gear_x for 3 samples", STREAM.sample_time_ns(100))
        rec.event("note", "operator pressed a key", STREAM.sample_time_ns(2000))
        with pytest.raises(ConfigurationError, match="event kind must be one of"):
            rec.event("explosion", "?", 0)
    src = ReplaySource(path)
    assert [(e.kind, e.time_ns) for e in src.events] == [
        ("clipping", STREAM.sample_time_ns(100)),
        ("note", STREAM.sample_time_ns(2000)),
    ]
    info = inspect(path)
    assert info.events_by_kind == {"clipping": 1, "note": 1}


def test_source_events_are_copied_by_record(tmp_path: Path) -> None:
    from acquisition.synthetic import DEFAULT_CHANNELS, SyntheticConfig, SyntheticNI9234

    # a +-50 mV input range (full scale ~4.9 m/s^2) is below the ~10 m/s^2 peaks: clipping
    small = tuple(dataclasses.replace(c, range_v=0.05) for c in DEFAULT_CHANNELS)
    cfg = SyntheticConfig(duration_s=0.5, channels=small, start_time_ns=0)
    src = SyntheticNI9234(cfg)
    record(src, tmp_path / "clip.mcap")
    assert src.events, "the fixture must clip"
    replay = ReplaySource(tmp_path / "clip.mcap")
    assert [(e.kind, e.message, e.time_ns) for e in replay.events] == [
        (e.kind, e.message, e.time_ns) for e in src.events
    ]


def test_gaps_and_out_of_order_blocks_are_found(tmp_path: Path, plausible: np.ndarray) -> None:
    data = plausible
    path = tmp_path / "gaps.mcap"
    bs = 1024
    order = [0, 1, 3, 4, 2, 5, 9, 10]  # 2 is lost (arrives late), 6..8 are lost
    with Recorder(path, STREAM, META) as rec:
        for seq in order:
            rec.write(make_block(STREAM, data[:, seq * bs : (seq + 1) * bs], seq * bs, seq))
    src = ReplaySource(path)
    blocks, _ = collect(src)
    assert [b.sequence for b in blocks] == [0, 1, 3, 4, 5, 9, 10]  # the late block is skipped
    assert [(g.start_sample, g.n_samples, g.after_sequence, g.n_blocks) for g in src.gaps] == [
        (2 * bs, bs, 1, 1),
        (6 * bs, 3 * bs, 5, 3),
    ]
    assert src.out_of_order == (2,)
    info = inspect(path)
    assert info.gaps == src.gaps and info.out_of_order == (2,)
    assert inspect(path, verify=True).gaps == src.gaps
    assert info.events_by_kind == {"gap": 2, "out_of_order": 1}
    assert info.n_samples == 7 * bs and info.n_blocks == 8 and info.span_s == 11 * bs / FS
    # re-blocked replay ends a block at the gap and keeps sequence = first_sample // size
    rb, _ = collect(ReplaySource(path, block_size=1500))
    assert [(b.first_sample, b.n_samples, b.sequence) for b in rb][:3] == [
        (0, 1500, 0),
        (1500, 548, 1),
        (3072, 1428, 2),
    ]


@pytest.mark.parametrize(
    ("start_s", "end_s", "block_size"),
    [(0.5, 1.25, None), (0.0, 0.001, None), (1.0, None, 333), (None, 2.0, 4096), (2.9, 9.0, 7)],
)
def test_time_range_replay(
    rec_path: Path,
    data: np.ndarray,
    start_s: float | None,
    end_s: float | None,
    block_size: int | None,
) -> None:
    src = ReplaySource(
        rec_path, check_values=False, start_s=start_s, end_s=end_s, block_size=block_size
    )
    blocks, out = collect(src)
    lo = 0 if start_s is None else math.ceil(start_s * FS - 1e-9)
    hi = data.shape[1] if end_s is None else min(math.ceil(end_s * FS - 1e-9), data.shape[1])
    assert blocks[0].first_sample == lo and blocks[-1].end_sample == hi
    assert bits(out).tobytes() == bits(data[:, lo:hi]).tobytes()
    assert all(b.start_time_ns == STREAM.sample_time_ns(b.first_sample) for b in blocks)


def test_bad_ranges_and_options_are_errors(rec_path: Path) -> None:
    with pytest.raises(ConfigurationError, match="end_s must be after start_s"):
        ReplaySource(rec_path, check_values=False, start_s=2.0, end_s=1.0)
    with pytest.raises(ConfigurationError, match="start_s must be a number of seconds >= 0"):
        ReplaySource(rec_path, check_values=False, start_s=-1.0)
    with pytest.raises(ConfigurationError, match=r"start_s=10\.0 is after the last block"):
        ReplaySource(rec_path, check_values=False, start_s=10.0)
    with pytest.raises(ConfigurationError, match="block_size must be a positive integer"):
        ReplaySource(rec_path, check_values=False, block_size=0)


def test_realtime_replay_is_paced(rec_path: Path) -> None:
    src = ReplaySource(rec_path, check_values=False, start_s=1.0, end_s=1.25, realtime=True)
    t0 = time.monotonic()
    _, out = collect(src)
    elapsed = time.monotonic() - t0
    assert out.shape[1] == 2048
    assert elapsed >= 0.25 - 0.01  # never faster than the signal (10 ms timer slack)


def test_recorder_checks_blocks_and_refuses_to_overwrite(tmp_path: Path, data: np.ndarray) -> None:
    path = tmp_path / "r.mcap"
    two = dataclasses.replace(STREAM, channels=STREAM.channels[:2])
    with Recorder(path, STREAM, META) as rec:
        with pytest.raises(ConfigurationError, match="block has 2 channels"):
            rec.write(make_block(two, data[:2, :10], 0, 0))
        shifted = make_block(dataclasses.replace(STREAM, start_time_ns=0), data[:, :10], 0, 0)
        with pytest.raises(ConfigurationError, match="starts at 0 ns, but its first_sample 0"):
            rec.write(shifted)
        rec.write(make_block(STREAM, data[:, :10], 0, 0))
    with pytest.raises(RecordingIOError, match="exists; choose another name"):
        Recorder(path, STREAM, META)
    with pytest.raises(RecordingIOError, match="cannot create recording"):
        Recorder(tmp_path / "r.mcap" / "x.mcap", STREAM, META)  # a file is not a folder
    with pytest.raises(ConfigurationError, match="flush_interval_s must be > 0"):
        Recorder(tmp_path / "n.mcap", STREAM, META, flush_interval_s=0.0)
    assert ReplaySource(path).metadata == META


def test_chunks_hold_at_most_the_flush_interval(tmp_path: Path, data: np.ndarray) -> None:
    path = tmp_path / "f.mcap"
    record(ArraySource(data, STREAM, META, block_size=256), path, flush_interval_s=0.25)
    rec = open_recording(path)
    assert rec.summary is not None
    spans = [ci.message_end_time - ci.message_start_time for ci in rec.summary.chunk_indexes]
    # a chunk is closed as soon as it holds >= 0.25 s = 2048 samples = 8 blocks of 256, so
    # its blocks start within 7 block lengths; a wall-clock flush (a stalled machine) can
    # only close chunks earlier, giving more, shorter chunks
    assert max(spans) <= STREAM.sample_time_ns(7 * 256) - STREAM.start_time_ns
    assert len(spans) >= data.shape[1] // 2048


def test_disk_full_is_a_clear_error(data: np.ndarray) -> None:
    with (
        pytest.raises(RecordingIOError, match="No space left on device"),
        Recorder("/dev/full", STREAM, META, overwrite=True) as rec,
    ):
        rec.write(make_block(STREAM, data[:, :1024], 0, 0))


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_chunk_writer_gives_mcap_writer_bytes_and_leaves_mcap_alone(
    tmp_path: Path, rng: np.random.Generator, compression: str
) -> None:
    """The recorder's own writer writes, for a fixed compression, exactly the file
    ``mcap.writer.Writer`` writes (records, chunk CRCs, message and chunk indexes, statistics,
    summary offsets, summary CRC), reusing one zstd context (level 3, as zstandard.compress)."""
    import io

    import mcap.writer
    import zstandard
    from mcap.writer import CompressionType, Writer

    from acquisition.mcapio.writer import ChunkWriter

    payloads = [
        rng.standard_normal(int(rng.integers(1, 3000))).astype(np.float32) for _ in range(300)
    ]

    def script(w: Writer | ChunkWriter) -> bytes:
        w.start("", "test library")
        sid = w.register_schema("x.Y", "protobuf", b"\x01\x02\x03")
        a = w.register_channel("/a", "protobuf", sid, {"k": "v"})
        b = w.register_channel("/b", "raw", 0)
        w.add_metadata("first", {"x": "1"})
        w.add_attachment(5, 6, "config.toml", "text/plain", b"a = 1")
        for i, p in enumerate(payloads):  # ~12 chunks, some closed by flush
            w.add_message(a if i % 3 else b, 10**18 + 7 * i, p.tobytes(), 10**18 + 7 * i, i)
            if i % 41 == 0:
                w.flush()
        w.add_metadata("last", {"y": "2"})
        w.finish()
        return buf.getvalue()

    kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    buf = io.BytesIO()
    plain = script(Writer(buf, chunk_size=1 << 16, compression=kind[compression]))
    buf = io.BytesIO()
    ours = script(ChunkWriter(buf, chunk_size=1 << 16, compression=compression))  # type: ignore[arg-type]
    assert ours == plain  # byte for byte
    assert mcap.writer.zstandard is zstandard  # mcap's writer is not patched


def test_compression_is_chosen_per_chunk_by_measurement(
    tmp_path: Path, rng: np.random.Generator
) -> None:
    """Noisy float32 gains 7.5 % from zstd for ~4x the recorder's CPU: its chunks are stored
    uncompressed and the file stays within 1.02x the raw samples; a quantised (16-bit steps)
    or silent signal compresses by far more than the 10 % threshold and is compressed. A
    change of signal is picked up at the next probe (every 64th chunk)."""
    from mcap.reader import make_reader

    stream = StreamDescription(FS, tuple(ChannelInfo(n) for n in "abcd"))
    noise = (rng.standard_normal((4, 8192 * 40)) * 3).astype(np.float32)
    steps = np.round(noise * 100) / 100  # 0.01 m/s^2 resolution: few distinct values
    silent = np.zeros_like(noise)

    def chunks(data: np.ndarray, name: str) -> tuple[list[str], float]:
        path = tmp_path / name
        record(ArraySource(data, stream, RunMetadata(), block_size=1024), path)
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
        assert summary is not None
        ratio = path.stat().st_size / data.nbytes
        _, back = collect(ReplaySource(path))
        assert bits(back).tobytes() == bits(data).tobytes()
        return [ci.compression for ci in summary.chunk_indexes], ratio

    kinds, ratio = chunks(noise, "noise.mcap")
    assert set(kinds) == {""} and 1.0 < ratio <= 1.02, (set(kinds), ratio)
    for data, name, most in ((steps, "steps.mcap", 0.9), (silent, "silent.mcap", 0.05)):
        kinds, ratio = chunks(data, name)
        assert set(kinds) == {"zstd"} and ratio < most, (name, set(kinds), ratio)
    # noise, then silence: the chunks after the next probe are compressed
    mixed = np.concatenate((noise[:, : 8192 * 20], silent[:, : 8192 * 20]), axis=1)
    kinds, _ = chunks(mixed, "mixed.mcap")
    first_silent = 20 * 2  # chunks of 0.5 s
    assert set(kinds[:first_silent]) == {""}
    assert set(kinds[64:]) == {"zstd"}  # the probe at chunk 64 found the silence


def test_concurrent_replays_in_threads_agree(rec_path: Path, data: np.ndarray) -> None:
    from concurrent.futures import ThreadPoolExecutor

    def replay(_: int) -> bytes:
        return bits(
            collect(ReplaySource(rec_path, check_values=False, block_size=777))[1]
        ).tobytes()

    with ThreadPoolExecutor(4) as pool:
        results = list(pool.map(replay, range(8)))
    assert all(r == bits(data).tobytes() for r in results)


def test_run_record_of_a_newer_writer_reads_but_the_stream_record_stays_strict() -> None:
    import acquisition.mcap_schema as ms
    from acquisition import ChannelInfo, RecordingFormatError, RunMetadata, StreamDescription

    run = RunMetadata(fault="tooth_crack", seed=7)
    record = ms.run_record(run)
    record["added_in_a_later_version"] = '"hello"'
    assert ms.parse_run_record(record) == run  # descriptive metadata: extra keys dropped
    stream = ms.stream_record(StreamDescription(fs_hz=8192.0, channels=(ChannelInfo("a"),)))
    stream["added_in_a_later_version"] = "1"
    with pytest.raises(RecordingFormatError, match="added_in_a_later_version"):
        ms.parse_stream_record(stream)  # decoding depends on it: versioned and strict
