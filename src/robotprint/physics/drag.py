"""Air drag with Chow's Reynolds-dependent coefficient (seed eqs 3.10-3.12, ERRATA 3-5).

    F = 1/2 rho_a C_D |u| u A,   u = v^f - v,   A = pi R^2,   Re = 2 R rho_a |u| / mu

Chow: C_D = 24/Re (Re < 1), 24/Re^0.646 (Re <= 400), 0.5 (Re <= 3e5),
0.000366 Re^0.4275 (Re <= 2e6), 0.18 beyond. The law is continuous at Re = 1, 400 and
2e6; at 3e5 it drops from 0.5 to 0.080 (the drag crisis, as Chow's fit has it).
``chow-seed-typo`` is the printed solution's version (Re/24 and Re^0.0646), kept only to
measure what the typo changes. ``stokes`` is 24/Re at every Re (linear drag).

The kernels return the factor ``k`` with ``a_drag = k u`` (1/s): in the Stokes regime
``k = 6 mu A / (R m)``, so nothing divides by |u| and u = 0 is harmless.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from robotprint.physics.layout import AREA_OVER_MASS, DRAG_LAW, MU_AIR, RADIUS, RHO_AIR

CHOW, CHOW_SEED_TYPO, STOKES = 1, 2, 3


@njit(cache=True, error_model="numpy")
def coefficient(reynolds: float, law: int) -> float:
    """Drag coefficient C_D at a Reynolds number (law codes as in the registry)."""
    if law == STOKES:
        return 24.0 / reynolds
    if reynolds < 1.0:
        return 24.0 / reynolds if law == CHOW else reynolds / 24.0
    if reynolds <= 400.0:
        return 24.0 / reynolds**0.646 if law == CHOW else 24.0 / reynolds**0.0646
    if reynolds <= 3e5:
        return 0.5
    if reynolds <= 2e6:
        return 0.000366 * reynolds**0.4275
    return 0.18


@njit(cache=True, error_model="numpy")
def factor(speed: float, params: np.ndarray) -> tuple[float, float, float]:
    """Drag factor k (1/s) with a = k u, and the Reynolds number and C_D behind it.

    Parameters
    ----------
    speed : float
        Slip speed |u| = |v^f - v|, m/s.
    params : model vector
    """
    law = int(params[DRAG_LAW])
    rho, mu, radius = params[RHO_AIR], params[MU_AIR], params[RADIUS]
    reynolds = 2.0 * radius * rho * speed / mu
    if law == 0:
        return 0.0, reynolds, 0.0
    if law == STOKES or (law == CHOW and reynolds < 1.0):
        # 1/2 rho (24/Re) |u| A / m = 6 mu A / (R m), finite at u = 0
        k = 6.0 * mu * params[AREA_OVER_MASS] / radius
        return k, reynolds, 24.0 / reynolds if reynolds > 0.0 else np.inf
    cd = coefficient(reynolds, law)
    return 0.5 * rho * cd * speed * params[AREA_OVER_MASS], reynolds, cd


def coefficient_numpy(reynolds: np.ndarray, law: str = "chow") -> np.ndarray:
    """Drag coefficient for many Reynolds numbers (reference implementation)."""
    re = np.asarray(reynolds, dtype=float)
    if law == "stokes":
        return 24.0 / re
    low = 24.0 / re if law == "chow" else re / 24.0
    mid = 24.0 / re**0.646 if law == "chow" else 24.0 / re**0.0646
    return np.select(
        [re < 1.0, re <= 400.0, re <= 3e5, re <= 2e6],
        [low, mid, 0.5, 0.000366 * re**0.4275],
        0.18,
    )


def acceleration_numpy(velocities: np.ndarray, scenario_air: object, radius: float,
                       mass: float, law: str) -> np.ndarray:
    """Drag acceleration of many droplets, (n, 3) m/s^2 (reference implementation).

    Parameters
    ----------
    velocities : (n, 3) m/s
    scenario_air : robotprint.scenario.Air
    radius : m
    mass : kg
    law : chow | chow-seed-typo | stokes | off
    """
    if law == "off":
        return np.zeros_like(velocities)
    slip = np.asarray(scenario_air.velocity) - velocities
    speed = np.linalg.norm(slip, axis=1)
    area = np.pi * radius**2
    reynolds = 2.0 * radius * scenario_air.density * speed / scenario_air.viscosity
    with np.errstate(divide="ignore", invalid="ignore"):
        k = 0.5 * scenario_air.density * coefficient_numpy(reynolds, law) * speed * area / mass
    stokes = 6.0 * scenario_air.viscosity * area / (radius * mass)
    if law == "stokes":
        k = np.full_like(speed, stokes)
    elif law == "chow":
        k = np.where(reynolds < 1.0, stokes, k)
    return k[:, None] * slip
