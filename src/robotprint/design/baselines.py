"""Other optimizers on the same problem: CMA-ES (pycma) and differential evolution (SciPy).

Both see the problem only through :class:`~robotprint.design.problem.Problem`, in
batches, and stop at the first generation whose best cost is below ``tolerance`` or when
``max_evaluations`` is spent. Each returns the best design, its cost and the evaluation
count at which each of the costs in ``milestones`` was first reached, and the best cost
after every batch (``trace``: evaluations, wall time, best).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import differential_evolution

from robotprint.design.problem import Problem


@dataclass
class BaselineResult:
    """Best design and cost; evaluations and wall time to first reach each milestone."""

    design: np.ndarray
    cost: float
    evaluations: int
    wall_time: float
    reached: dict[float, tuple[int, float]] = field(default_factory=dict)
    trace: dict[str, np.ndarray] = field(default_factory=dict)


class _Tracker:
    def __init__(self, problem: Problem, milestones: tuple[float, ...]) -> None:
        self.problem, self.milestones = problem, milestones
        self.best, self.best_x = np.inf, None
        self.reached: dict[float, tuple[int, float]] = {}
        self.start = time.perf_counter()
        self.trace: dict[str, list[float]] = {"evaluations": [], "wall_time": [], "best": []}

    def __call__(self, designs: np.ndarray) -> np.ndarray:
        # A design that cannot be scored (NaN) is the worst: CMA-ES fails on NaN, not on inf.
        costs = np.nan_to_num(self.problem.evaluate(designs), nan=np.inf, posinf=np.inf)
        i = int(np.argmin(costs))
        if costs[i] < self.best or self.best_x is None:  # a design even if none scores
            self.best, self.best_x = float(costs[i]), np.array(designs[i])
        for m in self.milestones:
            if self.best < m and m not in self.reached:
                self.reached[m] = (self.problem.evaluations, time.perf_counter() - self.start)
        for key, value in (("evaluations", self.problem.evaluations),
                           ("wall_time", time.perf_counter() - self.start),
                           ("best", self.best)):
            self.trace[key].append(value)
        return costs

    def result(self) -> BaselineResult:
        return BaselineResult(self.best_x, self.best, self.problem.evaluations,
                              time.perf_counter() - self.start, self.reached,
                              {k: np.asarray(v) for k, v in self.trace.items()})


def run_cma(problem: Problem, seed: int, tolerance: float = 1e-6,
            max_evaluations: int = 20000, milestones: tuple[float, ...] = (0.02, 1e-6),
            population: int | None = None) -> BaselineResult:
    """CMA-ES in the box, on coordinates scaled to [0, 1]."""
    space = problem.space
    track = _Tracker(problem, milestones)
    rng = np.random.default_rng(seed)
    options = {"bounds": [0.0, 1.0], "seed": int(rng.integers(1, 2**31 - 1)),
               "verbose": -9, "maxfevals": max_evaluations, "tolfun": 0.0, "tolx": 1e-14}
    if population:
        options["popsize"] = population
    import cma  # here, not at the top: importing it takes about a second

    es = cma.CMAEvolutionStrategy(rng.random(space.size), 0.3, options)

    def stopping() -> bool:
        # With every cost inf (no design scores) cma's own criteria subtract inf from inf;
        # the run says so in its warning, not in NumPy's.
        with np.errstate(invalid="ignore"):
            return bool(es.stop())

    while not stopping() and track.best >= tolerance:
        unit = np.array(es.ask())
        costs = track(space.lower + space.width * unit)
        es.tell(list(unit), list(costs))
    return track.result()


def run_de(problem: Problem, seed: int, tolerance: float = 1e-6,
           max_evaluations: int = 20000, milestones: tuple[float, ...] = (0.02, 1e-6),
           population: int = 15) -> BaselineResult:
    """SciPy's differential evolution, vectorised (one batch per generation)."""
    space = problem.space
    track = _Tracker(problem, milestones)

    def batch(x: np.ndarray) -> np.ndarray:
        return track(np.asarray(x).T)

    def stop(intermediate_result) -> bool:
        return track.best < tolerance

    generations = max(1, max_evaluations // (population * space.size))
    differential_evolution(batch, list(zip(space.lower, space.upper, strict=True)),
                           vectorized=True, updating="deferred", seed=seed, tol=0.0,
                           atol=0.0, maxiter=generations, popsize=population, polish=False,
                           callback=stop)
    return track.result()
