"""The driver and its schemes against closed forms, conservation laws and SciPy."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import robotprint as rp
import user_submodels  # noqa: F401  (registers physics.trap = "nan-band")
from conftest import fit_slope, gravity_only
from robotprint.errors import InputError
from robotprint.forward import initial_states
from robotprint.freefall import freefall_landing
from robotprint.integrate import (
    BLOCK,
    LANES,
    SCHEMES,
    Droplets,
    Scheme,
    block_size,
    derivatives,
    integrate,
    settings_for,
)
from robotprint.integrate.many import run_many
from robotprint.integrate.schemes import register_scheme
from robotprint.integrate.sensitivities import Tangents, integrate_tangents
from robotprint.integrate.status import FAILED, LANDED, NOT_LANDED
from robotprint.physics.coulomb import pixel_array
from robotprint.physics.model import pack

# A scheme registered the way a user would: Heun's method (order 2), so the convergence
# test below covers a scheme the package does not ship as well as its own.
if "heun" not in SCHEMES:
    register_scheme(Scheme("heun", 2, np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([0.5, 0.5]),
                           np.zeros(0), "locate", "Heun's method (test)"))


def test_free_fall_against_the_closed_form(small):
    sc = gravity_only(small)
    exact = freefall_landing(sc)
    for scheme in ("rk4", "dopri5", "heun"):
        got = rp.simulate(sc, scheme=scheme).landing_position
        # constant acceleration: RK of order >= 2 is exact, up to round-off
        np.testing.assert_allclose(got, exact, rtol=0, atol=1e-12)


def _stokes_case(small):
    """Gravity and linear (Stokes) drag in a viscous medium: a closed-form trajectory."""
    sc = small.with_overrides({"physics.electric": "off", "physics.drag": "stokes",
                               "air.viscosity": 1e-3, "air.velocity": [0.3, 0.0, -0.2],
                               "numerics.duration": 0.01, "numerics.settling_time": 4.0})
    mass = 3250 * 4 / 3 * math.pi * 1e-9
    k = 6 * 1e-3 * math.pi * 1e-6 / (1e-3 * mass)  # 6 mu (pi R^2) / (R m), 1/s
    vt = np.asarray(sc.air.velocity) + np.asarray(sc.fields.gravity) / k

    def exact(r0, v0):
        pos = lambda t: r0 + vt * t + (v0 - vt) * (1 - np.exp(-k * t)) / k  # noqa: E731
        t_land = brentq(lambda t: pos(t)[1], 1e-9, 10.0, xtol=1e-15, rtol=1e-15)
        return pos(t_land)

    return sc, exact


def _landing_errors(sc, exact, scheme, steps):
    """Largest landing error of the same droplets integrated at each step size."""
    times, initial = initial_states(sc)
    droplets = Droplets(initial, sc.end_time() - times, np.zeros(times.size, np.int64))
    ref = np.array([exact(p[:3], p[3:6]) for p in initial])
    errors = []
    for dt in steps:
        numerics = sc.numerics.model_copy(update={"dt": dt})
        out = integrate(pack(sc), scheme, droplets, settings_for(numerics))
        assert (out.status == LANDED).all()
        errors.append(np.abs(out.final[:, :3] - ref).max())
    return np.array(errors)


STEPS = {1: [1e-3, 5e-4, 2.5e-4, 1.25e-4], 2: [4e-3, 2e-3, 1e-3, 5e-4],
         4: [1.6e-2, 8e-3, 4e-3, 2e-3], 5: [4e-2, 2e-2, 1e-2, 5e-3]}


@pytest.mark.parametrize("name", sorted(SCHEMES))
def test_every_scheme_converges_at_its_declared_order(small, name):
    """One test for every registered scheme: the slope of log(landing error) against
    log(dt) on the Stokes closed form is the order the scheme declares. An adaptive
    scheme is run at fixed steps of its own tableau."""
    scheme = SCHEMES[name]
    fixed = scheme.fixed_step() if scheme.adaptive else scheme
    sc, exact = _stokes_case(small)
    steps = np.array(STEPS[scheme.order])
    errors = _landing_errors(sc, exact, fixed, steps)
    slope = fit_slope(steps, errors)
    assert slope == pytest.approx(scheme.order, abs=0.3), (errors, slope)


def test_dopri5_error_falls_with_its_tolerance(small):
    sc, exact = _stokes_case(small)
    errors = []
    for tol in (1e-5, 1e-7, 1e-9):
        res = rp.simulate(sc.with_overrides({"numerics.tolerance": tol}), scheme="dopri5")
        ref = np.array([exact(p, v) for p, v in zip(res.release_position, res.release_velocity,
                                                     strict=True)])
        errors.append(np.abs(res.landing_position - ref).max())
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 1e-9


def _one_pixel(small, charge=-8e-5):
    return small.with_overrides({
        "physics.drag": "off", "bed.pixels": 1, "bed.pixel_charge": charge,
        "numerics.duration": 0.02, "arm.base": [0.0, 0.3, 0.0],
    })


def _energy_per_mass(sc, states):
    q_over_m = 0.25e-3 / 3250  # C/kg
    k = sc.bed.pixel_charge / (4 * math.pi * 8.854e-12)
    r, v = states[:, :3], states[:, 3:6]
    potential = k / np.sqrt(np.sum(r**2, 1) + sc.bed.softening_length**2)
    return 0.5 * np.sum(v**2, 1) - r @ np.asarray(sc.fields.gravity) + q_over_m * potential


def test_one_charged_pixel_without_drag_conserves_energy(small):
    sc = _one_pixel(small)
    res = rp.simulate(sc.with_overrides({"numerics.tolerance": 1e-11}), scheme="dopri5")
    assert (res.status == LANDED).all()
    e0 = _energy_per_mass(sc, np.column_stack([res.release_position, res.release_velocity]))
    e1 = _energy_per_mass(sc, np.column_stack([res.landing_position, res.landing_velocity]))
    # the field does work comparable to gravity here, so the test has teeth
    assert np.max(np.abs(e1 - e0) / np.abs(e0)) < 1e-9
    errors, dts = [], np.array([2e-3, 1e-3, 5e-4])
    for dt in dts:
        r = rp.simulate(sc.with_overrides({"numerics.dt": dt, "numerics.release_interval":
                                           int(round(2e-3 / dt))}), scheme="rk4")
        a = _energy_per_mass(sc, np.column_stack([r.release_position, r.release_velocity]))
        b = _energy_per_mass(sc, np.column_stack([r.landing_position, r.landing_velocity]))
        errors.append(np.max(np.abs(b - a)))
    assert fit_slope(dts, np.array(errors)) == pytest.approx(4, abs=0.5)


def test_drag_alone_reaches_chow_terminal_velocity(small):
    sc = small.with_overrides({
        "physics.electric": "off", "air.velocity": [0.0, 0.0, 0.0], "arm.rates": [0, 0, 0],
        "arm.base": [0.0, 300.0, 0.0], "extrusion.velocity": [0.0, 0.0, 0.0],
        "numerics.duration": 0.001, "numerics.settling_time": 60.0,
        "numerics.domain_radius": 1000.0,
    })
    mass = 3250 * 4 / 3 * math.pi * 1e-9

    def chow(re):
        return (24 / re if re < 1 else 24 / re**0.646 if re <= 400 else 0.5 if re <= 3e5
                else 0.000366 * re**0.4275 if re <= 2e6 else 0.18)

    def balance(v):
        re = 2 * 1e-3 * 1.225 * v / 1.8e-5
        return 0.5 * 1.225 * chow(re) * v * v * math.pi * 1e-6 - mass * 9.81

    terminal = brentq(balance, 0.1, 100.0, xtol=1e-14)
    res = rp.simulate(sc, scheme="dopri5")
    assert res.status[0] == LANDED
    assert np.linalg.norm(res.landing_velocity[0]) == pytest.approx(terminal, rel=1e-7)


def test_lumped_cooling_in_flight_is_exponential(small):
    sc = small.with_overrides({"physics.radiation": "off", "physics.drag_heating": "off",
                               "physics.electric": "off"})
    res = rp.simulate(sc, scheme="dopri5")
    rate = 100.0 * 4 * math.pi * 1e-6 / (3250 * 1000 * 4 / 3 * math.pi * 1e-9)
    exact = 325 + (400 - 325) * np.exp(-rate * res.flight_time)
    np.testing.assert_allclose(res.landing_temperature, exact, rtol=1e-9)


def test_seed_scheme_reproduces_the_printed_algorithm(assignment):
    """A literal transcription of the printed MATLAB Part 1 loop, on a small case."""
    sc = assignment.with_overrides({"numerics.duration": 0.2, "bed.pixels": 3,
                                    "bed.softening_length": 0.0, "numerics.scheme": "seed",
                                    "arm.base": [0.0, -0.1, 0.0]})
    res = rp.simulate(sc)
    dt, n_d = 1e-3, 200
    n_t = round(1.2 * n_d)
    r0, th0 = np.array(sc.arm.base), np.array(sc.arm.initial_angles)
    w, L = np.array(sc.arm.rates), np.array(sc.arm.link_lengths)
    volume = 4 / 3 * math.pi * 1e-9
    m_i, q_i = 3250 * volume, 0.25e-3 * volume
    line = np.linspace(-0.4, 0.4, 3)
    gx, gz = np.meshgrid(line, line)
    r_p = np.column_stack([gx.ravel(order="F"), np.zeros(9), gz.ravel(order="F")])
    q_p, eps = -8e-5, 8.854e-12
    v_f, rho_a, mu_f, R = np.array([0.5, 0, 0.5]), 1.225, 1.8e-5, 1e-3
    A_i, F_g, del_v = math.pi * R**2, np.array([0, -9.81 * m_i, 0]), np.array([0, -1.2, 0])
    theta = th0.copy()
    r_drop, v_drop = np.full((n_d, 3), np.nan), np.full((n_d, 3), np.nan)
    t_fly = np.full(n_d, np.nan)
    for i in range(1, n_t + 1):
        if i <= n_d:
            theta = theta + w * dt
            r_drop[i - 1] = r0 + [L[0] * math.cos(theta[0]) + L[1] * math.cos(theta[1])
                                  + L[2] * math.sin(theta[2]),
                                  L[0] * math.sin(theta[0]) + L[1] * math.sin(theta[1]),
                                  L[2] * math.cos(theta[2])]
            v_drop[i - 1] = [-L[0] * w[0] * math.sin(theta[0]) - L[1] * w[1] * math.sin(theta[1])
                             + L[2] * w[2] * math.cos(theta[2]),
                             L[0] * w[0] * math.cos(theta[0]) + L[1] * w[1] * math.cos(theta[1]),
                             -L[2] * w[2] * math.sin(theta[2])] + del_v
        for k in range(min(i, n_d)):
            if r_drop[k, 1] <= 0:
                r_drop[k, 1] = 0
                if np.isnan(t_fly[k]):
                    t_fly[k] = i
            else:
                d = r_drop[k] - r_p
                F_elec = np.sum(q_p * q_i / (4 * math.pi * eps * np.linalg.norm(d, axis=1)[:, None]
                                             ** 3) * d, axis=0)
                rel = v_f - v_drop[k]
                Re = 2 * R * rho_a * np.linalg.norm(rel) / mu_f
                CD = (24 / Re if Re < 1 else 24 / Re**0.646 if Re <= 400 else 0.5 if Re <= 3e5
                      else 0.000366 * Re**0.4275 if Re <= 2e6 else 0.18)
                F_drag = 0.5 * rho_a * CD * np.linalg.norm(rel) * rel * A_i
                F_tot = F_g + F_drag + F_elec
                r_drop[k] = r_drop[k] + dt * v_drop[k]
                v_drop[k] = v_drop[k] + dt / m_i * F_tot
    landed = ~np.isnan(t_fly)
    assert 0 < landed.sum() < n_d  # the case has landed and unlanded droplets
    np.testing.assert_array_equal(res.status == LANDED, landed)
    assert (res.status[~landed] == NOT_LANDED).all()
    np.testing.assert_allclose(res.landing_position[landed], r_drop[landed], rtol=0, atol=1e-12)
    flight_steps = t_fly[landed] - np.arange(1, n_d + 1)[landed]
    np.testing.assert_array_equal(np.rint(res.flight_time[landed] / dt), flight_steps)


def test_integration_agrees_with_scipy_on_the_same_right_hand_side(assignment):
    """The driver (dopri5 at a tight tolerance, landing located) against SciPy's DOP853
    integrating the same compiled right-hand side, with SciPy's own event location."""
    sc = assignment.with_overrides({"physics.lorentz": "on", "physics.magnetic": "gradient",
                                    "droplet.magnetic_coefficient": 1e-6,
                                    "fields.magnetic_field": [0.2, 0.1, -0.3],
                                    "numerics.tolerance": 1e-12})
    model = pack(sc)
    converged = rp.simulate(sc)
    event = lambda t, s: s[1]  # noqa: E731
    event.terminal, event.direction = True, -1
    for i in range(0, sc.release_times().size, 300):
        s0 = np.concatenate([converged.release_position[i], converged.release_velocity[i],
                             [400.0]])
        sol = solve_ivp(lambda t, s: derivatives(model, s)[0], (0, 2.0), s0, method="DOP853",
                        rtol=1e-13, atol=1e-14, events=event)
        assert np.linalg.norm(sol.y_events[0][0][:3] - converged.landing_position[i]) < 1e-8
        assert sol.t_events[0][0] == pytest.approx(converged.flight_time[i], abs=1e-10)


def test_a_droplet_falling_onto_a_pixel_is_finite_and_reported(assignment):
    # a 9 x 9 grid has a pixel at the centre; by symmetry the drop falls straight onto it
    pixel = np.zeros(3)
    sc = assignment.with_overrides({
        "bed.pixels": 9, "arm.rates": [0, 0, 0], "air.velocity": [0, 0, 0],
        "numerics.duration": 0.005,
        "arm.base": [pixel[0] - 0.2, 0.5, pixel[2] - 0.08], "numerics.settling_time": 0.5,
    })
    for scheme in SCHEMES:
        res = rp.simulate(sc, scheme=scheme)
        for name in ("landing_position", "landing_velocity", "landing_temperature",
                     "flight_time", "final_temperature"):
            assert np.isfinite(res.arrays()[name]).all(), (scheme, name)
        assert set(np.unique(res.status)) <= {LANDED, FAILED}
        assert np.abs(res.landing_position[res.landed][:, [0, 2]] - pixel[[0, 2]]).max() < 1e-9


def test_a_landing_step_that_cannot_be_integrated_fails_the_droplet(assignment):
    """A law is NaN in a band 1e-8 m thick above the bed. The whole steps jump it; the
    landing search's partial steps end at the bed, and some evaluate their last stage in
    it. Such a droplet was reported landed with a NaN velocity (with the bed's heat terms
    off, which otherwise fail it through its NaN rate): 26 of these 200 with rk4, 28 with
    dopri5, all 200 reported landed. The forward and the tangent driver fail it, and
    every droplet reported landed is finite (the many-body driver takes no partial steps:
    it locates a contact on the step's cubic path)."""
    sc = assignment.with_overrides({
        "numerics.duration": 0.2, "numerics.settling_time": 0.6, "physics.trap": "nan-band",
        "physics.conduction": "off", "physics.convection": "off", "physics.radiation": "off",
        "physics.drag_heating": "off"})
    model = pack(sc)
    times, initial = initial_states(sc)
    droplets = Droplets(initial, sc.end_time() - times, np.zeros(times.size, np.int64))
    for scheme in ("rk4", "dopri5"):
        alone = integrate(model, SCHEMES[scheme], droplets, settings_for(sc.numerics))
        landed = alone.status == LANDED
        assert landed.sum() > 150 and (alone.status == FAILED).any(), scheme
        assert set(np.unique(alone.status)) == {LANDED, FAILED}
        assert np.isfinite(alone.final).all() and np.isfinite(alone.flight_time).all()
        dinitial = np.zeros((times.size, 7, 1))
        dinitial[:, 0, 0] = 1.0
        tangent, derivatives = integrate_tangents(model, SCHEMES[scheme], droplets, dinitial,
                                                  Tangents.none(model, 1),
                                                  settings_for(sc.numerics))
        np.testing.assert_array_equal(tangent.status, alone.status)
        np.testing.assert_array_equal(tangent.final, alone.final)
        assert np.isfinite(derivatives.final[landed]).all()


def _beside_a_pixel(scenario: rp.Scenario, count: int = 200) -> tuple[np.ndarray, Droplets]:
    """Droplets 2-9 mm above the bed, within 2 mm of a pixel, falling at 8.4 m/s (the
    `assignment` printer's droplet 1323 a step before it lands): at a 1 ms step the
    stages of their last step are evaluated below the bed, beside the pixel."""
    pixels = pixel_array(scenario)[:3].T
    pixel = pixels[np.argmin(np.linalg.norm(pixels - [0.2222, 0.0, -0.0444], axis=1))]
    rng = np.random.default_rng(1)
    angle, radius = rng.uniform(0, 2 * np.pi, count), rng.uniform(0.0, 2e-3, count)
    initial = np.zeros((count, 7))
    initial[:, 0] = pixel[0] + radius * np.cos(angle)
    initial[:, 1] = rng.uniform(2e-3, 9e-3, count)
    initial[:, 2] = pixel[2] + radius * np.sin(angle)
    initial[:, 3:] = [-0.32, -8.4, -0.62, 398.4]
    return pixel, Droplets(initial, np.full(count, 0.2), np.zeros(count, np.int64))


def test_a_fixed_step_that_reaches_below_the_bed_beside_a_pixel_lands_the_droplet(assignment):
    """Below the bed, beside a pixel, the field is huge (the droplets' 1.05e-12 C at 1 mm
    from a pixel's -8e-5 C: 5e4 m/s^2) and points back up: a fixed step whose stages were
    evaluated there threw some droplets metres away, though the step had reached the bed.
    Such a step is searched for its landing like one that ends below the bed. Reference:
    dopri5 at a local tolerance of 1e-11. A 1 ms step does not resolve the last
    millimetres beside the pixel, hence the tolerance: within 5 mm, median 0.5 mm."""
    model = pack(assignment)
    pixel, droplets = _beside_a_pixel(assignment)
    rk4 = integrate(model, SCHEMES["rk4"], droplets, settings_for(assignment.numerics))
    exact = integrate(model, SCHEMES["dopri5"], droplets,
                      settings_for(assignment.numerics.model_copy(update={"tolerance": 1e-11})))
    assert (exact.status == LANDED).all()
    assert (rk4.status == LANDED).all()  # before: 21 not landed in time, 1 left the domain
    error = np.linalg.norm(rk4.final[:, :3] - exact.final[:, :3], axis=1)
    assert error.max() < 5e-3 and np.median(error) < 5e-4
    assert np.abs(rk4.flight_time - exact.flight_time).max() < 2e-3  # within two steps
    assert np.all(rk4.final[:, 1] == 0.0)
    # the tangent driver takes the same steps and lands them at the same bits
    dinitial = np.zeros((droplets.initial.shape[0], 7, 2))
    dinitial[:, 0, 0] = dinitial[:, 2, 1] = 1.0  # d/dx and d/dz of the release point
    tangent, derivatives = integrate_tangents(model, SCHEMES["rk4"], droplets, dinitial,
                                              Tangents.none(model, 2),
                                              settings_for(assignment.numerics))
    np.testing.assert_array_equal(tangent.final, rk4.final)
    np.testing.assert_array_equal(tangent.flight_time, rk4.flight_time)
    # and its derivatives are those of the landings the forward driver computes (central
    # differences of it, 0.1 um apart; within 2 %): also for a landing search that
    # Newton's trials alone would not have ended (they circle the root beside a pixel)
    shifted = []
    for sign in (1.0, -1.0):
        moved = droplets.initial.copy()
        moved[:, 0] += sign * 1e-7
        shifted.append(integrate(model, SCHEMES["rk4"], Droplets(moved, droplets.time_limit,
                                                                  droplets.group),
                                 settings_for(assignment.numerics)))
    for got, plus, minus in ((derivatives.flight_time[:, 0], shifted[0].flight_time,
                              shifted[1].flight_time),
                             (derivatives.final[:, 0, 0], shifted[0].final[:, 0],
                              shifted[1].final[:, 0])):
        np.testing.assert_allclose(got, (plus - minus) / 2e-7, rtol=0.02, atol=1e-9)
    # the many-body driver looks at such a step again on the path to that stage's input
    together = run_many(assignment.with_overrides({"numerics.scheme": "rk4"}),
                        droplets.initial, np.zeros(droplets.initial.shape[0]), 0.2).outcome
    assert (together.status == LANDED).all()  # before: 20 not landed in time
    error = np.linalg.norm(together.final[:, :3] - exact.final[:, :3], axis=1)
    # its contact point lies on the cubic path through the step's end: where that end
    # was thrown but the path still meets the bed (9 of these droplets), it is off by up
    # to 24 mm, as before this rule
    assert np.median(error) < 5e-4 and error.max() < 3e-2


def test_a_droplet_stopped_at_its_time_limit_after_a_partial_step_ends_on_it(assignment):
    """Its second step reaches below the bed at a stage beside a pixel and is cut short
    (a partial step; the search's evaluations show it); the third ends on the limit, and
    the flight time reported is the limit itself, not a hair short of it."""
    initial = np.array([[0.31106681343690123, 0.015468350382959087, -0.13351475715144562,
                         -0.565095859014862, -4.12954399402641, -0.4685218619876008, 398.4]])
    out = integrate(pack(assignment), SCHEMES["rk4"],
                    Droplets(initial, np.array([0.003]), np.zeros(1, np.int64)),
                    settings_for(assignment.numerics))
    assert out.status[0] == NOT_LANDED and out.steps[0] == 3 and out.evaluations[0] > 12
    assert out.flight_time[0] == 0.003


def test_droplets_that_never_land_are_reported(small):
    sc = small.with_overrides({"extrusion.velocity": [0.0, 30.0, 0.0],
                               "physics.electric": "off", "numerics.duration": 0.01})
    for scheme in SCHEMES:
        res = rp.simulate(sc, scheme=scheme)
        assert (res.status == NOT_LANDED).all()
        assert np.isfinite(res.landing_position).all()
        assert res.summary()["outcomes"] == {"not landed in time": res.count}


def test_same_result_on_any_number_of_threads(assignment):
    for scheme in ("seed", "rk4", "dopri5"):
        one = rp.simulate(assignment, scheme=scheme, threads=1)
        two = rp.simulate(assignment, scheme=scheme, threads=2)
        np.testing.assert_array_equal(one.landing_position, two.landing_position)
        np.testing.assert_array_equal(one.flight_time, two.flight_time)


def test_a_droplet_gets_the_same_bits_however_a_call_is_cut(assignment):
    """Threads, block sizes and the pixel sum's padding change nothing of a droplet: 203
    droplets on 1, 2, 3 and 5 threads (blocks of 104, 104, 72 and 48 droplets, each
    padded differently as droplets land) and five of them alone (one point, padded to 8)."""
    for scheme, precision in (("seed", "single"), ("seed", "double"), ("dopri5", "double")):
        sc = assignment.with_overrides({"numerics.scheme": scheme,
                                        "numerics.field_precision": precision})
        model = pack(sc, thermal=False)
        times, initial = initial_states(sc)
        initial, limits = initial[::14][:203], (sc.end_time() - times)[::14][:203]
        settings = settings_for(sc.numerics)
        drops = Droplets(initial, limits, np.zeros(initial.shape[0], np.int64))
        one = integrate(model, SCHEMES[scheme], drops, settings, threads=1)
        for threads in (2, 3, 5):
            other = integrate(model, SCHEMES[scheme], drops, settings, threads=threads)
            np.testing.assert_array_equal(other.final, one.final)
            np.testing.assert_array_equal(other.steps, one.steps)
        for i in (0, 57, 101, 150, 202):
            alone = integrate(model, SCHEMES[scheme], Droplets(initial[i:i + 1], limits[i:i + 1],
                                                               np.zeros(1, np.int64)), settings)
            np.testing.assert_array_equal(alone.final[0], one.final[i])


def test_calls_are_cut_into_blocks_for_every_thread():
    """Blocks are multiples of the vector width, at most BLOCK droplets, and a call of at
    least 64 droplets a thread gives every thread a block, with no more blocks than the
    fewest of BLOCK droplets that share out evenly."""
    for threads in (1, 2, 3, 4):
        for count in range(1, 3000, 7):
            size = block_size(count, threads)
            blocks = math.ceil(count / size)
            assert size % LANES == 0 and 0 < size <= BLOCK
            assert blocks <= threads * math.ceil(count / (threads * BLOCK))
            if count >= 64 * threads:
                assert blocks >= threads, (count, threads, size)


def test_droplets_of_many_designs_in_one_call_equal_one_design_at_a_time(small):
    """A batch of groups (one per design) gives each droplet exactly what it gets alone."""
    from robotprint.physics.model import pack_groups

    cases = [small.with_overrides({"air.velocity": [0.5 * i, 0.0, 0.2], "arm.rates[2]": 9 + i})
             for i in range(3)]
    scheme = SCHEMES["dopri5"]
    alone = [rp.simulate(c) for c in cases]
    states = np.concatenate([np.column_stack([a.release_position, a.release_velocity,
                                              np.full(a.count, 400.0)]) for a in alone])
    limits = np.concatenate([c.end_time() - c.release_times() for c in cases])
    groups = np.repeat(np.arange(3), alone[0].count)
    out = integrate(pack_groups(cases), scheme, Droplets(states, limits, groups),
                    settings_for(small.numerics))
    expected = np.concatenate([a.landing_position for a in alone])
    np.testing.assert_array_equal(out.final[:, :3], expected)
    # designs mixed in any order within a block (each law's parameters are read anew
    # whenever the design changes from one droplet to the next)
    order = np.random.default_rng(0).permutation(groups.size)
    mixed = integrate(pack_groups(cases), scheme,
                      Droplets(states[order], limits[order], groups[order]),
                      settings_for(small.numerics))
    np.testing.assert_array_equal(mixed.final[:, :3], expected[order])


def test_dopri5_meets_its_accuracy_target_on_the_assignment(assignment):
    fast = rp.simulate(assignment, scheme="dopri5")
    converged = rp.simulate(assignment.with_overrides({"numerics.tolerance": 1e-13}))
    error = np.linalg.norm(fast.landing_position - converged.landing_position, axis=1)
    assert np.median(error) < 1e-6
    assert np.percentile(error, 99) < 1e-5
    seed = rp.simulate(assignment, scheme="seed")
    seed_error = np.linalg.norm(seed.landing_position - converged.landing_position, axis=1)
    assert 3e-4 < np.median(seed_error) < 3e-3  # the seed's scheme is about 1e-3 m off


def test_positions_at_follow_the_flight(small):
    res = rp.simulate(small, record_interval=0.01)
    present, pos = res.positions_at(small.end_time())
    assert present.all()
    np.testing.assert_array_equal(pos[res.landed], res.landing_position[res.landed])
    t = 0.03
    present, pos = res.positions_at(t)
    assert np.isfinite(pos).all() and 0 < present.sum() < res.count
    flying = present & (t - res.release_time < res.flight_time)
    assert flying.sum() > 5
    # the same droplets integrated to exactly t - release, without landing
    times, initial = initial_states(small)
    exact = rp.integrate_droplets(small, initial[flying], t - times[flying]).final[:, :3]
    np.testing.assert_allclose(pos[flying], exact, atol=2e-6)  # cubic Hermite, 0.01 s samples
    np.testing.assert_array_equal(pos[~present], res.release_position[~present])


def test_the_pure_python_path_runs_the_same_functions(tmp_path):
    """With NUMBA_DISABLE_JIT=1 the same laws, composition and driver run as Python."""
    script = (
        "import numpy as np, robotprint as rp\n"
        "sc = rp.load_scenario('assignment', ['numerics.duration=0.004',"
        " 'numerics.settling_time=0.4', 'bed.pixels=3'])\n"
        "for scheme in ('seed', 'dopri5'):\n"
        "    r = rp.simulate(sc, scheme=scheme)\n"
        "    np.save(f'{scheme}.npy', np.column_stack([r.landing_position, r.flight_time]))\n"
    )
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1", "ROBOTPRINT_CACHE_DIR": str(tmp_path / "c")}
    proc = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    sc = rp.load_scenario("assignment", ["numerics.duration=0.004",
                                         "numerics.settling_time=0.4", "bed.pixels=3"])
    for scheme in ("seed", "dopri5"):
        r = rp.simulate(sc, scheme=scheme)
        python = np.load(tmp_path / f"{scheme}.npy")
        np.testing.assert_allclose(python, np.column_stack([r.landing_position, r.flight_time]),
                                   rtol=0, atol=1e-12)


@pytest.mark.parametrize("linked", [False, True], ids=["path", "symlink"])
def test_an_edited_law_is_compiled_afresh_with_numba_cache_dir_set(tmp_path, linked):
    """Numba keeps a cached kernel when a function it inlines from another file changes.
    The package drops its cached kernels when its sources change, under NUMBA_CACHE_DIR
    too, and keeps them while they do not: in a copy of the package (imported through a
    symbolic link too, which changes the folder Numba names), the pixel sum of one unit
    charge 2 m away is 1/4 V/m (Coulomb's law), cached there by the first process and
    loaded by the second; with the law of a pixel (in another file) edited to twice the
    field, the third process gets 1/2."""
    source = Path(rp.__file__).resolve().parent
    package = tmp_path / "src" / "robotprint"
    shutil.copytree(source, package, ignore=shutil.ignore_patterns("__pycache__"))
    path = tmp_path / "src"
    if linked:
        (tmp_path / "linked").symlink_to(path, target_is_directory=True)
        path = tmp_path / "linked"
    script = ("import numpy as np, robotprint\n"
              "from robotprint.physics.coulomb import field_at\n"
              "print(robotprint.__file__)\n"
              "pixels = np.array([[0.0], [0.0], [0.0], [1.0]])\n"
              "print(field_at(0.0, 2.0, 0.0, pixels, 0.0, np.empty((3, 1)))[1])\n")
    env = {**os.environ, "PYTHONPATH": str(path), "NUMBA_CACHE_DIR": str(tmp_path / "numba"),
           "ROBOTPRINT_CACHE_DIR": str(tmp_path / "c")}

    def field() -> float:
        proc = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, env=env,
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        imported, value = proc.stdout.split()[-2:]
        assert Path(imported).resolve().is_relative_to(package)
        return float(value)

    def kernels() -> dict:
        return {path: path.stat().st_mtime_ns
                for path in (tmp_path / "numba").rglob("coulomb.field_at-*.nbc")}

    assert field() == 0.25
    cached = kernels()
    assert cached  # compiled there
    assert field() == 0.25
    assert kernels() == cached  # and loaded, not compiled again
    assert all((kernel.parent / "robotprint-sources.sha256").is_file() for kernel in cached)
    law = package / "physics" / "electrostatics.py"
    text = law.read_text()
    edited = text.replace("return s * dx, s * dy, s * dz",
                          "return 2 * s * dx, 2 * s * dy, 2 * s * dz")
    assert edited != text
    law.write_text(edited)
    assert field() == 0.5


# ---- closing the gaps that mutation testing found (tools/mutants.py) -------------------------
def _order_conditions(a, b):
    """Residuals of the Runge-Kutta order conditions up to order 5 for weights ``b`` on the
    matrix ``a`` (c = row sums), one per rooted tree, grouped by order (Butcher)."""
    c = a.sum(axis=1)
    ac, ac2, ac3 = a @ c, a @ c**2, a @ c**3
    trees = {
        1: [(b.sum(), 1)],
        2: [(b @ c, 1 / 2)],
        3: [(b @ c**2, 1 / 3), (b @ ac, 1 / 6)],
        4: [(b @ c**3, 1 / 4), (b @ (c * ac), 1 / 8), (b @ ac2, 1 / 12), (b @ (a @ ac), 1 / 24)],
        5: [(b @ c**4, 1 / 5), (b @ (c**2 * ac), 1 / 10), (b @ (c * ac2), 1 / 15),
            (b @ (c * (a @ ac)), 1 / 30), (b @ ac**2, 1 / 20), (b @ ac3, 1 / 20),
            (b @ (a @ (c * ac)), 1 / 40), (b @ (a @ ac2), 1 / 60), (b @ (a @ (a @ ac)), 1 / 120)],
    }
    return {order: [value - exact for value, exact in conditions]
            for order, conditions in trees.items()}


def test_dopri5_is_dormand_and_princes_pair():
    """The weights against the printed pair (Dormand & Prince 1980; Hairer, Norsett & Wanner,
    Solving ODEs I, table 5.2): b of order 5 and the embedded b_hat of order 4, whose
    difference is the error estimate (mutants dopri5-b-typo, dopri5-error-typo: the
    estimate of a mistyped pair is no longer O(h^5) and the step control follows it)."""
    scheme = SCHEMES["dopri5"]
    b = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
    b_hat = np.array([5179 / 57600, 0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100,
                      1 / 40])
    np.testing.assert_allclose(scheme.b, b, rtol=1e-15, atol=0)
    np.testing.assert_allclose(scheme.error, np.append(b, 0.0) - b_hat, rtol=1e-13, atol=1e-18)
    # the order conditions, independently of any literal: b to order 5 on a, and the
    # embedded weights (b - error) to order 4 on a with its FSAL seventh row, which is b
    residuals = _order_conditions(scheme.a, scheme.b)
    for order in range(1, 6):
        np.testing.assert_allclose(residuals[order], 0.0, atol=1e-14)
    a7 = np.zeros((7, 7))
    a7[:6, :6] = scheme.a
    a7[6, :6] = scheme.b
    embedded = _order_conditions(a7, np.append(scheme.b, 0.0) - scheme.error)
    for order in range(1, 5):
        np.testing.assert_allclose(embedded[order], 0.0, atol=1e-14)
    assert np.max(np.abs(embedded[5])) > 1e-4  # and it is only of order 4


def test_rk4_satisfies_the_order_conditions():
    scheme = SCHEMES["rk4"]
    residuals = _order_conditions(scheme.a, scheme.b)
    for order in range(1, 5):
        np.testing.assert_allclose(residuals[order], 0.0, atol=1e-15)


def test_every_landing_is_on_the_bed_exactly(small):
    """Landed droplets rest on y = 0 exactly, whatever the scheme: the located landing state
    has y set to 0 (mutant landing-y-not-zeroed) and the seed's clamp puts a droplet found
    below the bed on it (mutant seed-clamp-below)."""
    for scheme in SCHEMES:
        res = rp.simulate(small, scheme=scheme)
        assert res.landed.sum() > 50, scheme
        assert (res.landing_position[res.landed, 1] == 0.0).all(), scheme


def test_a_clamp_scheme_with_an_error_estimate_is_refused():
    """The clamp takes the step dt whatever the error estimate says: such a scheme would
    silently ignore its tolerance, so registering it is an input error."""
    euler_heun = Scheme("euler-heun-clamp", 1, np.array([[0.0, 0.0], [1.0, 0.0]]),
                        np.array([1.0, 0.0]), np.array([0.5, -0.5]), "clamp", "(test)")
    with pytest.raises(InputError, match="'clamp' landing takes fixed steps"):
        register_scheme(euler_heun)
    assert "euler-heun-clamp" not in SCHEMES


def test_the_clamp_reaches_the_driver_as_none():
    """The compiled driver leaves out the landing search and the step control where the
    tableau's ``locate`` is None (the clamp), and keeps them for the other schemes."""
    seed, rk4, dopri5 = (SCHEMES[name].tableau for name in ("seed", "rk4", "dopri5"))
    assert seed.locate is None and not seed.adaptive
    assert rk4.locate is True and not rk4.adaptive
    assert dopri5.locate is True and dopri5.adaptive and dopri5.error.shape == (7,)
