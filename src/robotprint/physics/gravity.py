"""Gravity: a uniform acceleration ``g`` (seed eq 3.8)."""

from __future__ import annotations

import numpy as np
from numba import njit

from robotprint.physics.layout import GX, GY, GZ


def acceleration_numpy(positions: np.ndarray, params: np.ndarray) -> np.ndarray:
    """Gravitational acceleration of every droplet, (n, 3) m/s^2."""
    return np.broadcast_to(params[GX:GZ + 1], positions.shape).copy()


@njit(cache=True, error_model="numpy")
def acceleration(params: np.ndarray) -> tuple[float, float, float]:
    """Gravitational acceleration of one droplet, m/s^2."""
    return params[GX], params[GY], params[GZ]
