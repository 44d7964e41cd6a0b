""".npy (memory-mapped) or .npz (as ``gearbench export`` writes it, or a single array).

``.npy``: an array (n_channels, n_samples), or 1-D for one channel; read in chunks (plain
reads at the array's offset, bounded memory). ``.npz``: ``data`` with
``fs_hz``, ``channel_names``, ``units``, ``start_time_ns`` (what ``gearbench export`` writes),
or a single array.
"""

from __future__ import annotations

import struct
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from acquisition.errors import RecordingFormatError
from acquisition.formats import FileArray, ImportedTable, numeric_dtype


def _stored_member(path: Path, member: str) -> Any:
    """An uncompressed ``.npy`` member of a zip as a :class:`FileArray`.

    ``export`` writes ``data`` so. None when the member is compressed or not a plain array.
    """
    try:
        with zipfile.ZipFile(path) as zf:
            info = zf.getinfo(member)
        if info.compress_type != zipfile.ZIP_STORED:
            return None
        with open(path, "rb") as fh:
            fh.seek(info.header_offset)
            local = fh.read(30)
            n_name, n_extra = struct.unpack("<HH", local[26:30])
            fh.seek(info.header_offset + 30 + n_name + n_extra)
            version = np.lib.format.read_magic(fh)
            header = getattr(np.lib.format, f"read_array_header_{version[0]}_0", None)
            if header is None:
                return None
            shape, fortran, dtype = header(fh)
            offset = fh.tell()
    except (KeyError, ValueError, OSError, struct.error):
        return None
    if dtype.hasobject or len(shape) not in (1, 2):
        return None
    shape2 = (1, shape[0]) if len(shape) == 1 else shape
    return FileArray(path, offset, dtype, shape2, "F" if fortran else "C")


def read_numpy(path: Path) -> ImportedTable:
    """``.npy`` or ``.npz`` (as written by ``gearbench export``).

    Read in chunks where the array is stored uncompressed.
    """
    try:
        loaded = np.load(path, mmap_mode="r", allow_pickle=False)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        raise RecordingFormatError(f"{path} is not a readable NumPy file: {exc}") from None
    try:
        return _read_loaded(path, loaded)
    except (zipfile.BadZipFile, zlib.error, EOFError) as exc:  # a damaged .npz member
        raise RecordingFormatError(f"{path} is a damaged NumPy archive: {exc}") from None


def _read_loaded(path: Path, loaded: Any) -> ImportedTable:
    """:func:`read_numpy` of what ``np.load`` opened."""
    fs = start = None
    names: tuple[str, ...] | None = None
    units: tuple[str | None, ...] = ()
    stored = None
    if isinstance(loaded, np.lib.npyio.NpzFile):
        with loaded:
            keys = loaded.files
            if "data" in keys:
                stored = _stored_member(path, "data.npy")
                arr = stored if stored is not None else loaded["data"]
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
    if stored is not None:
        arr = stored
    arr2: Any = arr[None, :] if arr.ndim == 1 else arr
    if isinstance(arr2, np.memmap) and arr2.ndim == 2 and arr2.offset is not None:
        fortran = bool(arr2.flags.f_contiguous and not arr2.flags.c_contiguous)
        arr2 = FileArray(path, arr2.offset, arr2.dtype, arr2.shape, "F" if fortran else "C")
    if arr2.ndim != 2 or not numeric_dtype(arr2.dtype):
        raise RecordingFormatError(
            f"{path}: samples must be a numeric array of shape (n_channels, n_samples), got "
            f"{arr.dtype} {arr.shape}"
        )
    if names is None:
        names = tuple(f"ch{i}" for i in range(arr2.shape[0]))
    return ImportedTable(
        n_samples=arr2.shape[1],
        names=names,
        read=lambda lo, hi: np.asarray(arr2[:, lo:hi]),
        fs_hz=fs,
        units=units,
        start_time_ns=start,
    )
