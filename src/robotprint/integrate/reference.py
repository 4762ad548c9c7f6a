"""The plain NumPy path: the same model and schemes, readable, vectorised over droplets.

It is the reference the compiled kernels are tested against, and the path a scenario
takes when it selects a user-registered force submodel (which has no compiled kernel).
It implements the ``seed`` and ``rk4`` schemes with the same landing rules as the
kernels; it is roughly 50 times slower.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robotprint.integrate.status import FAILED, LANDED, LEFT_DOMAIN, NOT_LANDED, RELEASED_BELOW_BED
from robotprint.materials import droplet_properties
from robotprint.physics import coulomb, drag, gravity, lorentz, magnetic
from robotprint.physics.layout import GX, GZ
from robotprint.physics.registry import CUSTOM_FORCES
from robotprint.physics.thermal import STEFAN_BOLTZMANN, whitaker_h


class ReferenceModel:
    """State derivatives of many droplets, in NumPy, from a scenario.

    Parameters
    ----------
    scenario : robotprint.Scenario
    field_on : bool
        False switches the pixel field off.
    """

    def __init__(self, scenario: Any, field_on: bool = True) -> None:
        self.scenario = scenario
        self.props = droplet_properties(scenario.droplet, scenario.material)
        phys = scenario.physics
        self.electric = field_on and phys.electric != "off"
        self.gravity = np.zeros(7)
        if phys.gravity == "uniform":
            self.gravity[GX:GZ + 1] = scenario.fields.gravity
        self.pixel_positions = scenario.pixel_positions()
        self.pixel_charges = scenario.pixel_charges()
        on = self.pixel_charges != 0.0
        self.pixel_positions, self.pixel_charges = self.pixel_positions[on], self.pixel_charges[on]

    def rates(self, states: np.ndarray) -> np.ndarray:
        """d(state)/dt for states (n, 7); returns (n, 7)."""
        sc, props, phys = self.scenario, self.props, self.scenario.physics
        r, v, theta = states[:, :3], states[:, 3:6], states[:, 6]
        q_over_m = props.charge / props.mass
        acc = np.zeros_like(r)
        for slot in ("gravity", "electric", "drag", "lorentz", "magnetic"):
            name = getattr(phys, slot)
            if name in CUSTOM_FORCES[slot]:
                acc += CUSTOM_FORCES[slot][name](r, v, sc)
        if phys.gravity == "uniform":
            acc += gravity.acceleration_numpy(r, self.gravity)
        if self.electric and phys.electric == "coulomb":
            acc += q_over_m * coulomb.field_numpy(
                r, self.pixel_positions, self.pixel_charges, sc.bed.softening_length
            )
        builtin_drag = phys.drag in ("chow", "chow-seed-typo", "stokes")
        if builtin_drag:
            acc += drag.acceleration_numpy(v, sc.air, sc.droplet.radius, props.mass, phys.drag)
        if phys.lorentz == "on":
            acc += lorentz.acceleration_numpy(r, v, q_over_m, sc.fields.magnetic_field,
                                              sc.fields.magnetic_gradient)
        if phys.magnetic == "gradient":
            acc += magnetic.acceleration_numpy(
                r, 2 * sc.droplet.magnetic_coefficient / props.mass,
                sc.fields.magnetic_field, sc.fields.magnetic_gradient)
        out = np.empty_like(states)
        out[:, :3] = v
        out[:, 3:6] = acc
        out[:, 6] = self._heat_rate(theta, v)
        return out

    def _heat_rate(self, theta: np.ndarray, v: np.ndarray) -> np.ndarray:
        sc, props, phys, air = self.scenario, self.props, self.scenario.physics, self.scenario.air
        radius = sc.droplet.radius
        slip = np.asarray(air.velocity) - v
        speed = np.linalg.norm(slip, axis=1)
        reynolds = 2 * radius * air.density * speed / air.viscosity
        if phys.convection == "fixed":
            h = np.full_like(speed, sc.thermal.convection_coefficient)
        elif phys.convection == "whitaker":
            h = whitaker_h(reynolds, air.heat_capacity * air.viscosity / air.conductivity,
                           air.conductivity, radius)
        else:
            h = np.zeros_like(speed)
        amb = air.temperature
        eps_sigma = sc.material.emissivity * STEFAN_BOLTZMANN if phys.radiation == "on" else 0.0
        area = 4 * np.pi * radius**2
        power = -area * (h * (theta - amb) + eps_sigma * (theta**4 - amb**4))
        if phys.drag_heating == "on" and phys.drag in ("chow", "chow-seed-typo", "stokes"):
            drag_acc = drag.acceleration_numpy(v, air, radius, props.mass, phys.drag)
            power += sc.thermal.drag_heating_efficiency * props.mass * np.einsum(
                "nk,nk->n", drag_acc, slip)
        return power / props.thermal_mass


def run(model: ReferenceModel, scheme: str, initial: np.ndarray, time_limit: np.ndarray,
        dt: float, max_steps: int, domain_radius: float) -> dict[str, np.ndarray]:
    """Integrate many droplets in lockstep with ``seed`` or ``rk4``.

    Returns
    -------
    dict with ``final`` (n, 7), ``flight_time`` (n,), ``status`` (n,), ``steps`` (n,)
    """
    n = initial.shape[0]
    state = initial.astype(float).copy()
    flight = np.zeros(n)
    steps = np.zeros(n, dtype=np.int64)
    status = np.full(n, NOT_LANDED, dtype=np.int8)
    active = np.ones(n, dtype=bool)
    below = state[:, 1] <= 0.0
    status[below], active[below] = RELEASED_BELOW_BED, False
    state[below, 1] = 0.0
    limit_steps = np.rint(time_limit / dt).astype(np.int64)
    step = 0
    while active.any():
        idx = np.flatnonzero(active)
        if scheme == "seed":
            over = steps[idx] > limit_steps[idx]
            active[idx[over]] = False
            idx = idx[~over]
            landed = state[idx, 1] <= 0.0
            state[idx[landed], 1] = 0.0
            status[idx[landed]] = LANDED
            active[idx[landed]] = False
            idx = idx[~landed]
            tired = steps[idx] >= max_steps
            status[idx[tired]], active[idx[tired]] = FAILED, False
            idx = idx[~tired]
            if idx.size == 0:
                break
            old = state[idx]
            new = old + dt * model.rates(old)
        else:
            remaining = time_limit[idx] - flight[idx]
            done = remaining <= time_limit[idx] * 1e-15
            active[idx[done]] = False
            idx, remaining = idx[~done], remaining[~done]
            tired = steps[idx] >= max_steps
            status[idx[tired]], active[idx[tired]] = FAILED, False
            idx, remaining = idx[~tired], remaining[~tired]
            if idx.size == 0:
                break
            h = np.minimum(dt, remaining)
            last = dt >= remaining
            old = state[idx]
            new = rk4_step(model, old, h)
        bad = ~np.isfinite(new).all(axis=1)
        status[idx[bad]], active[idx[bad]] = FAILED, False
        idx, new, old = idx[~bad], new[~bad], old[~bad]
        if scheme == "seed":
            state[idx] = new
            steps[idx] += 1
            flight[idx] = steps[idx] * dt
        else:
            h, last = h[~bad], last[~bad]
            steps[idx] += 1
            crossed = new[:, 1] <= 0.0
            if crossed.any():
                sigma, landing = locate_landing(model, old[crossed], h[crossed], new[crossed])
                new[crossed] = landing
                h = h.copy()
                h[crossed] = sigma
                status[idx[crossed]] = LANDED
                active[idx[crossed]] = False
            state[idx] = new
            flight[idx] = np.where(last & ~crossed, time_limit[idx], flight[idx] + h)
        far = np.einsum("nk,nk->n", state[idx, :3], state[idx, :3]) > domain_radius**2
        status[idx[far]], active[idx[far]] = LEFT_DOMAIN, False
        step += 1
    return {"final": state, "flight_time": flight, "status": status, "steps": steps}


def rk4_step(model: ReferenceModel, state: np.ndarray, h: np.ndarray) -> np.ndarray:
    """One classical RK4 step of sizes h (n,) for states (n, 7)."""
    h = np.asarray(h)[:, None]
    k1 = model.rates(state)
    k2 = model.rates(state + 0.5 * h * k1)
    k3 = model.rates(state + 0.5 * h * k2)
    k4 = model.rates(state + h * k3)
    return state + h * (k1 / 6 + k2 / 3 + k3 / 3 + k4 / 6)


def locate_landing(model: ReferenceModel, start: np.ndarray, h: np.ndarray,
                   end: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sizes sigma (n,) of the RK4 steps from ``start`` that end on y = 0, and those states."""
    lo, hi = np.zeros_like(h), h.copy()
    sigma = h * start[:, 1] / (start[:, 1] - end[:, 1])
    out, used = end, sigma
    for _ in range(60):
        out, used = rk4_step(model, start, sigma), sigma
        g = out[:, 1]
        lo = np.where(g > 0, sigma, lo)
        hi = np.where(g > 0, hi, sigma)
        if np.all((np.abs(g) <= 1e-14) | (hi - lo <= 1e-15 * h)):
            break
        vy = out[:, 4]
        with np.errstate(divide="ignore", invalid="ignore"):
            trial = np.where(vy != 0, sigma - g / vy, 0.5 * (lo + hi))
        inside = (trial > lo) & (trial < hi)
        sigma = np.where(inside, trial, 0.5 * (lo + hi))
    out = out.copy()
    out[:, 1] = 0.0
    return used, out
