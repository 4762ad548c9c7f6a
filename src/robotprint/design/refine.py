"""Gradient-based refinement of the best designs.

Bounded least squares on the residual vector ``landing - target`` (3N,), from each of the
best distinct designs of the GA. At a design that reproduces the target both the sum of
squares and Pi vanish, so the least-squares minimiser is the Pi minimiser there;
elsewhere it is a close, smooth surrogate.

The solver (:func:`bounded_least_squares`) is a Levenberg-Marquardt iteration written
here rather than taken from SciPy on purpose: its sums and its Cholesky factorisation are
compiled loops that add in index order (Numba without fast-math neither reorders nor
fuses them), and every other operation is an elementwise IEEE one, so its steps are the
same bits on every machine. SciPy's ``least_squares`` goes through BLAS and LAPACK, whose
kernels OpenBLAS picks per CPU; their last bits differ (AVX-512 against AVX2 kernels),
and over a few accepted or rejected steps that moved the refined design (Pi 2.64e-3 on
one machine, 2.98e-3 on another, for the same inputs and code).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from robotprint.design.cost import scaled_miss
from robotprint.design.problem import Problem

#: The finite-difference step, as a fraction of the search box, when none is given
#: (the square root of the machine epsilon).
DEFAULT_DIFF_STEP = math.sqrt(np.finfo(float).eps)

#: The least damping (relative to J^T J's diagonal) of a Levenberg-Marquardt step.
MIN_DAMPING = 1e-15

#: The refinement stops when its step, as a fraction of the search box, is no longer
#: than this in every coordinate.
STEP_TOLERANCE = 1e-12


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


@njit(cache=True, error_model="numpy")
def _sum_of_products(x: np.ndarray, y: np.ndarray) -> float:
    """sum(x y) of x, y (n,), in index order."""
    total = 0.0
    for i in range(x.shape[0]):
        total += x[i] * y[i]
    return total


@njit(cache=True, error_model="numpy")
def _matrix_vector(a: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A x of A (n, n), x (n,), each entry summed in index order."""
    out = np.zeros(a.shape[0])
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            out[i] += a[i, j] * x[j]
    return out


@njit(cache=True, error_model="numpy")
def _normal_equations(jac: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """J^T J (d, d) and J^T r (d,) of J (m, d), r (m,), each entry summed in index order."""
    m, d = jac.shape
    a = np.zeros((d, d))
    g = np.zeros(d)
    for k in range(m):
        for i in range(d):
            g[i] += jac[k, i] * r[k]
            for j in range(i + 1):
                a[i, j] += jac[k, i] * jac[k, j]
    for i in range(d):
        for j in range(i):
            a[j, i] = a[i, j]
    return a, g


@njit(cache=True, error_model="numpy")
def _damped_step(a: np.ndarray, g: np.ndarray, free: np.ndarray, damping: float,
                 scale: np.ndarray) -> tuple[np.ndarray, bool]:
    """p (len(free),) solving (A_ff + damping diag(scale_f)) p = -g_f by Cholesky, and
    whether that matrix is positive definite (if not, p is meaningless)."""
    n = free.shape[0]
    low = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            total = a[free[i], free[j]] + (damping * scale[free[i]] if i == j else 0.0)
            for k in range(j):
                total -= low[i, k] * low[j, k]
            if i == j:
                if not total > 0.0:
                    return np.zeros(n), False
                low[i, i] = np.sqrt(total)
            else:
                low[i, j] = total / low[j, j]
    y = np.zeros(n)
    for i in range(n):
        total = -g[free[i]]
        for k in range(i):
            total -= low[i, k] * y[k]
        y[i] = total / low[i, i]
    p = np.zeros(n)
    for i in range(n - 1, -1, -1):
        total = y[i]
        for k in range(i + 1, n):
            total -= low[k, i] * p[k]
        p[i] = total / low[i, i]
    return p, True


def forward_differences(residuals_many: Callable[[np.ndarray], np.ndarray],
                        diff_step: float = DEFAULT_DIFF_STEP
                        ) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The Jacobian J(u, r) (m, d) by forward differences of ``diff_step`` in the unit box
    (stepping inwards at an upper bound), its d columns' residuals as one batch
    ``residuals_many`` (k, d) -> (k, m)."""
    if not 0.0 < diff_step < 0.5:
        raise ValueError(f"diff_step: {diff_step!r}; a fraction of the box in (0, 0.5)")

    def jacobian(u: np.ndarray, r: np.ndarray) -> np.ndarray:
        h = np.where(u + diff_step <= 1.0, diff_step, -diff_step)
        shifted = u[None, :] + np.diag(h)
        return (residuals_many(shifted) - r[None, :]).T / h[None, :]
    return jacobian


def bounded_least_squares(residuals: Callable[[np.ndarray], np.ndarray],
                          jacobian: Callable[[np.ndarray, np.ndarray], np.ndarray],
                          u0: np.ndarray, max_evaluations: int
                          ) -> tuple[np.ndarray, float, str]:
    """Minimise sum(r(u)^2) over the unit box [0, 1]^d by Levenberg-Marquardt.

    Each iteration takes the Jacobian, fixes the coordinates on a bound whose gradient
    points out of the box, and tries the damped Gauss-Newton step of the others (the
    damping scaled per coordinate by the largest diagonal of J^T J seen, as in MINPACK),
    projected onto the box; a step that lowers the sum is taken and the damping relaxed
    by Nielsen's rule, a step that does not is retried with more damping. It stops when
    the step is no longer than :data:`STEP_TOLERANCE` in every coordinate, the sum is
    zero, or the evaluations are spent.

    Parameters
    ----------
    residuals : callable
        r(u): (d,) -> (m,).
    jacobian : callable
        J(u, r(u)): (m, d), e.g. :func:`forward_differences`.
    u0 : (d,) start, within the box
    max_evaluations : int
        Evaluations of ``residuals``, the start's included (the Jacobian's come on top),
        >= 1.

    Returns
    -------
    (u (d,), sum of squares at u, why it stopped: one line). Non-finite residuals at a
    trial step reject it; at the start, or in the Jacobian or its products, they end the
    iteration where it is.
    """
    u = np.clip(np.asarray(u0, dtype=float), 0.0, 1.0)
    r = residuals(u)
    best = _sum_of_products(r, r)
    evaluations = 1
    damping = 1e-6
    growth = 2.0
    scale = None
    reason = "the evaluations are spent"
    while evaluations < max_evaluations:
        if not np.isfinite(best):
            reason = "the residuals are not finite at the start"
            break
        if best == 0.0:
            reason = "the sum of squares is 0"
            break
        jac = jacobian(u, r)
        if not np.isfinite(jac).all():
            reason = "the Jacobian is not finite"
            break
        a, g = _normal_equations(np.ascontiguousarray(jac), r)
        if not (np.isfinite(a).all() and np.isfinite(g).all()):
            reason = "the Jacobian's products overflow"
            break
        free = np.flatnonzero(~(((u <= 0.0) & (g > 0.0)) | ((u >= 1.0) & (g < 0.0))))
        if free.size == 0 or np.max(np.abs(g[free])) == 0.0:
            reason = ("the gradient is 0 in every coordinate not held on a bound (a "
                      "minimum in the box)")
            break
        # Marquardt's damping, each coordinate by the largest diagonal of J^T J it has had
        # (as MINPACK does): steps that do not depend on the units of the parameters
        scale = np.diag(a).copy() if scale is None else np.maximum(scale, np.diag(a))
        scale = np.maximum(scale, max(1e-30 * float(np.max(scale)), 1e-300))
        moved = False
        while evaluations < max_evaluations:
            p, definite = _damped_step(a, g, free, damping, scale)
            if not definite:
                damping *= 2.0
                if not np.isfinite(damping):
                    reason = "the damping overflowed (no descent step found)"
                    break
                continue
            trial = u.copy()
            trial[free] = np.clip(u[free] + p, 0.0, 1.0)
            step = trial - u
            if np.max(np.abs(step)) <= STEP_TOLERANCE:
                reason = (f"the step is below {STEP_TOLERANCE:g} of the box in every "
                          "coordinate")
                break
            r_trial = residuals(trial)
            evaluations += 1
            value = _sum_of_products(r_trial, r_trial)
            # the Gauss-Newton model's fall: -(2 g.s + s.A.s)
            predicted = -(2.0 * _sum_of_products(g, step)
                          + _sum_of_products(step, _matrix_vector(a, step)))
            if np.isfinite(value) and value < best and predicted > 0.0:
                rho = (best - value) / predicted
                damping = max(damping * max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3),
                              MIN_DAMPING)
                growth = 2.0
                u, r, best, moved = trial, r_trial, value, True
                break
            damping *= growth
            growth *= 2.0
            if not np.isfinite(damping):
                reason = "the damping overflowed (no descent step found)"
                break
        if not moved:
            break
    return u, best, reason


def refine(problem: Problem, starts: np.ndarray, max_evaluations: int = 400,
           diff_step: float | None = None,
           progress: Callable[[int], None] | None = None) -> list[Refinement]:
    """Refine each start (k, d) by bounded least squares; returns one record per start.

    :func:`bounded_least_squares` in the search box scaled to [0, 1]. ``max_evaluations``
    counts residual evaluations, the start's included (those of the finite-difference
    Jacobian, d per iteration, come on top); ``diff_step`` is the finite-difference step as a
    fraction of the box (default :data:`DEFAULT_DIFF_STEP`). ``progress``, if given, is
    called with the number of residual evaluations so far (the refinement can take
    minutes on the full model). A start whose residuals are not finite is kept as it is,
    and so is one the refinement does not improve.
    """
    space = problem.space
    records = []
    counted = [0]

    def design_of(u: np.ndarray) -> np.ndarray:
        return space.lower + space.width * u

    def tick(count: int) -> None:
        counted[0] += count
        if progress is not None:
            progress(counted[0])

    def residuals(u: np.ndarray) -> np.ndarray:
        tick(1)
        return problem.residuals(design_of(u))

    def residuals_many(units: np.ndarray) -> np.ndarray:
        tick(units.shape[0])
        return problem.residuals_many(design_of(units))

    jacobian = forward_differences(residuals_many,
                                   DEFAULT_DIFF_STEP if diff_step is None else diff_step)
    for x0 in np.atleast_2d(starts):
        before = problem.evaluations
        c0 = scaled_miss(problem.landing(x0), problem.target, problem.denominator)
        x, c1 = x0, c0
        if np.isfinite(c0):
            u, _, _ = bounded_least_squares(residuals, jacobian,
                                            (x0 - space.lower) / space.width, max_evaluations)
            fitted = design_of(u)
            c1 = scaled_miss(problem.landing(fitted), problem.target, problem.denominator)
            x = fitted if c1 < c0 else x0
        records.append(Refinement(start=x0.copy(), design=np.array(x, dtype=float),
                                  cost_before=float(c0), cost_after=float(min(c0, c1)),
                                  evaluations=problem.evaluations - before))
    return records


def polish(problem: Problem, start: np.ndarray, max_evaluations: int = 1000,
           sigma: float = 0.02, seed: int = 0,
           progress: Callable[[int], None] | None = None) -> Refinement:
    """Derivative-free local refinement: CMA-ES from ``start`` with a small step.

    Parameters
    ----------
    start : (d,) design
    max_evaluations : int
    sigma : float
        Initial step as a fraction of the search box (coordinates are scaled to [0, 1]).
    seed : int
    progress : callable, optional
        Called with the number of designs evaluated so far.
    """
    space = problem.space
    before = problem.evaluations
    c0 = scaled_miss(problem.landing(start), problem.target, problem.denominator)
    unit = (np.asarray(start) - space.lower) / space.width
    import cma  # here, not at the top: importing it takes about a second

    es = cma.CMAEvolutionStrategy(unit, sigma, {"bounds": [0.0, 1.0], "seed": seed + 1,
                                                "verbose": -9, "maxfevals": max_evaluations})
    best_x, best_c = np.asarray(start, dtype=float), c0
    while not es.stop():
        trial = np.array(es.ask())
        costs = problem.evaluate(space.lower + space.width * trial)
        es.tell(list(trial), list(np.where(np.isfinite(costs), costs, 1e300)))
        if progress is not None:
            progress(problem.evaluations - before)
        i = int(np.argmin(costs))
        if costs[i] < best_c:
            best_c, best_x = float(costs[i]), space.lower + space.width * trial[i]
    return Refinement(start=np.asarray(start).copy(), design=best_x, cost_before=float(c0),
                      cost_after=float(best_c), evaluations=problem.evaluations - before)
