"""Gradient-based refinement of the best designs (seed step 6).

SciPy's bounded least squares (trust-region reflective) on the residual vector
``landing - target`` (3N,), from each of the best distinct designs of the GA. At a design
that reproduces the target both the sum of squares and Pi vanish, so the least-squares
minimiser is the Pi minimiser there; elsewhere it is a close, smooth surrogate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robotprint.design.cost import cost
from robotprint.design.problem import Problem


@dataclass(frozen=True)
class Refinement:
    """One refined start: where it began and ended, and Pi at both."""

    start: np.ndarray
    design: np.ndarray
    cost_before: float
    cost_after: float
    evaluations: int


def distinct(designs: np.ndarray, costs: np.ndarray, count: int, width: np.ndarray,
             separation: float = 1e-3) -> list[int]:
    """Indices of up to ``count`` best designs at least ``separation`` box widths apart."""
    chosen: list[int] = []
    for i in np.argsort(costs, kind="stable"):
        if all(np.max(np.abs(designs[i] - designs[j]) / width) > separation for j in chosen):
            chosen.append(int(i))
        if len(chosen) == count:
            break
    return chosen


def refine(problem: Problem, starts: np.ndarray, max_evaluations: int = 400,
           diff_step: float | None = None) -> list[Refinement]:
    """Refine each start (k, d) by bounded least squares; returns one record per start.

    ``max_evaluations`` is SciPy's ``max_nfev``; ``diff_step`` its relative
    finite-difference step.
    """
    from scipy.optimize import least_squares

    space = problem.space
    records = []
    for x0 in np.atleast_2d(starts):
        before = problem.evaluations
        c0 = cost(problem.landing(x0), problem.target)
        fit = least_squares(problem.residuals, x0, bounds=(space.lower, space.upper),
                            x_scale=space.width, method="trf", xtol=1e-15, ftol=1e-15,
                            gtol=1e-15, max_nfev=max_evaluations, diff_step=diff_step)
        c1 = cost(problem.landing(fit.x), problem.target)
        x = fit.x if c1 <= c0 else x0
        records.append(Refinement(start=x0.copy(), design=x.copy(), cost_before=float(c0),
                                  cost_after=float(min(c0, c1)),
                                  evaluations=problem.evaluations - before))
    return records
