"""The batch dataset: one hive-partitioned Parquet dataset of feature rows from many runs.

Layout (``docs/batch.md``)::

    DATASET/
      _batch.json                                   what made it (kind, options, extra columns)
      source=measured/fault=healthy/part-<key>.parquet   one file per run
      source=lumped/fault=healthy/part-<key>.parquet     (sweeps: one file per grid point)

A row is one (run, channel, feature): the feature-table columns of
:mod:`processing.features` plus run metadata columns (:data:`RUN_FIELDS`). ``source`` and
``fault`` are hive partition keys: they live in the directory names, not in the files, so
``pyarrow.dataset.dataset(DATASET, partitioning="hive")``, ``pandas.read_parquet(DATASET)``
and DuckDB's ``read_parquet('DATASET/**/*.parquet', hive_partitioning = true)`` all see them as
columns. ``<key>`` is the run's content key (:mod:`gearbench.batch.hashing`); the set of keys
present is what a re-run skips. Files are written to a dot-named temporary and renamed, so a
batch killed mid-write never leaves a half file that counts as done.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.dataset as pads
import pyarrow.parquet as pq
from numpy.typing import NDArray

from gearbench.errors import UsageError

FORMAT_NAME = "gearbench-batch"
FORMAT_VERSION = 2
"""2: unique ``run_id`` + ``recorded_run_id``; ``detected`` and ``text`` columns (undetected
lines are null, the ISO zone is a letter); velocities in mm/s and displacements in um with the
unit in the feature name (``velocity_rms_mm_s``). Version-1 datasets stay readable
(:data:`V1_FEATURE_NAMES`); a batch does not add runs to one (the manifest differs)."""
MANIFEST_NAME = "_batch.json"
PARTITION_KEYS: tuple[str, ...] = ("source", "fault")

RUN_FIELDS: tuple[pa.Field, ...] = (
    pa.field("run_id", pa.string()),  # unique in the dataset: recorded_run_id, or it + key
    pa.field("recorded_run_id", pa.string()),  # the recording's run id (file stem if unset)
    pa.field("content_hash", pa.string()),  # the key: BLAKE2b-128 of file bytes or parameters
    pa.field("source_path", pa.string()),  # absolute path of the recording or the grid file
    pa.field("start_time", pa.timestamp("ns", tz="UTC")),  # stream start; null for sweeps
    pa.field("speed_rpm", pa.float64()),  # nominal pinion speed (metadata or grid point)
    pa.field("load_torque_nm", pa.float64()),  # nominal load torque on the gear
    pa.field("measured_speed_rpm", pa.float64()),  # speed found by the analysis; null for sweeps
    pa.field("teeth_pinion", pa.int32()),
    pa.field("teeth_gear", pa.int32()),
    pa.field("seed", pa.int64()),  # generator seed of a synthetic recording, else null
    pa.field("duration_s", pa.float64()),  # analysed signal length; null for sweeps
    pa.field("fs_hz", pa.float64()),  # sample rate; null for sweeps
    pa.field("recorded_with", pa.string()),  # software version in the recording's metadata
    pa.field("analysed_with", pa.string()),  # gearbench version that made this row
)
FEATURE_FIELDS: tuple[pa.Field, ...] = (
    pa.field("channel", pa.string()),
    pa.field("feature", pa.string()),
    pa.field("value", pa.float64()),
    pa.field("unit", pa.string()),
    pa.field("method", pa.string()),
    pa.field("window", pa.string()),
    pa.field("averages", pa.int64()),
    pa.field("band_lo_hz", pa.float64()),
    pa.field("band_hi_hz", pa.float64()),
    pa.field("detected", pa.bool_()),  # spectral-line rows: found above noise; else null
    pa.field("text", pa.string()),  # a categorical value (iso_zone: "A".."D"); else null
)
OPTIONAL_FEATURE_COLUMNS: tuple[str, ...] = ("detected", "text")
"""Columns a task may leave out (written as null)."""

BENCH_UNITS: dict[str, tuple[str, float, str]] = {
    "m/s": ("mm/s", 1e3, "_mm_s"),
    "m": ("um", 1e6, "_um"),
}
"""SI unit -> (bench unit, factor, feature-name suffix): the units the CLI prints."""

V1_FEATURE_NAMES: dict[str, str] = {
    "velocity_rms": "velocity_rms_mm_s",
    "velocity_peak": "velocity_peak_mm_s",
    "velocity_peak_to_peak": "velocity_peak_to_peak_mm_s",
    "velocity_rms_band": "velocity_rms_band_mm_s",
    "velocity_sync_rms_pinion": "velocity_sync_rms_pinion_mm_s",
    "velocity_sync_rms_gear": "velocity_sync_rms_gear_mm_s",
    "displacement_rms": "displacement_rms_um",
    "displacement_peak": "displacement_peak_um",
    "displacement_peak_to_peak": "displacement_peak_to_peak_um",
    "displacement_sync_pp_pinion": "displacement_sync_pp_pinion_um",
    "displacement_sync_pp_gear": "displacement_sync_pp_gear_um",
}
"""Version-1 feature name (SI: m/s, m) -> version-2 name (mm/s, um) of ``batch analyze``."""


def bench_unit_arrays(
    unit: NDArray[np.object_], feature: NDArray[np.object_]
) -> tuple[NDArray[np.float64], NDArray[np.object_], NDArray[np.object_]] | None:
    """The conversion of :func:`bench_units` on column arrays (inputs are not changed).

    Returns ``(factors, unit, feature)`` in bench units (a factor per row, 1 where the unit
    stays), or None when no row's unit converts.
    """
    factors = np.ones(len(unit))
    new_unit, new_feature = unit.copy(), feature.copy()
    changed = False
    for si, (bench, factor, suffix) in BENCH_UNITS.items():
        hit = unit == si
        if not hit.any():
            continue
        changed = True
        factors[hit] = factor
        new_feature[hit] = [f"{f}{suffix}" for f in feature[hit]]
        new_unit[hit] = bench
    return (factors, new_unit, new_feature) if changed else None


def bench_units(rows: pd.DataFrame, value_columns: tuple[str, ...] = ("value",)) -> pd.DataFrame:
    """Rows in bench units: ``m/s`` -> ``mm/s``, ``m`` -> ``um``, the unit in the feature name.

    Parameters
    ----------
    rows : DataFrame
        Feature rows with ``feature``, ``unit`` and the ``value_columns``.
    value_columns : tuple of str
        Columns in the row's unit (e.g. also ``predicted_value``, ``abs_error``).

    Returns
    -------
    DataFrame
        A copy; ``velocity_rms`` (m/s) becomes ``velocity_rms_mm_s`` (mm/s), and so on.
    """
    out = rows.copy()
    converted = bench_unit_arrays(
        out["unit"].astype(object).to_numpy(), out["feature"].astype(object).to_numpy()
    )
    if converted is None:
        return out
    factors, new_unit, feature = converted
    for col in value_columns:
        if col not in out.columns:
            continue
        if out[col].dtype == np.float64:  # x * 1.0 is x (NaN stays NaN): one vector product
            out[col] = out[col].to_numpy() * factors
        else:
            hit = factors != 1.0
            out.loc[hit, col] = out.loc[hit, col].astype("float64") * factors[hit]
    out["feature"] = pd.Series(feature, index=out.index).astype(rows["feature"].dtype)
    out["unit"] = pd.Series(new_unit, index=out.index).astype(rows["unit"].dtype)
    return out


PARTITION_SCHEMA = pa.schema([pa.field(k, pa.string()) for k in PARTITION_KEYS])

_PART_RE = re.compile(r"^part-([0-9a-f]{8,64})\.parquet$")
_VALUE_RE = re.compile(r"^[A-Za-z0-9_.+-]+$")
_PART_GLOB = "/".join(f"{k}=*" for k in PARTITION_KEYS) + "/part-*.parquet"


def file_schema(extra: pa.Schema | None = None) -> pa.Schema:
    """Schema of one run file: run fields, feature fields, then ``extra`` (no partition keys)."""
    fields = [*RUN_FIELDS, *FEATURE_FIELDS, *(extra or pa.schema([]))]
    names = [f.name for f in fields]
    clash = sorted({n for n in names if names.count(n) > 1} | (set(names) & set(PARTITION_KEYS)))
    if clash:
        raise UsageError(f"extra dataset columns clash with fixed ones: {', '.join(clash)}")
    return pa.schema(fields)


def partition_dir(root: Path, source: str, fault: str) -> Path:
    """``root/source=<source>/fault=<fault>``; values must be plain identifiers."""
    for name, value in (("source", source), ("fault", fault)):
        if not _VALUE_RE.match(value):
            raise UsageError(
                f"{name} {value!r} cannot be a partition value: use letters, digits and _.+-"
            )
    return root / f"source={source}" / f"fault={fault}"


def write_run(
    root: str | Path,
    rows: pd.DataFrame,
    *,
    key: str,
    source: str,
    fault: str,
    extra: pa.Schema | None = None,
) -> Path:
    """Write one run's rows as ``part-<key>.parquet`` in its partition; return the path.

    ``rows`` has the columns of :func:`file_schema` (``extra`` included; ``detected`` and
    ``text`` may be left out: null, ``recorded_run_id``: the ``run_id``); values are cast to
    that schema, so every file of a dataset has the same types. The write is atomic (a
    temporary file renamed into place). Same as :func:`write_run_file` of
    :func:`encode_run`.
    """
    _check_key(key)
    return write_run_file(root, encode_run(rows, extra=extra), key=key, source=source, fault=fault)


def encode_run(rows: pd.DataFrame, *, extra: pa.Schema | None = None) -> bytes:
    """The bytes of one run's Parquet file (see :func:`write_run`): what a batch task returns.

    Encoding on the worker sends the client a compressed file (about 12 KiB for a recording's
    308 rows) instead of a pickled frame (140 KiB), and leaves the client only the write.
    """
    schema = file_schema(extra)
    nulls, copy_id = _fills(rows.columns)
    fill: dict[str, Any] = {
        c: pd.Series([None] * len(rows), index=rows.index, dtype=object) for c in nulls
    }
    if copy_id:
        fill["recorded_run_id"] = rows["run_id"]  # a run without an id of its own
    rows = rows.assign(**fill)
    _check_complete(schema, rows.columns)
    table = pa.Table.from_pandas(rows.loc[:, schema.names], schema=schema, preserve_index=False)
    return _file_bytes(table.replace_schema_metadata(None))  # no pandas metadata: reproducible


def encode_run_columns(cols: dict[str, Any], *, extra: pa.Schema | None = None) -> bytes:
    """:func:`encode_run` of the frame ``pd.DataFrame(cols)``, byte for byte, without pandas.

    ``cols`` maps each column of the file schema (the optional ones may be left out) to a
    sequence of one run's values; NaN in a float column is null, as pandas writes it. Making
    the frame and converting it back cost a batch task more than the Parquet encoding itself.
    """
    schema = file_schema(extra)
    n = len(next(iter(cols.values()))) if cols else 0
    nulls, copy_id = _fills(cols)
    full = {**cols, **dict.fromkeys(nulls, [None] * n)}
    if copy_id:
        full["recorded_run_id"] = cols["run_id"]
    _check_complete(schema, full)
    arrays = [pa.array(full[f.name], type=f.type, from_pandas=True) for f in schema]
    return _file_bytes(pa.Table.from_arrays(arrays, schema=schema))


def _fills(present: Any) -> tuple[list[str], bool]:
    """What a run's columns lack: optional columns (written as null), ``recorded_run_id``.

    The flag is True when ``recorded_run_id`` is missing but ``run_id`` is there (a run
    without an id of its own: the run id is copied).
    """
    nulls = [c for c in OPTIONAL_FEATURE_COLUMNS if c not in present]
    return nulls, "recorded_run_id" not in present and "run_id" in present


def _check_complete(schema: pa.Schema, present: Any) -> None:
    missing = [n for n in schema.names if n not in present]
    if missing:
        raise UsageError(f"run rows lack column(s) {', '.join(missing)}")


def _file_bytes(table: pa.Table) -> bytes:
    """The run file's bytes: ``table`` as zstd-compressed Parquet."""
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink, compression="zstd")
    return bytes(sink.getvalue())


def write_run_file(root: str | Path, data: bytes, *, key: str, source: str, fault: str) -> Path:
    """Write the encoded run ``data`` (:func:`encode_run`) atomically as its partition's file."""
    _check_key(key)
    part = partition_dir(Path(root), source, fault)
    part.mkdir(parents=True, exist_ok=True)
    final = part / f"part-{key}.parquet"
    tmp = part / f".part-{key}.parquet.tmp"
    tmp.write_bytes(data)
    os.replace(tmp, final)
    return final


def _check_key(key: str) -> None:
    if not _PART_RE.match(f"part-{key}.parquet"):
        raise UsageError(f"run key must be 8..64 lowercase hex characters, got {key!r}")


def done_keys(root: str | Path) -> set[str]:
    """Keys of the runs already in the dataset at ``root`` (empty if it does not exist)."""
    base = Path(root)
    if not base.is_dir():
        return set()
    keys = set()
    for p in base.glob(_PART_GLOB):
        m = _PART_RE.match(p.name)
        if m:
            keys.add(m.group(1))
    return keys


def run_id_claims(root: str | Path) -> tuple[dict[str, set[str]], set[str]]:
    """Which content keys claim each recorded run id in the dataset, and the run ids in use.

    Parameters
    ----------
    root : path
        The dataset (missing or empty: no claims).

    Returns
    -------
    claims : dict of str to set of str
        ``recorded_run_id`` -> the ``content_hash`` values of the runs that carry it.
    used : set of str
        Every ``run_id`` already written.
    """
    claims: dict[str, set[str]] = {}
    used: set[str] = set()
    if not done_keys(root):
        return claims, used
    dataset = open_dataset(root)
    names = set(dataset.schema.names)
    cols = [c for c in ("run_id", "recorded_run_id", "content_hash") if c in names]
    table = dataset.to_table(columns=cols).group_by(cols).aggregate([])
    for row in table.to_pylist():
        used.add(row["run_id"])
        claims.setdefault(row.get("recorded_run_id") or row["run_id"], set()).add(
            row["content_hash"]
        )
    return claims, used


def unique_run_id(base: str, key: str, claims: Mapping[str, set[str]], used: set[str]) -> str:
    """The dataset's run id for a run whose recording says ``base``.

    ``base`` itself when no other content claims it, else ``base~<key[:12]>`` (two
    recordings never share a run id).

    Parameters
    ----------
    base : str
        The recorded run id.
    key : str
        The run's content key (hex).
    claims : mapping
        ``base`` -> content keys claiming it (this batch's and the dataset's).
    used : set of str
        Run ids already written.

    Returns
    -------
    str
        The run id; deterministic for a given dataset and batch (not for completion order).
    """
    others = claims.get(base, set()) - {key}
    if not others and base not in used:
        return base
    return f"{base}~{key[:12]}"


def open_dataset(root: str | Path) -> pads.Dataset:
    """The dataset at ``root`` as a ``pyarrow.dataset.Dataset`` with its partition columns."""
    base = Path(root)
    if not base.is_dir():
        raise FileNotFoundError(2, "No such dataset directory", str(base))
    # the run files only (an explicit list): a stray file in the directory cannot break reading
    files = sorted(str(p) for p in base.glob(_PART_GLOB) if _PART_RE.match(p.name))
    try:
        return pads.dataset(
            files,
            format="parquet",
            partitioning=pads.partitioning(PARTITION_SCHEMA, flavor="hive"),
            partition_base_dir=str(base),
        )
    except (pa.ArrowInvalid, OSError) as exc:  # a run file that is not Parquet
        raise UsageError(f"{not_a_dataset(base)}: {str(exc).splitlines()[0]}") from None


def not_a_dataset(root: str | Path) -> str:
    """``"ROOT is not a gearbench batch dataset"`` with why when ``_batch.json`` is missing."""
    why = "" if manifest_path(root).is_file() else f" (no {MANIFEST_NAME})"
    return f"{root} is not a gearbench batch dataset{why}"


def read_dataset(
    root: str | Path, *, columns: list[str] | None = None, where: Any = None
) -> pd.DataFrame:
    """Read the dataset (or ``columns`` of the rows matching the pyarrow expression ``where``).

    Rows come sorted by (``source``, ``start_time``, ``run_id``, ``channel``, ``feature``), so two
    datasets with the same content read back equal whatever order their runs finished in.
    """
    dataset = open_dataset(root)
    if not dataset.files:  # nothing written yet: the fixed columns, no rows
        schema = pa.schema([*file_schema(), *PARTITION_SCHEMA])
        empty = schema.empty_table()
        table = empty.select(columns) if columns is not None else empty
    else:
        table = dataset.to_table(columns=columns, filter=where)
    df = table.to_pandas()
    order = [c for c in ("source", "start_time", "run_id", "channel", "feature") if c in df.columns]
    if order:
        df = df.sort_values(order, kind="stable", na_position="first")
    return df.reset_index(drop=True)


def manifest_path(root: str | Path) -> Path:
    """Path of the dataset's manifest (``_batch.json`` in ``root``)."""
    return Path(root) / MANIFEST_NAME


def check_manifest(
    root: str | Path, kind: str, options: Mapping[str, Any], *, create: bool = True
) -> None:
    """Check that the dataset was made by the same kind and options; create ``_batch.json``.

    Mixing runs analysed with different options (or sweeps with recordings) in one dataset
    would make the skip-by-key wrong, so a mismatch is a :class:`UsageError`.

    Parameters
    ----------
    root : path
        The dataset directory.
    kind : str
        ``analyze`` or ``sweep``.
    options : mapping
        The options that change the rows (JSON values).
    create : bool
        Write ``_batch.json`` when it is missing. ``False``: only check (a batch checks first
        and writes the manifest with its first run, so a batch that never got to run, e.g.
        because its scheduler was unreachable, leaves no directory behind).
    """
    path = manifest_path(root)
    want = {"format": FORMAT_NAME, "version": FORMAT_VERSION, "kind": kind, "options": options}
    want = json.loads(json.dumps(want, sort_keys=True))  # normalise tuples etc.
    if path.exists():
        try:
            have = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise UsageError(f"{path} is not a gearbench batch manifest ({exc})") from None
        if have != want:
            diff = _describe_diff(have, want)
            raise UsageError(
                f"dataset {Path(root)} was made with different settings ({diff}); "
                "use another output directory or the same options"
            )
        return
    if Path(root).is_dir() and any(Path(root).iterdir()):
        raise UsageError(
            f"output directory {Path(root)} is not empty and has no {MANIFEST_NAME}: "
            "refusing to write a batch dataset into it"
        )
    if not create:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{MANIFEST_NAME}.tmp")
    tmp.write_text(json.dumps(want, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def _describe_diff(have: Mapping[str, Any], want: Mapping[str, Any], prefix: str = "") -> str:
    parts = []
    for k in sorted(set(have) | set(want)):
        a, b = have.get(k), want.get(k)
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            sub = _describe_diff(a, b, f"{prefix}{k}.")
            if sub:
                parts.append(sub)
        elif a != b:
            parts.append(f"{prefix}{k}: dataset has {a!r}, now {b!r}")
    return "; ".join(parts)
