"""Run the forward model: where every droplet lands, when, and how hot.

:func:`simulate` releases one droplet per ``numerics.release_interval`` steps from the
moving dispenser, integrates each with the chosen scheme until it lands (or its time runs
out, or it leaves the domain, or it cannot be integrated), and returns a
:class:`~robotprint.results.Result`; every droplet is accounted for in its ``status``.
:func:`integrate_droplets` does the same from any initial states, and
:func:`electric_field` evaluates the bed's field at given points.
"""

from __future__ import annotations

import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from robotprint.deposits import Deposits
from robotprint.errors import check_whole_number
from robotprint.integrate import (
    Droplets,
    Outcome,
    bed_coolable,
    get_scheme,
    integrate,
    settings_for,
)
from robotprint.integrate.many import ManyOutcome, many_body, run_many
from robotprint.integrate.status import FAILED, LANDED, REMEDIES
from robotprint.physics.coulomb import charge_scale, field_at_many, pixel_array
from robotprint.physics.kinematics import release_spacing, release_states
from robotprint.physics.materials import DropletProperties
from robotprint.physics.materials import droplet_properties as properties_of
from robotprint.physics.model import Model, pack
from robotprint.results import Result, outcomes_text
from robotprint.scenario import Scenario, load_scenario


def initial_states(
    scenario: Scenario, rates: np.ndarray | None = None, extrusion: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Release times (N,) s and initial states (N, 7) of every droplet.

    ``rates`` (3,) rad/s and ``extrusion`` (3,) m/s replace the scenario's if given.
    """
    times = scenario.release_times()
    arm = scenario.arm
    if rates is not None:
        arm = SimpleNamespace(base=arm.base, link_lengths=arm.link_lengths,
                              initial_angles=arm.initial_angles, rates=rates)
    dv = scenario.extrusion.velocity if extrusion is None else extrusion
    return times, release_states(arm, times, dv, scenario.droplet.initial_temperature)


def droplet_spacing(scenario: Scenario) -> float:
    """How far apart a scenario's droplets leave the dispenser, m: the median over
    consecutive releases (:func:`robotprint.physics.kinematics.release_spacing`)."""
    times, initial = initial_states(scenario)
    return release_spacing(times, initial, np.asarray(scenario.fields.gravity, dtype=float))


#: Fewest steps of a fixed-step scheme that a landed droplet's flight should take.
FEWEST_FLIGHT_STEPS = 10


def real_stability_limit(a: np.ndarray, b: np.ndarray) -> float:
    """Largest s such that the explicit Runge-Kutta tableau (``a`` (s, s), ``b`` (s,))
    damps y' = -y / tau at every step dt <= s tau: |R(-x)| <= 1 for 0 < x <= s, with
    R(z) = 1 + z b^T (I - z A)^-1 1 (2 for Euler, 2.785 for classical RK4), scanned at
    steps of 1e-3 up to 20 (a limit beyond is given as 20; one unstable from the start
    as 0)."""
    coefficients, v = [1.0], np.ones(b.size)  # explicit: R(z) = 1 + sum_k b A^(k-1) 1 z^k
    for _ in range(b.size):
        coefficients.append(float(b @ v))
        v = a @ v
    x = np.linspace(1e-3, 20.0, 20_000)
    growth = np.abs(np.polynomial.polynomial.polyval(-x, coefficients))
    unstable = np.flatnonzero(growth > 1.0 + 1e-12)
    if not unstable.size:
        return float(x[-1])  # stable over the whole scan: 20 at least
    return float(x[unstable[0] - 1]) if unstable[0] else 0.0


def unstable_step_warning(scenario: Scenario) -> str:
    """One line when a fixed-step scheme's step is certainly too long to be stable against
    the drag ('' otherwise, and for an adaptive scheme or another drag law).

    The velocity's drag relaxation rate is k (1 + n), n = d ln k / d ln |u|, at the
    droplet's Reynolds number: k = 6 pi mu R / m (n = 0) in Stokes' law and in Chow's
    below Re = 1, more at every Re >= 1 (1.354 k_Stokes Re^0.354 up to Re = 400, 2 k from
    there). So a step longer than the scheme's limit s (:func:`real_stability_limit`)
    times tau = m / (6 pi mu R) amplifies the velocity wherever the droplet flies; a
    shorter one may still, at higher Re. (The misprint's coefficient, Re/24 below Re = 1,
    is not bounded so.)
    """
    scheme = get_scheme(scenario.numerics.scheme)
    if scheme.adaptive or scenario.physics.choices().get("drag") not in ("chow", "stokes"):
        return ""
    from robotprint.physics.drag import pack_stokes

    tau = 1.0 / pack_stokes(scenario, droplet_properties(scenario))[3]  # the Stokes rate's
    limit = real_stability_limit(scheme.tableau.a, scheme.tableau.b)
    dt = scenario.numerics.dt
    if not dt > limit * tau:
        return ""
    return (f"numerics.dt = {dt:g} s is {dt / tau:.3g} times the droplets' drag relaxation "
            f"time m/(6 pi mu R) = {tau:.3g} s, beyond the {scheme.name} scheme's stable "
            f"{limit:.3g}: its steps amplify the velocity rather than relax it, so the "
            f"flights are not physical; give numerics.dt well below {limit * tau:.3g} s "
            "(faster flights relax faster still) or numerics.scheme = dopri5")


def diverged_warning(result: Result) -> str:
    """One line when droplets end at temperatures at or below 0 K or not finite ('' if
    none): their integration diverged, as a fixed step too long for the drag makes it,
    whatever outcome their last state was given."""
    temperatures = np.column_stack([result.landing_temperature, result.final_temperature])
    bad = ~(np.isfinite(temperatures) & (temperatures > 0.0)).all(axis=1)
    if not bad.any():
        return ""
    sc = result.scenario
    advice = ("lower numerics.dt or give numerics.scheme = dopri5"
              if not get_scheme(sc.numerics.scheme).adaptive else "lower numerics.tolerance")
    return (f"{np.count_nonzero(bad)} of the {bad.size} droplets end at temperatures at or "
            f"below 0 K (down to {np.nanmin(temperatures[bad]):.3g} K): their integration "
            f"diverged, whatever their outcome says; {advice}")


def short_flight_warning(result: Result) -> str:
    """One line when landed droplets of a fixed-step scheme's run flew fewer than
    :data:`FEWEST_FLIGHT_STEPS` steps ('' otherwise, and for an adaptive scheme): too few
    to follow their speeds, drag heating and landing points."""
    sc = result.scenario
    if get_scheme(sc.numerics.scheme).adaptive:
        return ""
    short = result.landed & (result.steps < FEWEST_FLIGHT_STEPS)
    if not short.any():
        return ""
    return (f"{np.count_nonzero(short)} of the {np.count_nonzero(result.landed)} landed "
            f"droplets landed within {FEWEST_FLIGHT_STEPS} steps of numerics.dt = "
            f"{sc.numerics.dt:g} s, too few for the {sc.numerics.scheme} scheme to follow "
            "their speeds, heating and landing points; lower numerics.dt or give "
            "numerics.scheme = dopri5")


def no_landing_warning(result: Result) -> str:
    """One line when a run released droplets of which none landed ('' otherwise): the
    outcomes, and for the most common what to change (a run whose droplets all failed
    is refused at the command line instead)."""
    status = result.status
    if status.size == 0 or (status == LANDED).any():
        return ""
    codes, counts = np.unique(status, return_counts=True)
    remedy = REMEDIES.get(int(codes[np.argmax(counts)]))
    outcomes = outcomes_text(result.summary()["outcomes"])
    return f"no droplet landed ({outcomes})" + (f": {remedy}" if remedy else "")


def crowding_warning(result: Result) -> str:
    """One line when a many-body run's droplets leave the dispenser closer than their
    diameter ('' otherwise, and for a run without interactions or stacking).

    Such droplets overlap in flight, which neither the point charges of the interactions
    nor the contact of spheres describes; stacked, they stick where they meet, inside
    each other. The line gives the spacing (:func:`droplet_spacing`), the smallest
    release interval whose spacing clears a diameter by a tenth (:func:`clearing_interval`),
    and for a stacked run the touching pairs that rest inside each other.
    """
    sc = result.scenario
    if result.deposits is None:
        return ""
    spacing = droplet_spacing(sc)
    diameter = 2.0 * sc.droplet.radius
    if not spacing < diameter:
        return ""
    laws = [*(["the point charges of the interactions"]
              if sc.physics.interactions != "off" else []),
            *(["the contacts of spheres"] if result.deposits.stacked else [])]
    summary = result.deposits.summary()
    inside = (f"; {summary['overlapping_pairs']} of the {summary['touching_pairs']} touching "
              "deposit pairs rest inside each other (centres down to "
              f"{summary['closest_centres'] / sc.droplet.radius:.2f} R apart, 2 R touching)"
              if summary.get("overlapping_pairs") else "")
    enough = clearing_interval(sc)
    advice = (f"release fewer (numerics.release_interval = {enough} or more)" if enough
              else "no release interval of this run separates them")
    return (f"droplets leave the dispenser {1e3 * spacing:.3g} mm apart (median), closer "
            f"than their diameter of {1e3 * diameter:.3g} mm: they overlap in flight, "
            f"which {' and '.join(laws)} do not describe{inside}; {advice}")


def clearing_interval(scenario: Scenario, margin: float = 1.1) -> int | None:
    """The smallest ``numerics.release_interval`` at which the droplets leave the
    dispenser ``margin`` diameters apart or more (:func:`droplet_spacing`), or None when
    none that still releases two droplets does.

    The spacing grows with the interval, though not in proportion (gravity adds its
    square): doubling finds an interval that clears, bisection the smallest.
    """
    need = margin * 2.0 * scenario.droplet.radius
    longest = scenario.numerics.release_steps // 2  # the longest that releases two

    def spacing(k: int) -> float:
        return droplet_spacing(scenario.with_overrides({"numerics.release_interval": k}))

    low = scenario.numerics.release_interval
    if spacing(low) >= need:
        return low
    high = low
    while spacing(high) < need:
        if high >= longest:
            return None
        low, high = high, min(2 * high, longest)
    while high - low > 1:
        middle = (low + high) // 2
        if spacing(middle) < need:
            low = middle
        else:
            high = middle
    return high


def droplet_properties(scenario: Scenario) -> DropletProperties:
    """A scenario's droplet: radius (m), volume (m^3), density (kg/m^3), mass (kg), heat
    capacity (J/(kg K)), thermal mass (J/K), charge (C) and conductivity (W/(m K))."""
    return properties_of(scenario.droplet, scenario.material)


def integrate_droplets(
    scenario: Scenario,
    initial: np.ndarray,
    time_limit: np.ndarray,
    field: bool = True,
    record_interval: float = 0.0,
    threads: int | None = None,
    model: Model | None = None,
) -> Outcome:
    """Integrate droplets of a scenario from given initial states.

    Parameters
    ----------
    scenario : Scenario
        Its physics, numerics and scheme.
    initial : (N, 7)
        x, y, z (m), vx, vy, vz (m/s), theta (K) at release.
    time_limit : (N,) s
        Longest flight of each.
    field : bool
        False switches the pixel field off.
    record_interval : float
        If > 0, record states at this flight-time interval (s).
    threads : int, optional
    model : Model, optional
        The packed physics, if already at hand (default: packed from the scenario).

    Returns
    -------
    Outcome
        A droplet that landed too hot for its cooling on the bed to be followed has
        status ``FAILED`` (see :func:`robotprint.integrate.bed_coolable`).
    """
    model = model or pack(scenario, field_on=field)
    count = initial.shape[0]
    droplets = Droplets(initial, np.broadcast_to(time_limit, (count,)),
                        np.zeros(count, dtype=np.int64))
    return integrate(model, get_scheme(scenario.numerics.scheme), droplets,
                     settings_for(scenario.numerics, record_interval), threads)


def simulate(
    scenario: Scenario | str | Path,
    scheme: str | None = None,
    field: bool = True,
    record_interval: float = 0.0,
    threads: int | None = None,
    together: bool = False,
) -> Result:
    """Simulate a printer.

    Parameters
    ----------
    scenario : Scenario, or a preset name or TOML path for :func:`robotprint.load_scenario`
    scheme : str, optional
        Overrides ``numerics.scheme`` (``dopri5``, ``rk4``, ``seed``, or a registered one).
    field : bool
        False switches the pixel field off (``--no-field``).
    record_interval : float
        If > 0, record every droplet's state at this flight-time interval (s), for
        pictures, animations and exports.
    threads : int, optional
        Threads to use (default: all cores). Results do not depend on it.
    together : bool
        True steps the droplets together in the run's time with the many-body driver
        even when they are independent (``physics.interactions = "off"``,
        ``physics.deposition = "point"``), so that a run with interactions can be
        compared with one without on the same time grid and landing rule. Implied when
        the scenario is many-body.

    Returns
    -------
    Result
    """
    check_whole_number("threads", threads, 1, optional=True)
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    if scheme is not None:
        scenario = scenario.with_overrides({"numerics.scheme": scheme})
    times, initial = initial_states(scenario)
    model = pack(scenario, field_on=field)
    start = time.perf_counter()
    many = None
    if together or many_body(scenario):  # droplets that feel each other or stack
        many = run_many(scenario, initial, times, scenario.end_time(), field, record_interval,
                        model, threads=threads)
        out = many.outcome
    else:
        out = integrate_droplets(scenario, initial, scenario.end_time() - times, field,
                                 record_interval, threads, model)
    if many is not None:  # (the single-droplet driver fails these itself)
        landed = np.flatnonzero(out.status == LANDED)
        hot = ~bed_coolable(model, out.final[landed, 6], out.final[landed, :3])
        out.status[landed[hot]] = FAILED  # too hot for its cooling on the bed to be followed
    wall = time.perf_counter() - start
    recorded = record_interval > 0
    result = Result(
        scenario=scenario,
        scheme=scenario.numerics.scheme,
        field_on=field,
        release_time=times,
        release_position=initial[:, :3].copy(),
        release_velocity=initial[:, 3:6].copy(),
        landing_position=out.final[:, :3].copy(),
        landing_velocity=out.final[:, 3:6].copy(),
        landing_temperature=out.final[:, 6].copy(),
        flight_time=out.flight_time,
        status=out.status,
        steps=out.steps,
        evaluations=out.evaluations,
        wall_time=wall,
        record_interval=record_interval,
        samples=out.samples if recorded else None,
        sample_count=out.sample_count if recorded else None,
        model=model,
    )
    if many is not None:
        result.deposits = deposits_of(result, many)
    return result


def deposits_of(result: Result, many: ManyOutcome) -> Deposits:
    """The structure of a many-body run (temperatures from its heat network when it
    stacked, else from the independent on-bed balance)."""
    landed = result.landed
    temperature = many.temperature
    if temperature is None:
        temperature = result.final_temperature.copy()
    else:
        # a droplet still in flight (or failed) at the end keeps its last state's
        # temperature; asking final_temperature would also cool every deposit on its own,
        # N times T / BED_STEP evaluations, only to be replaced by the network's
        temperature = np.where(landed, temperature, result.landing_temperature)
        result._final_temperature = temperature
    return Deposits(position=result.landing_position, landed=landed,
                    landing_time=result.landing_time, radius=result.scenario.droplet.radius,
                    stacked=result.scenario.physics.deposition == "stack",
                    partner=np.where(landed, many.partner, -2), on_bed=many.on_bed & landed,
                    charge=many.charge, temperature=temperature, pairs=many.pairs,
                    peak_interaction=many.peak, step=many.step, sums=many.sums)


def electric_field(scenario: Scenario, points: np.ndarray) -> np.ndarray:
    """The bed's pixel field at points (n, 3) m, V/m (n, 3), whatever physics.electric says."""
    points = np.ascontiguousarray(np.atleast_2d(points), dtype=float)
    pixels = pixel_array(scenario)
    pixels[3] *= charge_scale(scenario)
    n = points.shape[0]
    out = np.empty((3, n))
    field_at_many(points[:, 0].copy(), points[:, 1].copy(), points[:, 2].copy(), n, pixels,
                  scenario.bed.softening_length**2, out[0], out[1], out[2])
    return out.T.copy()
