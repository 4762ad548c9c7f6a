"""The assembled model: one droplet's state derivative from the chosen submodels.

A droplet's state is ``(x, y, z, vx, vy, vz, theta)`` in m, m/s and K. The model is
autonomous (fields, air and bed do not change in time and droplets do not interact), so
every integrator works in each droplet's own flight time and droplets can be integrated
in any order, on any number of threads, with the same result.

Integrators (:mod:`robotprint.integrate`) call :func:`rates`; a scheme that evaluates
many droplets in lockstep computes the pixel field for all of them at once
(:func:`robotprint.physics.coulomb.field_many`) and calls :func:`rates_given_field`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from robotprint.physics import coulomb, drag, gravity, lorentz, magnetic, thermal
from robotprint.physics.layout import (
    DRAG_HEAT,
    ELECTRIC,
    LORENTZ_Q_OVER_M,
    MAG_OVER_M,
    SOFTENING2,
    SURFACE_OVER_MC,
    VFX,
    VFY,
    VFZ,
)

STATE_SIZE = 7


@njit(cache=True, error_model="numpy")
def rates_given_field(
    state: np.ndarray, ex: float, ey: float, ez: float, factor: float, params: np.ndarray,
    out: np.ndarray,
) -> None:
    """Write d(state)/dt into ``out`` (7,), given the pixel sum (ex, ey, ez) at the droplet.

    The field's acceleration is ``factor * (ex, ey, ez)``; ``factor`` is the droplet's
    charge over mass times the bed's charge scale (see :func:`robotprint.physics.model.pack`).
    """
    x, y, z = state[0], state[1], state[2]
    vx, vy, vz = state[3], state[4], state[5]
    ax, ay, az = gravity.acceleration(params)
    ax += factor * ex
    ay += factor * ey
    az += factor * ez
    ux = params[VFX] - vx
    uy = params[VFY] - vy
    uz = params[VFZ] - vz
    speed = np.sqrt(ux * ux + uy * uy + uz * uz)
    k, reynolds, _ = drag.factor(speed, params)
    ax += k * ux
    ay += k * uy
    az += k * uz
    lx = ly = lz = mx = my = mz = 0.0
    if params[LORENTZ_Q_OVER_M] != 0.0:  # the checks keep switched-off slots free
        lx, ly, lz = lorentz.acceleration(x, y, z, vx, vy, vz, params)
    if params[MAG_OVER_M] != 0.0:
        mx, my, mz = magnetic.acceleration(x, y, z, params)
    out[0] = vx
    out[1] = vy
    out[2] = vz
    out[3] = ax + lx + mx
    out[4] = ay + ly + my
    out[5] = az + lz + mz
    if params[SURFACE_OVER_MC] != 0.0 or params[DRAG_HEAT] != 0.0:
        out[6] = thermal.flight_rate(state[6], speed, reynolds, k, params)
    else:  # no thermal terms (e.g. a cost evaluation): skip the work
        out[6] = 0.0


@njit(cache=True, error_model="numpy")
def rates(
    state: np.ndarray, factor: float, params: np.ndarray, pixels: np.ndarray, work: np.ndarray,
    out: np.ndarray,
) -> None:
    """Write d(state)/dt of one droplet into ``out`` (7,).

    Parameters
    ----------
    state : (7,) x, y, z (m), vx, vy, vz (m/s), theta (K)
    factor : float
        Field acceleration per unit pixel sum (C/kg times the bed's charge scale)
    params : model vector (:mod:`robotprint.physics.layout`)
    pixels : (4, P) charged pixels
    work : (3, P) scratch for the field sum
    out : (7,) written
    """
    ex = ey = ez = 0.0
    if params[ELECTRIC] != 0.0:
        ex, ey, ez = coulomb.field(state[0], state[1], state[2], pixels, params[SOFTENING2], work)
    rates_given_field(state, ex, ey, ez, factor, params, out)
