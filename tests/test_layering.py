"""The layering of DESIGN.md, checked by import-linter (contracts in pyproject.toml).

The second test proves the check can fail: it copies the packages to a temporary tree, adds
a forbidden import, and expects ``lint-imports`` to reject it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("acquisition", "processing", "models", "gearbench")
LINT = Path(sys.executable).with_name("lint-imports")


def _lint(cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(cwd)}
    return subprocess.run(
        [str(LINT), "--no-cache"], cwd=cwd, capture_output=True, text=True, env=env, timeout=300
    )


def _copy_tree(dst: Path) -> None:
    shutil.copy(ROOT / "pyproject.toml", dst / "pyproject.toml")
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, dst / pkg, ignore=shutil.ignore_patterns("__pycache__"))


def test_layering_contracts_hold() -> None:
    r = _lint(ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "0 broken" in r.stdout


@pytest.mark.parametrize(
    ("module", "forbidden"),
    [("processing", "acquisition"), ("models", "processing"), ("acquisition", "gearbench")],
)
def test_forbidden_import_is_caught(tmp_path: Path, module: str, forbidden: str) -> None:
    _copy_tree(tmp_path)
    init = tmp_path / module / "__init__.py"
    init.write_text(init.read_text() + f"\nimport {forbidden}  # forbidden\n")
    r = _lint(tmp_path)
    assert r.returncode != 0, r.stdout
    assert "BROKEN" in r.stdout and f"{module} -> {forbidden}" in r.stdout
