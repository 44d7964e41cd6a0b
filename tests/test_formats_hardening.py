"""Imports hardening (issue 17): 24-bit WAV, rate overrides, printed time columns, 0-channel
WAV, clipping and dropouts, the TDMS group error. Each case failed on main before.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from nptdms import GroupObject, RootObject, TdmsWriter
from scipy.io import wavfile

from acquisition.importers import import_file, open_import
from acquisition.replay import ReplaySource
from gearbench.cli import main
from tests.source_contract import collect

G0 = 9.80665


def _wav(path: Path, fs: int, channels: int, bits: int, payload: bytes) -> None:
    align = channels * bits // 8
    fmt = struct.pack("<HHIIHH", 1, channels, fs, fs * align, align, bits)
    body = b"WAVE" + b"fmt " + struct.pack("<I", 16) + fmt
    body += b"data" + struct.pack("<I", len(payload)) + payload
    path.write_bytes(b"RIFF" + struct.pack("<I", len(body)) + body)


def _cli_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    capsys.readouterr()
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert "internal error" not in err[0]
    return err[0]


def test_24_bit_wav_imports(tmp_path: Path, rng: np.random.Generator) -> None:
    # 3-byte little-endian two's complement, 2 channels; includes both extremes
    pcm = rng.integers(-(2**23), 2**23, size=(3000, 2), dtype=np.int64)
    pcm[0] = [-(2**23), 2**23 - 1]
    raw = pcm.astype("<i4").view(np.uint8).reshape(3000, 2, 4)[..., :3].tobytes()
    f = tmp_path / "a24.wav"
    _wav(f, 8192, 2, 24, raw)
    # scipy's own (non-mapped) reader gives the same integers, left-justified in int32
    fs, ref = wavfile.read(f, mmap=False)
    assert fs == 8192 and np.array_equal(ref >> 8, pcm)
    out = tmp_path / "a24.mcap"
    import_file(f, out, unit="g", scale=2.0)
    src = ReplaySource(out)
    _, data = collect(src)
    # full scale 2^23 -> 1.0, then x 2 g: exact in float32 after one rounding (1 ulp allowed)
    np.testing.assert_allclose(data, (pcm.T / 2.0**23) * 2.0 * G0, rtol=2.0**-23, atol=0)


def test_fs_overrides_an_integer_wav_header_rate(
    tmp_path: Path, rng: np.random.Generator, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "a.wav"
    wavfile.write(f, 8533, (rng.uniform(-0.5, 0.5, 1000) * 32767).astype(np.int16))
    out = tmp_path / "a.mcap"
    capsys.readouterr()
    assert main(["import", str(f), "--fs", "8533.333", "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "--fs 8533.333 Hz overrides the file's sample rate 8533 Hz" in err
    assert ReplaySource(out).stream.fs_hz == 8533.333
    # the same rate as the header's: no notice
    res = import_file(f, tmp_path / "b.mcap", fs_hz=8533.0)
    assert not any("overrides" in n for n in res.notices)


@pytest.mark.parametrize("fs", [2560.0, 8533.333333333333, 51200.0 / 3])
def test_csv_time_printed_to_a_microsecond_is_uniform(
    tmp_path: Path, rng: np.random.Generator, fs: float
) -> None:
    n = 4000
    t = np.arange(n) / fs
    x = rng.standard_normal(n)
    f = tmp_path / "us.csv"
    np.savetxt(f, np.column_stack((t, x)), fmt=["%.6f", "%.17g"], delimiter=",",
               header="time_s,a [g]", comments="")  # fmt: skip
    # the steps jitter by 1 us (rounding of the printed times), which is not a gap
    steps = np.diff(np.loadtxt(f, delimiter=",", skiprows=1)[:, 0])
    assert steps.max() - steps.min() > 0.9e-6
    with open_import(f) as src:
        got = src.stream.fs_hz
    # rate from (n-1)/span; the printed first and last times are within 0.5 us each, so the
    # rate is within fs^2 * 1e-6 / (n-1) of the truth; an integer rate comes out exact
    assert abs(got - fs) <= fs * fs * 1e-6 / (n - 1)
    if fs == 2560.0:
        assert got == 2560.0


def test_csv_gap_is_refused_and_fs_overrides(tmp_path: Path, rng: np.random.Generator) -> None:
    n = 1000
    t = np.arange(n) / 1000.0
    t[500:] += 0.0025  # a 2.5 ms gap: 2.5 samples, far beyond the 1 us printing
    f = tmp_path / "gap.csv"
    np.savetxt(f, np.column_stack((t, rng.standard_normal(n))), fmt=["%.6f", "%.9g"],
               delimiter=",", header="t,a", comments="")  # fmt: skip
    with pytest.raises(ValueError, match=r"not uniformly sampled .*\(give --fs to ignore"):
        import_file(f, tmp_path / "g.mcap")
    res = import_file(f, tmp_path / "g.mcap", fs_hz=1000.0)
    assert res.n_samples == n and ReplaySource(tmp_path / "g.mcap").stream.fs_hz == 1000.0


def test_wav_with_zero_channels_is_a_one_line_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "zero.wav"
    _wav(f, 8000, 0, 16, b"")
    err = _cli_error(capsys, ["import", str(f), "-o", str(tmp_path / "z.mcap")])
    assert err.endswith(f"{f}: the WAV header says 0 channels; nothing to import")


def _clip_signal(rng: np.random.Generator, n: int = 20000) -> np.ndarray:
    t = np.arange(n) / 8192.0
    return 3.0 * np.sin(2 * np.pi * 97.0 * t) + 0.05 * rng.standard_normal(n)


def test_flat_topped_channel_is_flagged_at_any_level(
    tmp_path: Path, rng: np.random.Generator, capsys: pytest.CaptureFixture[str]
) -> None:
    good = _clip_signal(rng)
    clipped = np.clip(_clip_signal(rng), -1.7, 1.3)  # an odd, asymmetric clip level
    f = tmp_path / "c.npy"
    np.save(f, np.vstack((good, clipped)))
    out = tmp_path / "c.mcap"
    res = import_file(f, out, fs_hz=8192.0, names=["good", "bad"])
    msgs = [n for n in res.notices if n.startswith("clipping")]
    assert len(msgs) == 2 and all("channel bad" in m for m in msgs)
    assert "flat at +1.3 (its maximum)" in msgs[0] and "flat at -1.7 (its minimum)" in msgs[1]
    # in the recording: clipping events, shown by info
    info_events = ReplaySource(out).events
    assert [e.kind for e in info_events] == ["clipping", "clipping"]
    expected_first = int(np.flatnonzero(clipped >= 1.3)[0])
    assert info_events[0].time_ns == round(expected_first * 1e9 / 8192.0)
    capsys.readouterr()
    assert main(["info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "events    clipping 2" in text and "clipping: channel bad is flat at +1.3" in text


def test_range_and_sensitivity_give_the_full_scale(
    tmp_path: Path, rng: np.random.Generator
) -> None:
    x = _clip_signal(rng)  # peaks ~3.15 g
    f = tmp_path / "g.npy"
    np.save(f, x[None, :])
    # 100 mV/g into +-0.2 V: full scale 2 g; the samples beyond are flagged
    res = import_file(f, tmp_path / "r.mcap", fs_hz=8192.0, unit="g",
                      sensitivity_mv_per_g=100.0, range_v=0.2)  # fmt: skip
    over = int(np.count_nonzero(np.abs(x.astype(np.float64) * G0).astype(np.float32) >= 2 * G0))
    assert over > 0
    msg = [n for n in res.notices if "input range" in n]
    assert msg == [
        f"clipping: channel ch0 reaches its input range (+-{2 * G0:.6g} m/s^2) in {over} "
        f"samples, first at {np.flatnonzero(np.abs(x) >= 2)[0] / 8192.0:.6g} s"
    ]
    ch = ReplaySource(tmp_path / "r.mcap").stream.channels[0]
    assert (ch.sensitivity_mv_per_g, ch.range_v) == (100.0, 0.2)
    # within the range: nothing flagged (and the unclipped signal has no flat top)
    res = import_file(f, tmp_path / "s.mcap", fs_hz=8192.0, unit="g",
                      sensitivity_mv_per_g=100.0, range_v=5.0)  # fmt: skip
    assert not any(n.startswith("clipping") for n in res.notices)


def test_zero_filled_dropout_is_flagged(tmp_path: Path, rng: np.random.Generator) -> None:
    x = rng.standard_normal((2, 70_000))
    x[1, 65_500:66_000] = 0.0  # 500 zeros across the 64 Ki-sample read chunk boundary
    f = tmp_path / "d.npy"
    np.save(f, x)
    res = import_file(f, tmp_path / "d.mcap", fs_hz=8192.0)
    drop = [n for n in res.notices if n.startswith("dropout")]
    assert drop == [
        "dropout: channel ch1 holds 1 run(s) of >= 32 exact zeros, 500 samples, first at "
        f"{65_500 / 8192.0:.6g} s (500 samples)"
    ]
    ev = ReplaySource(tmp_path / "d.mcap").events
    assert [(e.kind, e.message) for e in ev] == [("note", drop[0])]
    # a channel that is all zeros is not a dropout inside it; 31 zeros are not flagged
    y = rng.standard_normal((2, 5000))
    y[0] = 0.0
    y[1, 100:131] = 0.0
    np.save(f, y)
    res = import_file(f, tmp_path / "e.mcap", fs_hz=8192.0)
    assert not any(n.startswith(("dropout", "clipping")) for n in res.notices)


def test_tdms_group_errors_mention_the_option(
    tmp_path: Path, rng: np.random.Generator, capsys: pytest.CaptureFixture[str]
) -> None:
    f = tmp_path / "nogroup.tdms"
    with TdmsWriter(f) as w:
        w.write_segment([RootObject({"x": 1}), GroupObject("Empty")])
    err = _cli_error(capsys, ["import", str(f), "--fs", "100", "-o", str(tmp_path / "a.mcap")])
    assert "holds no TDMS group with channels" in err and "--group" in err
    from nptdms import ChannelObject

    g = tmp_path / "two.tdms"
    with TdmsWriter(g) as w:
        w.write_segment([ChannelObject("A", "x", np.ones(8)), ChannelObject("B", "y", np.ones(8))])
    err = _cli_error(
        capsys, ["import", str(g), "--fs", "100", "--group", "C", "-o", str(tmp_path / "b.mcap")]
    )
    assert "TDMS group (--group) must be one of A, B" in err and "got 'C'" in err
    res = import_file(g, tmp_path / "c.mcap", fs_hz=100.0)
    assert any("importing 'A' (choose another with --group)" in n for n in res.notices)


def test_interrupted_import_leaves_nothing(
    tmp_path: Path, rng: np.random.Generator, monkeypatch: pytest.MonkeyPatch
) -> None:
    import os
    import signal

    from acquisition.errors import AcquisitionError
    from acquisition.formats.source import TableSource

    f = tmp_path / "long.npy"
    np.save(f, rng.standard_normal((2, 20_000)))
    real = TableSource.blocks

    def blocks(self: TableSource):  # type: ignore[no-untyped-def]
        for i, b in enumerate(real(self)):
            if i == 3:  # SIGTERM half-way: the recorder finishes the file early
                os.kill(os.getpid(), signal.SIGTERM)
            yield b

    monkeypatch.setattr(TableSource, "blocks", blocks)
    with pytest.raises(AcquisitionError, match=r"interrupted \(SIGTERM\) after .* nothing was"):
        # 20 blocks of 1024 (the import's default block, 8192, would give 3)
        import_file(f, tmp_path / "out.mcap", fs_hz=1000.0, block_size=1024)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long.npy"]


def test_a_pipe_is_refused_not_read(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import os

    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)  # opening it for reading would block forever
    err = _cli_error(capsys, ["import", str(fifo), "-o", str(tmp_path / "p.mcap")])
    assert err.endswith(f"{fifo} is not a regular file (a device, pipe or socket)")


@pytest.mark.parametrize("fmt", ["npy", "npz", "mat", "uff"])
@pytest.mark.parametrize("keep", [0.003, 0.5, 0.97])
def test_a_truncated_or_damaged_file_is_a_one_line_error(
    tmp_path: Path,
    rng: np.random.Generator,
    capsys: pytest.CaptureFixture[str],
    fmt: str,
    keep: float,
) -> None:
    """Cut a file exported by gearbench itself: one line naming the damage, exit 2, no file."""
    rec = tmp_path / "r.mcap"
    x = rng.standard_normal((3, 20_000)).astype(np.float32)
    np.save(tmp_path / "src.npy", x)
    import_file(tmp_path / "src.npy", rec, fs_hz=8192.0)
    whole = tmp_path / f"whole.{fmt}"
    ext = "npz" if fmt == "npy" else fmt
    assert main(["export", str(rec), "-o", str(tmp_path / f"w.{ext}")]) == 0
    if fmt == "npy":  # the bare array of the archive, as a .npy of its own
        with np.load(tmp_path / "w.npz") as z:
            np.save(whole, z["data"])
    else:
        (tmp_path / f"w.{ext}").rename(whole)
    data = whole.read_bytes()
    cut = tmp_path / f"cut.{fmt}"
    cut.write_bytes(data[: int(len(data) * keep)])
    out = tmp_path / "cut.mcap"
    err = _cli_error(capsys, ["import", str(cut), "-o", str(out), "--fs", "8192"])
    assert str(cut) in err or cut.name in err
    assert any(w in err for w in ("truncated", "not a readable", "damaged")), err
    assert not out.exists()


def test_a_damaged_uff_header_is_a_one_line_error(
    tmp_path: Path, rng: np.random.Generator, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = tmp_path / "r.mcap"
    np.save(tmp_path / "src.npy", rng.standard_normal((2, 5000)).astype(np.float32))
    import_file(tmp_path / "src.npy", rec, fs_hz=8192.0)
    uff = tmp_path / "w.uff"
    assert main(["export", str(rec), "-o", str(uff)]) == 0
    data = bytearray(uff.read_bytes())
    i = data.index(b"58b") + 4  # the byte-order field: a digit made a letter
    data[i] = ord("x")
    uff.write_bytes(bytes(data))
    err = _cli_error(capsys, ["import", str(uff), "-o", str(tmp_path / "o.mcap")])
    assert "damaged header" in err, err
