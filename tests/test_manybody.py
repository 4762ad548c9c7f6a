"""Many-body printing: droplets that feel each other, keep their charge, and stack.

Each check compares with a closed form or a conservation law (tolerances stated)."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import tomlkit
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.optimize import brentq

import robotprint as rp
from robotprint.design.problem import FullModelProblem
from robotprint.integrate.many import global_step, many_body, run_many
from robotprint.integrate.status import FAILED, LANDED
from robotprint.physics.contact import (
    contact_force,
    damping_ratio,
    equilibrium_overlap,
    hertz_damping,
    hertz_restitution_of,
    restitution_of,
)
from robotprint.physics.electrostatics import EPSILON_0
from robotprint.physics.interactions import fmm_available, pair_field
from robotprint.physics.materials import droplet_properties

QUIET = {"physics.electric": "off", "physics.drag": "off", "physics.convection": "off",
         "physics.radiation": "off", "physics.drag_heating": "off"}


def scenario(**over):
    base = {**QUIET, "numerics.scheme": "rk4", "numerics.duration": 0.01,
            "numerics.settling_time": 0.01}
    base.update(over)
    return rp.load_scenario("assignment").with_overrides(base)


def charge_density_for(charge: float, sc) -> float:
    """material.charge_density[1] that gives a droplet this charge (C)."""
    volume = 4 / 3 * math.pi * sc.droplet.radius**3
    return charge / (sc.material.volume_fraction * volume)


def two_body_time(r, d0, mu, strength):
    """Time for two like charges released at rest d0 apart to reach separation r:
    mu r'' = K / r^2, K = q^2 / (4 pi eps); t = sqrt(mu d0^3 / (2K)) (sqrt(u(u-1)) +
    acosh(sqrt(u))), u = r / d0."""
    u = r / d0
    return math.sqrt(mu * d0**3 / (2 * strength)) * (math.sqrt(u * (u - 1))
                                                     + math.acosh(math.sqrt(u)))


@pytest.mark.parametrize("method", ["direct", "fmm"])
def test_two_charged_droplets_separate_as_the_closed_form_and_conserve(method):
    if method == "fmm" and not fmm_available():
        pytest.skip("fmm3dpy is not installed")
    sc = scenario(**{"physics.gravity": "off", "physics.interactions": "coulomb",
                     "numerics.dt": 2e-4})
    q = 2e-9
    sc = sc.with_overrides({"material.charge_density": [0.0, charge_density_for(q, sc)]})
    props = rp.droplet_properties(sc)
    d0 = 0.01
    initial = np.array([[-d0 / 2, 0.5, 0.0, 0, 0, 0, 400.0], [d0 / 2, 0.5, 0.0, 0, 0, 0, 400.0]])
    end = 0.06 if method == "direct" else 0.016  # fmm3dpy: about 10 ms a call here
    many = run_many(sc, initial, np.zeros(2), end, record_interval=0.002, method=method)
    out = many.outcome
    strength = props.charge**2 / (4 * math.pi * EPSILON_0)
    mu = props.mass / 2
    counts = out.sample_count
    assert counts[0] == counts[1] and counts[0] > end / 0.002
    samples = out.samples[:, : counts[0]]
    separation = np.linalg.norm(samples[1, :, :3] - samples[0, :, :3], axis=1)
    times = 0.002 * np.arange(counts[0])
    for t, r in zip(times[1:], separation[1:], strict=True):
        expected = brentq(lambda x, t=t: two_body_time(x, d0, mu, strength) - t, d0, 10 * d0,
                          xtol=1e-15)
        assert r == pytest.approx(expected, rel=1e-7)  # RK4 at dt = 2e-4 s
    assert separation[-1] > (2 * d0 if method == "direct" else 1.05 * d0)  # they moved
    momentum = props.mass * (out.final[0, 3:6] + out.final[1, 3:6])
    assert np.abs(momentum).max() < 1e-12 * props.mass * np.abs(out.final[0, 3])
    energy = [0.5 * props.mass * np.sum(s[:, 3:6] ** 2) + strength / r
              for s, r in zip(np.transpose(samples, (1, 0, 2)), separation, strict=True)]
    assert np.ptp(energy) < 1e-9 * energy[0]


def test_the_fast_method_matches_direct_summation_to_1e_6():
    if not fmm_available():
        pytest.skip("fmm3dpy is not installed")
    rng = np.random.default_rng(7)
    radius = 1e-3
    for count in (1_000, 10_000, 100_000):
        sources = rng.uniform(-0.2, 0.2, (count, 3)) * [1, 0.05, 1]
        charges = rng.uniform(0.5, 1.5, count) * 1e-12
        targets = sources[rng.choice(count, min(count, 1000), replace=False)]
        direct = pair_field(targets, sources, charges, radius, "direct")
        fast = pair_field(targets, sources, charges, radius, "fmm")
        error = np.linalg.norm(fast - direct, axis=1) / np.linalg.norm(direct, axis=1)
        assert error.max() <= 1e-6, (count, error.max())


def test_the_pair_law_is_a_point_charge_outside_and_a_uniform_sphere_inside():
    q, radius = 1e-9, 1e-3
    k = 1 / (4 * math.pi * EPSILON_0)
    far = pair_field([[0.0, 0.0, 0.01]], [[0.0, 0.0, 0.0]], [q], radius)[0]
    assert far[2] == pytest.approx(k * q / 0.01**2, rel=1e-14)
    inside = pair_field([[0.0, 0.0, 0.4e-3]], [[0.0, 0.0, 0.0]], [q], radius)[0]
    assert inside[2] == pytest.approx(k * q * 0.4e-3 / radius**3, rel=1e-14)
    assert np.all(pair_field([[1.0, 2.0, 3.0]], [[1.0, 2.0, 3.0]], [q], radius) == 0.0)


def _settle(sc, initial, end=0.05):
    many = run_many(sc, initial, np.zeros(len(initial)), end)
    assert np.all(many.outcome.status == LANDED), many.outcome.status
    return many


@pytest.mark.parametrize("law", ["linear", "hertz"])
def test_a_droplet_resting_on_another_has_the_closed_form_overlaps(law):
    sc = scenario(**{"physics.deposition": "stack", "contact.capture": "rest",
                     "contact.law": law, "contact.restitution": 0.3,
                     "contact.adhesion": 2e-5})
    props = rp.droplet_properties(sc)
    radius, weight = props.radius, props.mass * 9.81
    initial = np.array([[0, radius, 0, 0, 0, 0, 400.0], [0, 3 * radius, 0, 0, 0, 0, 400.0]])
    many = _settle(sc, initial)
    y = many.outcome.final[:, 1]
    bed = radius - y[0]
    pair = 2 * radius - (y[1] - y[0])
    assert bed == pytest.approx(equilibrium_overlap(sc, 2 * weight, on_bed=True), rel=1e-2)
    assert pair == pytest.approx(equilibrium_overlap(sc, weight), rel=1e-2)
    # the same from docs/physics.md's laws written here: (W + F_a)/k, or Hertz's
    # ((W + F_a) / (4/3 E sqrt(R_eff)))^(2/3) with R_eff = R/2 between droplets, R on the bed
    adhesion = sc.contact.adhesion
    if law == "linear":
        expected = ((2 * weight + adhesion) / sc.contact.stiffness,
                    (weight + adhesion) / sc.contact.stiffness)
    else:
        modulus = sc.contact.youngs_modulus
        expected = tuple((load / (4 / 3 * modulus * math.sqrt(r_eff))) ** (2 / 3) for load, r_eff
                         in ((2 * weight + adhesion, radius), (weight + adhesion, radius / 2)))
    assert (bed, pair) == pytest.approx(expected, rel=1e-2)
    assert global_step(sc) <= 0.1 * math.sqrt(props.mass / 2 / 100.0) or law == "hertz"


def test_overlapping_droplets_in_flight_repel_as_point_charges():
    """Two droplets 1.5 R apart (closer than touching spheres, farther than the radius
    where the pair law turns into a uniform sphere's) push each other apart as point
    charges: from rest, gravity off, after 1e-4 s each moves at K q^2 t / (m d^2), to
    1e-6 (the separation grows by 3e-12 m meanwhile)."""
    base = scenario(**{"physics.gravity": "off", "physics.interactions": "coulomb",
                       "numerics.dt": 1e-5})
    sc = base.with_overrides({"material.charge_density": [0.0, charge_density_for(1e-12,
                                                                                  base)]})
    props = rp.droplet_properties(sc)
    d, end = 1.5 * props.radius, 1e-4
    initial = np.array([[-d / 2, 0.5, 0, 0, 0, 0, 400.0], [d / 2, 0.5, 0, 0, 0, 0, 400.0]])
    many = run_many(sc, initial, np.zeros(2), end)
    speed = props.charge**2 / (4 * math.pi * EPSILON_0 * d**2) / props.mass * end
    assert many.outcome.final[1, 3] == pytest.approx(speed, rel=1e-6)
    assert many.outcome.final[0, 3] == pytest.approx(-speed, rel=1e-6)


def test_friction_opposes_sliding_when_adhesion_pulls():
    """With adhesion the normal force may pull (k delta - F_a < 0); Coulomb's cap is
    mu |F_n| and the friction still opposes the sliding. By hand: k = 100 N/m,
    delta = 1e-7 m, F_a = 2e-5 N, mu = 0.5, sliding at 0.1 m/s along x on the bed:
    F_n = -1e-5 N, and the viscous 0.04 x 0.1 N is capped at 5e-6 N, against +x."""
    radius, overlap = 1e-3, 1e-7
    fx, fy, fz = contact_force(0.0, radius - overlap, 0.0, 0.1, 0.0, 0.0, radius,
                               (0.0, 100.0, 0.04, 2e-5, 0.5))
    assert fy == pytest.approx(100.0 * overlap - 2e-5, rel=1e-9)
    assert fx == pytest.approx(-0.5 * 1e-5, rel=1e-9) and fz == 0.0


def test_a_column_of_droplets_stays_upright_and_its_heights_match():
    count = 6
    sc = scenario(**{"physics.deposition": "stack", "contact.capture": "rest",
                     "contact.restitution": 0.2})
    props = rp.droplet_properties(sc)
    radius, weight, k = props.radius, props.mass * 9.81, sc.contact.stiffness
    initial = np.zeros((count, 7))
    initial[:, 1] = radius * (1 + 2 * np.arange(count))
    initial[:, 6] = 400.0
    many = _settle(sc, initial, end=0.3)
    final = many.outcome.final
    assert np.abs(final[:, [0, 2]]).max() < 1e-12
    expected = [radius - count * weight / k]
    for j in range(count - 1):
        expected.append(expected[-1] + 2 * radius - (count - 1 - j) * weight / k)
    overlap = count * weight / k
    assert np.abs(final[:, 1] - expected).max() < 2e-2 * overlap


def test_a_droplet_sliding_on_the_bed_slows_by_coulomb_friction():
    # on the bed at its equilibrium overlap (normal force = weight), sliding at v0: the
    # viscous friction c v_t (0.04 kg/s x 0.1 m/s) is far above mu m g, so the Coulomb cap
    # acts: v = v0 - mu g t, x = v0 t - mu g t^2 / 2 while v_t > mu m g / c (1.5 mm/s)
    sc = scenario(**{"physics.deposition": "stack", "contact.capture": "rest",
                     "contact.friction": 0.5})
    props = rp.droplet_properties(sc)
    radius, g, mu, v0, end = props.radius, 9.81, 0.5, 0.1, 0.01
    overlap = equilibrium_overlap(sc, props.mass * g, on_bed=True)
    initial = np.array([[0.0, radius - overlap, 0.0, v0, 0.0, 0.0, 400.0]])
    many = run_many(sc, initial, np.zeros(1), end)
    final = many.outcome.final[0]
    assert final[3] == pytest.approx(v0 - mu * g * end, rel=1e-9)
    assert final[0] == pytest.approx(v0 * end - 0.5 * mu * g * end**2, rel=1e-9)
    assert abs(final[1] - (radius - overlap)) < 1e-9 * radius  # it stays on the bed


def test_the_restitution_closed_form_matches_the_contact_integrated_numerically():
    # the linear contact that ends when its force k x + c x' vanishes (no pull), in units
    # of the natural frequency: x'' = -x - 2 zeta x', x(0) = 0, x'(0) = 1
    def integrated(zeta):
        def released(t, y):
            return y[0] + 2 * zeta * y[1] if t > 0 else 1.0
        released.terminal, released.direction = True, -1
        sol = solve_ivp(lambda t, y: [y[1], -y[0] - 2 * zeta * y[1]], (0, 100), [0.0, 1.0],
                        method="DOP853", events=released, rtol=1e-13, atol=1e-15)
        return -sol.y_events[0][0][1]

    for zeta in (0.05, 0.59, 0.999, 1.0, 1.24, 3.0):
        assert restitution_of(zeta) == pytest.approx(integrated(zeta), rel=1e-9)
    for e in (0.01, 0.1, 0.5, 0.9):
        assert restitution_of(damping_ratio(e)) == pytest.approx(e, rel=1e-12)
        assert hertz_restitution_of(hertz_damping(e)) == pytest.approx(e, rel=1e-9)


@pytest.mark.parametrize("law", ["linear", "hertz"])
def test_a_droplet_bounces_off_the_bed_with_the_restitution_asked_for(law):
    # zero gravity, 1 m/s onto the bed: out at e times the speed. The step (a tenth of
    # sqrt(m/k)) resolves it to 0.5 % (Hertz); the linear dashpot's force jumps to c v at
    # first touch, inside a step, an O(h) error: 4 % measured, 5 % allowed
    for e in (0.1, 0.5, 0.9):
        sc = scenario(**{"physics.deposition": "stack", "contact.capture": "rest",
                         "physics.gravity": "off", "contact.restitution": e,
                         "contact.law": law})
        initial = np.array([[0.0, sc.droplet.radius + 1e-5, 0.0, 0.0, -1.0, 0.0, 400.0]])
        final = run_many(sc, initial, np.zeros(1), 0.002).outcome.final[0]
        assert final[4] == pytest.approx(e, rel=0.05 if law == "linear" else 0.01)


def test_a_droplet_that_sinks_through_the_bed_is_failed_not_bounced():
    # zero gravity, 1 m/s onto the bed, a nearly elastic linear spring: the deepest
    # overlap is about v sqrt(m/k). At k = m v^2 / (2R)^2 the centre would pass the bed's
    # plane (the droplet through the bed): reported as failed at the step before. At
    # k = m v^2 / (R/2)^2 it bounces.
    base = scenario(**{"physics.deposition": "stack", "contact.capture": "rest",
                       "physics.gravity": "off", "contact.restitution": 0.9})
    radius = base.droplet.radius
    mass = droplet_properties(base.droplet, base.material).mass
    initial = np.array([[0.0, radius + 1e-5, 0.0, 0.0, -1.0, 0.0, 400.0]])
    for depth, sinks in ((2.0 * radius, True), (0.5 * radius, False)):
        sc = base.with_overrides({"contact.stiffness": mass / depth**2})
        out = run_many(sc, initial, np.zeros(1), 0.02).outcome
        assert (out.status[0] == FAILED) == sinks
        assert out.final[0, 1] > 0.0 and (sinks or out.final[0, 4] > 0.5)  # bounced up


def test_droplets_falling_on_one_spot_stack_into_a_column_by_capture():
    sc = scenario(**{"physics.deposition": "stack", "numerics.dt": 1e-3})
    radius = sc.droplet.radius
    count = 5
    initial = np.zeros((count, 7))
    initial[:, 1] = 0.05
    initial[:, 4] = -1.0
    initial[:, 6] = 400.0
    release = 0.02 * np.arange(count)
    many = run_many(sc, initial, release, 0.2)
    heights = many.outcome.final[:, 1]
    assert np.all(many.outcome.status == LANDED)
    assert np.abs(heights - radius * (1 + 2 * np.arange(count))).max() < 1e-12
    assert list(many.partner) == [-1, 0, 1, 2, 3]
    assert len(many.pairs) == count - 1 and many.on_bed.sum() == 1


def test_touching_deposits_conduct_heat_between_them_and_into_the_bed():
    sc = scenario(**{"physics.deposition": "stack"})
    props = rp.droplet_properties(sc)
    radius = props.radius
    initial = np.array([[0, radius, 0, 0, 0, 0, 400.0],
                        [0, 3 * radius + 1e-9, 0, 0, 0, 0, 500.0]])
    end = 0.5
    many = run_many(sc, initial, np.zeros(2), end)
    assert list(many.partner) == [-1, 0]
    depth = 2 * radius / 3
    g = props.conductivity * math.pi * radius**2 / depth / props.thermal_mass
    bed = sc.bed.temperature
    system = np.array([[-g - g / 2, g / 2], [g / 2, -g / 2]])
    # the lower one lands at once and cools into the bed alone until the upper one,
    # which comes to rest in the next step (deposits of one step do not see each other),
    # touches it; then x' = A x + c, c = (g theta_bed, 0)
    landed = many.outcome.flight_time
    assert landed[0] == 0.0 and 0.0 < landed[1] <= 1.5e-3
    lower = bed + (400.0 - bed) * math.exp(-g * landed[1])
    start = np.array([lower, 500.0])
    steady = np.linalg.solve(system, -np.array([g * bed, 0.0]))
    expected = steady + expm(system * (end - landed[1])) @ (start - steady)
    # K: the upper deposit joins the network's joint update (every 10 ms) 9 ms after it
    # lands, advanced from its landing, so the lower one feels it over those 9 ms too:
    # at most (g/2) (100 K) (9 ms) = 0.2 K, measured 0.04 K
    assert many.temperature == pytest.approx(expected, abs=0.06)


def test_droplets_still_in_flight_at_the_end_keep_their_flight_temperature():
    """A stacked print's structure takes the heat network's temperatures for its deposits
    and, for the droplets still in flight when the run ends, their temperature in flight:
    the same as a print without stacking gives them (they have touched nothing)."""
    cooling = {"physics.convection": "fixed", "physics.radiation": "on",
               "numerics.duration": 0.3}
    stacked = rp.simulate(scenario(**cooling, **{"physics.deposition": "stack"}))
    point = rp.simulate(scenario(**cooling))
    flying = ~stacked.landed
    assert flying.sum() > 10 and np.array_equal(flying, ~point.landed)
    theta = stacked.deposits.temperature[flying]
    assert np.all(theta < 400.0 - 1e-3)  # they cooled in flight: not the release value
    np.testing.assert_allclose(theta, point.final_temperature[flying], rtol=0, atol=1e-9)


def test_droplets_that_land_together_may_touch_more_than_twelve_deposits():
    """40 droplets released at one point land in the same step on one spot, each
    overlapping the 39 others (droplets landing in one step do not see each other), so a
    deposit touches more than the 12 spheres that fit around one without overlapping. The
    touching pairs are those of a brute-force count of the deposits' centres within
    2R (1 + TOUCH) (before: an IndexError past 12 a deposit)."""
    from robotprint.integrate.many import TOUCH

    sc = rp.load_scenario("assignment", ["physics.deposition=stack", "numerics.scheme=rk4",
                                         "physics.electric=off"])
    count = 40
    initial = np.tile([0.1, 0.01, 0.0, 0.0, -1.0, 0.0, 400.0], (count, 1))
    many = run_many(sc, initial, np.zeros(count), 0.05)
    assert (many.outcome.status == LANDED).all()
    centres = many.outcome.final[:, :3]
    radius = rp.droplet_properties(sc).radius
    gap = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    expected = {(i, j) for i in range(count) for j in range(i)
                if gap[i, j] <= 2 * radius * (1 + TOUCH)}
    found = {tuple(sorted(map(int, pair), reverse=True)) for pair in many.pairs}
    assert len(expected) > 12 * count and found == expected
    assert len(many.pairs) == len(found)  # each pair once


def test_interactions_shift_the_assignments_landings_by_little():
    sc = rp.load_scenario("assignment", ["numerics.duration=0.2", "numerics.settling_time=0.4",
                                         "numerics.scheme=rk4"])
    plain = rp.simulate(sc)
    assert not many_body(sc) and plain.deposits is None
    # the many-body driver without interactions lands where the independent one does:
    # steps agree bit for bit; the landing inside the last step is located on its cubic
    # Hermite path here (error O(h^4)), by retaking the step in the independent driver
    same = rp.simulate(sc, together=True)
    assert same.deposits is not None and np.all(same.deposits.peak_interaction == 0.0)
    gap = np.abs(same.flight_time - plain.flight_time)[plain.landed]
    assert plain.landed.sum() > 150 and np.median(gap) < 1e-7
    many = rp.simulate(sc.with_overrides({"physics.interactions": "coulomb"}))
    both = same.landed & many.landed
    shift = np.linalg.norm(many.landing_position - same.landing_position, axis=1)[both]
    # 1e-12 C droplets feel each other ~1e-4 of their weight: a shift of ~1e-8 m
    ratio = many.deposits.peak_interaction[many.landed] / np.linalg.norm(sc.fields.gravity)
    assert 1e-6 < ratio.max() < 1e-3
    assert 0.0 < np.median(shift) < 1e-6


def test_a_deposit_keeps_its_charge_or_loses_it_with_the_time_constant(tmp_path):
    sc = scenario(**{"physics.interactions": "coulomb", "bed.deposit_charge_decay": 0.05,
                     "numerics.dt": 1e-3})
    props = rp.droplet_properties(sc)
    initial = np.array([[0, 0.001, 0, 0, -1.0, 0, 400.0]])
    many = run_many(sc, initial, np.zeros(1), 0.1)
    landed_at = many.outcome.flight_time[0]
    assert many.charge[0] == pytest.approx(props.charge * math.exp(-(0.1 - landed_at) / 0.05),
                                           rel=1e-12)
    result = rp.simulate(sc)
    result.save(tmp_path)
    again = rp.Result.load(tmp_path)
    assert np.array_equal(again.deposits.charge, result.deposits.charge)
    assert np.array_equal(again.deposits.partner, result.deposits.partner)


def test_a_deposits_field_fades_with_its_charge():
    """tau = 1 ms: a droplet flying past a deposit 20-40 ms after it landed feels e^-19 of
    its charge, so (gravity off) it keeps its straight line, r0 + v t, to 1e-9 m; a
    deposit that kept its whole charge (1e-9 C each) in the field would push it by about
    K q^2 t^2 / (2 m d^2) ~ 1 mm as it passes 3 mm above."""
    base = scenario(**{"physics.gravity": "off", "numerics.dt": 1e-4})
    sc = base.with_overrides({
        "physics.interactions": "coulomb", "bed.deposit_charge_decay": 1e-3,
        "material.charge_density": [0.0, charge_density_for(1e-9, base)]})
    # the first lands at about 1 ms; the second leaves at 20 ms, 4 mm up, along +x
    initial = np.array([[0.0, 0.002, 0.0, 0.0, -1.0, 0.0, 400.0],
                        [-0.01, 0.004, 0.0, 1.0, 0.0, 0.0, 400.0]])
    many = run_many(sc, initial, np.array([0.0, 0.02]), 0.04)
    assert many.outcome.status[0] == LANDED
    np.testing.assert_allclose(many.outcome.final[1, :3], [0.01, 0.004, 0.0], atol=1e-9)
    kept = run_many(sc.with_overrides({"bed.deposit_charge_decay": None}), initial,
                    np.array([0.0, 0.02]), 0.04)
    assert np.linalg.norm(kept.outcome.final[1, :3] - [0.01, 0.004, 0.0]) > 1e-4


def test_a_deposits_fading_charge_pushes_by_its_integral():
    """tau = 1 ms: a deposit lands at t_l = 1e-7 s; a droplet released at rest 5 mm above
    it at t_1 = 1 ms (gravity off) is pushed by K q(t) q / (m d^2) with q(t) = q
    e^(-(t - t_l)/tau), so at T = 4 ms it moves up at a_0 tau (e^(-(t_1 - t_l)/tau) -
    e^(-(T - t_l)/tau)), to 1e-6 (it rises by under 3e-11 m meanwhile; RK4 at 0.1 ms takes the
    decay inside each step)."""
    tau, released, end = 1e-3, 1e-3, 4e-3
    base = scenario(**{"physics.gravity": "off", "physics.interactions": "coulomb",
                       "numerics.dt": 1e-4, "bed.deposit_charge_decay": tau})
    sc = base.with_overrides({"material.charge_density": [0.0, charge_density_for(1e-12,
                                                                                  base)]})
    props = rp.droplet_properties(sc)
    d = 5e-3
    initial = np.array([[0, 1e-7, 0, 0, -1.0, 0, 400.0], [0, d, 0, 0, 0, 0, 400.0]])
    many = run_many(sc, initial, np.array([0.0, released]), end)
    landed = many.outcome.flight_time[0]
    assert many.outcome.status[0] == LANDED and landed < 1e-6
    a0 = props.charge**2 / (4 * math.pi * EPSILON_0 * d**2) / props.mass
    expected = a0 * tau * (math.exp(-(released - landed) / tau)
                           - math.exp(-(end - landed) / tau))
    assert many.outcome.final[1, 4] == pytest.approx(expected, rel=1e-6)


def test_a_stacked_print_writes_its_structure_figures_and_vtk_spheres(tmp_path):
    sc = rp.load_scenario("assignment", [
        "arm.rates=[0.0, 0.0, 10.0]", "numerics.release_interval=3", "numerics.scheme=rk4",
        "numerics.duration=0.7", "numerics.settling_time=0.3", "physics.deposition=stack"])
    results = rp.write_simulation(sc, tmp_path / "run", compare=False, exports=["vtk"],
                                  progress=False)
    result = results[0]
    d = result.deposits
    s = d.summary()
    assert s["deposits"] == result.landed.sum() > 100 and s["layers"] >= 2
    # a second pass lands on the first: heights are multiples of the diameter's rise
    assert d.height[d.layer == 0].max() == pytest.approx(2 * sc.droplet.radius, rel=1e-9)
    assert np.all(np.diff(d.height_profile(np.linspace(0, sc.end_time(), 50))) >= 0)
    for name in ("structure", "structure_temperature", "layers", "deposit_charge"):
        assert (tmp_path / "run" / f"{name}.png").stat().st_size > 10_000
    text = (tmp_path / "run" / "vtk" / "deposits.vtk").read_text()
    count = int(d.landed.sum())
    assert f"POINTS {42 * count} double" in text and f"POLYGONS {80 * count} " in text
    assert f"CELL_DATA {80 * count}" in text and "SCALARS temperature double 1" in text
    again = rp.Result.load(tmp_path / "run")
    assert np.array_equal(again.deposits.layer, d.layer)
    assert np.array_equal(again.final_temperature, result.final_temperature)
    assert np.array_equal(again.deposits.temperature, d.temperature)


def test_a_many_body_design_is_scored_by_the_many_body_driver(tmp_path):
    sc = rp.load_scenario("assignment", ["numerics.duration=0.05", "numerics.settling_time=0.4",
                                         "numerics.scheme=rk4", "physics.interactions=coulomb"])
    truth = rp.simulate(sc)
    (tmp_path / "scenario.toml").write_text(sc.to_toml())
    (tmp_path / "design.toml").write_text(tomlkit.dumps({
        "name": "many", "scenario": "scenario.toml",
        "objective": {"model": "full", "scheme": "rk4"},
        "parameters": {"arm.rates[2]": [9.0, 11.0]}}))
    problem = FullModelProblem(rp.load_design(tmp_path / "design.toml"),
                               truth.landing_position)
    assert problem.many
    assert problem.evaluate(np.array([[sc.arm.rates[2]]]))[0] == pytest.approx(0.0, abs=1e-12)
    assert problem.evaluate(np.array([[sc.arm.rates[2] * 1.05]]))[0] > 1e-3
    # the refinement's batched landings (its Jacobian) come from the same driver
    x = np.array([sc.arm.rates[2] * 1.02])
    np.testing.assert_array_equal(problem.landings(x[None])[0], problem.landing(x))
    from robotprint.tolerance import check_arguments

    with pytest.raises(rp.InputError, match="tolerance study follows droplets that fly"):
        check_arguments(sc, 4, 0.01, 0.02, 0.05)


def test_the_command_line_prints_the_structure_and_refuses_bad_contact_values(tmp_path):
    def run(*args):
        return subprocess.run([sys.executable, "-m", "robotprint", *args], capture_output=True,
                              text=True, timeout=600)

    sets = ["--set", "numerics.duration=0.05", "--set", "numerics.settling_time=0.4",
            "--set", "physics.deposition=stack",
            "--set", "physics.interactions=coulomb", "--set", "numerics.scheme=rk4"]
    proc = run("simulate", "assignment", "--out", str(tmp_path / "a"), "--no-compare", *sets)
    assert proc.returncode == 0, proc.stderr
    assert "structure: 50 deposits in " in proc.stdout
    assert (tmp_path / "a" / "structure.png").is_file()
    for bad, field in (("contact.restitution=0", "contact.restitution"),
                       ("contact.capture=glue", "contact.capture"),
                       ("bed.deposit_charge_decay=-1", "bed.deposit_charge_decay"),
                       ("physics.deposition=off", "physics.deposition")):
        proc = run("simulate", "assignment", "--out", str(tmp_path / "b"), "--set", bad)
        assert proc.returncode == 2 and field in proc.stderr and len(
            proc.stderr.strip().splitlines()) == 1, proc.stderr
        assert not (tmp_path / "b").exists()


def test_threads_that_share_the_pair_sums_change_no_bit(monkeypatch):
    import robotprint.integrate.many as many_module

    monkeypatch.setattr(many_module, "PARALLEL_PAIRS", 0)  # share every sum, however small
    sc = rp.load_scenario("assignment", ["numerics.duration=0.1", "numerics.settling_time=0.3",
                                         "numerics.scheme=rk4", "physics.interactions=coulomb",
                                         "physics.deposition=stack"])
    one, two = (rp.simulate(sc, threads=n) for n in (1, 3))
    assert one.landed.sum() > 50
    assert np.array_equal(one.landing_position, two.landing_position)
    assert np.array_equal(one.deposits.peak_interaction, two.deposits.peak_interaction)
    assert np.array_equal(one.final_temperature, two.final_temperature)


def test_droplets_released_closer_than_a_diameter_are_named_and_rest_inside_each_other():
    """With a still arm each droplet leaves from the same point, so the one released
    before has moved by v dt + g dt^2 / 2: the spacing is |v| dt + g dt^2 / 2 for a
    vertical extrusion, by hand. The assignment's printer releases its 2 mm droplets
    about 1.2 mm apart: stacked, they stick where they meet in flight, inside each other.
    The deposits that rest inside each other are counted by a brute-force search of
    their centres; released every second step they clear a diameter, and nothing is said."""
    from robotprint.forward import crowding_warning
    from robotprint.physics.kinematics import release_spacing

    still = rp.load_scenario("assignment", ["arm.rates=[0, 0, 0]",
                                            "extrusion.velocity=[0, -1.2, 0]"])
    for interval in (1, 3):
        sc = still.with_overrides({"numerics.release_interval": interval})
        times, initial = rp.initial_states(sc)
        gap = interval * sc.numerics.dt
        assert release_spacing(times, initial, np.array(sc.fields.gravity)) == pytest.approx(
            1.2 * gap + 0.5 * 9.81 * gap**2, rel=1e-9)
    over = ["physics.deposition=stack", "physics.interactions=coulomb",
            "numerics.duration=0.3"]
    crowded = rp.simulate(rp.load_scenario("assignment", over))
    d, radius = crowded.deposits, crowded.scenario.droplet.radius
    centres = d.position[d.landed]
    gap = np.linalg.norm(centres[:, None] - centres[None], axis=2)
    inside = np.sum(np.triu(gap < 2 * radius * (1 - 1e-3), k=1))
    s = d.summary()
    assert s["overlapping_pairs"] == inside > s["touching_pairs"] / 2
    assert s["closest_centres"] == pytest.approx(gap[np.triu_indices(len(centres), 1)].min(),
                                                 rel=1e-12)
    times, initial = rp.initial_states(crowded.scenario)
    spacing = release_spacing(times, initial, np.array(crowded.scenario.fields.gravity))
    line = crowding_warning(crowded)
    assert line.startswith(f"droplets leave the dispenser {1e3 * spacing:.3g} mm apart")
    assert f"{inside} of the {s['touching_pairs']} touching deposit pairs rest inside" in line
    assert "numerics.release_interval = 2 or more" in line
    assert "which the point charges of the interactions and the contacts of spheres" in line
    spaced = rp.simulate(rp.load_scenario("assignment", [*over, "numerics.release_interval=2"]))
    assert spaced.deposits.summary()["overlapping_pairs"] == 0
    assert crowding_warning(spaced) == "" and crowding_warning(rp.simulate(still)) == ""


def test_the_release_interval_that_clears_a_diameter_is_the_smallest():
    """Dropped from a still dispenser with no extrusion speed, the droplet before has
    fallen g (k dt)^2 / 2 when the next leaves: a tenth over a 2 mm diameter needs
    k dt >= sqrt(2 x 2.2e-3 / 9.81) = 21.18 ms, k = 22 at dt = 1 ms (by hand; the
    spacing is not proportional to k). Without gravity they never part."""
    from robotprint.forward import clearing_interval, crowding_warning

    still = rp.load_scenario("assignment", [
        "arm.rates=[0, 0, 0]", "extrusion.velocity=[0, 0, 0]", "numerics.duration=0.2",
        "numerics.settling_time=0.6", "physics.deposition=stack"])
    assert clearing_interval(still) == 22
    tower = rp.simulate(still.with_overrides({"numerics.release_interval": 22}))
    summary = tower.deposits.summary()
    assert summary["deposits"] == 9 and summary["overlapping_pairs"] == 0
    assert crowding_warning(tower) == ""
    line = crowding_warning(rp.simulate(still.with_overrides({"numerics.duration": 0.05})))
    assert "which the contacts of spheres do not describe" in line and "interactions" not in line
    assert line.endswith("release fewer (numerics.release_interval = 22 or more)")
    weightless = still.with_overrides({"fields.gravity": [0.0, 0.0, 0.0]})
    assert clearing_interval(weightless) is None
