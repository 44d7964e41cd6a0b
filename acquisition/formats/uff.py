"""Universal File Format dataset 58 (pyuff), one dataset per channel.

Datasets are function type 1 (time response).

Read: every dataset 58 of the file must be a time response (function type 1) with even
abscissa spacing, and all of the same length and increment; anything else (a FRF, a spectrum,
uneven abscissa) is a one-line error naming the dataset. fs = 1 / abscissa increment; the
format prints the increment to 6 significant digits (E13.5), so the rate is known to about
5e-6 relative (a rate within that of an integer is the integer; ``--fs`` gives the true one).
Names from ``id1``, units from the ordinate axis units label. pyuff finds the datasets; the
samples of a binary dataset (58b) are read in chunks at their offset (bounded memory), an
ASCII dataset is read whole by pyuff (one float64 array per channel).

Write (``gearbench export -o x.uff``): binary 58 (``58b``) datasets, one per channel:
``id1`` the channel name, ``id2`` a ``gearbench`` tag with the known sensor fields, ``id3``
its location, ``id4`` the start time (or ``unknown``), ``id5`` a ``gearbench`` tag with the
exact rate and start time (the fixed-width fields cannot hold them exactly); ordinate
acceleration (specific data type 12) in m/s^2, abscissa time (17) in s.
"""

from __future__ import annotations

import datetime as dt
import os
import re
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from acquisition.contracts import StreamDescription
from acquisition.errors import RecordingFormatError
from acquisition.formats import (
    CHANNEL_KEYS,
    FileArray,
    ImportedTable,
    clean_name,
    optional_import,
)

_TAG = "gearbench"
_REL_RES = 5e-6  # E13.5: 6 significant digits


def _tag(text: str) -> dict[str, str]:
    if not text.startswith(_TAG + " "):
        return {}
    return dict(re.findall(r"(\w+)=(\S+)", text))


def _binary_58(path: Path, start: int) -> dict[str, Any] | None:
    """The header fields and a :class:`FileArray` over the data of a binary dataset 58 (58b).

    The dataset starts at ``start`` (its ``-1`` line). None for an ASCII dataset (pyuff
    reads it).
    """
    try:
        return _parse_binary_58(path, start)
    except RecordingFormatError:  # said already (a truncated file)
        raise
    except (ValueError, IndexError) as exc:  # a damaged header: a number that is not one
        raise RecordingFormatError(
            f"{path}: the binary dataset 58 at byte {start} has a damaged header: {exc}"
        ) from None


def _parse_binary_58(path: Path, start: int) -> dict[str, Any] | None:
    """:func:`_binary_58` without the error translation."""
    with open(path, "rb") as fh:
        fh.seek(start)
        fh.readline()  # "    -1"
        head = fh.readline().decode("latin1")
        parts = head.split()
        if not parts or parts[0] != "58b" or len(parts) < 5:
            return None
        order, fp, n_ascii = int(parts[1]), int(parts[2]), int(parts[3])
        lines = [fh.readline().decode("latin1").rstrip("\r\n") for _ in range(n_ascii)]
        offset = fh.tell()
    if fp != 2 or n_ascii < 11:
        return None
    r7 = lines[6]
    ord_type, num_pts, spacing = int(r7[0:10]), int(r7[10:20]), int(r7[20:30])
    if ord_type not in (2, 4) or spacing != 1:
        return None  # complex or uneven: pyuff reads it and the checks below refuse it
    dtype = np.dtype(("<" if order == 1 else ">") + ("f4" if ord_type == 2 else "f8"))
    return {
        "id1": lines[0].strip(),
        "id2": lines[1].strip(),
        "id3": lines[2].strip(),
        "id5": lines[4].strip(),
        "func_type": int(lines[5][0:5]),
        "abscissa_spacing": spacing,
        "abscissa_inc": float(r7[43:56]),
        "ordinate_axis_units_lab": lines[8][47:67].strip(),
        "data": FileArray(path, offset, dtype, (1, num_pts)),
        "num_pts": num_pts,
    }


def _index_binary(path: Path) -> list[dict[str, Any]] | None:
    """The datasets of a file made only of binary datasets 58 (58b).

    Found by reading their headers and skipping their data; None when another dataset comes
    (pyuff reads it all). pyuff's own index reads the whole file into memory.
    """
    out: list[dict[str, Any]] = []
    with open(path, "rb") as fh:
        while True:
            pos = fh.tell()
            line = fh.readline()
            if not line:
                return out
            if line.strip() != b"-1":
                if line.strip():
                    return None
                continue
            head = fh.readline()
            if not head.strip():
                return out
            if head.split()[0] != b"58b":
                return None
            d = _binary_58(path, pos)
            if d is None:
                return None
            fh.seek(d["data"].offset + int(head.split()[4]))
            end = fh.readline()
            if end.strip() == b"":
                end = fh.readline()
            if end.strip() != b"-1":
                return None
            out.append(d)


def read_uff(path: Path) -> ImportedTable:
    """The time-response datasets 58 of a UFF file, one channel each."""
    binary = _index_binary(path)
    if binary:
        return _table(path, binary, list(range(len(binary))), lambda i: binary[i])
    pyuff = optional_import("pyuff", "reading a UFF file")

    try:
        uff = pyuff.UFF(str(path))
        types = list(uff.get_set_types())
    except (ValueError, IndexError, OSError, UnicodeDecodeError, Exception) as exc:
        if isinstance(exc, FileNotFoundError):
            raise
        raise RecordingFormatError(f"{path} is not a readable UFF file: {exc}") from None
    idx = [i for i, t in enumerate(types) if int(t) == 58]
    if not idx:
        raise RecordingFormatError(
            f"{path} holds no dataset 58 (time response); it has datasets "
            f"{', '.join(str(int(t)) for t in types) or 'none'}"
        )

    def one(i: int) -> Any:
        return _binary_58(path, int(uff._block_ind[i][0])) or uff.read_sets(i)

    return _table(path, None, idx, one)


def _table(path: Path, _: Any, idx: list[int], get: Callable[[int], Any]) -> ImportedTable:
    arrays: list[Any] = []
    names: list[str] = []
    units: list[str | None] = []
    chan_props: list[dict[str, Any]] = []
    fs = start = None
    inc0 = None
    tag: dict[str, str] = {}
    for i in idx:
        try:
            s = get(i)
        except Exception as exc:  # pyuff raises bare exceptions on malformed records
            raise RecordingFormatError(f"{path}: dataset {i} (58) is not readable: {exc}") from None
        label = str(s.get("id1", "")).strip()
        if int(s.get("func_type", 0)) != 1:
            raise RecordingFormatError(
                f"{path}: dataset {i} ({label or 'unnamed'}) is function type "
                f"{s.get('func_type')}, not a time response (1); only time data import"
            )
        if int(s.get("abscissa_spacing", 1)) != 1:
            raise RecordingFormatError(
                f"{path}: dataset {i} ({label}) has uneven abscissa spacing; a recording is "
                "uniformly sampled"
            )
        data = s["data"]
        if not isinstance(data, FileArray):
            data = np.asarray(data)[None, :]
        if np.iscomplexobj(data):
            raise RecordingFormatError(f"{path}: dataset {i} ({label}) is complex")
        inc = float(s["abscissa_inc"])
        if inc0 is None:
            inc0 = inc
        elif abs(inc - inc0) > _REL_RES * inc0:
            raise RecordingFormatError(
                f"{path}: dataset {i} ({label}) has abscissa increment {inc:g} s, the first "
                f"has {inc0:g} s; all channels must share one rate"
            )
        if arrays and data.shape[1] != arrays[0].shape[1]:
            raise RecordingFormatError(
                f"{path}: dataset {i} ({label}) has {data.shape[1]} points, the first has "
                f"{arrays[0].shape[1]}"
            )
        arrays.append(data)
        names.append(clean_name(label, f"ch{len(names)}"))
        u = str(s.get("ordinate_axis_units_lab", "")).strip()
        units.append(None if u.upper() in ("", "NONE") else u)
        tag = _tag(str(s.get("id5", "")).strip())
        sensor = _tag(str(s.get("id2", "")).strip())
        p: dict[str, Any] = {k: sensor[k] for k in CHANNEL_KEYS if k in sensor}
        if p.get("direction") == "unknown":
            p["direction"] = None
        loc = str(s.get("id3", "")).strip()
        if sensor and loc.upper() != "NONE":
            p["location"] = loc
        chan_props.append(p)
        if "fs_hz" in tag:
            fs = float(tag["fs_hz"])
        if "start_time_ns" in tag and int(tag["start_time_ns"]) > 0:
            start = int(tag["start_time_ns"])
    if len(set(names)) != len(names):
        names = [f"{n}_{k}" for k, n in enumerate(names)]
    resolution = 0.0
    if fs is None:
        fs = 1.0 / float(inc0 or 1.0)
        resolution = fs * _REL_RES
        if abs(fs - round(fs)) <= resolution:
            fs = float(round(fs))
    for p in chan_props:
        for k in ("sensitivity_mv_per_g", "range_v"):
            if k in p:
                p[k] = float(p[k])
    stacked = arrays

    def read(lo: int, hi: int) -> NDArray[np.floating]:
        return np.concatenate([np.asarray(a[:, lo:hi]) for a in stacked])

    return ImportedTable(
        n_samples=int(arrays[0].shape[1]),
        names=tuple(names),
        read=read,
        fs_hz=fs,
        units=tuple(units),
        start_time_ns=start,
        channel_properties=tuple(chan_props),
        fs_resolution_hz=resolution,
    )


def write_uff(
    path: Path,
    stream: StreamDescription,
    channel: Callable[[int], NDArray[np.float32]],
    start_time_ns: int,
) -> None:
    """Write one binary dataset 58 per channel (``channel(k)`` gives its samples)."""
    pyuff = optional_import("pyuff", "writing a UFF file")

    if path.exists():
        os.remove(path)  # pyuff appends to an existing file
    uff = pyuff.UFF(str(path))
    when = (
        dt.datetime.fromtimestamp(start_time_ns / 1e9, tz=dt.UTC).strftime("%d-%b-%y %H:%M:%S")
        if start_time_ns > 0
        else "unknown"
    )
    for k, c in enumerate(stream.channels):
        timing = [_TAG, f"fs_hz={stream.fs_hz!r}", f"start_time_ns={start_time_ns}"]
        sensor = [_TAG]
        for key in CHANNEL_KEYS:
            v = getattr(c, key, None)
            if v not in (None, "") and " " not in str(v) and key != "location":
                sensor.append(f"{key}={v}")
        if c.direction is None:
            sensor.append("direction=unknown")
        data = np.asarray(channel(k), dtype=np.float32)
        d: dict[str, Any] = pyuff.prepare_58(
            binary=1,
            id1=c.name,
            id2=" ".join(sensor)[:80],
            id3=c.location[:80] or "NONE",
            id4=when,
            id5=" ".join(timing)[:80],
            func_type=1,
            rsp_node=k + 1,
            rsp_dir=0,
            ref_node=0,
            ref_dir=0,
            abscissa_spacing=1,
            abscissa_min=0.0,
            abscissa_inc=1.0 / stream.fs_hz,
            abscissa_spec_data_type=17,
            abscissa_axis_units_lab="s",
            ordinate_spec_data_type=12,
            ordinate_axis_units_lab="m/s^2",
            orddenom_spec_data_type=0,
            num_pts=int(data.size),
        )
        d["data"] = data.astype(np.float64)
        d["x"] = np.arange(data.size) / stream.fs_hz
        uff.write_sets([d], mode="add")


def channels_from(
    blocks: Callable[[], Iterable[Any]], n_samples: int, k: int
) -> NDArray[np.float32]:
    """Channel ``k`` of a fresh pass over ``blocks()`` (one pass per channel: bounded memory)."""
    out = np.empty(n_samples, dtype=np.float32)
    n = 0
    for b in blocks():
        out[n : n + b.n_samples] = b.data[k]
        n += b.n_samples
    return out[:n]
