"""Import what other benches produce (NI TDMS, CSV, WAV, NumPy) as gearbench recordings.

Each reader turns a file into an :class:`ImportedTable` (sample rate, channel names and units,
start time and any run properties the file carries, plus a function reading samples
``[start, stop)``); :func:`import_file` converts the samples to SI (m/s^2), describes the
stream and run, and records it with :func:`acquisition.recording.record`, so the result is a
normal recording. What the file says is used unless an option overrides it; what neither says
is an error (no guessed sample rate).

Per format
    ``.tdms`` (npTDMS, streamed): the channels of one group (``group``, default the only or
    first group with data). ``wf_increment`` gives fs, ``wf_start_time`` the start,
    ``unit_string`` the unit. File, group or channel properties named like the run fields
    (``speed_rpm``, ``load_torque_nm``, ``teeth_pinion``, ``teeth_gear``, ``module_m``,
    ``fault``, ``operator_note``, ``sensitivity_mv_per_g``) fill the run metadata.
    ``.csv`` (pandas): a header row; a column ``time_s``, ``time`` or ``t`` (s) gives fs (it
    must be uniform); ``name [unit]`` headers give units. ``gearbench export`` CSVs re-import.
    ``.wav`` (scipy, memory-mapped): fs and channel count from the header; integer PCM is
    scaled to [-1, 1) (full scale = 1, then ``scale``), float WAV is taken as is.
    ``.npy`` (memory-mapped): an array (n_channels, n_samples), or 1-D for one channel.
    ``.npz``: ``data`` with ``fs_hz``, ``channel_names``, ``units``, ``start_time_ns`` (what
    ``gearbench export`` writes), or a single array.

Units accepted for the raw values: ``m/s^2`` (also ``m/s2``), ``mm/s^2``, ``g``; and ``V`` or
``mV`` with ``sensitivity_mv_per_g`` (a = V / (S * 1e-3) * g0). Multiplying by ``scale`` comes
first.
"""

from __future__ import annotations

import dataclasses
import math
import re
import struct
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from acquisition.contracts import (
    STANDARD_GRAVITY,
    Block,
    ChannelInfo,
    DeviceInfo,
    Direction,
    RunMetadata,
    StreamDescription,
    make_block,
)
from acquisition.errors import ConfigurationError, RecordingFormatError, RecordingIOError
from acquisition.files import StrPath, check_output, file_format, replacing
from acquisition.recording import RecordingSummary, record, software_version
from acquisition.source import SourceBase
from models.geometry import GearPair, OperatingPoint

IMPORT_FORMATS: tuple[str, ...] = ("tdms", "csv", "wav", "npy", "npz")
UNITS: tuple[str, ...] = ("m/s^2", "mm/s^2", "g", "V", "mV")
_UNIT_ALIASES = {"m/s2": "m/s^2", "m/s²": "m/s^2", "mm/s2": "mm/s^2", "mm/s²": "mm/s^2"}
_TIME_COLUMNS = ("time_s", "time", "t")
_PROPERTY_KEYS = (
    "speed_rpm",
    "load_torque_nm",
    "teeth_pinion",
    "teeth_gear",
    "module_m",
    "fault",
    "operator_note",
    "sensitivity_mv_per_g",
)

Reader = Callable[[int, int], NDArray[np.floating]]


@dataclass(frozen=True)
class ImportedTable:
    """A file's samples as the reader sees them (raw values, file units)."""

    n_samples: int
    names: tuple[str, ...]
    read: Reader = field(repr=False)  # (start, stop) -> (n_channels, stop - start)
    fs_hz: float | None = None
    units: tuple[str | None, ...] = ()
    start_time_ns: int | None = None
    properties: Mapping[str, Any] = field(default_factory=dict)


def format_of(path: StrPath, fmt: str | None = None) -> str:
    """The import format: ``fmt`` or the suffix of ``path``."""
    return file_format(path, fmt, IMPORT_FORMATS, "import")


def _unit_factor(unit: str, sensitivity_mv_per_g: float | None, channel: str) -> float:
    """Multiplier from ``unit`` to m/s^2."""
    u = _UNIT_ALIASES.get(unit.strip(), unit.strip())
    if u == "m/s^2":
        return 1.0
    if u == "mm/s^2":
        return 1e-3
    if u == "g":
        return STANDARD_GRAVITY
    if u in ("V", "mV"):
        if sensitivity_mv_per_g is None:
            raise ConfigurationError(
                f"channel {channel} is in {u}: give the sensor sensitivity (mV/g) to convert it "
                "to m/s^2 (--sensitivity)"
            )
        volts = 1.0 if u == "V" else 1e-3
        return volts / (sensitivity_mv_per_g * 1e-3) * STANDARD_GRAVITY
    raise ConfigurationError(
        f"unit of channel {channel} must be one of {', '.join(UNITS)}, got {unit!r}"
    )


# --- readers ------------------------------------------------------------------------------------


def read_tdms(path: Path, *, group: str | None = None) -> ImportedTable:
    """The channels of one TDMS group (streamed with ``TdmsFile.open``)."""
    from nptdms import TdmsFile

    try:
        tdms = TdmsFile.open(path, raw_timestamps=True)
    except (ValueError, KeyError, OSError, EOFError) as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        raise RecordingFormatError(f"{path} is not a readable TDMS file: {exc}") from None
    groups = [g for g in tdms.groups() if g.channels()]
    if not groups:
        tdms.close()
        raise RecordingFormatError(f"{path} holds no TDMS channel with data")
    if group is None:
        chosen = groups[0]
    else:
        match = [g for g in groups if g.name == group]
        if not match:
            tdms.close()
            raise ConfigurationError(
                f"TDMS group must be one of {', '.join(g.name for g in groups)}, got {group!r}"
            )
        chosen = match[0]
    channels = chosen.channels()
    lengths = {len(c) for c in channels}
    if len(lengths) != 1:
        tdms.close()
        raise RecordingFormatError(
            f"{path}: channels of group {chosen.name!r} have different lengths {sorted(lengths)}"
        )
    bad = [c.name for c in channels if not _numeric_dtype(c.dtype)]
    if bad:
        tdms.close()
        raise RecordingFormatError(
            f"{path}: channel(s) {', '.join(bad)} of group {chosen.name!r} are not numeric "
            f"({', '.join(str(c.dtype) for c in channels if c.name in bad)}); a recording "
            "holds numbers only"
        )
    props: dict[str, Any] = {}
    for obj in (tdms, chosen, *channels):
        props.update({k: v for k, v in obj.properties.items() if k in _PROPERTY_KEYS})
    first = channels[0].properties
    fs = 1.0 / float(first["wf_increment"]) if "wf_increment" in first else None
    start = _tdms_time_ns(first["wf_start_time"]) if "wf_start_time" in first else None

    def read(lo: int, hi: int) -> NDArray[np.floating]:
        return np.stack([np.asarray(c[lo:hi], dtype=np.float64) for c in channels])

    return ImportedTable(
        n_samples=lengths.pop(),
        names=tuple(c.name for c in channels),
        read=read,
        fs_hz=fs,
        units=tuple(c.properties.get("unit_string") for c in channels),
        start_time_ns=start,
        properties=props,
    )


def _numeric_dtype(dtype: Any) -> bool:
    """Whether ``dtype`` is a real or integer numpy dtype (not bool, complex, text, time)."""
    try:
        dt = np.dtype(dtype)
    except TypeError:
        return False
    return bool(np.issubdtype(dt, np.integer) or np.issubdtype(dt, np.floating))


_TDMS_EPOCH_S = 2_082_844_800  # 1904-01-01 (LabVIEW epoch) to 1970-01-01, in s


def _tdms_time_ns(value: Any) -> int:
    """ns since 1970 of a TDMS timestamp (raw seconds + 2^-64 fractions, rounded to 1 ns)."""
    if hasattr(value, "second_fractions"):
        frac_ns = (int(value.second_fractions) * 10**9 + 2**63) >> 64
        return (int(value.seconds) - _TDMS_EPOCH_S) * 10**9 + frac_ns
    return int(np.datetime64(value, "ns").astype(np.int64))


_HEADER_UNIT = re.compile(r"^\s*(?P<name>[^\[\]]+?)\s*\[(?P<unit>[^\]]+)\]\s*$")


def read_csv(path: Path, *, time_column: str | None = None) -> ImportedTable:
    """A CSV with a header row (loaded with pandas)."""
    import pandas as pd

    try:
        df = pd.read_csv(path)
    except (ValueError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        raise RecordingFormatError(f"{path} is not a readable CSV file: {exc}") from None
    names, units = [], []
    for col in df.columns:
        m = _HEADER_UNIT.match(str(col))
        names.append(m["name"] if m else str(col).strip())
        units.append(m["unit"] if m else None)
    tcol = time_column
    if tcol is None:
        tcol = next((n for n in names if n.lower() in _TIME_COLUMNS), None)
    elif tcol not in names:
        raise ConfigurationError(f"time column must be one of {', '.join(names)}, got {tcol!r}")
    # pandas >= 3 reads text as StringDtype, which numpy cannot interpret: ask pandas
    numeric = [
        pd.api.types.is_numeric_dtype(dt) and not pd.api.types.is_bool_dtype(dt) for dt in df.dtypes
    ]
    bad = [names[i] for i in range(len(names)) if not numeric[i]]
    if bad:
        first = df.iloc[:, names.index(bad[0])]
        sample = next((v for v in first if not _is_number(v)), first.iloc[0])
        raise RecordingFormatError(
            f"{path}: column(s) {', '.join(bad)} are not numeric (column {bad[0]} holds "
            f"{str(sample)[:40]!r}); every column must hold numbers only"
        )
    fs = None
    if tcol is not None:
        t = df.iloc[:, names.index(tcol)].to_numpy(dtype=np.float64)
        if not np.all(np.isfinite(t)):
            row = int(np.argwhere(~np.isfinite(t))[0][0])
            raise RecordingFormatError(
                f"{path}: time column {tcol}, row {row}: not a finite number"
            )
        fs = _rate_from_times(t, path)
        keep = [i for i, n in enumerate(names) if n != tcol]
    else:
        keep = list(range(len(names)))
    data = df.iloc[:, keep]
    values = np.ascontiguousarray(data.to_numpy(dtype=np.float64).T)
    return ImportedTable(
        n_samples=values.shape[1],
        names=tuple(names[i] for i in keep),
        read=lambda lo, hi: values[:, lo:hi],
        fs_hz=fs,
        units=tuple(units[i] for i in keep),
    )


def _is_number(value: Any) -> bool:
    try:
        float(value)
    except (TypeError, ValueError):
        return False
    return True


def _rate_from_times(t: NDArray[np.float64], path: Path) -> float:
    if t.size < 2:
        raise RecordingFormatError(f"{path}: the time column needs at least 2 rows")
    dt = np.diff(t)
    step = (t[-1] - t[0]) / (t.size - 1)
    if not step > 0 or np.max(np.abs(dt - step)) > 1e-6 * step + 2e-9:
        raise RecordingFormatError(
            f"{path}: the time column is not uniformly sampled (steps from {dt.min():.9g} to "
            f"{dt.max():.9g} s); gaps cannot be imported"
        )
    fs = 1.0 / step
    nearest = round(fs)
    return float(nearest) if abs(fs - nearest) < 1e-6 * fs else fs


def read_wav(path: Path) -> ImportedTable:
    """A WAV file (scipy, memory-mapped); integer PCM scaled to [-1, 1)."""
    from scipy.io import wavfile

    try:
        fs, arr = wavfile.read(path, mmap=True)
    except (ValueError, EOFError, struct.error) as exc:
        raise RecordingFormatError(f"{path} is not a readable WAV file: {exc}") from None
    arr2 = arr[:, None] if arr.ndim == 1 else arr
    if np.issubdtype(arr2.dtype, np.integer):
        info = np.iinfo(arr2.dtype)
        full = float(-int(info.min)) if info.min < 0 else float(info.max + 1) / 2
        offset = 0.0 if info.min < 0 else full  # 8-bit WAV is unsigned
    else:
        full, offset = 1.0, 0.0

    def read(lo: int, hi: int) -> NDArray[np.floating]:
        return (np.asarray(arr2[lo:hi], dtype=np.float64).T - offset) / full

    n_ch = arr2.shape[1]
    return ImportedTable(
        n_samples=arr2.shape[0],
        names=tuple(f"ch{i}" for i in range(n_ch)),
        read=read,
        fs_hz=float(fs),
    )


def read_numpy(path: Path) -> ImportedTable:
    """``.npy`` (memory-mapped) or ``.npz`` (as written by ``gearbench export``)."""
    try:
        loaded = np.load(path, mmap_mode="r", allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        raise RecordingFormatError(f"{path} is not a readable NumPy file: {exc}") from None
    fs = start = None
    names: tuple[str, ...] | None = None
    units: tuple[str | None, ...] = ()
    if isinstance(loaded, np.lib.npyio.NpzFile):
        with loaded:
            keys = loaded.files
            if "data" in keys:
                arr = loaded["data"]
            elif len(keys) == 1:
                arr = loaded[keys[0]]
            else:
                raise RecordingFormatError(
                    f"{path} holds arrays {', '.join(keys)}; the samples must be 'data' (or "
                    "the only array)"
                )
            if "fs_hz" in keys:
                try:
                    fs = float(loaded["fs_hz"])
                except (TypeError, ValueError):
                    raise RecordingFormatError(
                        f"{path}: fs_hz must be a number, got {loaded['fs_hz']!r}"
                    ) from None
            if "channel_names" in keys:
                names = tuple(str(n) for n in loaded["channel_names"])
            if "units" in keys:
                units = tuple(str(u) for u in loaded["units"])
            if "start_time_ns" in keys:
                try:
                    start = int(loaded["start_time_ns"])
                except (TypeError, ValueError):
                    raise RecordingFormatError(
                        f"{path}: start_time_ns must be an integer, got {loaded['start_time_ns']!r}"
                    ) from None
    else:
        arr = loaded
    arr2 = arr[None, :] if arr.ndim == 1 else arr
    if arr2.ndim != 2 or not _numeric_dtype(arr2.dtype):
        raise RecordingFormatError(
            f"{path}: samples must be a numeric array of shape (n_channels, n_samples), got "
            f"{arr.dtype} {arr.shape}"
        )
    if names is None:
        names = tuple(f"ch{i}" for i in range(arr2.shape[0]))
    return ImportedTable(
        n_samples=arr2.shape[1],
        names=names,
        read=lambda lo, hi: np.asarray(arr2[:, lo:hi], dtype=np.float64),
        fs_hz=fs,
        units=units,
        start_time_ns=start,
    )


def read_table(path: StrPath, fmt: str | None = None, **options: Any) -> ImportedTable:
    """Read ``path`` with the reader of its format (options: ``group``, ``time_column``)."""
    p = Path(path)
    kind = format_of(p, fmt)
    if p.is_dir():
        raise RecordingIOError(f"{p} is a directory, not a {kind} file")
    if not p.is_file():
        raise FileNotFoundError(2, "No such file or directory", str(p))
    allowed = {"tdms": ("group",), "csv": ("time_column",)}.get(kind, ())
    extra = [k for k, v in options.items() if v is not None and k not in allowed]
    if extra:
        raise ConfigurationError(
            f"option(s) {', '.join(extra)} do not apply to {kind} files"
            + (f" (they take {', '.join(allowed)})" if allowed else "")
        )
    given = {k: v for k, v in options.items() if v is not None}
    if kind == "tdms":
        return read_tdms(p, **given)
    if kind == "csv":
        return read_csv(p, **given)
    if kind == "wav":
        return read_wav(p)
    return read_numpy(p)


# --- the import ---------------------------------------------------------------------------------


class TableSource(SourceBase):
    """A :class:`~acquisition.source.Source` over an :class:`ImportedTable` (SI conversion)."""

    def __init__(
        self,
        table: ImportedTable,
        stream: StreamDescription,
        metadata: RunMetadata,
        factors: NDArray[np.float64],
        columns: Sequence[int],
        *,
        block_size: int = 1024,
        origin: str = "",
    ) -> None:
        self._origin = origin
        self._table = table
        self._stream = stream
        self._metadata = metadata
        self._factors = factors[:, None]
        self._columns = list(columns)
        self._block_size = block_size

    def blocks(self) -> Iterator[Block]:
        n = self._table.n_samples
        step = max(self._block_size, 64 * 1024 // self._block_size * self._block_size)
        seq = 0
        for lo in range(0, n, step):
            chunk = self._table.read(lo, min(lo + step, n))[self._columns] * self._factors
            if not np.all(np.isfinite(chunk)):
                row, col = (int(v) for v in np.argwhere(~np.isfinite(chunk))[0])
                raw = self._table.read(lo + col, lo + col + 1)[self._columns[row], 0]
                what = (
                    "NaN"
                    if np.isnan(raw)
                    else "inf"
                    if np.isinf(raw)
                    else "too large after the unit conversion"
                )
                where = f"{self._origin}: " if self._origin else ""
                raise RecordingFormatError(
                    f"{where}channel {self._stream.channels[row].name}, sample {lo + col} is not "
                    f"a finite number ({what}); nothing was written"
                )
            for a in range(0, chunk.shape[1], self._block_size):
                part = chunk[:, a : a + self._block_size]
                yield make_block(self._stream, part, lo + a, seq)
                seq += 1


def _direction(name: str) -> Direction:
    """x, y or z from a name ending in ``_x``/``_y``/``_z``; x otherwise."""
    tail = name.rsplit("_", 1)[-1].lower()
    return "y" if tail == "y" else "z" if tail == "z" else "x"


def import_file(
    path: StrPath,
    output: StrPath,
    *,
    fmt: str | None = None,
    fs_hz: float | None = None,
    select: Sequence[str] | None = None,
    names: Sequence[str] | None = None,
    unit: str | Sequence[str] | None = None,
    scale: float = 1.0,
    sensitivity_mv_per_g: float | None = None,
    speed_rpm: float | None = None,
    load_torque_nm: float | None = None,
    gear_pair: GearPair | None = None,
    fault: str | None = None,
    note: str | None = None,
    start_time_ns: int | None = None,
    group: str | None = None,
    time_column: str | None = None,
    block_size: int = 1024,
    overwrite: bool = False,
) -> RecordingSummary:
    """Import ``path`` as the gearbench recording ``output``.

    Parameters
    ----------
    fmt : str, optional
        One of :data:`IMPORT_FORMATS`; default from the suffix.
    fs_hz : float, optional
        Sample rate (Hz); required when the file does not give it, checked when it does.
    select : sequence of str, optional
        Channels to take, by their name in the file (at most 4); default all.
    names : sequence of str, optional
        New names for the taken channels (same length).
    unit : str or sequence of str, optional
        Unit of the raw values (one for all or one per channel); default the file's, else
        m/s^2. See :data:`UNITS`.
    scale : float
        Multiplier applied to the raw values before the unit conversion.
    sensitivity_mv_per_g : float, optional
        Sensor sensitivity (mV/g): stored with the channels, needed for V / mV data.
    speed_rpm, load_torque_nm, gear_pair, fault, note
        Run metadata; default the file's properties, else the seed bench defaults and
        ``"unknown"`` fault. When neither ``speed_rpm`` nor the file gives the speed, the
        run is stored with ``operating_point_known=False`` (the default operating point is a
        placeholder).
    start_time_ns : int, optional
        Absolute time of the first sample (ns since epoch); default the file's, else 0.
    group, time_column
        TDMS group / CSV time column to use.
    block_size : int
        Samples per recorded block.
    """
    src_path = Path(path)
    kind = format_of(src_path, fmt)
    out = check_output(output, overwrite=overwrite, inputs=(src_path,))
    table = read_table(src_path, kind, group=group, time_column=time_column)
    if table.n_samples == 0:
        raise RecordingFormatError(f"{src_path} holds no samples")
    if not (math.isfinite(scale) and scale != 0):
        raise ConfigurationError(f"scale must be a finite non-zero number, got {scale!r}")
    if block_size <= 0:
        raise ConfigurationError(f"block_size must be > 0, got {block_size!r}")
    # channels
    if select is not None:
        missing = [s for s in select if s not in table.names]
        if missing:
            raise ConfigurationError(
                f"channel(s) {', '.join(missing)} not in {src_path.name}; it has "
                f"{', '.join(table.names)}"
            )
        columns = [table.names.index(s) for s in select]
    else:
        columns = list(range(len(table.names)))
    if not 1 <= len(columns) <= 4:
        raise ConfigurationError(
            f"a recording holds 1..4 channels, {src_path.name} has {len(columns)} "
            f"({', '.join(table.names[i] for i in columns)}); pick some with --channels"
        )
    new_names = list(names) if names is not None else [table.names[i] for i in columns]
    if len(new_names) != len(columns):
        raise ConfigurationError(
            f"names must give one name per channel ({len(columns)}), got {len(new_names)}"
        )
    # rate
    rate = fs_hz if fs_hz is not None else table.fs_hz
    if rate is None:
        raise ConfigurationError(f"{src_path.name} does not say its sample rate: give it (--fs HZ)")
    if (
        fs_hz is not None
        and table.fs_hz is not None
        and not math.isclose(fs_hz, table.fs_hz, rel_tol=1e-9)
    ):
        raise ConfigurationError(
            f"--fs {fs_hz:g} Hz contradicts the file's sample rate {table.fs_hz:g} Hz"
        )
    # units
    props = dict(table.properties)
    sens = sensitivity_mv_per_g
    if sens is None and "sensitivity_mv_per_g" in props:
        sens = float(props["sensitivity_mv_per_g"])
    if unit is None:
        units = [(table.units[i] if i < len(table.units) else None) or "m/s^2" for i in columns]
    elif isinstance(unit, str):
        units = [unit] * len(columns)
    else:
        units = list(unit)
        if len(units) != len(columns):
            raise ConfigurationError(
                f"unit must be one value or one per channel ({len(columns)}), got {len(units)}"
            )
    factors = np.array(
        [scale * _unit_factor(u, sens, n) for u, n in zip(units, new_names, strict=True)]
    )
    channels = tuple(ChannelInfo(name=n, direction=_direction(n), unit="m/s^2") for n in new_names)
    if sens is not None:
        channels = tuple(dataclasses.replace(c, sensitivity_mv_per_g=sens) for c in channels)
    start = start_time_ns if start_time_ns is not None else (table.start_time_ns or 0)
    stream = StreamDescription(
        fs_hz=float(rate),
        channels=channels,
        device=DeviceInfo(model=f"unknown (imported from {kind.upper()})", serial=""),
        start_time_ns=start,
    )
    # run
    base_pair = gear_pair or GearPair()
    if gear_pair is None and any(k in props for k in ("teeth_pinion", "teeth_gear", "module_m")):
        base_pair = dataclasses.replace(
            base_pair,
            teeth_pinion=int(props.get("teeth_pinion", base_pair.teeth_pinion)),
            teeth_gear=int(props.get("teeth_gear", base_pair.teeth_gear)),
            module_m=float(props.get("module_m", base_pair.module_m)),
        )
    op = OperatingPoint(
        speed_rpm=float(speed_rpm if speed_rpm is not None else props.get("speed_rpm", 800.0)),
        load_torque_nm=float(
            load_torque_nm if load_torque_nm is not None else props.get("load_torque_nm", 165.0)
        ),
    )
    metadata = RunMetadata(
        operating_point=op,
        # without a speed the stored operating point is the bench default, not a measurement
        operating_point_known=speed_rpm is not None or "speed_rpm" in props,
        gear_pair=base_pair,
        fault=fault or str(props.get("fault", "unknown")),
        seed=None,
        software_version=software_version(),
        run_id=f"import-{src_path.stem}",
        operator_note=note if note is not None else str(props.get("operator_note", "")),
        source=f"import:{kind}:{src_path.name}",
    )
    source = TableSource(
        table, stream, metadata, factors, columns, block_size=block_size, origin=str(src_path)
    )
    # written beside OUT and renamed when complete: a bad sample half-way, or a failed write,
    # leaves no partial OUT and keeps the file --force would have replaced
    with replacing(out, "importing") as tmp:
        try:
            summary = record(source, tmp, overwrite=True)
        except RecordingIOError as exc:  # it names the temporary file, which goes away
            what = str(exc).split("; ")[0]
            raise RecordingIOError(f"cannot write {out} ({what}); nothing was written") from None
    return dataclasses.replace(summary, path=out)
