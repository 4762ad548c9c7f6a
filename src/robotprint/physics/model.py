"""The model vector: a scenario's physics packed into flat arrays for the kernels.

Compiled kernels take two arrays: ``params`` (a float64 vector) and
``pixels`` (4, P): rows x, y, z (m) and ``q_p / (4 pi eps)`` (V m) of every charged
pixel. The indices live in :mod:`robotprint.physics.layout`.
Each index names what it holds and its unit. A slot that is switched off stores zeros
(or code 0), so the kernels need no other flags.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from robotprint.materials import droplet_properties
from robotprint.physics.coulomb import EPSILON_0
from robotprint.physics.layout import (
    AREA_OVER_MASS,
    BX,
    BZ,
    CONVECTION,
    DOMAIN_R2,
    DRAG_HEAT,
    DRAG_LAW,
    ELECTRIC,
    FIELD_SINGLE,
    GRAD_B,
    GX,
    GZ,
    H_FIXED,
    K_AIR,
    LORENTZ_Q_OVER_M,
    MAG_OVER_M,
    MU_AIR,
    PRANDTL,
    Q_OVER_M,
    RADIATION,
    RADIUS,
    RHO_AIR,
    SIZE,
    SOFTENING2,
    SURFACE_OVER_MC,
    THETA_AMB,
    VFX,
    VFZ,
)
from robotprint.physics.registry import BUILTIN
from robotprint.physics.thermal import STEFAN_BOLTZMANN


def pack(scenario: Any, field_on: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Pack a scenario into ``(params, pixels)`` for the kernels.

    Parameters
    ----------
    scenario : robotprint.Scenario
    field_on : bool
        False switches the pixel field off whatever the scenario says (``--no-field``).

    Returns
    -------
    params : (SIZE,) float64
        ``params[Q_OVER_M]`` is the field factor: droplet charge over mass times
        :func:`charge_scale`.
    pixels : (4, P) float64
        The pixels that are on (:func:`pixel_array`), in the order of
        ``scenario.pixel_positions()``.
    """
    phys = scenario.physics
    props = droplet_properties(scenario.droplet, scenario.material)
    radius = scenario.droplet.radius
    p = np.zeros(SIZE)
    if phys.gravity == "uniform":
        p[GX:GZ + 1] = scenario.fields.gravity
    electric = field_on and phys.electric == "coulomb"
    p[ELECTRIC] = float(electric)
    p[Q_OVER_M] = props.charge / props.mass * charge_scale(scenario) if electric else 0.0
    p[DRAG_LAW] = BUILTIN["drag"].get(phys.drag, 0)
    air = scenario.air
    p[RHO_AIR], p[MU_AIR] = air.density, air.viscosity
    p[VFX:VFZ + 1] = air.velocity
    p[RADIUS] = radius
    p[AREA_OVER_MASS] = math.pi * radius**2 / props.mass
    p[LORENTZ_Q_OVER_M] = props.charge / props.mass if phys.lorentz == "on" else 0.0
    p[BX:BZ + 1] = scenario.fields.magnetic_field
    p[GRAD_B:GRAD_B + 9] = np.asarray(scenario.fields.magnetic_gradient, dtype=float).ravel()
    gamma = scenario.droplet.magnetic_coefficient
    p[MAG_OVER_M] = 2.0 * gamma / props.mass if phys.magnetic == "gradient" else 0.0
    p[CONVECTION] = BUILTIN["convection"][phys.convection]
    p[H_FIXED] = scenario.thermal.convection_coefficient
    p[K_AIR] = air.conductivity
    p[PRANDTL] = air.heat_capacity * air.viscosity / air.conductivity
    p[SURFACE_OVER_MC] = 4.0 * math.pi * radius**2 / props.thermal_mass
    p[RADIATION] = (
        scenario.material.emissivity * STEFAN_BOLTZMANN if phys.radiation == "on" else 0.0
    )
    p[THETA_AMB] = air.temperature
    if phys.drag_heating == "on" and phys.drag != "off":
        p[DRAG_HEAT] = scenario.thermal.drag_heating_efficiency / props.heat_capacity
    p[SOFTENING2] = scenario.bed.softening_length**2
    p[DOMAIN_R2] = scenario.numerics.domain_radius**2
    p[FIELD_SINGLE] = float(scenario.numerics.field_precision == "single")
    return p, pixel_array(scenario) if electric else np.zeros((4, 0))


def charge_scale(scenario: Any) -> float:
    """The bed's charge scale, C: ``bed.pixel_charge`` when it is one number, else 1.

    The pixel array holds charges relative to this scale, so that a design can change a
    uniform pixel charge through the field factor alone.
    """
    charge = scenario.bed.pixel_charge
    return 1.0 if isinstance(charge, list) else float(charge)


def pixel_array(scenario: Any) -> np.ndarray:
    """Pixels that are on, as (4, P): x, y, z (m) and q_p / (4 pi eps) relative to
    :func:`charge_scale` (V m/C; 1/(4 pi eps) for a uniform charge)."""
    positions = scenario.pixel_positions()
    n = scenario.bed.pixels
    mask = (np.ones(n * n, dtype=bool) if scenario.bed.pixel_mask is None
            else np.asarray(scenario.bed.pixel_mask, dtype=bool).ravel(order="F"))
    if isinstance(scenario.bed.pixel_charge, list):
        weights = scenario.pixel_charges()
        mask &= weights != 0.0
    else:
        weights = np.ones(n * n)
    out = np.empty((4, int(mask.sum())))
    out[:3] = positions[mask].T
    out[3] = weights[mask] / (4.0 * math.pi * EPSILON_0)
    return np.ascontiguousarray(out)
