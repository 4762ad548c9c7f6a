"""The field of one softened point charge: the law of a pixel of the bed.

    E(r) = q (r - r_p) / (4 pi eps (|r - r_p|^2 + a^2)^(3/2))

with a softening length ``a`` that keeps it finite at the charge. The bed's pixels sum
it directly (:mod:`robotprint.physics.coulomb`) or near each point of the fast solver's
tables (:mod:`robotprint.physics.fastfield`), and the tangent integration differentiates
it (:mod:`robotprint.integrate.sensitivity_driver`). It lives apart from those so that
each of them imports it, rather than the solvers importing each other. (The droplets'
fields on each other, :mod:`robotprint.physics.interactions`, are cut off at the
droplet's radius instead, a law of their own.)
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Electric permittivity used by the course module, F/m.
EPSILON_0 = 8.854e-12


@njit(error_model="numpy", inline="always")
def point_charge(dx, dy, dz, q, softening2):
    """Field at offset (dx, dy, dz) m of a point charge with ``q = q_p / (4 pi eps)`` (V m).

    ``softening2`` is a^2 (m^2). Returns (ex, ey, ez), V/m.
    """
    r2 = dx * dx + dy * dy + dz * dz + softening2
    s = q / (r2 * np.sqrt(r2))
    return s * dx, s * dy, s * dz
