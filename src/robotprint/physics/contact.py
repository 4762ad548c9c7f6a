"""Contact between droplets, and with the bed, by the Discrete Element Method.

One pair law, :func:`contact_force`, acts between two touching spheres (or a sphere and
the bed, a plane), with ``overlap = D - |d|`` where d is the offset between the centres
(to the bed: from the droplet's foot point on the plane) and D the contact distance
(2R between droplets, R to the bed). While the overlap is positive:

- normal: a spring, linear ``k delta`` or Hertz ``k_h delta^(3/2)`` with
  ``k_h = 4/3 E* sqrt(R_eff)``, and a dashpot, ``-c v_n`` (linear) or
  ``-c delta^(1/4) v_n`` (Hertz, so that e does not depend on the impact speed); an
  adhesion ``F_a`` pulls the two together; the normal force is never more attractive
  than ``-F_a``, so without adhesion the contact ends when its force vanishes, before
  the overlap does. The dashpot's c gives the coefficient of restitution e of exactly
  that contact (without adhesion): in closed form for the linear spring
  (:func:`restitution_of`, :func:`damping_ratio`; the textbook
  ``zeta = -ln e / sqrt(pi^2 + ln^2 e)`` assumes a contact that pulls at its end and
  would give 0.25 for e = 0.1), by integrating the dimensionless contact once for Hertz
  (:func:`hertz_restitution_of`, :func:`hertz_damping`);
- tangential: a viscous friction ``-c v_t`` capped by Coulomb's ``mu |F_n|``.

Static equilibrium under a load W: ``delta = (W + F_a) / k`` (linear) or
``((W + F_a) / k_h)^(2/3)`` (Hertz). The contact lasts about ``pi sqrt(m_eff / k)``:
the many-body driver's step is a tenth of ``sqrt(m_eff / k)`` when droplets move on
contact (``contact.capture = "rest"``).

Heat between touching deposits and into the bed flows by the conduction law of
:mod:`robotprint.physics.thermal` (:func:`robotprint.physics.thermal.conduction`), with
the other droplet's (or the bed's) temperature in place of the substrate's.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np
from numba import njit

LINEAR, HERTZ = 0, 1

#: The contact step is this fraction of sqrt(m_eff / k) (the contact lasts pi times that).
STEP_FRACTION = 0.1

#: Impact speed used to pick the Hertz contact's stiffness for the step, m/s.
IMPACT_SPEED = 5.0


@njit(error_model="numpy", inline="always")
def contact_force(dx, dy, dz, dvx, dvy, dvz, reach, p):
    """Contact force on droplet 1 from droplet 2 (or the bed), N.

    Parameters
    ----------
    dx, dy, dz : float
        Offset r_1 - r_2 of the centres, m (to the bed: (0, y, 0)).
    dvx, dvy, dvz : float
        Velocity v_1 - v_2, m/s.
    reach : float
        Contact distance D, m: 2R between droplets, R to the bed.
    p : tuple
        ``(law, k, c, adhesion, friction)``: law 0 linear (k in N/m, c in kg/s) or 1
        Hertz (k_h in N/m^1.5, c in kg/(s m^(1/4))); adhesion F_a in N; Coulomb's mu.

    Returns
    -------
    (fx, fy, fz) N; zeros when the two do not touch.
    """
    d2 = dx * dx + dy * dy + dz * dz
    if d2 >= reach * reach or d2 == 0.0:
        return 0.0, 0.0, 0.0
    d = np.sqrt(d2)
    overlap = reach - d
    nx = dx / d
    ny = dy / d
    nz = dz / d
    vn = dvx * nx + dvy * ny + dvz * nz
    if p[0] == HERTZ:
        root = np.sqrt(overlap)
        damping = p[2] * np.sqrt(root)
        normal = p[1] * overlap * root - damping * vn
    else:
        damping = p[2]
        normal = p[1] * overlap - damping * vn
    normal = max(normal - p[3], -p[3])
    tx = dvx - vn * nx
    ty = dvy - vn * ny
    tz = dvz - vn * nz
    vt = np.sqrt(tx * tx + ty * ty + tz * tz)
    ft = 0.0
    if vt > 0.0:
        ft = min(damping * vt, p[4] * abs(normal)) / vt
    return normal * nx - ft * tx, normal * ny - ft * ty, normal * nz - ft * tz


class ContactParameters(NamedTuple):
    """Packed contact laws: ``(law, k, c, adhesion, friction)`` for each kind of contact.

    Attributes
    ----------
    pair : two droplets that both move (m_eff = m / 2, R_eff = R / 2)
    fixed : a moving droplet on a deposit at rest (m_eff = m, R_eff = R / 2)
    bed : a moving droplet on the bed (m_eff = m, R_eff = R)
    step : s, the longest step that resolves a contact (a tenth of sqrt(m_eff / k))
    """

    pair: tuple
    fixed: tuple
    bed: tuple
    step: float


def restitution_of(zeta: float) -> float:
    """Coefficient of restitution of the linear spring-dashpot with damping ratio ``zeta``
    whose contact ends when its force vanishes (it never pulls: the normal force is
    clipped at 0 without adhesion), in closed form.

    In units of the natural frequency the overlap is x(t) = v0 exp(-zeta t) sin(w t) / w,
    w = sqrt(1 - zeta^2); the force k x + c x' vanishes at w t = 2 atan(w / zeta), where
    |x'| = v0 exp(-zeta t), so e = exp(-(2 zeta / w) atan(w / zeta)), and with atanh and
    sqrt(zeta^2 - 1) above critical damping (e = exp(-2) there). Without the clip (the
    contact ending at x = 0) e would be exp(-pi zeta / w): 0.1 at zeta = 0.59, where the
    clipped contact gives 0.25.
    """
    g = float(zeta)
    if g <= 0.0:
        return 1.0
    if abs(g - 1.0) < 1e-12:
        return math.exp(-2.0)
    if g < 1.0:
        w = math.sqrt(1.0 - g * g)
        return math.exp(-2.0 * g / w * math.atan(w / g))
    b = math.sqrt(g * g - 1.0)
    return math.exp(-2.0 * g / b * math.log(g + b))  # atanh(b / g) = log(g + b)


def damping_ratio(restitution: float) -> float:
    """zeta of a linear spring-dashpot (contact ending when its force vanishes) with
    coefficient of restitution e in (0, 1]: :func:`restitution_of` inverted (e falls
    from 1 at zeta = 0 towards 0 as zeta grows: 0.135 at critical damping, 1 / (4 zeta^2)
    when heavily damped)."""
    if restitution >= 1.0:
        return 0.0
    if restitution < restitution_of(1e4):  # heavily damped: e -> 1 / (4 zeta^2)
        return 0.5 / math.sqrt(restitution)
    from scipy.optimize import brentq  # here: SciPy takes a third of a second to import

    return float(brentq(lambda z: restitution_of(z) - restitution, 1e-12, 1e4, xtol=1e-15,
                        rtol=1e-14, maxiter=500))


def hertz_restitution_of(alpha: float) -> float:
    """Coefficient of restitution of the Hertz contact with the damping
    ``c delta^(1/4) v_n``, ``alpha = c / sqrt(k_h m_eff)``, ending when its force vanishes.

    In units that scale out k_h, m_eff and the impact speed, the overlap obeys
    x'' = -x^(3/2) - alpha x^(1/4) x' (x(0) = 0, x'(0) = 1), so e depends on alpha alone
    (not on the speed); it is integrated to 1e-12 (DOP853) up to the instant the force
    x^(1/4) (x^(5/4) + alpha x') vanishes, and e = -x' there.
    """
    if alpha <= 0.0:
        return 1.0

    def rates(_: float, y: np.ndarray) -> list[float]:
        x = max(y[0], 0.0)
        return [y[1], -x**1.5 - alpha * x**0.25 * y[1]]

    def released(t: float, y: np.ndarray) -> float:
        return max(y[0], 0.0) ** 1.25 + alpha * y[1] if t > 0.0 else 1.0

    released.terminal = True
    released.direction = -1
    from scipy.integrate import solve_ivp  # here: SciPy takes a third of a second to import

    solution = solve_ivp(rates, (0.0, 1e3), [0.0, 1.0], method="DOP853", events=released,
                         rtol=1e-12, atol=1e-14)
    return float(-solution.y_events[0][0][1])


@functools.lru_cache(maxsize=64)
def hertz_damping(restitution: float) -> float:
    """``alpha = c / sqrt(k_h m_eff)`` of the Hertz contact with coefficient of restitution
    e in (0, 1] (:func:`hertz_restitution_of` inverted, to 1e-10)."""
    if restitution >= 1.0:
        return 0.0
    low, high = 0.0, 1.0
    while hertz_restitution_of(high) > restitution:
        low, high = high, 4.0 * high
    from scipy.optimize import brentq  # here: SciPy takes a third of a second to import

    return float(brentq(lambda a: hertz_restitution_of(a) - restitution, low, high,
                        xtol=1e-12, rtol=1e-10))


def pack_contact(scenario, mass: float) -> ContactParameters:
    """The laws of ``scenario.contact`` for droplets of mass ``mass`` (kg)."""
    c = scenario.contact
    radius = scenario.droplet.radius
    law = HERTZ if c.law == "hertz" else LINEAR

    def one(m_eff: float, r_eff: float) -> tuple[tuple, float]:
        if law == HERTZ:
            k = 4.0 / 3.0 * c.youngs_modulus * math.sqrt(r_eff)
            damping = hertz_damping(c.restitution) * math.sqrt(k * m_eff)
            peak = (15.0 * m_eff * IMPACT_SPEED**2 / (16.0 * math.sqrt(r_eff))
                    / c.youngs_modulus) ** 0.4  # E last: 16 E overflows for E near 1e308
            stiffness = 1.5 * k * math.sqrt(peak)
        else:
            k = c.stiffness
            damping = 2.0 * damping_ratio(c.restitution) * math.sqrt(k * m_eff)
            stiffness = k
        step = STEP_FRACTION * math.sqrt(m_eff / stiffness) if stiffness else math.inf
        return (float(law), k, damping, c.adhesion, c.friction), step

    pair, s1 = one(mass / 2.0, radius / 2.0)
    fixed, s2 = one(mass, radius / 2.0)
    bed, s3 = one(mass, radius)
    return ContactParameters(pair, fixed, bed, min(s1, s2, s3))


def equilibrium_overlap(scenario, load: float, on_bed: bool = False) -> float:
    """Overlap (m) of a contact at rest under a normal load (N), in closed form."""
    c = scenario.contact
    force = load + c.adhesion
    if c.law == "hertz":
        r_eff = scenario.droplet.radius * (1.0 if on_bed else 0.5)
        return (force / (4.0 / 3.0 * c.youngs_modulus * math.sqrt(r_eff))) ** (2.0 / 3.0)
    return force / c.stiffness
