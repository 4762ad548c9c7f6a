"""Time stepping against closed forms, conservation laws and independent computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import robotprint as rp
from conftest import fit_slope, gravity_only
from robotprint.freefall import freefall_landing
from robotprint.integrate import SCHEMES, runge_kutta
from robotprint.integrate.reference import ReferenceModel
from robotprint.integrate.status import FAILED, LANDED, NOT_LANDED
from robotprint.materials import droplet_properties


def test_free_fall_against_the_closed_form(small):
    sc = gravity_only(small)
    exact = freefall_landing(sc)
    for scheme in ("rk4", "dopri5"):
        got = rp.simulate(sc, scheme=scheme).landing_position
        # constant acceleration: RK of order >= 2 is exact, up to round-off
        np.testing.assert_allclose(got, exact, rtol=0, atol=1e-12)
    errors = []
    dts = np.array([1e-3, 5e-4, 2.5e-4, 1.25e-4])
    for dt in dts:
        s = sc.with_overrides({"numerics.dt": dt, "numerics.duration": 0.06,
                               "numerics.release_interval": int(round(2e-3 / dt)),
                               "numerics.scheme": "seed"})
        got = rp.simulate(s).landing_position
        errors.append(np.abs(got - freefall_landing(s)).max())
    assert fit_slope(dts, np.array(errors)) == pytest.approx(SCHEMES["seed"].order, abs=0.15)


def _stokes_case(small):
    """Gravity and linear (Stokes) drag in a viscous medium: a closed-form trajectory."""
    sc = small.with_overrides({"physics.electric": "off", "physics.drag": "stokes",
                               "air.viscosity": 1e-3, "air.velocity": [0.3, 0.0, -0.2],
                               "numerics.duration": 0.01, "numerics.settling_time": 4.0})
    props = droplet_properties(sc.droplet, sc.material)
    radius = sc.droplet.radius
    k = 6 * sc.air.viscosity * math.pi * radius**2 / (radius * props.mass)
    vt = np.asarray(sc.air.velocity) + np.asarray(sc.fields.gravity) / k

    def exact(r0, v0):
        pos = lambda t: r0 + vt * t + (v0 - vt) * (1 - np.exp(-k * t)) / k  # noqa: E731
        t_land = brentq(lambda t: pos(t)[1], 1e-9, 10.0, xtol=1e-15, rtol=1e-15)
        return pos(t_land)

    return sc, exact


@pytest.mark.parametrize("scheme", ["seed", "rk4"])
def test_fixed_step_schemes_converge_at_their_declared_order(small, scheme):
    sc, exact = _stokes_case(small)
    dts = np.array([4e-3, 2e-3, 1e-3, 5e-4]) if scheme == "rk4" else np.array(
        [1e-3, 5e-4, 2.5e-4, 1.25e-4])
    errors = []
    for dt in dts:
        s = sc.with_overrides({"numerics.dt": dt, "numerics.scheme": scheme,
                               "numerics.duration": 0.01,
                               "numerics.release_interval": max(1, int(round(1e-3 / dt)))})
        res = rp.simulate(s)
        ref = np.array([exact(p, v) for p, v in zip(res.release_position, res.release_velocity,
                                                     strict=True)])
        errors.append(np.abs(res.landing_position - ref).max())
    slope = fit_slope(dts, np.array(errors))
    assert slope == pytest.approx(SCHEMES[scheme].order, abs=0.3), (errors, slope)


def test_dormand_prince_tableau_is_fifth_order(small):
    """The dopri5 step itself, at fixed sizes, on the Stokes problem at a fixed time."""
    from robotprint.physics.model import pack

    sc, _ = _stokes_case(small)
    params, pixels = pack(sc)
    r0, v0 = np.array([0.1, 0.8, 0.05]), np.array([0.5, -1.0, 0.2])
    props = droplet_properties(sc.droplet, sc.material)
    k = 6 * sc.air.viscosity * math.pi * sc.droplet.radius**2 / (sc.droplet.radius * props.mass)
    vt = np.asarray(sc.air.velocity) + np.asarray(sc.fields.gravity) / k
    t_end = 0.2
    exact = r0 + vt * t_end + (v0 - vt) * (1 - np.exp(-k * t_end)) / k
    errors, hs = [], np.array([0.04, 0.02, 0.01, 0.005])
    for h in hs:
        state = np.concatenate([r0, v0, [400.0]])
        stages = np.empty((6, 7))
        work, tmp, new = np.empty((3, 0)), np.empty(7), np.empty(7)
        for _ in range(int(round(t_end / h))):
            rp_engine_rates(state, 0.0, params, pixels, work, stages[0])
            runge_kutta._step(state, h, runge_kutta.DP_A, runge_kutta.DP_B, stages, 0.0,
                              params, pixels, work, tmp, new)
            state = new.copy()
        errors.append(np.abs(state[:3] - exact).max())
    assert fit_slope(hs, np.array(errors)) == pytest.approx(SCHEMES["dopri5"].order, abs=0.3)


def rp_engine_rates(*args):
    from robotprint.engine import rates

    rates(*args)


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
    props = droplet_properties(sc.droplet, sc.material)
    q_over_m = props.charge / props.mass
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
    props = droplet_properties(sc.droplet, sc.material)
    area = math.pi * sc.droplet.radius**2
    from robotprint.physics.drag import coefficient_numpy

    def balance(v):
        re = 2 * sc.droplet.radius * sc.air.density * v / sc.air.viscosity
        return 0.5 * sc.air.density * coefficient_numpy(re) * v * v * area - props.mass * 9.81

    terminal = brentq(balance, 0.1, 100.0, xtol=1e-14)
    res = rp.simulate(sc, scheme="dopri5")
    assert res.status[0] == LANDED
    assert np.linalg.norm(res.landing_velocity[0]) == pytest.approx(terminal, rel=1e-7)


def test_lumped_cooling_in_flight_is_exponential(small):
    sc = small.with_overrides({"physics.radiation": "off", "physics.drag_heating": "off",
                               "physics.electric": "off"})
    res = rp.simulate(sc, scheme="dopri5")
    props = droplet_properties(sc.droplet, sc.material)
    rate = 100.0 * 4 * math.pi * sc.droplet.radius**2 / props.thermal_mass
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
    props = droplet_properties(sc.droplet, sc.material)
    m_i, q_i = props.mass, props.charge
    r_p, q_p, eps = sc.pixel_positions(), -8e-5, 8.854e-12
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


def test_compiled_path_equals_the_numpy_path(small):
    sc = small.with_overrides({
        "numerics.duration": 0.03, "physics.lorentz": "on", "physics.magnetic": "gradient",
        "physics.convection": "whitaker", "droplet.magnetic_coefficient": 1e-6,
        "fields.magnetic_field": [0.2, 0.1, -0.3],
        "fields.magnetic_gradient": [[0.1, 0.0, 0.2], [0.0, -0.3, 0.0], [0.2, 0.0, 0.2]],
    })
    model = ReferenceModel(sc)
    from robotprint.engine import rates
    from robotprint.physics.layout import Q_OVER_M
    from robotprint.physics.model import pack

    params, pixels = pack(sc)
    rng = np.random.default_rng(3)
    states = np.column_stack([rng.uniform(-0.5, 0.5, (50, 3)) + [0, 0.6, 0],
                              rng.normal(0, 2, (50, 3)), rng.uniform(300, 400, 50)])
    got = np.empty_like(states)
    work = np.empty((3, pixels.shape[1]))
    for i, s in enumerate(states):
        rates(s, params[Q_OVER_M], params, pixels, work, got[i])
    np.testing.assert_allclose(got, model.rates(states), rtol=1e-11, atol=1e-12)
    from robotprint.forward import _integrate_reference, initial_states

    times, initial = initial_states(sc)
    limit = sc.end_time() - times
    for scheme in ("seed", "rk4"):
        s = sc.with_overrides({"numerics.scheme": scheme})
        fast = rp.simulate(s)
        slow = _integrate_reference(s, initial, limit, True, 0.0)
        np.testing.assert_array_equal(fast.status, slow["status"])
        np.testing.assert_allclose(fast.landing_position, slow["final"][:, :3], atol=1e-10)
        np.testing.assert_allclose(fast.flight_time, slow["flight_time"], atol=1e-12)


def test_registered_submodel_runs_on_the_numpy_path(small):
    from robotprint.physics.registry import CUSTOM_FORCES, register_force

    def uniform_gravity(r, v, scenario):
        return np.broadcast_to(scenario.fields.gravity, r.shape)

    register_force("gravity", "test-uniform", uniform_gravity)
    try:
        sc = small.with_overrides({"numerics.scheme": "rk4", "numerics.duration": 0.02})
        mine = rp.simulate(sc.with_overrides({"physics.gravity": "test-uniform"}))
        builtin = rp.simulate(sc)
        np.testing.assert_allclose(mine.landing_position, builtin.landing_position, atol=1e-10)
    finally:
        del CUSTOM_FORCES["gravity"]["test-uniform"]


def test_every_registered_name_runs(small):
    from robotprint.physics.registry import BUILTIN

    base = small.with_overrides({"numerics.duration": 0.005})
    for slot, names in BUILTIN.items():
        for name in names:
            res = rp.simulate(base.with_overrides({f"physics.{slot}": name}))
            assert np.isfinite(res.landing_position).all(), (slot, name)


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


def test_droplets_that_never_land_are_reported(small):
    sc = small.with_overrides({"extrusion.velocity": [0.0, 30.0, 0.0],
                               "physics.electric": "off", "numerics.duration": 0.01})
    for scheme in SCHEMES:
        res = rp.simulate(sc, scheme=scheme)
        assert (res.status == NOT_LANDED).all()
        assert np.isfinite(res.landing_position).all()
        assert res.summary()["outcomes"] == {"not landed in time": res.count}


def test_same_result_on_any_number_of_threads(assignment):
    for scheme in SCHEMES:
        one = rp.simulate(assignment, scheme=scheme, threads=1)
        two = rp.simulate(assignment, scheme=scheme, threads=2)
        np.testing.assert_array_equal(one.landing_position, two.landing_position)
        np.testing.assert_array_equal(one.flight_time, two.flight_time)


def test_dopri5_meets_its_accuracy_target_on_the_assignment(assignment):
    fast = rp.simulate(assignment, scheme="dopri5")
    converged = rp.simulate(assignment.with_overrides({"numerics.tolerance": 1e-13}))
    error = np.linalg.norm(fast.landing_position - converged.landing_position, axis=1)
    assert np.median(error) < 1e-6
    assert np.percentile(error, 99) < 1e-5
    seed = rp.simulate(assignment, scheme="seed")
    seed_error = np.linalg.norm(seed.landing_position - converged.landing_position, axis=1)
    assert 3e-4 < np.median(seed_error) < 3e-3  # the seed's scheme is about 1e-3 m off
    # the converged solution against SciPy's DOP853 on the NumPy model, for a sample
    model = ReferenceModel(assignment)
    event = lambda t, s: s[1]  # noqa: E731
    event.terminal, event.direction = True, -1
    for i in range(0, assignment.release_times().size, 150):
        s0 = np.concatenate([converged.release_position[i], converged.release_velocity[i],
                             [400.0]])
        sol = solve_ivp(lambda t, s: model.rates(s[None])[0], (0, 2.0), s0, method="DOP853",
                        rtol=1e-13, atol=1e-14, events=event)
        landing = sol.y_events[0][0][:3]
        assert np.linalg.norm(landing - converged.landing_position[i]) < 1e-8
        assert sol.t_events[0][0] == pytest.approx(converged.flight_time[i], abs=1e-10)


def test_positions_at_follow_the_flight(small):
    from robotprint.forward import initial_states, integrate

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
    exact = integrate(small, initial[flying], t - times[flying])["final"][:, :3]
    np.testing.assert_allclose(pos[flying], exact, atol=2e-6)  # cubic Hermite, 0.01 s samples
    np.testing.assert_array_equal(pos[~present], res.release_position[~present])
