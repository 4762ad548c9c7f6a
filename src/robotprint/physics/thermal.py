"""The lumped thermal model (seed section 1.6, ERRATA 9-12).

In flight (sphere, surface A_s = 4 pi R^2):

    m C dtheta/dt = - h A_s (theta - theta_amb) - eps sigma A_s (theta^4 - theta_amb^4)
                    + gamma F_drag . u

with ``F_drag . u = 1/2 rho_a C_D |u|^3 A_D = m k |u|^2`` (k from the drag kernel).
On the bed the drop is a cylinder of radius R and height L = 4R/3: it conducts through
its base (area pi R^2, over the distance d from its centre to the bed, default L/2) and
loses heat from the rest (area pi R^2 + 2 pi R L):

    m C dtheta/dt = K (theta_sub - theta) pi R^2 / d - (h (theta - theta_amb)
                    + eps sigma (theta^4 - theta_amb^4)) (pi R^2 + 2 pi R L)

K is the droplet's effective conductivity (Hashin-Shtrikman bound). The convection
coefficient h is fixed, or Whitaker's ``Nu = 2 + (0.4 Re^0.5 + 0.06 Re^(2/3)) Pr^0.4``
(mu_s = mu) with ``h = Nu k_f / (2R)``; on the bed Re uses |v^f| (the drop is at rest).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from robotprint.physics.layout import (
    CONVECTION,
    DRAG_HEAT,
    H_FIXED,
    K_AIR,
    PRANDTL,
    RADIATION,
    RADIUS,
    SURFACE_OVER_MC,
    THETA_AMB,
)

#: Stefan-Boltzmann constant, W/(m^2 K^4).
STEFAN_BOLTZMANN = 5.670374419e-8

FIXED, WHITAKER = 1, 2


def whitaker_h(reynolds: float | np.ndarray, prandtl: float, k_air: float, radius: float):
    """Convection coefficient from Whitaker's correlation, W/(m^2 K)."""
    nusselt = 2.0 + (0.4 * np.sqrt(reynolds) + 0.06 * np.cbrt(reynolds) ** 2) * prandtl**0.4
    return nusselt * k_air / (2.0 * radius)


@njit(cache=True, error_model="numpy")
def convection_coefficient(reynolds: float, params: np.ndarray) -> float:
    """h for the chosen convection submodel, W/(m^2 K)."""
    mode = int(params[CONVECTION])
    if mode == FIXED:
        return params[H_FIXED]
    if mode == WHITAKER:
        nusselt = 2.0 + (0.4 * np.sqrt(reynolds) + 0.06 * reynolds ** (2.0 / 3.0)) * params[
            PRANDTL
        ] ** 0.4
        return nusselt * params[K_AIR] / (2.0 * params[RADIUS])
    return 0.0


@njit(cache=True, error_model="numpy")
def flight_rate(
    theta: float, slip_speed: float, reynolds: float, drag_k: float, params: np.ndarray
) -> float:
    """dtheta/dt of a droplet in flight, K/s.

    Parameters
    ----------
    theta : K
    slip_speed : |v^f - v|, m/s
    reynolds : Reynolds number of the slip
    drag_k : drag factor k (1/s), a_drag = k u
    params : model vector
    """
    amb = params[THETA_AMB]
    h = convection_coefficient(reynolds, params)
    loss = h * (theta - amb)
    if params[RADIATION] != 0.0:
        t2 = theta * theta  # (theta^2)^2: a pow call costs more than the rest together
        a2 = amb * amb
        loss += params[RADIATION] * (t2 * t2 - a2 * a2)
    return -params[SURFACE_OVER_MC] * loss + params[DRAG_HEAT] * drag_k * (slip_speed * slip_speed)


@dataclass(frozen=True)
class BedContact:
    """Coefficients of the on-bed heat balance ``dtheta/dt = c (theta_sub - theta) - s q(theta)``.

    Attributes
    ----------
    conduction : 1/s, K pi R^2 / (d m C)
    surface_over_mc : m^2 K/J, (pi R^2 + 2 pi R L) / (m C)
    h : W/(m^2 K)
    radiation : W/(m^2 K^4), eps sigma (zero when off)
    theta_sub, theta_amb : K
    """

    conduction: float
    surface_over_mc: float
    h: float
    radiation: float
    theta_sub: float
    theta_amb: float

    def rate(self, theta: np.ndarray) -> np.ndarray:
        """dtheta/dt on the bed, K/s, for temperatures (n,) K."""
        loss = self.h * (theta - self.theta_amb) + self.radiation * (
            theta**4 - self.theta_amb**4
        )
        return self.conduction * (self.theta_sub - theta) - self.surface_over_mc * loss


def bed_contact(scenario: Any) -> BedContact:
    """The on-bed heat balance of a scenario's droplets."""
    from robotprint.materials import droplet_properties

    props = droplet_properties(scenario.droplet, scenario.material)
    radius = scenario.droplet.radius
    height = 4.0 * radius / 3.0
    depth = scenario.thermal.contact_depth or height / 2.0
    phys, air = scenario.physics, scenario.air
    if phys.convection == "fixed":
        h = scenario.thermal.convection_coefficient
    elif phys.convection == "whitaker":
        reynolds = 2.0 * radius * air.density * float(np.linalg.norm(air.velocity)) / air.viscosity
        prandtl = air.heat_capacity * air.viscosity / air.conductivity
        h = float(whitaker_h(reynolds, prandtl, air.conductivity, radius))
    else:
        h = 0.0
    conduction = 0.0
    if phys.conduction == "on":
        conduction = props.conductivity * math.pi * radius**2 / depth / props.thermal_mass
    return BedContact(
        conduction=conduction,
        surface_over_mc=(math.pi * radius**2 + 2 * math.pi * radius * height) / props.thermal_mass,
        h=h,
        radiation=scenario.material.emissivity * STEFAN_BOLTZMANN
        if phys.radiation == "on" else 0.0,
        theta_sub=scenario.bed.temperature,
        theta_amb=air.temperature,
    )


def bed_temperature(
    contact: BedContact, landing_temperature: np.ndarray, elapsed: np.ndarray,
    max_step: float = 2e-3,
) -> np.ndarray:
    """Temperature of landed droplets after ``elapsed`` seconds on the bed.

    Classical RK4 on the on-bed heat balance, all droplets at once, with steps of at
    most ``max_step`` (the balance relaxes over ~0.1-1 s; RK4 at 2 ms is exact to
    ~1e-9 K there).

    Parameters
    ----------
    contact : BedContact
    landing_temperature : (n,) K
    elapsed : (n,) s, >= 0

    Returns
    -------
    (n,) K
    """
    theta = np.array(landing_temperature, dtype=float)
    elapsed = np.broadcast_to(np.asarray(elapsed, dtype=float), theta.shape)
    if theta.size == 0:
        return theta
    steps = max(1, int(np.ceil(float(np.max(elapsed)) / max_step)))
    h = elapsed / steps
    for _ in range(steps):
        k1 = contact.rate(theta)
        k2 = contact.rate(theta + 0.5 * h * k1)
        k3 = contact.rate(theta + 0.5 * h * k2)
        k4 = contact.rate(theta + h * k3)
        theta = theta + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return theta
