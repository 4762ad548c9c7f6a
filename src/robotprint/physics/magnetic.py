"""Force on a magnetisable droplet, grad(gamma B.B) = 2 gamma (grad B)^T B (ERRATA 13).

Component j is ``2 gamma sum_i B_i dB_i/dx_j``, with B(r) = B0 + G r and G_ij = dB_i/dx_j.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from robotprint.physics.layout import GRAD_B, MAG_OVER_M
from robotprint.physics.lorentz import magnetic_field


@njit(cache=True, error_model="numpy")
def acceleration(x: float, y: float, z: float, params: np.ndarray) -> tuple[float, float, float]:
    """(2 gamma / m) G^T B(r) for one droplet, m/s^2 (zero when the slot is off)."""
    c = params[MAG_OVER_M]
    if c == 0.0:
        return 0.0, 0.0, 0.0
    bx, by, bz = magnetic_field(x, y, z, params)
    g = GRAD_B
    return (
        c * (bx * params[g] + by * params[g + 3] + bz * params[g + 6]),
        c * (bx * params[g + 1] + by * params[g + 4] + bz * params[g + 7]),
        c * (bx * params[g + 2] + by * params[g + 5] + bz * params[g + 8]),
    )


def acceleration_numpy(
    positions: np.ndarray, coefficient: float, b0: np.ndarray, gradient: np.ndarray
) -> np.ndarray:
    """(2 gamma / m) G^T B(r) for many droplets, (n, 3) m/s^2 (reference implementation)."""
    g = np.asarray(gradient, dtype=float)
    field = np.asarray(b0) + positions @ g.T
    return coefficient * field @ g
