"""Trajectory samples at a fixed flight-time interval, for pictures and exports."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def record_samples(
    start: np.ndarray,
    end: np.ndarray,
    start_velocity: np.ndarray,
    end_velocity: np.ndarray,
    t0: float,
    t1: float,
    interval: float,
    out: np.ndarray,
    count: int,
) -> int:
    """Write the samples at flight times ``count * interval`` that fall in (t0, t1].

    Positions come from the cubic Hermite interpolant of the step (exact at its ends),
    velocity and temperature linearly. A call with ``t0 == t1 == 0`` writes the
    initial state. Returns the new sample count (at most ``out.shape[0]``).
    """
    capacity = out.shape[0]
    if t1 <= 0.0:
        if count < capacity:
            out[count] = start
            count += 1
        return count
    h = t1 - t0
    while count < capacity and count * interval <= t1 * (1.0 + 1e-12):
        s = (count * interval - t0) / h
        if s < 0.0:
            s = 0.0
        if s > 1.0:
            s = 1.0
        h00 = (1.0 + 2.0 * s) * (1.0 - s) ** 2
        h10 = s * (1.0 - s) ** 2
        h01 = s * s * (3.0 - 2.0 * s)
        h11 = s * s * (s - 1.0)
        for j in range(3):
            out[count, j] = (h00 * start[j] + h10 * h * start_velocity[j] + h01 * end[j]
                             + h11 * h * end_velocity[j])
        for j in range(3, out.shape[1]):
            out[count, j] = (1.0 - s) * start[j] + s * end[j]
        count += 1
    return count
