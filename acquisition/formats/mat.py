"""MATLAB ``.mat``: read v5 (scipy.io) and v7.3 (HDF5, h5py); write v5, or v7.3 above 2 GB.

Read. The channels come from one variable (``variable``, or found as below):

- a numeric matrix: the longer dimension is time, the shorter the channels (MATLAB's
  ``data(:, k)`` convention, or rows when the matrix is wide); a row or column vector is one
  channel. A square matrix is ambiguous and refused.
- a 1x1 struct: its numeric vector fields of equal length are the channels (named by field),
  and its scalar fields give the rate (``fs``, ``Fs``, ``FS``, ``fs_hz``, ``SampFreq``,
  ``SampleRate``, ``sample_rate``, ``srate``; or ``dt`` = 1/fs).
- without ``variable``: ``data`` if present; else the only struct with channel fields; else
  the only matrix; else top-level vectors of equal length, one channel each.

The rate, ``channel_names``/``names``, ``units``/``unit``, ``start_time_ns`` and the sensor
fields (:data:`~acquisition.formats.CHANNEL_KEYS`: one value per channel, NaN or '' for
unknown) and run fields come from top-level variables or, for a struct, its fields. What the
file does not hold is unknown. Uncompressed numeric v5 variables and all v7.3 datasets are
read in slices (plain reads / HDF5 hyperslabs, bounded memory); a compressed v5 variable
(MATLAB's default ``save``) is decompressed whole by scipy. Duplicate variable names (some
vendor exporters write them) are a notice; the last one is used, as scipy does.

Write (``gearbench export -o x.mat``): ``data`` (n_samples x n_channels single, m/s^2),
``fs`` (Hz), ``channel_names`` and ``units`` (cell arrays in v5, char matrices in v7.3),
``start_time_ns`` (int64, 0 = unknown), ``first_sample``, the sensor fields and the known run
fields. ``data`` is written in place column by column, so memory stays bounded.
"""

from __future__ import annotations

import io
import struct
import warnings
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from acquisition.contracts import Block, StreamDescription
from acquisition.errors import ConfigurationError, RecordingFormatError
from acquisition.formats import (
    CHANNEL_KEYS,
    RUN_KEYS,
    FileArray,
    ImportedTable,
    clean_name,
    optional_import,
)

RATE_KEYS = ("fs", "Fs", "FS", "fs_hz", "SampFreq", "SampleRate", "sample_rate", "srate")
V73_LIMIT_BYTES = 2**31 - 2**20  # MATLAB's v5/v7 limit is 2 GB per variable
_NUMERIC_CLASSES = {6, 7, 8, 9, 10, 11, 12, 13, 14, 15}  # mxDOUBLE .. mxUINT64
_MI_DTYPES = {
    1: "i1",
    2: "u1",
    3: "i2",
    4: "u2",
    5: "i4",
    6: "u4",
    7: "f4",
    9: "f8",
    12: "i8",
    13: "u8",
}


class _Array:
    """A 2-D numeric variable in MATLAB orientation, sliced lazily."""

    def __init__(self, name: str, dims: tuple[int, int], get: Callable[[Any], Any]) -> None:
        self.name, self.dims, self._get = name, dims, get

    def __getitem__(self, key: Any) -> NDArray[np.floating]:
        return np.asarray(self._get(key))


def _is_v73(path: Path) -> bool:
    with open(path, "rb") as fh:
        head = fh.read(520)
    return head[:19] == b"MATLAB 7.3 MAT-file" or head[512:520] == b"\x89HDF\r\n\x1a\n"


# --- v5 ---------------------------------------------------------------------------------------


def _scan_v5(path: Path) -> tuple[dict[str, Any], list[str]]:
    """Variables of a v5 file: numeric ones as lazy :class:`_Array`, others loaded."""
    from scipy.io import loadmat
    from scipy.io.matlab._mio5 import MatFile5Reader

    found: dict[str, Any] = {}
    counts: dict[str, int] = {}
    others: list[str] = []
    with open(path, "rb") as fh:
        reader = MatFile5Reader(fh)
        try:
            fh.seek(0)
            reader.initialize_read()
            reader.read_file_header()
            order = "<" if reader.byte_order in ("<", "little") else ">"
            while not reader.end_of_stream():
                start = fh.tell()
                compressed = struct.unpack(order + "I", fh.read(4))[0] == 15  # miCOMPRESSED
                fh.seek(start)
                hdr, nxt = reader.read_var_header()
                name = hdr.name.decode("latin1") if isinstance(hdr.name, bytes) else str(hdr.name)
                counts[name] = counts.get(name, 0) + 1
                dims = tuple(int(d) for d in hdr.dims)
                mapped = None
                if hdr.mclass in _NUMERIC_CLASSES and len(dims) == 2 and not compressed:
                    pos = fh.tell()
                    tag = struct.unpack(order + "II", fh.read(8))
                    small = tag[0] >> 16 != 0
                    mdt, nbytes = (tag[0] & 0xFFFF, tag[0] >> 16) if small else tag
                    dt = _MI_DTYPES.get(mdt)
                    end = pos + 8 + nbytes + (-nbytes % 8)
                    n = dims[0] * dims[1]
                    if (
                        not small
                        and dt is not None
                        and nbytes == n * np.dtype(dt).itemsize
                        and end >= nxt
                    ):
                        mapped = (pos + 8, np.dtype(order + dt))
                if mapped is not None and dims[0] * dims[1] > 1:
                    fa = FileArray(path, mapped[0], mapped[1], (dims[0], dims[1]), order="F")
                    found[name] = _Array(name, (dims[0], dims[1]), fa.__getitem__)
                else:
                    others.append(name)
                    found[name] = None
                reader.mat_stream.seek(nxt)
        except RecordingFormatError:  # said already (a truncated file)
            raise
        except (ValueError, TypeError, struct.error, EOFError, OverflowError, OSError) as exc:
            # scipy reads past the end of a truncated file as OSError("could not read bytes")
            raise RecordingFormatError(
                f"{path} is not a readable MATLAB file (damaged or truncated?): {exc}"
            ) from None
    notices = [
        f"{path.name}: variable {k} appears {n} times; the last one is used"
        for k, n in counts.items()
        if n > 1
    ]
    if others:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # duplicate names: already a notice
            try:
                loaded = loadmat(path, variable_names=others, squeeze_me=False)
            except (ValueError, TypeError, NotImplementedError, OSError) as exc:
                # scipy reads a truncated variable as OSError("could not read bytes")
                raise RecordingFormatError(
                    f"{path} is not a readable MATLAB file (damaged or truncated?): {exc}"
                ) from None
        for k in others:
            found[k] = _wrap_loaded(k, loaded.get(k))
    return found, notices


def _wrap_loaded(name: str, value: Any) -> Any:
    """A loaded v5 value: a numeric matrix as :class:`_Array`, a 1x1 struct as a dict."""
    if isinstance(value, np.ndarray) and value.dtype.names and value.size == 1:
        rec = value.reshape(-1)[0]
        return {f: _wrap_loaded(f, rec[f]) for f in value.dtype.names}
    if isinstance(value, np.ndarray) and value.dtype.kind in "fiu" and value.ndim == 2:
        if value.size == 1:
            return value.reshape(()).item()
        return _Array(name, (value.shape[0], value.shape[1]), value.__getitem__)
    if isinstance(value, np.ndarray) and value.dtype.kind == "c":
        return ("complex", value.shape)
    return value


# --- v7.3 -------------------------------------------------------------------------------------


def _h5_value(name: str, obj: Any, f: Any) -> Any:
    h5py = optional_import("h5py", "reading a MATLAB v7.3 file")

    cls = obj.attrs.get("MATLAB_class", b"")
    cls = cls.decode() if isinstance(cls, bytes) else str(cls)
    if isinstance(obj, h5py.Group):
        return {k: _h5_value(k, obj[k], f) for k in obj if not k.startswith("#")}
    if cls == "char":
        arr = np.asarray(obj[()])
        if arr.ndim == 2:  # MATLAB R x L is stored L x R
            return ["".join(chr(c) for c in arr[:, i]).rstrip("\x00 ") for i in range(arr.shape[1])]
        return "".join(chr(c) for c in arr.ravel())
    if cls == "cell":
        refs = np.asarray(obj[()]).T.ravel()
        out = []
        for r in refs:
            v = _h5_value(name, f[r], f)
            out.append(v[0] if isinstance(v, list) and len(v) == 1 else v)
        return out
    if obj.dtype.names and {"real", "imag"} <= set(obj.dtype.names):
        return ("complex", obj.shape)
    if obj.dtype.kind in "fiub" and obj.ndim == 2:
        rows, cols = obj.shape[1], obj.shape[0]  # MATLAB dims are the HDF5 shape reversed
        if rows * cols == 1:
            return obj[0, 0].item()

        def get(key: Any, ds: Any = obj) -> Any:
            r, c = key if isinstance(key, tuple) else (key, slice(None))
            return np.asarray(ds[c, r]).T

        return _Array(name, (rows, cols), get)
    return None


def _scan_v73(path: Path) -> tuple[dict[str, Any], list[str], Callable[[], None]]:
    h5py = optional_import("h5py", "reading a MATLAB v7.3 file")

    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise RecordingFormatError(f"{path} is not a readable MATLAB v7.3 file: {exc}") from None
    found = {k: _h5_value(k, f[k], f) for k in f if not k.startswith("#")}
    return found, [], f.close


# --- reading ----------------------------------------------------------------------------------


def _strings(value: Any) -> list[str] | None:
    if value is None:
        return None
    if isinstance(value, str):
        return [value]
    if isinstance(value, list):
        return [str(v) for v in value]
    arr = np.asarray(value, dtype=object).ravel()
    out = []
    for v in arr:
        v = np.asarray(v).ravel()
        out.append(str(v[0]) if v.size else "")
    return out


def _numbers(value: Any) -> list[float] | None:
    if isinstance(value, _Array):
        return [float(v) for v in value[:, :].ravel()]
    if isinstance(value, int | float):
        return [float(value)]
    return None


def _channels_of(arr: _Array, path: Path) -> tuple[int, Callable[[int, int], Any], int]:
    """(n_channels, read, n_samples) of a matrix variable."""
    r, c = arr.dims
    if r == c and r > 1:
        raise RecordingFormatError(
            f"{path}: variable {arr.name} is a square {r}x{c} matrix: which dimension is time "
            "is ambiguous"
        )
    if r >= c:  # samples down the rows: data(:, k) is channel k
        return c, lambda lo, hi: arr[lo:hi, :].T, r
    return r, lambda lo, hi: arr[:, lo:hi], c


def read_mat(path: Path, *, variable: str | None = None) -> ImportedTable:
    """The channels of a MATLAB file (see the module docstring for how they are found)."""
    close: Callable[[], None] = lambda: None  # noqa: E731
    if _is_v73(path):
        found, notices, close = _scan_v73(path)
    else:
        found, notices = _scan_v5(path)
    try:
        return _table(path, found, notices, variable, close)
    except BaseException:
        close()
        raise


def _table(
    path: Path,
    found: dict[str, Any],
    notices: list[str],
    variable: str | None,
    close: Callable[[], None],
) -> ImportedTable:
    def has_channels(v: Any) -> bool:
        return isinstance(v, dict) and any(isinstance(x, _Array) for x in v.values())

    if variable is not None:
        if variable not in found:
            raise ConfigurationError(
                f"variable (--variable) must be one of {', '.join(found) or 'none'} in "
                f"{path.name}, got {variable!r}"
            )
        chosen = variable
    elif isinstance(found.get("data"), _Array):
        chosen = "data"
    else:
        structs = [k for k, v in found.items() if has_channels(v)]
        arrays = [k for k, v in found.items() if isinstance(v, _Array)]
        matrices = [k for k in arrays if min(found[k].dims) > 1]
        if len(structs) == 1 and not arrays:
            chosen = structs[0]
        elif len(matrices) == 1:
            chosen = matrices[0]
        elif arrays and not matrices:
            chosen = ""  # the top-level vectors
        elif complex_vars := [
            k for k, v in found.items() if isinstance(v, tuple) and v[:1] == ("complex",)
        ]:
            raise RecordingFormatError(
                f"{path}: variable {complex_vars[0]} is complex; samples must be real"
            )
        else:
            what = ", ".join(
                f"{k} ({'x'.join(map(str, found[k].dims))})" if k in arrays else f"{k} (struct)"
                for k in arrays + structs
            )
            raise RecordingFormatError(
                f"{path} holds {what or 'no numeric variable'}: choose the variable with the "
                "channels (--variable NAME)"
                if what
                else f"{path} holds no numeric variable to import"
            )
    value = found[chosen] if chosen else None
    meta: Mapping[str, Any] = found
    if isinstance(value, dict):
        meta = value
        vectors = {k: v for k, v in value.items() if isinstance(v, _Array)}
    elif isinstance(value, _Array):
        vectors = {chosen: value}
    elif chosen == "":
        vectors = {k: v for k, v in found.items() if isinstance(v, _Array)}
    elif isinstance(value, tuple) and value and value[0] == "complex":
        raise RecordingFormatError(f"{path}: variable {chosen} is complex; samples must be real")
    else:
        raise RecordingFormatError(
            f"{path}: variable {chosen} is not a numeric matrix or a struct of channels "
            f"({type(value).__name__})"
        )
    # channels
    if len(vectors) == 1:
        only = next(iter(vectors.values()))
        n_ch, read, n = _channels_of(only, path)
        default_names = [only.name] if n_ch == 1 else [f"{only.name}_{i}" for i in range(n_ch)]
    else:
        bad = [k for k, v in vectors.items() if min(v.dims) != 1]
        lengths = {max(v.dims) for v in vectors.values()}
        if bad or len(lengths) != 1:
            raise RecordingFormatError(
                f"{path}: the vectors {', '.join(vectors)} must be of equal length (got "
                + ", ".join(f"{k} {'x'.join(map(str, v.dims))}" for k, v in vectors.items())
                + "): choose one with --variable"
            )
        n = lengths.pop()
        vs = list(vectors.values())
        n_ch = len(vs)

        def read(lo: int, hi: int) -> Any:
            return np.vstack([v[lo:hi, 0] if v.dims[1] == 1 else v[0, lo:hi] for v in vs])

        default_names = list(vectors)
    names = _strings(meta.get("channel_names", meta.get("names"))) or default_names
    if len(names) != n_ch:
        notices.append(f"{path.name}: channel_names has {len(names)} names for {n_ch} channels")
        names = default_names
    given_units = _strings(meta.get("units", meta.get("unit"))) or []
    if len(given_units) == 1 and n_ch > 1:
        given_units = given_units * n_ch
    units: list[str | None] = (
        [u or None for u in given_units] if len(given_units) == n_ch else [None] * n_ch
    )
    fs = None
    for key in RATE_KEYS:
        v = meta.get(key)
        if isinstance(v, int | float) and not isinstance(v, bool):
            fs = float(v)
            break
    if fs is None and isinstance(meta.get("dt"), float) and meta["dt"] > 0:
        fs = 1.0 / meta["dt"]
    start = meta.get("start_time_ns")
    start_ns = int(start) if isinstance(start, int | float) and start > 0 else None
    chan_props: list[dict[str, Any]] = [{} for _ in range(n_ch)]
    for key in CHANNEL_KEYS:
        v = meta.get(key)
        vals: list[Any] | None = (
            _numbers(v) if key in ("sensitivity_mv_per_g", "range_v") else _strings(v)
        )
        if vals is not None and len(vals) == n_ch:
            for p, x in zip(chan_props, vals, strict=True):
                if x not in ("", None) and not (isinstance(x, float) and np.isnan(x)):
                    p[key] = x
                elif key == "direction":
                    p[key] = None  # the file says unknown
    props: dict[str, Any] = {}
    for key in RUN_KEYS:
        v = meta.get(key)
        if isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v):
            props[key] = v
        elif key in ("fault", "operator_note") and v is not None:
            s = _strings(v)
            if s:
                props[key] = s[0]
    return ImportedTable(
        n_samples=n,
        names=tuple(clean_name(x, f"ch{i}") for i, x in enumerate(names)),
        read=read,
        fs_hz=fs,
        units=tuple(units),
        start_time_ns=start_ns,
        properties=props,
        channel_properties=tuple(chan_props),
        notices=tuple(notices),
        close=close,
    )


# --- writing ----------------------------------------------------------------------------------


def _v5_header() -> bytes:
    text = b"MATLAB 5.0 MAT-file, Platform: gearbench, Created by: gearbench export"
    return text.ljust(116, b" ") + b"\x00" * 8 + struct.pack("<H", 0x0100) + b"IM"


def _v5_single_matrix_header(name: bytes, rows: int, cols: int) -> bytes:
    nbytes = rows * cols * 4
    pad_name = name + b"\x00" * (-len(name) % 8)
    body = struct.pack("<II", 6, 8) + struct.pack("<II", 7, 0)  # array flags: mxSINGLE_CLASS
    body += struct.pack("<IIii", 5, 8, rows, cols)  # dimensions
    body += struct.pack("<II", 1, len(name)) + pad_name  # name (miINT8)
    body += struct.pack("<II", 7, nbytes)  # real part: miSINGLE
    total = len(body) + nbytes + (-nbytes % 8)
    return struct.pack("<II", 14, total) + body


def write_mat(
    fh: IO[bytes],
    path: Path,
    stream: StreamDescription,
    blocks: Iterable[Block],
    n_samples: int,
    extras: Mapping[str, Any],
    *,
    version: str | None = None,
) -> int:
    """Write ``blocks`` (``n_samples`` in all, no gaps) and ``extras`` as a MAT file.

    ``version`` ``"5"`` or ``"7.3"``; default v5, v7.3 when ``data`` exceeds 2 GB.
    """
    n_ch = stream.n_channels
    data_bytes = n_samples * n_ch * 4
    if version is None:
        version = "7.3" if data_bytes > V73_LIMIT_BYTES else "5"
    if version == "7.3":
        fh.close()
        return _write_v73(path, stream, blocks, n_samples, extras)
    from scipy.io import savemat

    small = io.BytesIO()
    savemat(
        small, {k: _v5_value(v) for k, v in extras.items()}, do_compression=False, oned_as="column"
    )
    fh.write(_v5_header())
    fh.write(small.getvalue()[128:])
    fh.write(_v5_single_matrix_header(b"data", n_samples, n_ch))
    base = fh.tell()
    n = 0
    for b in blocks:
        for k in range(n_ch):
            fh.seek(base + 4 * (k * n_samples + n))
            fh.write(np.ascontiguousarray(b.data[k], dtype="<f4").tobytes())
        n += b.n_samples
    fh.seek(base + data_bytes)
    fh.write(b"\x00" * (-data_bytes % 8))
    return n


def _v5_value(v: Any) -> Any:
    if isinstance(v, list | tuple) and all(isinstance(x, str) for x in v):
        arr = np.empty((len(v), 1), dtype=object)
        arr[:, 0] = list(v)
        return arr
    return v


def _write_v73(
    path: Path,
    stream: StreamDescription,
    blocks: Iterable[Block],
    n_samples: int,
    extras: Mapping[str, Any],
) -> int:
    h5py = optional_import("h5py", "writing a MATLAB v7.3 file")

    n_ch = stream.n_channels
    with h5py.File(path, "w", userblock_size=512) as f:
        ds = f.create_dataset(
            "data",
            shape=(n_ch, n_samples),
            dtype="<f4",
            chunks=(n_ch, min(n_samples, 65536)) if n_samples else None,
        )
        ds.attrs["MATLAB_class"] = np.bytes_("single")
        n = 0
        for b in blocks:
            ds[:, n : n + b.n_samples] = b.data
            n += b.n_samples
        for key, value in extras.items():
            _h5_write(f, key, value)
    text = (
        b"MATLAB 7.3 MAT-file, Platform: gearbench, Created by: gearbench export HDF5 schema 1.00 ."
    )
    with open(path, "r+b") as out:
        out.write(text.ljust(116, b" ") + b"\x00" * 8 + struct.pack("<H", 0x0200) + b"IM")
    return n


def _h5_write(f: Any, key: str, value: Any) -> None:
    if isinstance(value, str):
        value = [value]
    if isinstance(value, list | tuple) and all(isinstance(x, str) for x in value):
        width = max([len(x) for x in value] + [1])
        arr = np.zeros((width, len(value)), dtype=np.uint16)  # MATLAB R x L stored L x R
        for i, s in enumerate(value):
            arr[:, i] = [ord(c) for c in s.ljust(width)]
        ds = f.create_dataset(key, data=arr)
        ds.attrs["MATLAB_class"] = np.bytes_("char")
        ds.attrs["MATLAB_int_decode"] = np.int32(2)
        return
    arr = np.atleast_2d(np.asarray(value))
    cls = {"f8": "double", "f4": "single", "i8": "int64", "i4": "int32", "u8": "uint64"}.get(
        arr.dtype.str[1:], "double"
    )
    if cls == "double":
        arr = arr.astype(np.float64)
    ds = f.create_dataset(key, data=arr.T)
    ds.attrs["MATLAB_class"] = np.bytes_(cls)


def matlab_name(text: str, taken: set[str]) -> str:
    """A valid, unused MATLAB identifier (letter first, letters/digits/_, <= 63 chars)."""
    out = "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in text)
    if not out or not out[0].isalpha():
        out = "x" + out
    out = out[:63]
    base, k = out, 1
    while out in taken:
        out = f"{base[: 60 - len(str(k))]}_{k}"
        k += 1
    taken.add(out)
    return out


def write_table_mat(table: Any, path: Path, name: str) -> tuple[int, int]:
    """Write a pandas DataFrame (a feature table, the scores) as a MATLAB v5 struct ``name``.

    The struct holds column vectors (numbers as double, text as cell arrays of char), with the
    original column names in ``<name>_columns`` (MATLAB field names cannot hold ``+`` or
    ``.``).

    Returns (rows, columns).
    """
    from scipy.io import savemat

    taken: set[str] = set()
    fields: dict[str, Any] = {}
    for col in table.columns:
        series = table[col]
        key = matlab_name(str(col), taken)
        if series.dtype.kind in "fiub":
            fields[key] = series.to_numpy(dtype=np.float64)[:, None]
        else:
            cell = np.empty((len(series), 1), dtype=object)
            cell[:, 0] = ["" if v is None else str(v) for v in series.tolist()]
            fields[key] = cell
    names = np.empty((len(table.columns), 1), dtype=object)
    names[:, 0] = [str(c) for c in table.columns]
    savemat(path, {name: fields, f"{name}_columns": names}, do_compression=True)
    return len(table), len(table.columns)
