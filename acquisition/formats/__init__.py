"""File formats other benches write, one module per format.

Each module is a reader into an :class:`ImportedTable` (and, where gearbench exports to the
format, a writer).

A reader says only what its file says: a rate, a unit, a start time or a sensor property the
file does not carry is ``None`` in the table, never a plausible default. The samples are read
lazily, ``[start, stop)`` at a time, so memory stays bounded where the format allows it.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from acquisition.errors import RecordingFormatError

Reader = Callable[[int, int], NDArray[np.floating]]

#: per-channel sensor metadata keys a file (or gearbench's own export) may carry
CHANNEL_KEYS: tuple[str, ...] = (
    "sensitivity_mv_per_g",
    "range_v",
    "direction",
    "location",
    "serial",
    "physical_channel",
)
#: run metadata keys a file may carry (TDMS properties, MATLAB struct fields, MDF comments)
RUN_KEYS: tuple[str, ...] = (
    "speed_rpm",
    "load_torque_nm",
    "teeth_pinion",
    "teeth_gear",
    "module_m",
    "fault",
    "operator_note",
    "sensitivity_mv_per_g",
)


def _no_close() -> None:
    return None


@dataclass(frozen=True)
class ImportedTable:
    """A file's samples as the reader sees them (raw values, file units).

    Parameters
    ----------
    n_samples : int
        Samples per channel.
    names : tuple of str
        Channel names in the file.
    read : callable
        ``read(start, stop)`` -> array (n_channels, stop - start) of float64 raw values.
    fs_hz : float or None
        Sample rate the file states (Hz); None when it says none.
    units : tuple of (str or None)
        Unit per channel as the file states it (None: not stated).
    start_time_ns : int or None
        Absolute time of the first sample (ns since the Unix epoch); None when unknown.
    properties : mapping
        Run properties the file carries (keys of :data:`RUN_KEYS`).
    channel_properties : tuple of mappings
        Per channel, the sensor metadata the file carries (keys of :data:`CHANNEL_KEYS`).
    fs_resolution_hz : float
        How precisely the file states ``fs_hz`` (0 = exactly, e.g. a binary increment; a
        WAV's integer header rate: 0.5 Hz; a printed time column: from its printed digits).
    notices : tuple of str
        What the reader noticed and the user should know (duplicate variables, ...).
    close : callable
        Releases the file (TDMS, HDF5, MDF handles).
    """

    n_samples: int
    names: tuple[str, ...]
    read: Reader = field(repr=False)
    fs_hz: float | None = None
    units: tuple[str | None, ...] = ()
    start_time_ns: int | None = None
    properties: Mapping[str, Any] = field(default_factory=dict)
    channel_properties: tuple[Mapping[str, Any], ...] = ()
    fs_resolution_hz: float = 0.0
    notices: tuple[str, ...] = ()
    close: Callable[[], None] = field(default=_no_close, repr=False)


class FileArray:
    """A 2-D array stored raw in a file at ``offset``, read with plain ``read`` calls per slice.

    Unlike a memory map, the pages read do not stay in the process's resident memory, so an
    hour-long file imports in bounded memory.

    Only basic slices ``a[r0:r1, c0:c1]`` (step 1) are supported.
    """

    def __init__(
        self, path: Any, offset: int, dtype: Any, shape: tuple[int, int], order: str = "C"
    ) -> None:
        self._path, self.offset = path, int(offset)
        self.dtype = np.dtype(dtype)
        self.shape = (int(shape[0]), int(shape[1]))
        self._order = order
        need = self.offset + self.shape[0] * self.shape[1] * self.dtype.itemsize
        size = os.path.getsize(path)
        if size < need:  # a truncated file: say so now, not as a short read later
            raise RecordingFormatError(
                f"{path} is truncated: its {self.shape[0]} x {self.shape[1]} {self.dtype} array "
                f"needs {need} bytes, the file has {size}"
            )

    @property
    def ndim(self) -> int:
        """Number of dimensions: always 2 (samples, columns)."""
        return 2

    def __getitem__(self, key: Any) -> NDArray[Any]:
        rows, cols = key if isinstance(key, tuple) else (key, slice(None))
        if isinstance(rows, int):
            rows = slice(rows, rows + 1)
        if isinstance(cols, int):
            cols = slice(cols, cols + 1)
        r0, r1, _ = rows.indices(self.shape[0])
        c0, c1, _ = cols.indices(self.shape[1])
        r1, c1 = max(r0, r1), max(c0, c1)
        if self._order == "F":  # the transpose is C-ordered
            return self._read(c0, c1, r0, r1, self.shape[0]).T
        return self._read(r0, r1, c0, c1, self.shape[1])

    def _read(self, a0: int, a1: int, b0: int, b1: int, width: int) -> NDArray[Any]:
        """Rows a0:a1, columns b0:b1 of the C-ordered (., width) array."""
        item = self.dtype.itemsize
        with open(self._path, "rb") as fh:
            if b0 == 0 and b1 == width:
                fh.seek(self.offset + a0 * width * item)
                flat = np.fromfile(fh, self.dtype, count=(a1 - a0) * width)
                return flat.reshape(a1 - a0, width)
            out = np.empty((a1 - a0, b1 - b0), self.dtype)
            for i in range(a0, a1):
                fh.seek(self.offset + (i * width + b0) * item)
                out[i - a0] = np.fromfile(fh, self.dtype, count=b1 - b0)
            return out


def optional_import(module: str, purpose: str) -> Any:
    """Import an optional dependency of the ``formats`` extra.

    When it is missing, say in one line what to install (a
    :class:`~acquisition.errors.ConfigurationError`).
    """
    import importlib

    from acquisition.errors import ConfigurationError

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ConfigurationError(
            f"{purpose} needs the Python package {module}: pip install 'gearbench[formats]'"
        ) from None


def numeric_dtype(dtype: Any) -> bool:
    """Whether ``dtype`` is a real or integer numpy dtype (not bool, complex, text, time)."""
    try:
        dt = np.dtype(dtype)
    except TypeError:
        return False
    return bool(np.issubdtype(dt, np.integer) or np.issubdtype(dt, np.floating))


def clean_name(text: str, fallback: str) -> str:
    """A channel identifier (letters, digits, ``_``) made from ``text``; ``fallback`` if empty."""
    out = "".join(ch if ch.isalnum() else "_" for ch in str(text).strip()).strip("_")
    while "__" in out:
        out = out.replace("__", "_")
    return out or fallback


def scalar(value: Any) -> Any:
    """A Python scalar from a 0-d / 1-element array (MATLAB's 1x1), else ``value``."""
    arr = np.asarray(value)
    if arr.dtype.kind in "fiub" and arr.size == 1:
        return arr.reshape(()).item()
    if arr.dtype.kind == "U" and arr.size == 1:
        return str(arr.reshape(()))
    return value
