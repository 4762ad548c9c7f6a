"""Closed-form landing under gravity alone (the assignment's Part 2; docs/freefall.md).

A droplet released at r0 with velocity v0 under constant g (g_y < 0) reaches y = 0 at

    t* = (-v0_y - sqrt(v0_y^2 - 2 g_y y0)) / g_y      (the positive root)

and lands at ``r0 + v0 t* + g t*^2 / 2`` (with y set to 0 exactly). Vectorised over
droplets and over a whole population of designs; :func:`freefall_costs` is the compiled
version that goes straight to the cost of each design.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit, prange

from robotprint.errors import InputError
from robotprint.physics.kinematics import dispenser_state, tip_offset, tip_velocity

# the arm's formulas, compiled where the costs need them
_tip_offset = njit(inline="always")(tip_offset)
_tip_velocity = njit(inline="always")(tip_velocity)

DERIVATION = """\
Gravity alone: m r'' = m g, g = (0, -g, 0). A droplet released at t_i = i dt starts at
the dispenser, r0 = r^d(t_i), with v0 = v^d(t_i) + dv^d. Integrating twice,

    v(t) = v0 + g t,      r(t) = r0 + v0 t + g t^2 / 2     (t: time since release)

It lands when y(t) = y0 + v0y t - (g/2) t^2 = 0; the positive root is

    t* = ( v0y + sqrt(v0y^2 + 2 g y0) ) / g

and the landing point is x* = x0 + v0x t*, y* = 0, z* = z0 + v0z t*.
"""


def _gravity(scenario: Any) -> np.ndarray:
    g = np.asarray(scenario.fields.gravity, dtype=float)
    if not g[1] < 0:
        raise InputError("fields.gravity: free fall needs a downward g_y < 0")
    return g


def landing_from_release(position: np.ndarray, velocity: np.ndarray,
                         gravity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Landing points (..., 3) m and flight times (...,) s from release states (..., 3).

    A release below the bed, or so fast that the closed form overflows, gives a point
    that is not finite, without NumPy's warnings: the callers report it
    (:func:`freefall_landing` refuses it, the free-fall objective scores the design
    +inf).
    """
    g = np.asarray(gravity, dtype=float)
    y0, vy = position[..., 1], velocity[..., 1]
    with np.errstate(over="ignore", invalid="ignore"):
        t = (-vy - np.sqrt(vy * vy - 2.0 * g[1] * y0)) / g[1]
        landing = position + velocity * t[..., None] + 0.5 * g * (t * t)[..., None]
    landing[..., 1] = 0.0
    return landing, t


def freefall_landing(scenario: Any, rates: np.ndarray | None = None,
                     extrusion: np.ndarray | None = None) -> np.ndarray:
    """Landing points of every droplet of a scenario under gravity alone.

    Parameters
    ----------
    scenario : robotprint.Scenario
    rates : (..., 3) rad/s, optional
        Arm rates for a population (leading axes broadcast); default the scenario's.
    extrusion : (..., 3) m/s, optional
        Extrusion velocities, broadcast against ``rates``.

    Returns
    -------
    (..., N, 3) m, in release order

    Raises
    ------
    InputError
        A droplet without a landing point: released below the bed (y < 0) or so fast
        that the closed form overflows.
    """
    times = scenario.release_times()
    position, velocity = dispenser_state(scenario.arm, times, rates)
    dv = np.asarray(scenario.extrusion.velocity if extrusion is None else extrusion, float)
    landing, _ = landing_from_release(position, velocity + dv[..., None, :], _gravity(scenario))
    lost = ~np.isfinite(landing).all(axis=-1)
    if lost.any():
        first = np.argwhere(lost)[0]
        where = f"design {tuple(int(i) for i in first[:-1])}, " if first.size > 1 else ""
        raise InputError(f"free fall: {int(lost.sum())} of {lost.size} droplets have no "
                         f"landing point ({where}droplet {int(first[-1])} the first): "
                         "released below the bed (y < 0), or so fast that the closed "
                         "form overflows")
    return landing


#: Release steps between exact evaluations of the link angles in :func:`freefall_costs`;
#: in between, (cos, sin) advance by an exact rotation, so the angles are accurate to a
#: few ulps times this number.
ANGLE_BLOCK = 32


@njit(cache=True, error_model="numpy", parallel=True)
def freefall_costs(base, lengths, angles, rates, extrusion, gravity, first_time, time_step,
                   target, out_costs):
    """Cost Pi of many designs under free fall, without storing their patterns.

    Parameters
    ----------
    base, lengths, angles, rates, extrusion : (n, 3)
        Per design: arm base (m), link lengths (m), initial angles (rad), rates (rad/s),
        extrusion velocity (m/s).
    gravity : (3,) m/s^2, g_y < 0
    first_time, time_step : float
        Release times are ``first_time + i * time_step``, s (i = 0..N-1).
    target : (N, 3) m
    out_costs : (n,) written: sum_i |target_i - landing_i| / sum_i |target_i|
    """
    n_designs = rates.shape[0]
    n_drops = target.shape[0]
    denominator = 0.0
    for i in range(n_drops):
        denominator += np.sqrt(target[i, 0] ** 2 + target[i, 1] ** 2 + target[i, 2] ** 2)
    gx, gy, gz = gravity[0], gravity[1], gravity[2]
    for d in prange(n_designs):
        l1, l2, l3 = lengths[d, 0], lengths[d, 1], lengths[d, 2]
        w1, w2, w3 = rates[d, 0], rates[d, 1], rates[d, 2]
        dc1, ds1 = np.cos(w1 * time_step), np.sin(w1 * time_step)
        dc2, ds2 = np.cos(w2 * time_step), np.sin(w2 * time_step)
        dc3, ds3 = np.cos(w3 * time_step), np.sin(w3 * time_step)
        total = 0.0
        c1 = s1 = c2 = s2 = c3 = s3 = 0.0
        for i in range(n_drops):
            if i % ANGLE_BLOCK == 0:
                t = first_time + i * time_step
                c1, s1 = np.cos(angles[d, 0] + w1 * t), np.sin(angles[d, 0] + w1 * t)
                c2, s2 = np.cos(angles[d, 1] + w2 * t), np.sin(angles[d, 1] + w2 * t)
                c3, s3 = np.cos(angles[d, 2] + w3 * t), np.sin(angles[d, 2] + w3 * t)
            else:
                c1, s1 = c1 * dc1 - s1 * ds1, s1 * dc1 + c1 * ds1
                c2, s2 = c2 * dc2 - s2 * ds2, s2 * dc2 + c2 * ds2
                c3, s3 = c3 * dc3 - s3 * ds3, s3 * dc3 + c3 * ds3
            ox, oy, oz = _tip_offset(l1, l2, l3, c1, s1, c2, s2, c3, s3)
            x0, y0, z0 = ox + base[d, 0], oy + base[d, 1], oz + base[d, 2]
            vx, vy, vz = _tip_velocity(l1, l2, l3, w1, w2, w3, c1, s1, c2, s2, c3, s3)
            vx += extrusion[d, 0]
            vy += extrusion[d, 1]
            vz += extrusion[d, 2]
            tf = (-vy - np.sqrt(vy * vy - 2.0 * gy * y0)) / gy
            dx = target[i, 0] - (x0 + vx * tf + 0.5 * gx * tf * tf)
            dy = target[i, 1]
            dz = target[i, 2] - (z0 + vz * tf + 0.5 * gz * tf * tf)
            total += np.sqrt(dx * dx + dy * dy + dz * dz)
        out_costs[d] = total / denominator
