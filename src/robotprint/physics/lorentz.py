"""The magnetic part of the Lorentz force, q v x B(r), with B(r) = B0 + G r (seed eq 1.14).

The electric part q E is the pixel field (:mod:`robotprint.physics.coulomb`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from robotprint.physics.layout import BX, BY, BZ, GRAD_B, LORENTZ_Q_OVER_M


@njit(cache=True, error_model="numpy")
def magnetic_field(x: float, y: float, z: float, params: np.ndarray) -> tuple[float, float, float]:
    """B(r) = B0 + G r at one point, T."""
    g = GRAD_B  # indexing, not slicing: a slice is a new array object in the hot loop
    bx = params[BX] + params[g] * x + params[g + 1] * y + params[g + 2] * z
    by = params[BY] + params[g + 3] * x + params[g + 4] * y + params[g + 5] * z
    bz = params[BZ] + params[g + 6] * x + params[g + 7] * y + params[g + 8] * z
    return bx, by, bz


@njit(cache=True, error_model="numpy")
def acceleration(
    x: float, y: float, z: float, vx: float, vy: float, vz: float, params: np.ndarray
) -> tuple[float, float, float]:
    """(q/m) v x B(r) for one droplet, m/s^2 (zero when the slot is off)."""
    qm = params[LORENTZ_Q_OVER_M]
    if qm == 0.0:
        return 0.0, 0.0, 0.0
    bx, by, bz = magnetic_field(x, y, z, params)
    return qm * (vy * bz - vz * by), qm * (vz * bx - vx * bz), qm * (vx * by - vy * bx)


def acceleration_numpy(
    positions: np.ndarray, velocities: np.ndarray, q_over_m: float, b0: np.ndarray,
    gradient: np.ndarray,
) -> np.ndarray:
    """(q/m) v x B(r) for many droplets, (n, 3) m/s^2 (reference implementation)."""
    field = np.asarray(b0) + positions @ np.asarray(gradient).T
    return q_over_m * np.cross(velocities, field)
