"""Gear geometry against hand calculations (independent of the code's formulas)."""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from models import GearPair, Material, OperatingPoint, ParameterError

DEG = math.pi / 180


def test_default_pair_radii_and_contact_ratio() -> None:
    g = GearPair()
    # Hand values for m = 2 mm, z = 55/75, alpha = 20 deg: r = m z / 2, r_b = r cos(alpha).
    assert_allclose(g.pitch_radius_pinion_m, 0.055, rtol=1e-12)
    assert_allclose(g.base_radius_pinion_m, 0.055 * math.cos(20 * DEG), rtol=1e-12)
    assert_allclose(g.tip_radius_gear_m, 0.077, rtol=1e-12)
    assert_allclose(g.centre_distance_m, 0.130, rtol=1e-12)
    # Path of contact by the textbook formula, written out independently:
    rbp, rbg = 0.055 * math.cos(20 * DEG), 0.075 * math.cos(20 * DEG)
    g_alpha = (
        math.sqrt(0.057**2 - rbp**2) + math.sqrt(0.077**2 - rbg**2) - 0.130 * math.sin(20 * DEG)
    )
    assert_allclose(g.path_of_contact_m, g_alpha, rtol=1e-12)
    assert_allclose(g.contact_ratio, g_alpha / (math.pi * 0.002 * math.cos(20 * DEG)), rtol=1e-12)
    assert_allclose(g.contact_ratio, 1.794, atol=5e-4)  # planning note's figure
    assert g.path_start_m < g.pitch_point_m < g.path_end_m


def test_masses_are_solid_disks_of_pitch_radius() -> None:
    g = GearPair()
    m_p = 7850 * math.pi * 0.055**2 * 0.020
    assert_allclose(g.pinion_mass_kg, m_p, rtol=1e-12)
    assert_allclose(g.pinion_inertia_kg_m2, 0.5 * m_p * 0.055**2, rtol=1e-12)
    assert_allclose(g.pinion_mass_kg, 1.4920, atol=1e-4)
    assert_allclose(g.gear_mass_kg, 2.7744, atol=1e-4)
    g2 = GearPair(mass_pinion_kg=2.0, inertia_pinion_kg_m2=1e-3)
    assert g2.pinion_mass_kg == 2.0 and g2.pinion_inertia_kg_m2 == 1e-3


def test_static_forces_equal_torque_balance() -> None:
    f = GearPair().static_forces(165.0)
    # Acceptance: F_t = T/r_g = 2200 N, F_r = 800.7 N, F_n = 2341.2 N within 0.5 %.
    assert_allclose(f.tangential_n, 2200.0, rtol=5e-3)
    assert_allclose(f.radial_n, 800.7, rtol=5e-3)
    assert_allclose(f.normal_n, 2341.2, rtol=5e-3)
    assert_allclose(math.hypot(f.tangential_n, f.radial_n), f.normal_n, rtol=1e-12)
    assert_allclose(f.input_torque_nm, 165.0 * 55 / 75, rtol=1e-12)


def test_mesh_and_shaft_frequencies() -> None:
    g = GearPair()
    assert_allclose(g.mesh_frequency_hz(800.0), 55 * 800 / 60, rtol=1e-15)  # 733.33, not 735.97
    f_p, f_g = g.shaft_rates_hz(800.0)
    assert_allclose((f_p, f_g), (800 / 60, 800 / 60 * 55 / 75), rtol=1e-15)
    assert_allclose(g.mesh_frequency_hz(800.0), 75 * f_g, rtol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"teeth_pinion": -5}, "teeth_pinion"),
        ({"teeth_gear": 0}, "teeth_gear"),
        ({"module_m": 0.0}, "module_m"),
        ({"pressure_angle_rad": 50 * DEG}, "pressure_angle_rad"),
        ({"teeth_pinion": 12}, "undercut"),
        ({"face_width_m": -1e-3}, "face_width_m"),
        ({"profile_shift_pinion": 0.3}, "profile_shift"),
    ],
)
def test_bad_parameters_name_the_parameter(kwargs: dict, needle: str) -> None:
    with pytest.raises(ParameterError, match=needle):
        GearPair(**kwargs)


def test_bad_operating_point_and_material() -> None:
    with pytest.raises(ParameterError, match="speed_rpm must be > 0, got -1"):
        OperatingPoint(speed_rpm=-1.0)
    with pytest.raises(ParameterError, match="speed_rpm"):
        OperatingPoint(speed_rpm=float("nan"))
    with pytest.raises(ParameterError, match="poisson_ratio"):
        Material(poisson_ratio=0.6)
    assert issubclass(ParameterError, ValueError)
