"""TOML files for frozen parameter dataclasses (the app layer owns file I/O)."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any, TypeVar

import tomli_w

from gearbench.errors import UsageError
from models.serde import from_dict, to_dict

T = TypeVar("T")


def dumps_toml(obj: Any) -> str:
    """TOML text of a (nested) parameter dataclass."""
    return tomli_w.dumps(to_dict(obj))


def loads_toml(cls: type[T], text: str, *, where: str = "") -> T:
    """Build ``cls`` from TOML text; syntax errors and unknown keys raise UsageError."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{where or 'TOML'}: {exc}") from None
    return from_dict(cls, data, where=where or cls.__name__)


def save_toml(obj: Any, path: str | Path) -> Path:
    """Write ``obj`` as TOML to ``path`` (parents created) and return the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(dumps_toml(obj), encoding="utf-8")
    return p


def _read_text(p: Path) -> str:
    """The file's text; a directory or a binary file is a one-line UsageError."""
    if p.is_dir():
        raise UsageError(f"{p}: is a directory, expected a TOML file")
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise UsageError(f"{p}: not a TOML file (not UTF-8 text)") from None


def load_toml(cls: type[T], path: str | Path) -> T:
    """Read ``cls`` from the TOML file ``path``."""
    p = Path(path)
    return loads_toml(cls, _read_text(p), where=str(p))


def read_toml_table(path: str | Path) -> dict[str, Any]:
    """Read a TOML file into a dict, with one-line errors."""
    p = Path(path)
    try:
        return tomllib.loads(_read_text(p))
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"{p}: {exc}") from None
