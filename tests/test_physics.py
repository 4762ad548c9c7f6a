"""Every law against a closed form or a hand value computed without the project's code.

Hand values were worked out from the formulas in docs/physics.md (a calculator, or the
one-line Python expression quoted beside them); they are literals here, so a misreading
written consistently into a law and its packing (a flipped sign, a moved band edge, a
dropped term, the other bound) makes at least one of these tests fail.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

import robotprint as rp
from robotprint.integrate import bed_temperatures, derivatives
from robotprint.physics import drag, lorentz, magnetic, thermal
from robotprint.physics.kinematics import arm_joints, dispenser_state, release_states
from robotprint.physics.materials import droplet_properties, hashin_shtrikman, mixture
from robotprint.physics.model import pack

OFF = {"physics.gravity": "off", "physics.electric": "off", "physics.drag": "off",
       "physics.convection": "off", "physics.radiation": "off",
       "physics.drag_heating": "off", "physics.conduction": "off"}

# assignment droplet: R = 1 mm, rho = 0.75 * 2000 + 0.25 * 7000 = 3250 kg/m^3
VOLUME = 4 / 3 * math.pi * 1e-9  # m^3
MASS = 3250 * VOLUME  # 1.361356816555577e-05 kg
THERMAL_MASS = 3250 * 1000 * VOLUME  # 0.01361356816555577 J/K


def only(scenario, **physics):
    """The scenario with every slot off but the named ones."""
    return scenario.with_overrides({**OFF, **{f"physics.{k}": v for k, v in physics.items()}})


# ---- drag ------------------------------------------------------------------------------------
# C_D = 24/Re, 24/Re^0.646, 0.5, 0.000366 Re^0.4275, 0.18 (Chow), at points inside every band
# and on both sides of every band edge; e.g. 24 / 100 ** 0.646 = 1.225211999940975.
CHOW = [(0.5, 48.0), (0.999, 24.024024024024023), (1.001, 23.984508748548116),
        (10.0, 5.422645848530347), (100.0, 1.225211999940975), (399.0, 0.5011673283367837),
        (400.0, 0.5003575845438416), (401.0, 0.5), (1e4, 0.5), (2.9e5, 0.5), (2.99e5, 0.5),
        (3.01e5, 0.08045782019454313), (3.1e5, 0.08147759653823301),
        (1e6, 0.13442532198229898), (1.9e6, 0.176867586597185), (1.99e6, 0.18040176222440313),
        (2.01e6, 0.18), (2.1e6, 0.18), (5e6, 0.18)]


def drag_coefficient_of(law, reynolds, misprint=0.0):
    """C_D recovered from a drag law's acceleration at a given Re (air at rest)."""
    rho, mu, radius = 1.2, 1.8e-5, 1e-3
    u = reynolds * mu / (2 * radius * rho)
    p = (0.0, 0.0, 0.0, rho, mu, radius, 1.0, misprint)  # A/m = 1 m^2/kg
    ax, ay, az = law(0.0, 0.5, 0.0, -u, 0.0, 0.0, p)  # droplet moving -x: slip +x
    assert ay == 0.0 and az == 0.0
    return 2 * ax / (rho * u * u)


@pytest.mark.parametrize("reynolds, expected", CHOW)
def test_chow_coefficient_in_every_band(reynolds, expected):
    assert drag_coefficient_of(drag.chow, reynolds) == pytest.approx(expected, rel=1e-12)


def test_the_printed_misprints_are_what_they_say():
    # Re/24 below Re = 1 and the exponent 0.0646 up to Re = 400
    assert drag_coefficient_of(drag.chow, 0.5, 1.0) == pytest.approx(0.5 / 24, rel=1e-12)
    assert drag_coefficient_of(drag.chow, 100.0, 1.0) == pytest.approx(
        17.82424904915274, rel=1e-12)
    # beyond Re = 400 the printed law is Chow's
    assert drag_coefficient_of(drag.chow, 1e4, 1.0) == 0.5


# chow and chow-seed-typo share one law, and so one call in the composed right-hand side:
# each must still get its own parameters (the misprint flag) through it
@pytest.mark.parametrize("option, exponent", [("chow", 0.646), ("chow-seed-typo", 0.0646)])
def test_drag_pushes_the_droplet_along_the_slip_through_the_model(assignment, option,
                                                                   exponent):
    """The packed model: a = 1/2 rho C_D |u| u pi R^2 / m with u = v_air - v."""
    sc = only(assignment, drag=option)  # air (0.5, 0, 0.5) m/s, rho 1.225, mu 1.8e-5
    v = np.array([1.0, -2.0, 0.25])
    u = np.array([0.5, 0.0, 0.5]) - v
    speed = float(np.linalg.norm(u))  # 2.3048861143232218 m/s
    reynolds = 2 * 1e-3 * 1.225 * speed / 1.8e-5  # 313.7206100 in Chow's second band
    cd = 24 / reynolds**exponent
    expected = 0.5 * 1.225 * cd * speed * u * math.pi * 1e-6 / MASS
    got = derivatives(pack(sc), np.array([0.1, 0.4, 0.0, *v, 350.0]))[0]
    np.testing.assert_allclose(got[3:6], expected, rtol=1e-12)
    np.testing.assert_array_equal(got[:3], v)
    assert got[6] == 0.0


def test_stokes_drag_is_linear():
    # 6 pi mu R u / m: p = (air velocity, 6 mu A / (R m))
    ax, ay, az = drag.stokes(0.0, 0.0, 0.0, 1.0, 2.0, -1.0, (0.5, 0.0, 0.0, 3.0))
    assert (ax, ay, az) == pytest.approx((3.0 * -0.5, 3.0 * -2.0, 3.0 * 1.0), rel=1e-15)


# ---- the bed's field ------------------------------------------------------------------------
def test_one_pixel_attracts_a_positive_droplet_with_coulombs_law(assignment):
    sc = only(assignment, electric="coulomb").with_overrides(
        {"bed.pixels": 1, "bed.pixel_charge": -8e-5, "bed.softening_length": 0.0})
    r = np.array([0.3, 0.4, 0.0])  # |r| = 0.5 m from the pixel at the origin
    got = derivatives(pack(sc), np.array([*r, 0.0, 0.0, 0.0, 400.0]))[0]
    charge = 0.25 * 1e-3 * VOLUME  # 1.0471975511965978e-12 C
    force = -8e-5 * charge / (4 * math.pi * 8.854e-12 * 0.25)  # q_p q / (4 pi eps d^2), N
    np.testing.assert_allclose(got[3:6], force / MASS * r / 0.5, rtol=1e-12)
    assert got[4] < 0  # pulled down, towards the pixel
    np.testing.assert_allclose(rp.electric_field(sc, r[None])[0] * charge / MASS, got[3:6],
                               rtol=1e-12)


# ---- magnetic -------------------------------------------------------------------------------
B0 = (0.2, -0.1, 0.3)
GRADIENT = ((0.1, 0.7, -0.2), (0.0, -0.3, 0.5), (0.4, 0.1, 0.2))  # not symmetric


def test_magnetic_force_is_the_gradient_of_gamma_b_squared():
    """(2 gamma / m) G^T B against a central difference of gamma |B0 + G r|^2 / m."""
    gamma_over_m = 0.7
    p = (2 * gamma_over_m, *B0, *np.ravel(GRADIENT))
    r = np.array([0.3, 0.2, -0.4])

    def energy(point):
        b = np.asarray(B0) + np.asarray(GRADIENT) @ point
        return gamma_over_m * b @ b

    h = 1e-6
    numeric = [(energy(r + h * e) - energy(r - h * e)) / (2 * h) for e in np.eye(3)]
    np.testing.assert_allclose(magnetic.gradient(*r, 0.0, 0.0, 0.0, p), numeric, rtol=1e-9)


def test_lorentz_force_is_q_v_cross_b():
    qm = 2.5
    p = (qm, *B0, *np.ravel(GRADIENT))
    r, v = np.array([0.1, -0.2, 0.3]), np.array([1.0, 2.0, -0.5])
    b = np.asarray(B0) + np.asarray(GRADIENT) @ r
    np.testing.assert_allclose(lorentz.lorentz(*r, *v, p), qm * np.cross(v, b), rtol=1e-13)


def test_lorentz_force_through_the_model_takes_b_where_the_droplet_is(assignment):
    """The scenario's B0 and G reach the law: q/m v x (B0 + G r) by hand, at a point away
    from the origin (a packing of B0 alone passed the law's own test and the cyclotron's,
    whose G is 0). q/m = 0.25 * 1e6 / 3250 C/kg."""
    sc = only(assignment, lorentz="on").with_overrides({
        "material.charge_density": [0.0, 1e6], "fields.magnetic_field": list(B0),
        "fields.magnetic_gradient": [list(row) for row in GRADIENT]})
    r, v = np.array([0.1, 0.3, -0.2]), np.array([1.0, 2.0, -0.5])
    got = derivatives(pack(sc), np.array([*r, *v, 400.0]))[0]
    b = np.asarray(B0) + np.asarray(GRADIENT) @ r
    np.testing.assert_allclose(got[3:6], 0.25 * 1e6 / 3250 * np.cross(v, b), rtol=1e-12)


def test_a_charged_droplet_circles_in_a_uniform_field(assignment):
    """Cyclotron motion: radius m v / (|q| B), period 2 pi m / (|q| B), and the sense of
    turning of q v x B."""
    sc = only(assignment, lorentz="on").with_overrides({
        "material.charge_density": [0.0, 1e6],  # q/m = 0.25e6 / 3250 = 76.92 C/kg
        "fields.magnetic_field": [0.0, 1.0, 0.0], "arm.rates": [0.0, 0.0, 0.0],
        "extrusion.velocity": [0.0, 0.0, 0.0], "numerics.duration": 0.001,
        "numerics.settling_time": 0.05, "numerics.tolerance": 1e-12})
    q_over_m = 0.25 * 1e6 / 3250
    omega = q_over_m * 1.0  # rad/s
    speed = 0.8
    r0 = np.array([0.0, 0.5, 0.0])
    initial = np.array([[*r0, speed, 0.0, 0.0, 400.0]])
    t = 0.05
    out = rp.integrate_droplets(sc, initial, np.array([t]))
    assert out.status[0] == 1  # still in the air: it circles at constant height
    # v x B with v = +x and B = +y points to +z: the centre is at r0 + (v / omega) z
    centre = r0 + np.array([0.0, 0.0, speed / omega])
    phase = omega * t
    expected = centre + speed / omega * np.array([math.sin(phase), 0.0, -math.cos(phase)])
    np.testing.assert_allclose(out.final[0, :3], expected, atol=1e-9)
    assert np.linalg.norm(out.final[0, :3] - centre) == pytest.approx(speed / omega, rel=1e-8)


# ---- the uniform external field ---------------------------------------------------------------
def test_external_field_gives_a_uniform_acceleration(assignment):
    field = np.array([20.0, -10.0, 30.0])  # V/m: about 1.5 m/s^2
    sc = only(assignment, external_field="uniform").with_overrides(
        {"fields.electric_field": field.tolist(), "material.charge_density": [0.0, 1e3]})
    q_over_m = 0.25 * 1e3 / 3250  # C/kg
    initial = np.array([[0.1, 0.6, 0.0, 0.5, -1.0, 0.2, 400.0]])
    t = 0.2
    out = rp.integrate_droplets(sc, initial, np.array([t]))
    expected = initial[0, :3] + initial[0, 3:6] * t + 0.5 * q_over_m * field * t * t
    np.testing.assert_allclose(out.final[0, :3], expected, atol=1e-12)
    off = rp.integrate_droplets(sc.with_overrides({"physics.external_field": "off"}),
                                initial, np.array([t]))
    np.testing.assert_allclose(off.final[0, :3], initial[0, :3] + initial[0, 3:6] * t,
                               atol=1e-12)


# ---- heat -------------------------------------------------------------------------------------
def test_radiative_cooling_on_the_bed_against_its_implicit_closed_form(assignment):
    """d theta/dt = -c (theta^4 - a^4) has t = [ln((th+a)/(th-a)) + 2 atan(th/a)] / (4 c a^3)
    between the temperatures, with c = eps sigma A_s / (m C)."""
    sc = only(assignment, radiation="on")
    area = math.pi * 1e-6 + 2 * math.pi * 1e-3 * (4e-3 / 3)  # pi R^2 + 2 pi R L, L = 4R/3
    c = 0.75 * 5.670374419e-8 * area / THERMAL_MASS
    a = 325.0

    def clock(theta):
        return (math.log((theta + a) / (theta - a)) + 2 * math.atan(theta / a)) / (4 * c * a**3)

    elapsed = np.array([0.5, 1.0, 5.0, 30.0])
    got = bed_temperatures(pack(sc), np.full(4, 1200.0), elapsed, np.zeros((4, 3)))
    for t, theta in zip(elapsed, got, strict=True):
        exact = brentq(lambda th, t=t: clock(th) - clock(1200.0) - t, a + 1e-9, 1200.0,
                       xtol=1e-13)
        assert theta == pytest.approx(exact, abs=1e-8)
    assert 325.0 < got[-1] < got[0] < 1200.0


def test_radiation_in_flight_uses_the_sphere(assignment):
    sc = only(assignment, radiation="on")
    theta = 600.0
    got = derivatives(pack(sc), np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.0, theta]))[0, 6]
    expected = -0.75 * 5.670374419e-8 * 4 * math.pi * 1e-6 * (theta**4 - 325.0**4) / THERMAL_MASS
    assert got == pytest.approx(expected, rel=1e-12)


def test_fixed_convection_cools_towards_the_air(assignment):
    sc = only(assignment, convection="fixed")  # h = 100 W/(m^2 K), air at 325 K
    got = derivatives(pack(sc), np.array([[0.0, 0.5, 0.0, 1.0, 0.0, 0.0, 400.0],
                                          [0.0, 0.5, 0.0, 1.0, 0.0, 0.0, 300.0]]))[:, 6]
    rate = 100.0 * 4 * math.pi * 1e-6 / THERMAL_MASS
    np.testing.assert_allclose(got, [-rate * 75.0, rate * 25.0], rtol=1e-12)


def test_whitaker_coefficient_hand_value():
    # Re = 100, Pr = 1005 * 1.8e-5 / 0.026: Nu = 2 + (0.4 * 10 + 0.06 * 100^(2/3)) Pr^0.4
    # = 6.5778351576798215, h = Nu k / (2 R) = 85.51185704983767 W/(m^2 K)
    prandtl = 1005 * 1.8e-5 / 0.026
    h = thermal.whitaker_coefficient(100.0, prandtl**0.4, 0.026, 1e-3)
    assert h == pytest.approx(85.51185704983767, rel=1e-12)


def test_whitaker_convection_in_flight_through_the_model(assignment):
    sc = only(assignment, convection="whitaker").with_overrides(
        {"air.velocity": [0.0, 0.0, 0.0]})
    speed = 100 * 1.8e-5 / (2e-3 * 1.225)  # the droplet's speed for Re = 100
    got = derivatives(pack(sc), np.array([0.0, 0.5, 0.0, 0.0, -speed, 0.0, 400.0]))[0, 6]
    expected = -85.51185704983767 * 4 * math.pi * 1e-6 * 75.0 / THERMAL_MASS
    assert got == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("gravity", ["off", "uniform"])
def test_drag_heating_warms_by_the_drags_work(assignment, gravity):
    """gamma 1/2 rho C_D |u|^3 pi R^2 / (m C), positive whichever way the slip points;
    with gravity on too, whose acceleration does no work on the drop's heat."""
    sc = only(assignment, drag="chow", drag_heating="on", gravity=gravity).with_overrides(
        {"air.velocity": [0.0, 0.0, 0.0], "thermal.drag_heating_efficiency": 0.5})
    for v in ([0.0, -2.5, 0.0], [1.0, 0.5, -1.0]):  # Re 340 and 204: 24/Re^0.646
        speed = float(np.linalg.norm(v))
        reynolds = 2 * 1e-3 * 1.225 * speed / 1.8e-5
        cd = 24 / reynolds**0.646
        power = 0.5 * 0.5 * 1.225 * cd * speed**3 * math.pi * 1e-6  # W
        got = derivatives(pack(sc), np.array([0.0, 0.5, 0.0, *v, 400.0]))[0, 6]
        assert got == pytest.approx(power / THERMAL_MASS, rel=1e-12) and got > 0
    # no drag, no heating
    none = only(assignment, drag_heating="on")
    assert derivatives(pack(none), np.array([0.0, 0.5, 0.0, 0.0, -3.0, 0.0, 400.0]))[0, 6] == 0


def test_conduction_into_the_bed_has_the_rate_k_a_over_d_m_c(assignment):
    """K = 12 W/(m K) (the lower bound below), A = pi R^2, d = L/2 = 2R/3, m C above:
    K A / (d m C) = 4.153846153846154 1/s."""
    sc = only(assignment, conduction="on")
    elapsed = np.linspace(0.0, 2.0, 5)
    got = bed_temperatures(pack(sc), np.full(5, 400.0), elapsed, np.zeros((5, 3)))
    np.testing.assert_allclose(got, 300.0 + 100.0 * np.exp(-4.153846153846154 * elapsed),
                               atol=1e-7)


def test_a_long_stay_on_the_bed_ends_at_the_balances_equilibrium(assignment):
    """Conduction alone ends at the bed's 300 K; radiation alone at the air's 325 K, where
    theta^4 - a^4 = 0 (its relaxation rate 4 c a^3 is about 5e-3 1/s, so 5e4 s is 245
    e-folds), to within 1e-8 K: a step's increment h 4 c a^3 (theta - a) is below half the
    spacing of floats at 325 K (2.8e-14 K) from ulp / (2 h 4 c a^3), about 3e-9 K at
    h = 2 ms, so the stepping stands still there. Days on the bed: 5e8 RK4 steps of 2 ms
    at 1e6 s, which finish because a drop whose step leaves its temperature unchanged
    stops stepping."""
    conduction = only(assignment, conduction="on")
    got = bed_temperatures(pack(conduction), np.array([400.0, 1500.0, 290.0]),
                           np.array([2e5, 5e5, 1e6]), np.zeros((3, 3)))
    np.testing.assert_allclose(got, 300.0, rtol=0, atol=1e-9)
    radiation = only(assignment, radiation="on")
    got = bed_temperatures(pack(radiation), np.array([1200.0, 400.0]), np.array([5e4, 1e5]),
                           np.zeros((2, 3)))
    np.testing.assert_allclose(got, 325.0, rtol=0, atol=1e-8)


def test_a_series_of_frames_follows_the_cooling_on_the_bed_as_its_closed_form(small):
    """Result.temperatures_along (the frames of an animation or a VTK series) follows each
    landed droplet from frame to frame, not from its landing each time: with conduction
    alone on the bed its temperature is 300 + (theta_L - 300) exp(-4.1538 (t - t_L)) K
    (the rate above), met to 1e-7 K at each of 40 times, as temperatures_at meets it."""
    from robotprint.runs import recording_interval

    sc = only(small, gravity="uniform", conduction="on")
    result = rp.simulate(sc, record_interval=recording_interval(sc))
    times = np.linspace(0.0, sc.end_time(), 40)
    along = list(result.temperatures_along(times))
    assert len(along) == times.size and result.landed.all()
    for t, (present, theta) in zip(times, along, strict=True):
        on_bed = result.landing_time <= t
        exact = 300.0 + (result.landing_temperature - 300.0) * np.exp(
            -4.153846153846154 * (t - result.landing_time))
        np.testing.assert_allclose(theta[on_bed], exact[on_bed], rtol=0, atol=1e-7)
        np.testing.assert_allclose(result.temperatures_at(t)[1][on_bed], exact[on_bed],
                                   rtol=0, atol=1e-7)
        np.testing.assert_array_equal(present, result.release_time <= t)
        flying = present & ~on_bed  # in flight the temperature is the recorded state's
        np.testing.assert_array_equal(theta[flying], result.temperatures_at(t)[1][flying])
    with pytest.raises(rp.InputError, match="times: must not decrease"):
        result.temperatures_along([0.2, 0.1])
    with pytest.raises(rp.InputError, match="times: must be finite"):
        result.temperatures_along([0.1, np.nan])


def test_on_the_bed_the_drop_loses_heat_through_its_exposed_area(assignment):
    sc = only(assignment, convection="fixed")
    exposed = math.pi * 1e-6 + 2 * math.pi * 1e-3 * (4e-3 / 3)  # 11/3 pi R^2
    rate = 100.0 * exposed / THERMAL_MASS
    got = bed_temperatures(pack(sc), np.array([400.0]), np.array([1.5]), np.zeros((1, 3)))
    assert got[0] == pytest.approx(325.0 + 75.0 * math.exp(-rate * 1.5), abs=1e-8)


# ---- materials ---------------------------------------------------------------------------------
def test_hashin_shtrikman_hand_values_and_the_chosen_bound(assignment):
    # k1 = 10, k2 = 20, nu2 = 0.25: lower = 10 + 0.25 / (1/10 + 0.75/30) = 12,
    # upper = 20 + 0.75 / (1/(10 - 20) + 0.25/60) = 12.173913043478262
    assert hashin_shtrikman(10.0, 20.0, 0.25) == pytest.approx((12.0, 12.173913043478262),
                                                               rel=1e-14)
    assert hashin_shtrikman(20.0, 10.0, 0.75) == pytest.approx((12.0, 12.173913043478262),
                                                               rel=1e-14)
    lower = droplet_properties(assignment.droplet, assignment.material)
    upper = droplet_properties(assignment.droplet, assignment.material.model_copy(
        update={"conductivity_bound": "upper"}))
    assert lower.conductivity == pytest.approx(12.0, rel=1e-14)
    assert upper.conductivity == pytest.approx(12.173913043478262, rel=1e-14)


def test_hashin_shtrikman_brackets_and_collapses():
    k1, k2 = 10.0, 20.0
    assert hashin_shtrikman(k1, k2, 0.0) == pytest.approx((k1, k1), rel=1e-14)
    assert hashin_shtrikman(k1, k2, 1.0) == pytest.approx((k2, k2), rel=1e-14)
    for nu in np.linspace(0.01, 0.99, 50):
        lo, hi = hashin_shtrikman(k1, k2, nu)
        harmonic = 1 / ((1 - nu) / k1 + nu / k2)
        arithmetic = (1 - nu) * k1 + nu * k2
        assert harmonic < lo < hi < arithmetic  # inside the Wiener bounds


def test_droplet_mass_charge_and_thermal_mass(assignment):
    props = droplet_properties(assignment.droplet, assignment.material)
    assert props.mass == pytest.approx(1.361356816555577e-05, rel=1e-14)
    assert props.charge == pytest.approx(1.0471975511965978e-12, rel=1e-14)
    assert props.thermal_mass == pytest.approx(0.01361356816555577, rel=1e-14)
    assert mixture(2000, 7000, 0.25) == 3250


def test_both_phases_carry_charge_by_volume(assignment):
    """q = ((1 - nu_2) q_1 + nu_2 q_2) V: the presets' binder carries none, so give it
    some (q_1 = 2e-3, q_2 = 1e-3 C/m^3, nu_2 = 0.25: 1.75e-3 C/m^3)."""
    material = assignment.material.model_copy(update={"charge_density": (2e-3, 1e-3)})
    props = droplet_properties(assignment.droplet, material)
    assert props.charge == pytest.approx(1.75e-3 * VOLUME, rel=1e-14)


def test_gravity_acts_along_each_of_its_components(assignment):
    """A tilted gravity (the presets' has no horizontal part) is the acceleration itself."""
    g = [1.5, -9.81, -0.7]
    sc = only(assignment, gravity="uniform").with_overrides({"fields.gravity": g})
    state = np.array([[0.1, 0.3, -0.2, 0.5, -1.0, 0.25, 400.0]])
    np.testing.assert_array_equal(derivatives(pack(sc), state)[0, 3:6], g)


def _one_pixel_named_9_0(value):
    """A 10 x 10 table that is ``value`` at [9][0] and False or 0 elsewhere."""
    table = [[type(value)()] * 10 for _ in range(10)]
    table[9][0] = value
    return table


@pytest.mark.parametrize("layout", ["mask", "charge table"])
def test_one_pixel_charges_the_place_its_row_and_column_name(assignment, layout):
    """bed.pixel_mask and a bed.pixel_charge table are table[z][x]: on a 10 x 10 bed of
    side s, [9][0] alone (mask[9][0] on, or a table of charges 0 but for [9][0]) is the
    pixel at x = -s/2, z = +s/2. Above it its field points straight up, kq/h^2 (every
    preset pattern is symmetric about x = z, so a transposed mask or table passed them)."""
    over = ({"bed.pixel_mask": _one_pixel_named_9_0(True), "bed.pixel_charge": -8e-5}
            if layout == "mask" else {"bed.pixel_charge": _one_pixel_named_9_0(-8e-5)})
    sc = assignment.with_overrides({"bed.pixels": 10, **over})
    half, h = sc.bed.size / 2, 0.1
    field = rp.electric_field(sc, np.array([[-half, h, half], [half, h, -half]]))
    k = 1 / (4 * math.pi * 8.854e-12)
    np.testing.assert_allclose(field[0], [0.0, k * -8e-5 / h**2, 0.0], rtol=1e-9, atol=1e-6)
    assert abs(field[1, 0]) > 0.1 * abs(field[1, 1])  # the other corner: far, and slanted


def test_droplets_are_released_at_k_release_intervals_from_k_1(assignment):
    """t_k = k * release_interval * dt, k = 1..N (the first droplet leaves after one
    interval, not at t = 0): the assignment's dt = 1e-3 s, and an interval of 3 steps."""
    np.testing.assert_allclose(assignment.release_times()[:3], [1e-3, 2e-3, 3e-3], rtol=1e-15)
    sc = assignment.with_overrides({"numerics.release_interval": 3, "numerics.duration": 0.03})
    np.testing.assert_allclose(sc.release_times(), 3e-3 * np.arange(1, 11), rtol=1e-14)


def test_thermal_mass_rules_differ_when_the_heat_capacities_do(assignment):
    """C = (1000, 3000) J/(kg K): the module's rule (mixed rho)(mixed C) V = 3250 * 1500 V,
    the exact sum (0.75 * 2000 * 1000 + 0.25 * 7000 * 3000) V = 6.75e6 V: 27.8 % lower."""
    material = assignment.material.model_copy(update={"heat_capacity": (1000.0, 3000.0)})
    module = droplet_properties(assignment.droplet, material)
    exact = droplet_properties(assignment.droplet,
                               material.model_copy(update={"thermal_mass_rule": "exact"}))
    assert module.thermal_mass == pytest.approx(4.875e6 * VOLUME, rel=1e-14)
    assert exact.thermal_mass == pytest.approx(6.75e6 * VOLUME, rel=1e-14)
    assert 1 - module.thermal_mass / exact.thermal_mass == pytest.approx(0.2777777, rel=1e-6)


# ---- the arm -----------------------------------------------------------------------------------
def test_dispenser_velocity_is_the_derivative_of_its_position(assignment):
    arm = assignment.arm.model_copy(update={"rates": (1.3, -0.7, 4.0),
                                            "initial_angles": (0.4, 1.1, -0.3)})
    t = np.linspace(0.0, 2.0, 9)
    h = 1e-6
    _, velocity = dispenser_state(arm, t)
    ahead, _ = dispenser_state(arm, t + h)
    behind, _ = dispenser_state(arm, t - h)
    np.testing.assert_allclose(velocity, (ahead - behind) / (2 * h), atol=1e-7)


def test_the_release_velocity_is_the_dispensers_plus_the_extrusion(assignment):
    """At t = 0 the dispenser moves at (0.74, -0.04, 0) m/s (the hand value below); the
    droplet leaves it with the extrusion velocity added, at the initial temperature."""
    extrusion = np.array([0.3, -1.7, 0.25])
    state = release_states(assignment.arm, np.zeros(1), extrusion, 412.5)[0]
    np.testing.assert_allclose(state[:3], [0.2, 0.8, 0.08], atol=1e-15)
    np.testing.assert_allclose(state[3:6], [0.74 + 0.3, -0.04 - 1.7, 0.25], atol=1e-15)
    assert state[6] == 412.5


def test_dispenser_position_hand_value(assignment):
    # at t = 0: base (0, 0.5, 0) + L1 (cos pi/2, sin pi/2, 0) + L2 (1, 0, 0) + L3 (0, 0, 1)
    position, velocity = dispenser_state(assignment.arm, np.zeros(1))
    np.testing.assert_allclose(position[0], [0.2, 0.8, 0.08], atol=1e-15)
    # rates (0.2, -0.2, 10): v = (-0.3*0.2*1 - 0 + 0.08*10*1, 0 + 0.2*(-0.2)*1, -0)
    np.testing.assert_allclose(velocity[0], [-0.06 + 0.8, -0.04, 0.0], atol=1e-15)
    np.testing.assert_allclose(arm_joints(assignment.arm, 0.0)[-1], position[0], atol=1e-15)


# ---- closing the gaps that mutation testing found (tools/mutants.py) -------------------------
# Each test below fails on one misreading the tests above let through; the expected values
# are computed here from the formulas of docs/physics.md, never from the package's output.
AIR = np.array([0.5, 0.0, 0.5])  # the assignment's air velocity, m/s


def test_magnetic_force_through_the_model_has_the_factor_two(assignment):
    """grad(gamma B.B) / m = (2 gamma / m) G^T B, with the packing's gamma and mass: a
    central difference of gamma |B0 + G r|^2 / m (mutant magnetic-no-factor-2)."""
    gamma = 2e-6  # J/T^2 per droplet
    sc = only(assignment, magnetic="gradient").with_overrides({
        "droplet.magnetic_coefficient": gamma, "fields.magnetic_field": list(B0),
        "fields.magnetic_gradient": [list(row) for row in GRADIENT]})
    r = np.array([0.3, 0.2, -0.4])

    def energy_per_mass(point):
        b = np.asarray(B0) + np.asarray(GRADIENT) @ point
        return gamma * (b @ b) / MASS

    h = 1e-6
    numeric = [(energy_per_mass(r + h * e) - energy_per_mass(r - h * e)) / (2 * h)
               for e in np.eye(3)]
    got = derivatives(pack(sc), np.array([*r, 0.0, 0.0, 0.0, 400.0]))[0]
    np.testing.assert_allclose(got[3:6], numeric, rtol=1e-8)


def test_whitaker_convection_takes_the_slip_in_flight_and_the_air_on_the_bed(assignment):
    """Re of Whitaker's h is 2 R rho_a |v^f - v| / mu in flight and 2 R rho_a |v^f| / mu on
    the bed (mutant whitaker-still-air). In flight the droplet moves with the air plus a
    slip of the Re = 100 speed, so h = 85.51185704983767 W/(m^2 K) (the hand value above)."""
    sc = only(assignment, convection="whitaker")  # air (0.5, 0, 0.5) m/s
    slip = 100 * 1.8e-5 / (2e-3 * 1.225) * np.array([0.6, -0.8, 0.0])  # |slip|: Re = 100
    v = AIR - slip
    got = derivatives(pack(sc), np.array([0.0, 0.5, 0.0, *v, 400.0]))[0, 6]
    assert got == pytest.approx(-85.51185704983767 * 4 * math.pi * 1e-6 * 75.0 / THERMAL_MASS,
                                rel=1e-12)
    # on the bed: Re = 2e-3 * 1.225 * sqrt(0.5) / 1.8e-5 = 96.24335..., exposed area 11/3 pi R^2
    reynolds = 2e-3 * 1.225 * math.sqrt(0.5) / 1.8e-5
    prandtl = 1005 * 1.8e-5 / 0.026
    nusselt = 2 + (0.4 * reynolds**0.5 + 0.06 * reynolds ** (2 / 3)) * prandtl**0.4
    h = nusselt * 0.026 / 2e-3
    rate = h * (11 / 3 * math.pi * 1e-6) / THERMAL_MASS
    theta = bed_temperatures(pack(sc), np.array([400.0]), np.array([1.5]), np.zeros((1, 3)))
    assert theta[0] == pytest.approx(325.0 + 75.0 * math.exp(-rate * 1.5), abs=1e-8)


def test_drag_heating_takes_the_slip_in_moving_air(assignment):
    """gamma 1/2 rho C_D |u|^3 pi R^2 / (m C) with u = v^f - v in moving air (mutant
    drag-heating-still-air: the drag's power on v instead of u)."""
    sc = only(assignment, drag="chow", drag_heating="on").with_overrides(
        {"thermal.drag_heating_efficiency": 0.5})
    v = np.array([1.0, -2.0, 0.25])
    speed = float(np.linalg.norm(AIR - v))  # 2.3048861143232218 m/s
    reynolds = 2 * 1e-3 * 1.225 * speed / 1.8e-5  # 313.72: 24/Re^0.646
    power = 0.5 * 0.5 * 1.225 * (24 / reynolds**0.646) * speed**3 * math.pi * 1e-6  # W
    got = derivatives(pack(sc), np.array([0.0, 0.5, 0.0, *v, 400.0]))[0, 6]
    assert got == pytest.approx(power / THERMAL_MASS, rel=1e-12)


def test_the_exact_rule_gives_a_heat_capacity_that_agrees_with_its_thermal_mass(assignment):
    """C = (1000, 3000) J/(kg K), exact rule: m C = 6.75e6 V J/K and m = 3250 V kg, so
    C = 6.75e6 / 3250 = 2076.923076923077 J/(kg K), and drag heating (gamma F.u / C per
    unit mass) divides by that C (mutant exact-rule-heat-capacity)."""
    over = {"material.heat_capacity": [1000.0, 3000.0], "material.thermal_mass_rule": "exact"}
    exact = droplet_properties(assignment.droplet, assignment.material.model_copy(
        update={"heat_capacity": (1000.0, 3000.0), "thermal_mass_rule": "exact"}))
    assert exact.heat_capacity == pytest.approx(2076.923076923077, rel=1e-14)
    assert exact.heat_capacity * exact.mass == pytest.approx(exact.thermal_mass, rel=1e-14)
    sc = only(assignment, drag="chow", drag_heating="on").with_overrides(
        {**over, "air.velocity": [0.0, 0.0, 0.0], "thermal.drag_heating_efficiency": 1.0})
    speed = 2.5
    reynolds = 2 * 1e-3 * 1.225 * speed / 1.8e-5  # 340.28
    power = 0.5 * 1.225 * (24 / reynolds**0.646) * speed**3 * math.pi * 1e-6  # W
    got = derivatives(pack(sc), np.array([0.0, 0.5, 0.0, 0.0, -speed, 0.0, 400.0]))[0, 6]
    assert got == pytest.approx(power / (6.75e6 * VOLUME), rel=1e-12)


def test_the_softened_field_close_to_a_pixel(assignment):
    """1 mm above one pixel, with a = 1 um: E = q_p d / (4 pi eps (d^2 + a^2)^1.5), which is
    the point charge's field to 1.5e-6 (mutant softening-a-not-a2 takes a^2 = 1e-6 m^2)."""
    sc = only(assignment, electric="coulomb").with_overrides(
        {"bed.pixels": 1, "bed.pixel_charge": -8e-5})
    d, a = 1e-3, 1e-6
    got = derivatives(pack(sc), np.array([0.0, d, 0.0, 0.0, 0.0, 0.0, 400.0]))[0]
    charge = 0.25 * 1e-3 * VOLUME
    expected = -8e-5 * charge * d / (4 * math.pi * 8.854e-12 * (d * d + a * a) ** 1.5) / MASS
    assert got[4] == pytest.approx(expected, rel=1e-12)
    assert got[3] == 0.0 and got[5] == 0.0
