"""Time-stepping schemes: the seed's explicit Euler, RK4, adaptive Dormand-Prince 5(4).

:data:`SCHEMES` maps ``numerics.scheme`` names to :class:`~robotprint.integrate.base.Scheme`
entries; :mod:`robotprint.integrate.base` says what a new scheme must provide.
"""

from __future__ import annotations

from robotprint.integrate import runge_kutta, seed
from robotprint.integrate.base import Scheme

SCHEMES: dict[str, Scheme] = {
    "seed": Scheme("seed", seed.ORDER, seed.run, False,
                   "the seed's explicit Euler with the landing clamp (ERRATA 16)"),
    "rk4": Scheme("rk4", runge_kutta.ORDERS["rk4"], runge_kutta.run_rk4, False,
                  "classical RK4 at the step dt, landing located inside the step"),
    "dopri5": Scheme("dopri5", runge_kutta.ORDERS["dopri5"], runge_kutta.run_dopri5, True,
                     "adaptive Dormand-Prince 5(4), landing located inside the step"),
}
