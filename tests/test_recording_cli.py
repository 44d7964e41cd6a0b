"""The recording commands: record, info, replay, recover, export; damaged files end as one
line on stderr with exit code 2, never a traceback or a hang.
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from mcap.writer import Writer

from acquisition.replay import ReplaySource, inspect
from gearbench.cli import main
from tests.source_contract import collect

ROOT = Path(__file__).resolve().parents[1]


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    rc = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return rc, out, err


def one_line_error(rc: int, err: str, command: str) -> str:
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1, err
    assert lines[0].startswith(f"gearbench {command}: error: ") and "Traceback" not in err
    return lines[0]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("cli") / "wear.mcap"
    rc = main(
        [
            "record",
            "--duration",
            "2",
            "--fault",
            "wear",
            "--rpm",
            "900",
            "--torque",
            "120",
            "--seed",
            "11",
            "--note",
            "bench 2, after oil change",
            "-o",
            str(path),
        ]
    )
    assert rc == 0
    return path


def test_record_stores_the_run(recorded: Path) -> None:
    from acquisition.synthetic import SyntheticConfig, SyntheticNI9234
    from models.geometry import OperatingPoint

    src = ReplaySource(recorded)
    run_md = src.metadata
    assert (run_md.fault, run_md.seed, run_md.operator_note) == (
        "wear",
        11,
        "bench 2, after oil change",
    )
    assert run_md.operating_point == OperatingPoint(speed_rpm=900.0, load_torque_nm=120.0)
    cfg = SyntheticConfig(
        duration_s=2.0,
        fault="wear",
        seed=11,
        operating_point=OperatingPoint(900.0, 120.0),
        start_time_ns=src.stream.start_time_ns,
    )
    _, expected = collect(SyntheticNI9234(cfg))
    _, got = collect(src)
    assert np.array_equal(got.view(np.uint32), expected.view(np.uint32))
    assert inspect(recorded).attachments == ("synthetic_config.toml",)


def test_default_output_is_under_recordings() -> None:
    import datetime as dt

    from gearbench.cli.commands.record import default_output

    t = dt.datetime(2026, 12, 14, 5, 6, 7, tzinfo=dt.UTC)
    assert default_output("wear", 812.5, t) == Path(
        "recordings/20261214T050607Z_wear_812.5rpm.mcap"
    )


def test_info_json(recorded: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run(capsys, "info", recorded, "--json")
    assert rc == 0
    info = json.loads(out)
    assert info["status"] == "ok" and info["fs_hz"] == 8192.0
    assert [c["name"] for c in info["channels"]] == ["pinion_x", "pinion_y", "gear_x", "gear_y"]
    assert info["n_samples"] == 16384 and info["n_blocks"] == 16 and info["duration_s"] == 2.0
    assert info["gaps"] == [] and info["run"]["fault"] == "wear"
    assert info["size_bytes"] == recorded.stat().st_size
    assert info["bytes_per_raw_float32_byte"] <= 1.0  # zstd beats the container overhead
    rc, out, _ = run(capsys, "info", recorded)
    assert rc == 0 and "4 channels at 8192 Hz" in out and "bench 2, after oil change" in out


def test_replay_json_stats_match_numpy(recorded: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, _ = run(capsys, "replay", recorded, "--json", "--start", "0.5", "--end", "1.5")
    assert rc == 0
    res = json.loads(out)
    _, data = collect(ReplaySource(recorded))
    part = data[:, 4096:12288].astype(np.float64)
    assert res["n_samples"] == 8192 and res["start_s"] == 0.5 and res["end_s"] == 1.5
    rms = [c["rms"] for c in res["channels"]]
    # both sum float64 squares of the same float32 values; only the order differs
    np.testing.assert_allclose(rms, np.sqrt(np.mean(part**2, axis=1)), rtol=1e-12)
    assert [c["peak"] for c in res["channels"]] == np.abs(part).max(axis=1).tolist()
    rc, out, _ = run(capsys, "replay", recorded, "--blocks", "--block-size", "4096")
    assert rc == 0 and len([ln for ln in out.splitlines() if " t=" in ln]) == 4


@pytest.mark.parametrize("suffix", ["csv", "parquet", "npz"])
def test_export_round_trips(
    recorded: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], suffix: str
) -> None:
    out_path = tmp_path / f"part.{suffix}"
    rc, _, err = run(capsys, "export", recorded, "-o", out_path, "--start", "0.25", "--end", "1")
    assert rc == 0, err
    _, data = collect(ReplaySource(recorded))
    expected = data[:, 2048:8192]
    names = ["pinion_x", "pinion_y", "gear_x", "gear_y"]
    if suffix == "npz":
        z = np.load(out_path)
        assert z["data"].shape == (4, 6144) and z["fs_hz"] == 8192.0
        assert z["channel_names"].tolist() == names and int(z["first_sample"]) == 2048
        got = z["data"]
    else:
        df = pd.read_csv(out_path) if suffix == "csv" else pd.read_parquet(out_path)
        assert list(df.columns) == ["time_s", *names]
        # time to 1 ns in the CSV, exact (float64 of k/8192) in Parquet
        np.testing.assert_allclose(df["time_s"], (2048 + np.arange(6144)) / 8192, atol=1e-9)
        got = df[names].to_numpy().T.astype(np.float32)  # CSV: 9 digits, exact for float32
    assert np.array_equal(got.view(np.uint32), expected.view(np.uint32))
    # and back: the export imports as a recording with the same samples
    if suffix in ("csv", "npz"):
        back = tmp_path / f"back_{suffix}.mcap"
        rc, _, err = run(capsys, "import", out_path, "-o", back)
        assert rc == 0, err
        src = ReplaySource(back)
        _, again = collect(src)
        assert src.stream.fs_hz == 8192.0 and src.stream.channel_names == tuple(names)
        assert np.array_equal(again.view(np.uint32), expected.view(np.uint32))


def test_export_refuses_npz_over_a_gap(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from acquisition import ChannelInfo, RunMetadata, StreamDescription, make_block
    from acquisition.recording import Recorder

    st = StreamDescription(8192.0, (ChannelInfo("a"),))
    path = tmp_path / "gap.mcap"
    with Recorder(path, st, RunMetadata()) as rec:
        for seq in (0, 2):
            rec.write(make_block(st, np.ones((1, 1024), np.float32), seq * 1024, seq))
    rc, _, err = run(capsys, "export", path, "-o", tmp_path / "g.npz")
    assert "gap(s) in the range" in one_line_error(rc, err, "export")
    assert not (tmp_path / "g.npz").exists()
    rc, _, err = run(capsys, "export", path, "-o", tmp_path / "g.npz", "--end", "0.1")
    assert rc == 0, err  # the first block alone has no gap
    rc, _, _ = run(capsys, "export", path, "-o", tmp_path / "g.csv")
    assert rc == 0
    t = pd.read_csv(tmp_path / "g.csv")["time_s"].to_numpy()
    assert t[1024] - t[1023] == pytest.approx(1025 / 8192, abs=1e-9)  # the gap shows


# --- damaged and foreign files -----------------------------------------------------------------


def wrong_schema(path: Path) -> Path:
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        sid = w.register_schema("pose", "jsonschema", b"{}")
        cid = w.register_channel("/pose", "json", sid)
        w.add_message(cid, log_time=1, publish_time=1, data=b'{"x": 1}')
        w.finish()
    return path


@pytest.mark.parametrize(
    ("kind", "message"),
    [
        ("empty", "is empty (0 bytes)"),
        ("text", "is not an MCAP file"),
        ("wrong_schema", "is an MCAP file but not a gearbench recording"),
        ("truncated", "is truncated (no footer: the recorder did not finish); "),
        ("header_only", "is truncated before"),
        ("missing", "no such recording"),
        ("directory", "is a directory"),
        ("summary_flip", "the summary section is damaged (CRC mismatch)"),
    ],
)
@pytest.mark.parametrize("command", ["info", "replay", "export"])
def test_damaged_files_are_one_line_errors(
    recorded: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    kind: str,
    message: str,
    command: str,
) -> None:
    raw = recorded.read_bytes()
    path = tmp_path / f"{kind}.mcap"
    if kind == "empty":
        path.write_bytes(b"")
    elif kind == "text":
        path.write_text("time_s,a\n0,1\n")
    elif kind == "wrong_schema":
        wrong_schema(path)
    elif kind == "truncated":
        path.write_bytes(raw[: len(raw) // 2])
    elif kind == "header_only":
        path.write_bytes(raw[:40])
    elif kind == "directory":
        path.mkdir()
    elif kind == "summary_flip":
        b = bytearray(raw)
        b[len(raw) - 200] ^= 0x10  # inside the summary section (before the 37-byte footer)
        path.write_bytes(bytes(b))
    args = [command, path] + (["-o", tmp_path / "x.csv"] if command == "export" else [])
    rc, _, err = run(capsys, *args)
    assert message in one_line_error(rc, err, command)


def test_recover_rebuilds_damaged_files(
    recorded: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    raw = bytearray(recorded.read_bytes())
    _, data = collect(ReplaySource(recorded))
    # flip one byte inside the second chunk's compressed data: its CRC fails
    from acquisition.replay import open_recording

    rec = open_recording(recorded)
    assert rec.summary is not None
    chunks = sorted(rec.summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    second = chunks[1]
    raw[second.chunk_start_offset + second.chunk_length // 2] ^= 0x01
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(raw))
    rc, _, err = run(capsys, "replay", bad)
    assert "damaged chunk" in one_line_error(rc, err, "replay")
    rc, out, err = run(capsys, "recover", bad, tmp_path / "fixed.mcap", "--json")
    assert rc == 0, err
    rep = json.loads(out)
    assert rep["chunks_skipped"] == 1 and rep["n_gaps"] == 1
    src = ReplaySource(tmp_path / "fixed.mcap")
    _, got = collect(src)
    # the lost chunk held 4 blocks: the rest is bit-identical and the gap is reported
    assert len(src.gaps) == 1 and src.gaps[0].n_blocks == 4
    keep = np.concatenate(
        [
            data[:, : src.gaps[0].start_sample],
            data[:, src.gaps[0].start_sample + src.gaps[0].n_samples :],
        ],
        axis=1,
    )
    assert np.array_equal(got.view(np.uint32), keep.view(np.uint32))
    rc, _, err = run(capsys, "recover", bad, tmp_path / "fixed.mcap")
    assert "exists" in one_line_error(rc, err, "recover")
    rc, _, err = run(capsys, "recover", tmp_path / "nope.mcap", tmp_path / "y.mcap")
    assert "no such recording" in one_line_error(rc, err, "recover")


def test_random_bit_flips_never_crash(
    recorded: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    raw = recorded.read_bytes()
    rng = np.random.default_rng(2026)
    path = tmp_path / "flip.mcap"
    outcomes = []
    for _ in range(60):
        b = bytearray(raw)
        for pos in rng.integers(0, len(raw), 3):
            b[pos] ^= 1 << int(rng.integers(0, 8))
        path.write_bytes(bytes(b))
        for command in ("info", "replay"):
            rc, _, err = run(capsys, command, path)
            assert rc in (0, 2), err  # 1 would be an internal error (an unhandled exception)
            if rc == 2:
                one_line_error(rc, err, command)
            outcomes.append(rc)
    # most flips land in compressed sample data, which the chunk CRC catches on replay
    assert outcomes.count(2) > len(outcomes) // 3


def test_damaged_file_in_a_subprocess_does_not_hang(tmp_path: Path, recorded: Path) -> None:
    raw = bytearray(recorded.read_bytes())
    raw[len(raw) // 3] ^= 0xFF
    path = tmp_path / "bad.mcap"
    path.write_bytes(bytes(raw[: len(raw) * 2 // 3]))
    r = subprocess.run(
        [sys.executable, "-m", "gearbench", "replay", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=ROOT,
    )
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.stderr


def test_record_view_gets_every_block(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import gearbench.viz.live as live

    seen: dict[str, object] = {"blocks": []}

    class FakeView:
        def __init__(self, stream: object, metadata: object) -> None:
            seen["stream"] = stream

        def submit(self, block: object) -> None:
            seen["blocks"].append(block)  # type: ignore[attr-defined]

        def close(self) -> None:
            seen["closed"] = True

    monkeypatch.setattr(live, "LiveView", FakeView)
    path = tmp_path / "v.mcap"
    rc, _, err = run(capsys, "record", "--duration", "0.5", "--view", "-o", path)
    assert rc == 0, err
    _, data = collect(ReplaySource(path))
    shown = np.concatenate([b.data for b in seen["blocks"]], axis=1)  # type: ignore[attr-defined]
    assert seen["closed"] is True and np.array_equal(shown, data)


def test_rerun_mcap_tools_accept_recordings_and_recoveries(
    recorded: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # an independent reader: the Rust MCAP reader bundled with rerun-sdk ("rerun mcap check")
    rerun_cli = pytest.importorskip("rerun_cli")
    exe = Path(rerun_cli.__file__).parent / "rerun"

    def check(path: Path) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [str(exe), "mcap", "check", str(path)], capture_output=True, text=True, timeout=60
        )

    r = check(recorded)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "ok" in r.stdout and "/bench/accel" in r.stdout and "/bench/summary" in r.stdout
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(recorded.read_bytes()[:150_000])
    assert check(cut).returncode != 0  # a torn file has no summary
    rc, _, err = run(capsys, "recover", cut, tmp_path / "fixed.mcap")
    assert rc == 0, err
    assert check(tmp_path / "fixed.mcap").returncode == 0


# --- outputs: refused before any work, never a partial file, never an input destroyed ---------


def test_outputs_that_would_lose_data_are_refused(
    recorded: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rec = tmp_path / "rec.mcap"
    rec.write_bytes(recorded.read_bytes())
    before = rec.read_bytes()
    folder = tmp_path / "folder.csv"
    folder.mkdir()
    fifo = tmp_path / "fifo.csv"  # like /dev/null: renaming over it would replace the node
    os.mkfifo(fifo)
    cases = [
        (("export", rec, "-o", fifo, "--force"), "is not a regular file"),
        (("import", folder, "-o", fifo, "--force"), "is not a regular file"),
        (("recover", rec, fifo, "--force"), "is not a regular file"),
        (("export", rec, "-o", rec, "--format", "csv", "--force"), "is the input file"),
        (("recover", rec, rec, "--force"), "is the input file"),
        (("export", rec, "-o", folder, "--force"), "is a directory"),
        (("recover", rec, folder, "--force"), "is a directory"),
        (("record", "--duration", "0.25", "-o", folder, "--force"), "it is a directory"),
        (("export", rec, "-o", tmp_path / "x.csv", "--format", "parquet"), "contradicts"),
        (("export", rec, "-o", tmp_path / "x.mcap"), "export format must be one of csv"),
        (("import", folder, "-o", tmp_path / "i.mcap"), "is a directory, not a csv file"),
    ]
    for args, message in cases:
        rc, _, err = run(capsys, *args)
        assert message in one_line_error(rc, err, str(args[0])), args
    assert rec.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo.csv", "folder.csv", "rec.mcap"]
    assert stat.S_ISFIFO(fifo.stat().st_mode)


def test_a_failed_import_leaves_no_partial_output_and_keeps_the_old_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    good, bad = tmp_path / "good.csv", tmp_path / "bad.csv"
    t = np.arange(70_000) / 1000.0
    pd.DataFrame({"time_s": t, "a": np.sin(t)}).to_csv(good, index=False)
    values = np.sin(t)
    # after the first 65536-sample read: 64 blocks are already recorded when the import fails
    values[68_000] = np.nan
    pd.DataFrame({"time_s": t, "a": values}).to_csv(bad, index=False)
    out = tmp_path / "out.mcap"
    rc, _, err = run(capsys, "import", bad, "-o", out)
    assert "sample 68000 is not a finite number" in one_line_error(rc, err, "import")
    assert not out.exists()
    rc, _, err = run(capsys, "import", good, "-o", out)
    assert rc == 0, err
    kept = out.read_bytes()
    rc, _, err = run(capsys, "import", bad, "-o", out, "--force")
    assert "not a finite number" in one_line_error(rc, err, "import")
    assert out.read_bytes() == kept  # --force replaces only with a complete import
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv", "good.csv", "out.mcap"]
    torn = tmp_path / "torn.wav"
    torn.write_bytes(b"RIFF\x00\x00")
    rc, _, err = run(capsys, "import", torn, "-o", tmp_path / "w.mcap")
    assert "is not a readable WAV file" in one_line_error(rc, err, "import")
