"""Export a recording (or a time range of it) to CSV, Parquet or NumPy ``.npz``.

All three are written block by block from :class:`~acquisition.replay.ReplaySource`, so memory
stays bounded for hour-long recordings.

- ``.csv``: header ``time_s,<channel>,...``; time in s from the first sample of the stream
  (printed to 1 ns), samples in m/s^2 with 9 significant digits (float32 values read back
  exactly).
- ``.parquet``: columns ``time_s`` (float64) and one float32 column per channel (m/s^2), row
  groups of ~1 s .. 8 s; the schema metadata holds ``fs_hz``, ``start_time_ns``, the channel
  descriptions (JSON) and the source path.
- ``.npz``: ``data`` (n_channels, n_samples) float32 m/s^2, ``fs_hz``, ``channel_names``,
  ``start_time_ns`` (of the first exported sample), ``first_sample``, ``units``. A gap cannot
  be represented in a plain array: a range with gaps is refused (use CSV or Parquet, whose time
  column shows the gap). ``data`` is stored in Fortran order (that is how it can be streamed);
  ``np.load`` returns it with the right shape.

Output goes to a temporary file beside the target, renamed when complete.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from acquisition.contracts import Block, StreamDescription
from acquisition.errors import RecordingFormatError
from acquisition.files import StrPath, check_output, file_format, replacing
from acquisition.replay import ReplaySource, inspect

FORMATS: tuple[str, ...] = ("csv", "parquet", "npz")
_PARQUET_ROWS = 65536  # rows per Parquet row group (8 s at 8192 Hz)


@dataclass(frozen=True)
class ExportSummary:
    """What :func:`export` wrote."""

    path: Path
    format: str
    n_samples: int
    channel_names: tuple[str, ...]
    start_s: float | None
    end_s: float | None
    n_gaps: int
    size_bytes: int

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": str(self.path),
            "format": self.format,
            "n_samples": self.n_samples,
            "channel_names": list(self.channel_names),
            "start_s": self.start_s,
            "end_s": self.end_s,
            "n_gaps": self.n_gaps,
            "size_bytes": self.size_bytes,
        }


def format_of(path: StrPath, fmt: str | None = None) -> str:
    """The export format: ``fmt`` or the suffix of ``path``."""
    return file_format(path, fmt, FORMATS, "export")


def export(
    recording: StrPath,
    output: StrPath,
    *,
    start_s: float | None = None,
    end_s: float | None = None,
    fmt: str | None = None,
    overwrite: bool = False,
) -> ExportSummary:
    """Write the samples of ``recording`` in ``[start_s, end_s)`` to ``output``.

    Raises
    ------
    ConfigurationError
        Unknown format or bad range.
    RecordingFormatError
        The recording is damaged, or has gaps in the range and the format is ``npz``.
    RecordingIOError
        ``output`` exists (without ``overwrite``), is a directory or the recording itself, or
        cannot be written.
    """
    kind = format_of(output, fmt)
    out = check_output(output, overwrite=overwrite, inputs=(recording,))
    src = ReplaySource(recording, start_s=start_s, end_s=end_s)
    stream = src.stream
    with replacing(out, "exporting") as tmp, open(tmp, "wb") as fh:
        if kind == "csv":
            n, first, last = _csv(src, fh)
        elif kind == "parquet":
            n, first, last = _parquet(src, fh, recording)
        else:
            n, first, last = _npz(src, fh, recording)
    return ExportSummary(
        path=out,
        format=kind,
        n_samples=n,
        channel_names=stream.channel_names,
        start_s=None if first is None else first / stream.fs_hz,
        end_s=None if last is None else last / stream.fs_hz,
        n_gaps=len(src.gaps),
        size_bytes=out.stat().st_size,
    )


def _times(stream: StreamDescription, block: Block) -> NDArray[np.float64]:
    return (block.first_sample + np.arange(block.n_samples)) / stream.fs_hz


def _blocks(src: ReplaySource) -> Iterator[Block]:
    with src:
        yield from src.blocks()


def _csv(src: ReplaySource, fh: IO[bytes]) -> tuple[int, int | None, int | None]:
    stream = src.stream
    fh.write((",".join(("time_s", *stream.channel_names)) + "\n").encode())
    fmt = ["%.9f"] + ["%.9g"] * stream.n_channels
    n, first, last = 0, None, None
    for b in _blocks(src):
        table = np.column_stack((_times(stream, b), b.data.T.astype(np.float64)))
        np.savetxt(fh, table, fmt=fmt, delimiter=",")
        n += b.n_samples
        first = b.first_sample if first is None else first
        last = b.end_sample
    return n, first, last


def _parquet(
    src: ReplaySource, fh: IO[bytes], recording: StrPath
) -> tuple[int, int | None, int | None]:
    import pyarrow as pa
    import pyarrow.parquet as pq

    from models.serde import to_dict

    stream = src.stream
    schema = pa.schema(
        [pa.field("time_s", pa.float64())]
        + [pa.field(c, pa.float32()) for c in stream.channel_names],
        metadata={
            "fs_hz": repr(stream.fs_hz),
            "start_time_ns": str(stream.start_time_ns),
            "unit": "m/s^2",
            "channels": json.dumps([to_dict(c) for c in stream.channels]),
            "source": str(recording),
        },
    )
    n, first, last = 0, None, None
    pending: list[Block] = []
    pending_rows = 0
    with pq.ParquetWriter(fh, schema) as writer:

        def flush() -> None:
            t = np.concatenate([_times(stream, b) for b in pending])
            data = np.concatenate([b.data for b in pending], axis=1)
            writer.write_table(pa.Table.from_arrays([t, *data], schema=schema))

        for b in _blocks(src):
            pending.append(b)
            pending_rows += b.n_samples
            n += b.n_samples
            first = b.first_sample if first is None else first
            last = b.end_sample
            if pending_rows >= _PARQUET_ROWS:
                flush()
                pending, pending_rows = [], 0
        if pending:
            flush()
    return n, first, last


def _npz(
    src: ReplaySource, fh: IO[bytes], recording: StrPath
) -> tuple[int, int | None, int | None]:
    stream = src.stream
    info = inspect(recording)
    start, end = src.sample_range
    lo = max(start, info.first_sample)
    hi = info.end_sample if end is None else min(end, info.end_sample)
    gaps = [g for g in info.gaps if g.start_sample < hi and g.start_sample + g.n_samples > lo]
    if gaps or info.out_of_order:
        where = f"{gaps[0].describe(stream.fs_hz)}" if gaps else "out-of-order blocks"
        raise RecordingFormatError(
            f"{recording} has {len(gaps) or len(info.out_of_order)} gap(s) in the range "
            f"({where}); .npz holds one contiguous array: export to .csv or .parquet (their "
            f"time column shows the gap) or choose a range without gaps"
        )
    n_total = max(hi - lo, 0)
    n, first, last = 0, None, None
    with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_STORED) as zf:
        with zf.open("data.npy", "w", force_zip64=True) as fp:
            np.lib.format.write_array_header_2_0(
                fp, {"descr": "<f4", "fortran_order": True, "shape": (stream.n_channels, n_total)}
            )
            for b in _blocks(src):
                fp.write(np.ascontiguousarray(b.data.T).tobytes())
                n += b.n_samples
                first = b.first_sample if first is None else first
                last = b.end_sample
        if n != n_total:
            raise RecordingFormatError(
                f"{recording}: read {n} samples in the range, the index promised {n_total}"
            )
        extras: dict[str, Any] = {
            "fs_hz": np.float64(stream.fs_hz),
            "channel_names": np.array(stream.channel_names),
            "units": np.array([c.unit for c in stream.channels]),
            "first_sample": np.int64(lo),
            "start_time_ns": np.int64(stream.sample_time_ns(lo)),
        }
        for key, value in extras.items():
            with zf.open(f"{key}.npy", "w") as fp:
                np.lib.format.write_array(fp, np.asarray(value), allow_pickle=False)
    return n, first, last
