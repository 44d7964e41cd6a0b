"""The committed example recordings analyse to the numbers of the fixture.

``tests/data/analyze_examples.json`` holds every leaf of ``gearbench analyze REC --json`` for
the three ``recordings/example_*.mcap``. It was first captured with the code of commit 96c5319
(before ``processing/analysis.py`` became a package, the refactor this test guarded); it is
rewritten by ``tests/data/make_analyze_examples.py`` only for a deliberate change of the
analysis or of the examples (last: the TSA removes every in-band mesh harmonic by default, and
the examples were re-recorded with the card's filters settled at the start; docs/condition.md;
then the TSA's uniform-sample spline and the block-moment DTFT of issue 18, which moved the TSA
indicators by at most 1.4e-10 relative, the rounding of the former angle-coordinate spline;
then the mesh baseband's polyphase decimation and the compiled block moments of issue 18,
float32 and summation rounding: the speed profile's rpm by ~1e-11 relative and its scatter
``uncertainty_rpm`` by up to 4e-6 relative, the kurtosis by up to 4e-15, nothing else).
Every number must agree to 1e-12 relative (the same arithmetic in the same order gives the same
doubles; the margin only covers printing), every string and flag exactly; fields added since
are allowed.
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BEFORE = json.loads((ROOT / "tests" / "data" / "analyze_examples.json").read_text())
# the fixture's own generator: the same flattening of the same command
_SPEC = importlib.util.spec_from_file_location(
    "make_analyze_examples", ROOT / "tests" / "data" / "make_analyze_examples.py"
)
assert _SPEC is not None and _SPEC.loader is not None
MAKE = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(MAKE)


@pytest.mark.parametrize(
    ("name", "threads"),
    [(n, "0") for n in sorted(BEFORE["documents"])] + [("example_tooth_crack", "2")],
)
def test_example_analyses_as_before(
    name: str, threads: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Integrating inline (the default) or on the two helper threads gives the same numbers."""
    monkeypatch.setenv("GEARBENCH_INTEGRATION_THREADS", threads)
    now = MAKE.document(ROOT / "recordings" / f"{name}.mcap")
    before = dict(BEFORE["documents"][name])
    assert now.pop("/warnings") == before.pop("/warnings")
    assert len(before) > 500  # the fixture holds the whole document
    for key, old in before.items():
        assert key in now, f"{key} vanished from the JSON"
        new = now[key]
        if isinstance(old, float) and isinstance(new, float):
            assert math.isclose(new, old, rel_tol=1e-12, abs_tol=1e-300), (key, old, new)
        else:
            assert new == old, (key, old, new)
