"""The three-link arm: where the dispenser is, and how fast it moves.

Links 1 and 2 turn in the x-y plane, link 3 in the x-z plane, each at a constant rate
``w_j`` from its initial angle, ``th_j = th_j^0 + w_j t``; the link lengths are constant.
The dispenser is at the end of the three link vectors,

    link 1 = L1 (cos th1, sin th1, 0),  link 2 = L2 (cos th2, sin th2, 0),
    link 3 = L3 (sin th3, 0, cos th3),

added to the arm's fixed base, and its velocity is their time derivative:

    vx = -L1 w1 sin th1 - L2 w2 sin th2 + L3 w3 cos th3
    vy =  L1 w1 cos th1 + L2 w2 cos th2
    vz = -L3 w3 sin th3

:func:`tip_offset` and :func:`tip_velocity` state this once, on numbers or on NumPy arrays;
compiled code (the free-fall costs) compiles the same two functions.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def tip_offset(l1, l2, l3, c1, s1, c2, s2, c3, s3):
    """Dispenser position relative to the base, m: the sum of the three link vectors.

    ``l1, l2, l3`` are the link lengths (m) and ``c_j, s_j`` the cosine and sine of the
    link angles; numbers or arrays that broadcast. Returns ``(x, y, z)``.
    """
    return l1 * c1 + l2 * c2 + l3 * s3, l1 * s1 + l2 * s2, l3 * c3


def tip_velocity(l1, l2, l3, w1, w2, w3, c1, s1, c2, s2, c3, s3):
    """Dispenser velocity, m/s, for link rates ``w_j`` (rad/s): ``(vx, vy, vz)``."""
    return (-l1 * w1 * s1 - l2 * w2 * s2 + l3 * w3 * c3, l1 * w1 * c1 + l2 * w2 * c2,
            -l3 * w3 * s3)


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
        Angular rates to use instead of ``arm.rates``.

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
    lengths = length[..., 0], length[..., 1], length[..., 2]
    trig = cos[..., 0], sin[..., 0], cos[..., 1], sin[..., 1], cos[..., 2], sin[..., 2]
    position = np.stack(tip_offset(*lengths, *trig), axis=-1)
    position = position + np.asarray(arm.base, dtype=float)[..., None, :]
    velocity = np.stack(tip_velocity(*lengths, w[..., 0], w[..., 1], w[..., 2], *trig), axis=-1)
    return position, velocity


def release_states(arm: Any, times: np.ndarray, extrusion: np.ndarray,
                   temperature: float) -> np.ndarray:
    """Droplet states at release (..., N, 7): at the dispenser, with its velocity plus
    the extrusion velocity (m/s), at the given temperature (K).

    ``arm``'s fields and ``extrusion`` may be (3,) or (..., 3) for many arms at once.
    """
    position, velocity = dispenser_state(arm, times)
    dv = np.asarray(extrusion, dtype=float)[..., None, :]
    states = np.empty(position.shape[:-1] + (7,))
    states[..., :3] = position
    states[..., 3:6] = velocity + dv
    states[..., 6] = temperature
    return states


def arm_joints(arm: Any, time: float) -> np.ndarray:
    """Positions of base, joint 1, joint 2 and dispenser, (4, 3) m, for drawing the arm.

    Each joint is the tip of the arm cut after that link.
    """
    l1, l2, l3 = arm.link_lengths
    th = np.asarray(arm.initial_angles) + np.asarray(arm.rates) * time
    trig = np.cos(th[0]), np.sin(th[0]), np.cos(th[1]), np.sin(th[1]), np.cos(th[2]), np.sin(
        th[2])
    base = np.asarray(arm.base, dtype=float)
    cuts = [(0.0, 0.0, 0.0), (l1, 0.0, 0.0), (l1, l2, 0.0), (l1, l2, l3)]
    return np.array([base + np.array(tip_offset(*cut, *trig)) for cut in cuts])


def release_spacing(times: np.ndarray, initial: np.ndarray, gravity: np.ndarray) -> float:
    """How far apart droplets are as they leave the dispenser, m: the median distance
    from each droplet at its release to the one released before it, that one moved on
    ballistically since its own release (drag and field act little over one interval).

    Parameters
    ----------
    times : (N,) s, release times in order
    initial : (N, 7) release states: x, y, z (m), vx, vy, vz (m/s), theta (K)
    gravity : (3,) m/s^2

    Returns
    -------
    float
        m; infinity with fewer than two droplets.
    """
    if len(times) < 2:
        return float("inf")
    gap = np.diff(times)[:, None]
    before = (initial[:-1, :3] + initial[:-1, 3:6] * gap
              + 0.5 * np.asarray(gravity, dtype=float) * gap**2)
    return float(np.median(np.linalg.norm(initial[1:, :3] - before, axis=1)))
