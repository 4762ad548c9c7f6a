"""Submodels against closed forms and each other."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robotprint.materials import droplet_properties, hashin_shtrikman, mixture
from robotprint.physics import coulomb, drag
from robotprint.physics.thermal import bed_contact, bed_temperature


def test_chow_is_continuous_at_its_breakpoints_except_the_drag_crisis():
    law = drag.CHOW
    below = lambda re: drag.coefficient(re * (1 - 1e-12), law)  # noqa: E731
    above = lambda re: drag.coefficient(re * (1 + 1e-12), law)  # noqa: E731
    assert below(1.0) == pytest.approx(above(1.0), rel=1e-9)  # 24 both sides
    assert below(400.0) == pytest.approx(above(400.0), rel=1e-3)  # 0.5004 vs 0.5
    assert below(2e6) == pytest.approx(above(2e6), rel=1e-2)  # 0.1813 vs 0.18
    # Chow's fit drops at Re = 3e5 (the drag crisis): 0.5 -> 0.080, by design
    assert below(3e5) == 0.5
    assert above(3e5) == pytest.approx(0.000366 * 3e5**0.4275, rel=1e-9)


def test_chow_matches_the_numpy_reference_over_all_regimes():
    re = np.logspace(-3, 8, 400)
    for name, code in (("chow", drag.CHOW), ("chow-seed-typo", drag.CHOW_SEED_TYPO),
                       ("stokes", drag.STOKES)):
        ref = drag.coefficient_numpy(re, name)
        got = np.array([drag.coefficient(r, code) for r in re])
        np.testing.assert_allclose(got, ref, rtol=1e-14)


def test_seed_typo_overstates_drag_about_15x_at_re_100():
    ratio = drag.coefficient(100.0, drag.CHOW_SEED_TYPO) / drag.coefficient(100.0, drag.CHOW)
    assert 14 < ratio < 16


def test_hashin_shtrikman_brackets_and_collapses():
    k1, k2 = 10.0, 20.0
    assert hashin_shtrikman(k1, k2, 0.0) == pytest.approx((k1, k1), rel=1e-14)
    assert hashin_shtrikman(k1, k2, 1.0) == pytest.approx((k2, k2), rel=1e-14)
    for nu in np.linspace(0.01, 0.99, 50):
        lo, hi = hashin_shtrikman(k1, k2, nu)
        harmonic = 1 / ((1 - nu) / k1 + nu / k2)
        arithmetic = (1 - nu) * k1 + nu * k2
        # HS bounds lie strictly inside the Wiener bounds
        assert harmonic < lo < hi < arithmetic
        # swapping the phases changes nothing
        assert hashin_shtrikman(k2, k1, 1 - nu) == pytest.approx((lo, hi), rel=1e-13)
    # the lower bound is Maxwell's formula for spheres of phase 2 in phase 1
    nu = 0.25
    maxwell = k1 * (k2 + 2 * k1 + 2 * nu * (k2 - k1)) / (k2 + 2 * k1 - nu * (k2 - k1))
    assert hashin_shtrikman(k1, k2, nu)[0] == pytest.approx(maxwell, rel=1e-13)


def test_droplet_properties_of_the_assignment(assignment):
    props = droplet_properties(assignment.droplet, assignment.material)
    volume = 4 / 3 * math.pi * 1e-9
    assert props.mass == pytest.approx(3250 * volume, rel=1e-14)
    assert props.charge == pytest.approx(0.25e-3 * volume, rel=1e-14)
    assert mixture(2000, 7000, 0.25) == 3250


def test_field_kernel_equals_direct_summation(assignment):
    from robotprint.physics.model import pixel_array

    pixels = pixel_array(assignment)
    rng = np.random.default_rng(1)
    points = rng.uniform([-0.5, 0.001, -0.5], [0.5, 1.0, 0.5], size=(200, 3))
    ref = coulomb.field_numpy(points, assignment.pixel_positions(), assignment.pixel_charges(),
                              assignment.bed.softening_length)
    work = np.empty((3, pixels.shape[1]))
    # the pixel array holds charges relative to the uniform charge, -8e-5 C
    got = -8e-5 * np.array([coulomb.field(*p, pixels, 1e-12, work) for p in points])
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=0)
    ex, ey, ez = (np.empty(200) for _ in range(3))
    coulomb.field_many(points[:, 0].copy(), points[:, 1].copy(), points[:, 2].copy(), 200,
                       pixels, 1e-12, ex, ey, ez)
    np.testing.assert_array_equal(-8e-5 * np.column_stack([ex, ey, ez]), got)  # same bits


def test_field_is_finite_on_a_pixel(assignment):
    from robotprint.physics.model import pixel_array

    pixels = pixel_array(assignment)
    work = np.empty((3, pixels.shape[1]))
    p = assignment.pixel_positions()[37]
    e = coulomb.field(*p, pixels, assignment.bed.softening_length**2, work)
    assert np.isfinite(e).all()


def test_bed_cooling_by_conduction_alone_is_exponential(assignment):
    sc = assignment.with_overrides({"physics.convection": "off", "physics.radiation": "off"})
    contact = bed_contact(sc)
    t = np.linspace(0, 2, 9)
    got = bed_temperature(contact, np.full(9, 400.0), t)
    exact = 300 + 100 * np.exp(-contact.conduction * t)
    np.testing.assert_allclose(got, exact, rtol=0, atol=1e-8)
    # the rate constant is K pi R^2 / (d m C) with d = 2R/3
    props = droplet_properties(sc.droplet, sc.material)
    radius = sc.droplet.radius
    expected = props.conductivity * math.pi * radius**2 / (2 * radius / 3) / props.thermal_mass
    assert contact.conduction == pytest.approx(expected, rel=1e-14)
