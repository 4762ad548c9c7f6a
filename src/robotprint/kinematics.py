"""The three-link arm: dispenser position and velocity at given times (seed eqs 3.1-3.7).

Links 1 and 2 turn in the x-y plane, link 3 in the x-z plane, each at a constant rate
(ERRATA row 1):

    x = x0 + L1 cos th1 + L2 cos th2 + L3 sin th3
    y = y0 + L1 sin th1 + L2 sin th2
    z = z0 + L3 cos th3
    vx = -L1 w1 sin th1 - L2 w2 sin th2 + L3 w3 cos th3
    vy =  L1 w1 cos th1 + L2 w2 cos th2
    vz = -L3 w3 sin th3

with th_j = th_j^0 + w_j t.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def dispenser_state(
    arm: Any, times: np.ndarray, rates: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Dispenser position and velocity.

    Parameters
    ----------
    arm : robotprint.scenario.Arm, or any object with these four fields
        Base, link lengths, initial angles, rates: (3,) each, or (..., 3) for many
        arms at once (the leading axes broadcast).
    times : (N,) s
        Times at which to evaluate.
    rates : (..., 3) rad/s, optional
        Angular rates to use instead of ``arm.rates``; leading axes broadcast (for a
        whole population of designs at once).

    Returns
    -------
    position : (..., N, 3) m
    velocity : (..., N, 3) m/s
    """
    w = np.asarray(arm.rates if rates is None else rates, dtype=float)[..., None, :]
    length = np.asarray(arm.link_lengths, dtype=float)[..., None, :]
    angles = np.asarray(arm.initial_angles, dtype=float)[..., None, :]
    theta = angles + w * np.asarray(times)[:, None]
    cos, sin = np.cos(theta), np.sin(theta)
    l1, l2, l3 = length[..., 0], length[..., 1], length[..., 2]
    position = np.stack(
        [
            l1 * cos[..., 0] + l2 * cos[..., 1] + l3 * sin[..., 2],
            l1 * sin[..., 0] + l2 * sin[..., 1],
            l3 * cos[..., 2],
        ],
        axis=-1,
    ) + np.asarray(arm.base, dtype=float)[..., None, :]
    w1, w2, w3 = w[..., 0], w[..., 1], w[..., 2]
    velocity = np.stack(
        [
            -l1 * w1 * sin[..., 0] - l2 * w2 * sin[..., 1] + l3 * w3 * cos[..., 2],
            l1 * w1 * cos[..., 0] + l2 * w2 * cos[..., 1],
            -l3 * w3 * sin[..., 2],
        ],
        axis=-1,
    )
    return position, velocity


def arm_joints(arm: Any, time: float) -> np.ndarray:
    """Positions of base, joint 1, joint 2 and dispenser, (4, 3) m, for drawing the arm."""
    l1, l2, l3 = arm.link_lengths
    th = np.asarray(arm.initial_angles) + np.asarray(arm.rates) * time
    base = np.asarray(arm.base, dtype=float)
    j1 = base + [l1 * np.cos(th[0]), l1 * np.sin(th[0]), 0.0]
    j2 = j1 + [l2 * np.cos(th[1]), l2 * np.sin(th[1]), 0.0]
    tip = j2 + [l3 * np.sin(th[2]), 0.0, l3 * np.cos(th[2])]
    return np.array([base, j1, j2, tip])
