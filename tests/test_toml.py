"""Parameters round-trip through TOML; unknown keys are errors, not silent defaults."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from acquisition import RunMetadata
from gearbench.config import dumps_toml, load_toml, loads_toml, save_toml
from gearbench.errors import UsageError
from models import GearPair, Material, OperatingPoint, ParameterError


def test_gear_pair_round_trip(tmp_path: Path) -> None:
    g = GearPair(
        teeth_pinion=31,
        teeth_gear=67,
        face_width_m=0.025,
        mass_gear_kg=3.5,
        material=Material(poisson_ratio=0.3),
    )
    p = save_toml(g, tmp_path / "sub" / "pair.toml")
    back = load_toml(GearPair, p)
    assert back == g
    assert back.mass_pinion_kg is None  # unset stays unset
    assert "teeth_pinion = 31" in p.read_text()


@settings(max_examples=50, deadline=None)
@given(
    rpm=st.floats(min_value=1.0, max_value=1e5, allow_nan=False),
    torque=st.floats(min_value=0.0, max_value=1e4, allow_nan=False),
    z=st.integers(min_value=18, max_value=200),
    seed=st.one_of(st.none(), st.integers(min_value=0, max_value=2**63 - 1)),
    note=st.text(max_size=40),
)
def test_run_metadata_round_trip(
    rpm: float, torque: float, z: int, seed: int | None, note: str
) -> None:
    md = RunMetadata(
        operating_point=OperatingPoint(rpm, torque),
        gear_pair=GearPair(teeth_pinion=z, teeth_gear=z + 20),
        fault="tooth_crack",
        seed=seed,
        operator_note=note,
    )
    assert loads_toml(RunMetadata, dumps_toml(md)) == md


def test_unknown_key_is_an_error() -> None:
    with pytest.raises(ParameterError, match=r"unknown key\(s\) teeth_pinon in GearPair"):
        loads_toml(GearPair, "teeth_pinon = 30\n")
    with pytest.raises(ParameterError, match=r"unknown key\(s\) young in GearPair.material"):
        loads_toml(GearPair, "[material]\nyoung = 1\n")
    with pytest.raises(UsageError, match=r"pair\.toml"):
        loads_toml(GearPair, "teeth = = 3", where="pair.toml")
    # values are validated by the dataclass itself after loading:
    with pytest.raises(ParameterError, match="module_m"):
        loads_toml(GearPair, "module_m = 0.0\n")
    assert math.isclose(loads_toml(GearPair, "module_m = 3\n").module_m, 3.0)


def test_binary_or_directory_parameter_file_is_a_usage_error(tmp_path: Path) -> None:
    from gearbench.config import read_toml_table

    blob = tmp_path / "params.toml"
    blob.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
    with pytest.raises(UsageError, match=r"not a TOML file \(not UTF-8 text\)"):
        load_toml(GearPair, blob)
    with pytest.raises(UsageError, match="not a TOML file"):
        read_toml_table(blob)
    with pytest.raises(UsageError, match="is a directory"):
        read_toml_table(tmp_path)


def test_unknown_keys_can_be_dropped_for_metadata_from_newer_writers() -> None:
    from models.serde import from_dict, to_dict

    md = RunMetadata(fault="wear", seed=3)
    data = to_dict(md)
    data["new_top_level_key"] = 1
    data["gear_pair"]["new_nested_key"] = "x"
    with pytest.raises(ParameterError, match="new_top_level_key"):
        from_dict(RunMetadata, data)  # strict by default, as for files people write
    assert from_dict(RunMetadata, data, unknown="ignore") == md
