"""Submodels registered the way a user would, in a module of their own (for the tests)."""

from __future__ import annotations

import numpy as np
from numba import njit

import robotprint as rp


@njit
def lift(x, y, z, vx, vy, vz, p):
    """A uniform upward acceleration p[0] (m/s^2)."""
    return 0.0, p[0], 0.0


def pack_lift(scenario, droplet):
    return [scenario.custom["lift"]]


@njit
def heater(theta, x, y, z, vx, vy, vz, dax, day, daz, p):
    """A constant heating rate p[0] (K/s)."""
    return p[0]


def pack_heater(scenario, droplet, phase):
    return [scenario.custom["heating"] if phase == "flight" else 2 * scenario.custom["heating"]]


@njit
def gravity_again(x, y, z, vx, vy, vz, p):
    """The built-in uniform gravity, written as a user's law (for the speed comparison)."""
    return p[0], p[1], p[2]


def pack_gravity_again(scenario, droplet):
    return scenario.fields.gravity


@njit
def nan_band(x, y, z, vx, vy, vz, p):
    """A sideways acceleration that is NaN less than p[0] m above the bed (the tangent
    driver calls laws with complex states and parameters too: it compares real parts)."""
    if 0.0 < y.real < p[0].real:
        return np.nan, 0.0, 0.0
    return 0.0, 0.0, 0.0


def pack_nan_band(scenario, droplet):
    return [scenario.custom["nan_band"]]


def register() -> None:
    """Register the four submodels (once)."""
    from robotprint.physics.registry import SLOTS

    if "lift" in SLOTS and "constant" in SLOTS["lift"].options:
        return
    rp.register_force("lift", "constant", lift, pack_lift, 1, description="a uniform upward push",
                      parameters={"lift": 2.0})
    rp.register_heat("heater", "constant", heater, pack_heater, 1, ("flight", "bed"),
                     description="constant heating", parameters={"heating": 10.0})
    rp.register_force("gravity", "user-uniform", gravity_again, pack_gravity_again, 3,
                      description="uniform gravity, as a user would write it")
    rp.register_force("trap", "nan-band", nan_band, pack_nan_band, 1,
                      description="NaN just above the bed", parameters={"nan_band": 1e-8})


register()
