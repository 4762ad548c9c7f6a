"""Time-stepping schemes: explicit Runge-Kutta steppers that declare what they are.

A scheme is a stepper for the driver (:mod:`robotprint.integrate.driver`), which owns
everything schemes share (the release clock, time and step limits, finiteness, landing,
leaving the domain, recording, status). What a new scheme must provide, as a
:class:`Scheme` registered with :func:`register_scheme`:

1. ``name``: the value of ``numerics.scheme`` that selects it.
2. ``order``: its order of accuracy in the landing point; one test fits the slope of
   log(error) against log(dt) for every registered scheme and checks it against this.
3. ``tableau``: its Butcher tableau ``a`` (s, s) and weights ``b`` (s,); the stages are
   evaluated for a whole block of droplets at once.
4. ``error``: weights of its embedded error estimate, ``b - b_hat`` (over the s stages, or
   s + 1 when ``fsal``: first stage of the next step at the end of this one), or empty
   for a fixed step. With an estimate the step adapts to ``numerics.tolerance``;
   without one it is ``numerics.dt``.
5. ``landing``: ``"locate"`` retakes the step that ends below the bed with the size that
   ends on y = 0 (as accurate as the scheme); ``"clamp"`` is the printed solution's
   rule: a droplet found at y <= 0 at the start of a step is put on y = 0 where it is,
   and a run may take one step past the droplet's time limit.

The schemes here: ``seed`` (explicit Euler with the clamp, the course solution's algorithm
exactly), ``rk4`` (classical, fixed step) and ``dopri5`` (Dormand-Prince 5(4), adaptive).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal, NamedTuple

import numpy as np

from robotprint.errors import InputError


class Tableau(NamedTuple):
    """A scheme as the compiled driver reads it.

    Attributes
    ----------
    a : (s, s) float64, Butcher matrix (strictly lower triangular)
    b : (s,) float64, weights of the solution
    error : (s,) or (s + 1,) float64, weights of the error estimate; (0,) for none
    adaptive : bool, whether the step adapts to the error estimate
    fsal : bool, whether the stage at the new state is the next step's first
    locate : True where the landing is located inside the step; None for the printed
        solution's clamp (a fixed step)

    None rather than False: the compiled driver branches on ``locate is None``, which
    Numba decides while compiling, so the driver of a clamp scheme is compiled without
    the landing search and the step-size control, and once for the clamp schemes and
    once for the others.
    """

    a: np.ndarray
    b: np.ndarray
    error: np.ndarray
    adaptive: bool
    fsal: bool
    locate: bool | None


@dataclass(frozen=True)
class Scheme:
    """A registered time-stepping scheme (see the module docstring)."""

    name: str
    order: int
    a: np.ndarray
    b: np.ndarray
    error: np.ndarray
    landing: Literal["locate", "clamp"]
    description: str
    fsal: bool = False

    @property
    def adaptive(self) -> bool:
        """Whether the step size adapts to ``numerics.tolerance``."""
        return self.error.size > 0

    @property
    def tableau(self) -> Tableau:
        """The arrays the compiled driver reads."""
        return Tableau(np.ascontiguousarray(self.a, dtype=float),
                       np.ascontiguousarray(self.b, dtype=float),
                       np.ascontiguousarray(self.error, dtype=float), self.adaptive,
                       self.fsal, True if self.landing == "locate" else None)

    def fixed_step(self) -> Scheme:
        """The same stepper at the fixed step ``numerics.dt`` (for convergence studies)."""
        return replace(self, name=f"{self.name}-fixed", error=np.zeros(0), fsal=False)


#: Every scheme, by name.
SCHEMES: dict[str, Scheme] = {}


def register_scheme(scheme: Scheme) -> None:
    """Make ``numerics.scheme = scheme.name`` a choice."""
    s = scheme.b.size
    if scheme.a.shape != (s, s) or np.any(np.triu(scheme.a) != 0):
        raise InputError(f"scheme {scheme.name}: 'a' must be strictly lower triangular, "
                         f"{s} x {s}")
    if scheme.error.size not in (0, s, s + 1) or (scheme.error.size == s + 1) != scheme.fsal:
        raise InputError(f"scheme {scheme.name}: 'error' must have {s} weights, or {s + 1} "
                         "with fsal, or none")
    if scheme.landing not in ("locate", "clamp"):
        raise InputError(f"scheme {scheme.name}: landing must be 'locate' or 'clamp'")
    if scheme.landing == "clamp" and scheme.error.size:
        raise InputError(f"scheme {scheme.name}: a 'clamp' landing takes fixed steps: "
                         "'error' must be empty")
    SCHEMES[scheme.name] = scheme


def get_scheme(name: str) -> Scheme:
    """The scheme registered as ``name``."""
    try:
        return SCHEMES[name]
    except KeyError:
        raise InputError(f"numerics.scheme: '{name}' is not one of "
                         f"{' | '.join(SCHEMES)}") from None


register_scheme(Scheme(
    "seed", 1, np.zeros((1, 1)), np.ones(1), np.zeros(0), "clamp",
    "the course solution's algorithm: explicit Euler, a droplet found at y <= 0 is put on "
    "the bed where it is"))
register_scheme(Scheme(
    "rk4", 4,
    np.array([[0.0, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0],
              [0.0, 0.0, 1.0, 0.0]]),
    np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]), np.zeros(0), "locate",
    "classical Runge-Kutta at the step dt, landing located inside the step"))
register_scheme(Scheme(
    "dopri5", 5,
    np.array([
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0],
        [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0],
    ]),
    np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84]),
    np.array([71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40]),
    "locate", "Dormand-Prince 5(4), adaptive (first same as last), landing located inside "
    "the step", fsal=True))
