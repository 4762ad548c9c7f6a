"""Exact derivatives of where droplets land, by forward sensitivities through the scheme.

:func:`integrate_tangents` runs the sensitivity driver
(:mod:`robotprint.integrate.sensitivity_driver`, compiled with the model's composed
right-hand side by :func:`robotprint.integrate.compose.kernels`): the droplets are
stepped exactly as :func:`robotprint.integrate.integrate` steps them (the same landing
points, to the bit) while the derivatives of every state along D design directions are
carried with them. What a direction changes is described by :class:`Tangents`: the
initial states (the arm and the extrusion), the pixel charges, the field factor, or any
packed law parameter.

Why this way. Every law is written once: the Jacobians of the laws come from complex-step
evaluations of the same compiled functions (exact to rounding, no difference step to
choose), the pixel field's derivative in a charge is that pixel's own field (the field is
linear in the charges), and the scheme itself is differentiated, step sizes and the
located landing time included, so the result is the derivative of the function the
forward model computes. Forward sensitivities give the whole Jacobian of the landing
points (3N x D), which least squares and the cost's gradient both need; their cost grows
with D (for a bed of 100 pixels about 74 forward evaluations, docs/benchmarks.md), and
an adjoint would need the field's position derivative as well.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from robotprint.errors import InputError
from robotprint.integrate import block_size
from robotprint.integrate.compose import kernels
from robotprint.integrate.containers import Droplets, Outcome, Settings
from robotprint.integrate.schemes import Scheme
from robotprint.parallel import run_in_threads
from robotprint.physics.model import Model

#: The template the sensitivity kernels are compiled from.
TEMPLATE = "sensitivity_driver"


class Tangents(NamedTuple):
    """What each of D design directions changes, per parameter group (G groups).

    Attributes
    ----------
    weights : (G, P) float64
        Each group's pixel charges over 4 pi eps (V m), relative to the field factor's
        charge scale, for the P pixels of ``model.pixels`` (a pixel may carry 0).
    factor : (G, D) float64
        Derivative of the field factor ``model.field_factor`` (C/kg x C per unit of the
        direction).
    flight : (G, K, D) float64
        Derivatives of the packed law parameters ``model.flight``.
    columns : (C,) int64
        The columns of ``flight`` that any direction changes.
    entry_start : (P + 1,) int64
        Pixel p's entries are ``entry_start[p]:entry_start[p + 1]``: sparse derivatives
        of the weights,
    entry_direction : (E,) int64
        the direction of each entry,
    entry_coefficient : (G, E) float64
        and d weight / d direction (V m per unit of the direction).
    """

    weights: np.ndarray
    factor: np.ndarray
    flight: np.ndarray
    columns: np.ndarray
    entry_start: np.ndarray
    entry_direction: np.ndarray
    entry_coefficient: np.ndarray

    @classmethod
    def none(cls, model: Model, directions: int) -> Tangents:
        """Directions that change nothing of the model (only the initial states)."""
        a = model.arrays
        groups, pixels = a.flight.shape[0], a.pixels.shape[1]
        return cls(np.repeat(a.pixels[3][None], groups, axis=0),
                   np.zeros((groups, directions)),
                   np.zeros((groups, a.flight.shape[1], directions)),
                   np.zeros(0, dtype=np.int64), np.zeros(pixels + 1, dtype=np.int64),
                   np.zeros(0, dtype=np.int64), np.zeros((groups, 0)))


class TangentOutcome(NamedTuple):
    """Derivatives of what :class:`~robotprint.integrate.containers.Outcome` reports.

    Attributes
    ----------
    final : (N, 7, D), d(final state)/d(direction): m, m/s, K per unit of the direction
        (the y component of a landed droplet is 0: it lands on y = 0)
    flight_time : (N, D), s per unit of the direction
    """

    final: np.ndarray
    flight_time: np.ndarray


def check_scheme(scheme: Scheme, settings: Settings) -> None:
    """Refuse what the derivatives cannot go through, with one line naming the field."""
    if scheme.landing != "locate":
        raise InputError(f"numerics.scheme: '{scheme.name}' puts a droplet on the bed where "
                         "it is found (a landing clamp), so the landing points are not "
                         "differentiable; use dopri5 or rk4 for derivatives")
    if settings.field_single:
        raise InputError("numerics.field_precision: derivatives need the double-precision "
                         "field ('double')")


def integrate_tangents(model: Model, scheme: Scheme, droplets: Droplets,
                       dinitial: np.ndarray, tangents: Tangents, settings: Settings,
                       threads: int | None = None) -> tuple[Outcome, TangentOutcome]:
    """Integrate droplets from release to landing with their derivatives.

    Parameters
    ----------
    model : Model
        The packed physics; ``model.arrays.pixels`` lists every pixel that may carry a
        charge, ``tangents.weights`` their charges per group.
    scheme : Scheme
        One that locates the landing (``dopri5``, ``rk4``).
    droplets : Droplets
    dinitial : (N, 7, D)
        Derivatives of the initial states along the D directions.
    tangents : Tangents
    settings : Settings
        Double-precision field, no recording.
    threads : int, optional
        Threads to use (default: every core). Results do not depend on it.

    Returns
    -------
    Outcome
        As :func:`robotprint.integrate.integrate` gives it (the same bits), except that a
        droplet whose derivatives stop being finite is ``integration failed``.
    TangentOutcome
    """
    check_scheme(scheme, settings)
    count = droplets.initial.shape[0]
    dinitial = np.require(dinitial, float, ["C", "W"])
    directions = dinitial.shape[2] if dinitial.ndim == 3 else -1
    if dinitial.shape != (count, 7, directions):
        raise ValueError("dinitial: must be (N, 7, D) for N droplets")
    a = model.arrays
    groups = a.flight.shape[0]
    pixels = a.pixels.shape[1]
    tangents = Tangents(*(np.require(v, dtype, ["C", "W"]) for v, dtype in zip(
        tangents, (float, float, float, np.int64, np.int64, np.int64, float), strict=True)))
    entries = tangents.entry_direction.size
    shapes = {"weights": (groups, pixels), "factor": (groups, directions),
              "flight": (groups, a.flight.shape[1], directions), "entry_start": (pixels + 1,),
              "entry_coefficient": (groups, entries)}
    for name, shape in shapes.items():
        if getattr(tangents, name).shape != shape:
            raise ValueError(f"tangents.{name}: must be {shape}")
    if entries and (tangents.entry_start[-1] != entries
                    or tangents.entry_direction.min() < 0
                    or tangents.entry_direction.max() >= directions):
        raise ValueError("tangents: entries must name directions 0 .. D - 1, by pixel")
    out = Outcome.empty(count, 0)
    dout = TangentOutcome(np.zeros((count, 7, directions)), np.zeros((count, directions)))
    if count == 0:
        return out, dout
    droplets = Droplets(*(np.require(v, dtype, ["C", "W"]) for v, dtype in
                          zip(droplets, (float, float, np.int64), strict=True)))
    if droplets.group.min() < 0 or droplets.group.max() >= groups:
        raise ValueError("droplets.group: a droplet names a parameter group the model lacks")
    compiled = kernels(model.composition, template=TEMPLATE)
    tableau = scheme.tableau
    plain = settings._replace(record_interval=0.0)

    block = block_size(count, threads)

    def task(first: int, last: int) -> None:
        compiled.run_tangent_blocks(first, last, block, droplets, dinitial, model.arrays,
                                    tangents, tableau, plain, out, dout)

    plain.cancel[0] = 0
    run_in_threads(task, math.ceil(count / block), threads, plain.cancel)
    return out, dout
