"""Gear geometry, PE mesh stiffness, Fourier series and ISO 1328-1 against known values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gerotor_ros.core.errors import ParameterError
from gerotor_ros.core.model.gears import (
    Gear,
    Material,
    fourier_series,
    hertz_stiffness,
    idler_mesh_phase,
    iso1328_tolerances_um,
    mesh_geometry,
    pe_mesh_stiffness,
    rectangular_mesh_stiffness,
    tooth_compliance,
)

G1, G2, G3 = Gear(36, bore_m=20e-3), Gear(31, bore_m=16e-3), Gear(24, bore_m=15e-3)
STEEL = Material()


def test_involute_geometry_of_the_study_gears():
    assert G1.base_radius_m * 2e3 == pytest.approx(67.658, abs=1e-3)
    assert G3.base_radius_m * 2e3 == pytest.approx(45.105, abs=1e-3)
    assert (G2.tip_radius_m * 2e3, G2.root_radius_m * 2e3) == pytest.approx((66.0, 57.0))
    assert G1.base_pitch_m * 1e3 == pytest.approx(5.904, abs=1e-3)


def test_contact_ratio_matches_the_closed_form():
    for a, b, expected in ((G1, G2, 1.677), (G2, G3, 1.631)):
        geom = mesh_geometry(a, b)
        aw = a.pressure_angle_rad
        closed = (
            math.sqrt(a.tip_radius_m**2 - a.base_radius_m**2)
            + math.sqrt(b.tip_radius_m**2 - b.base_radius_m**2)
            - geom.center_distance_m * math.sin(aw)
        ) / (math.pi * a.module_m * math.cos(aw))
        assert geom.contact_ratio == pytest.approx(closed, rel=1e-12)
        assert geom.contact_ratio == pytest.approx(expected, abs=1e-3)


def test_inertias_of_solid_discs():
    assert G1.inertia_kg_m2(STEEL) == pytest.approx(2.471e-4, rel=1e-3)
    assert G2.inertia_kg_m2(STEEL) == pytest.approx(1.360e-4, rel=1e-3)
    assert G3.inertia_kg_m2(STEEL) == pytest.approx(4.862e-5, rel=1e-3)


def test_hertz_stiffness_is_the_yang_sun_constant():
    assert 1e9 / hertz_stiffness(STEEL, 12e-3) == pytest.approx(0.469, abs=1e-3)


def test_compliance_breakdown_at_mid_contact_matches_the_reference_prototype():
    # docs/model.md, "Mesh stiffness": driver 0.214/0.793/0.025/2.296, driven 0.229/0.798/0.024/2.415 (1e-9 m/N).
    geom = mesh_geometry(G1, G2)
    s = geom.contact_length_m / 2
    u1 = (geom.t1_a_m + s) / G1.base_radius_m
    u2 = (geom.t1_t2_m - geom.t1_a_m - s) / G2.base_radius_m
    for gear, u, ref in (
        (G1, u1, (0.214, 0.793, 0.025, 2.296)),
        (G2, u2, (0.229, 0.798, 0.024, 2.415)),
    ):
        c = tooth_compliance(gear, np.array([u]), STEEL)
        got = [float(v[0]) * 1e9 for v in (c.bending, c.shear, c.axial, c.fillet)]
        assert got == pytest.approx(ref, abs=2e-3)


def test_pe_mesh_stiffness_levels_and_fourier_ratios():
    c12 = pe_mesh_stiffness(G1, G2, STEEL, 512)
    assert c12.mean_n_m == pytest.approx(2.089e8, rel=2e-3)
    assert np.max(c12.stiffness_n_m) == pytest.approx(2.47e8, rel=3e-3)
    assert np.min(c12.stiffness_n_m) == pytest.approx(1.36e8, rel=3e-3)
    series = fourier_series(c12, 10)
    assert series.ratios[:3] == pytest.approx([0.2845, 0.1323, 0.0052], abs=2e-3)
    assert series.phase_rad[:2] == pytest.approx([-2.125, -1.106], abs=5e-3)
    # Two pairs share the load for the first (eps - 1) of the cycle.
    double = c12.tau < c12.contact_ratio - 1
    assert np.min(c12.stiffness_n_m[double]) > np.max(c12.stiffness_n_m[~double])


def test_fourier_series_reconstructs_the_stiffness_curve():
    curve = pe_mesh_stiffness(G2, G3, STEEL, 256)
    full = fourier_series(curve, 128).evaluate(curve.tau)
    assert np.allclose(full, curve.stiffness_n_m, rtol=1e-10)
    err = [
        np.sqrt(np.mean((fourier_series(curve, n).evaluate(curve.tau) - curve.stiffness_n_m) ** 2))
        for n in (5, 10, 20, 40)
    ]
    assert all(a > b for a, b in zip(err, err[1:]))  # truncation error falls with N
    assert err[1] / curve.mean_n_m < 0.05


def test_rectangular_wave_series_matches_the_closed_form():
    ks, kd, eps = 1.37e8, 2.47e8, 1.677
    curve = rectangular_mesh_stiffness(ks, kd, eps, 4096)
    series = fourier_series(curve, 5)
    w = eps - 1
    n = np.arange(1, 6)
    amplitude = 2 * (kd - ks) / (n * np.pi) * np.abs(np.sin(n * np.pi * w))
    assert series.mean == pytest.approx(ks + w * (kd - ks), rel=1e-3)
    assert series.amplitude == pytest.approx(amplitude, rel=5e-3, abs=2e5)


def test_iso_1328_grade_7_tolerances_of_the_study_gears():
    # docs/model.md, "Static transmission error" table (um) for m = 2, b = 12.
    expected = {
        72: dict(f_pt=11.2, F_p=36.4, F_alpha=14.2, f_f_alpha=11.0, f_H_alpha=9.0,
                 F_beta=14.5, f_i_prime=23.8, F_r=29.1),
        48: dict(f_pt=10.9, F_p=32.5, F_alpha=13.5, f_f_alpha=10.4, f_H_alpha=8.6,
                 F_beta=14.2, f_i_prime=23.1, F_r=26.0),
    }  # fmt: skip
    for d, values in expected.items():
        got = iso1328_tolerances_um(d, 2, 12, 7)
        for key, value in values.items():
            assert got[key] == pytest.approx(value, abs=0.06), key


def test_iso_1328_grades_scale_by_root_two_and_grade_5_is_the_formula():
    g5 = iso1328_tolerances_um(100, 3, 20, 5)
    assert g5['f_pt'] == pytest.approx(0.3 * (3 + 0.4 * 10) + 4)
    assert g5['F_p'] == pytest.approx(0.3 * 3 + 1.25 * 10 + 7)
    g6 = iso1328_tolerances_um(100, 3, 20, 6)
    assert g6['F_alpha'] / g5['F_alpha'] == pytest.approx(math.sqrt(2))


@pytest.mark.parametrize(
    ('make', 'message'),
    [
        (lambda: Gear(0), 'integer number of teeth'),
        (lambda: Gear(36, module_m=-1e-3), 'module_m must be positive'),
        (lambda: Gear(24, bore_m=0.1), 'does not fit inside the root circle'),
        (lambda: iso1328_tolerances_um(72, 2, 12, 13), 'grade must be an integer 0..12'),
        (lambda: mesh_geometry(Gear(36), Gear(31, module_m=3e-3)), 'same module'),
    ],
)
def test_bad_gear_data_is_rejected_clearly(make, message):
    with pytest.raises(ParameterError, match=message):
        make()


def test_idler_mesh_phase_of_the_150_degree_layout_and_its_sensitivity():
    # docs/model.md, "Static transmission error" (mesh phase): gamma = 0.387 for the section-3 gears at a 150 deg layout; one degree
    # of layout moves gamma by z2 / 360.
    gamma = idler_mesh_phase(G2, G3, math.radians(150.0))
    assert gamma == pytest.approx(0.387, abs=1e-3)
    step = idler_mesh_phase(G2, G3, math.radians(151.0)) - gamma
    assert step == pytest.approx(31 / 360, rel=1e-9)
