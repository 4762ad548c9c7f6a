"""Gradient-based design: bounded quasi-Newton from several starts, and the hybrid.

``--optimizer gradient`` minimises the design file's ``gradient.objective`` (``squares``,
smooth, or Pi itself) with its exact gradient (:mod:`robotprint.design.sensitivity`) by
SciPy's L-BFGS-B in the box of the parameters, scaled to [0, 1]; with a total-charge
limit (``total`` of a charge table) by SciPy's SLSQP, which also keeps the linear
constraint ``sum |q_p| <= total``. It runs from ``gradient.starts`` designs: the
design's own start (each scalar at the scenario's value, clipped into its box, each
table at its ``start``), then random designs in the box drawn from the seeded generator.

``--optimizer hybrid`` first searches the few scalar parameters globally (the GA or
CMA-ES of ``hybrid.first``) with every table at its start, then runs the gradient on all
parameters from that stage's best distinct designs.

Both write ``checkpoint.json`` after every start (the hybrid's first stage, when it is the
GA, writes the GA's own checkpoint every generation): ``--resume`` skips the finished
starts and runs the interrupted one again from its beginning, so a resumed run ends with
the same ``best.json`` as an uninterrupted one. The history (``history.csv``) has one row
per evaluation of the cost and its gradient.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import minimize

from robotprint import atomic
from robotprint.design.cost import pi_denominator, scaled_miss
from robotprint.design.ga import checkpoint_text, read_checkpoint, run_ga
from robotprint.design.problem import Problem
from robotprint.design.refine import bounded_least_squares
from robotprint.design.sensitivity import Derivatives
from robotprint.design.space import Design, DesignSpace
from robotprint.errors import InputError
from robotprint.outdir import CLI, Words

GRADIENT_COLUMNS = ("evaluation", "start", "iteration", "pi", "best", "objective",
                    "wall_time")


class _Reached(Exception):
    """Pi fell below ``gradient.tolerance``: the start is done."""


@dataclass
class GradientStart:
    """One start of the quasi-Newton method: where it began and ended, Pi at both."""

    start: list[float]
    design: list[float]
    cost_before: float
    cost_after: float
    iterations: int
    evaluations: int
    message: str


@dataclass
class GradientResult:
    """Every start's best design and Pi, the history, and the evaluations spent.

    Attributes
    ----------
    designs : (k, d), the best design of each start, best first
    costs : (k,), their Pi
    starts : list of GradientStart, in the order run
    history : dict of str to array, :data:`GRADIENT_COLUMNS`
    evaluations : int, evaluations of the cost and its gradient (all starts)
    first_stage : dict, the hybrid's first stage (population, costs, history), or None
    """

    designs: np.ndarray
    costs: np.ndarray
    starts: list[GradientStart]
    history: dict[str, np.ndarray]
    evaluations: int
    first_stage: dict[str, Any] | None = None


@dataclass
class _State:
    starts: np.ndarray
    done: list[GradientStart] = field(default_factory=list)
    history: dict[str, list[float]] = field(
        default_factory=lambda: {c: [] for c in GRADIENT_COLUMNS})
    evaluations: int = 0
    first_stage: dict[str, Any] | None = None

    def to_json(self, digest: str) -> str:
        return json.dumps({
            "kind": "gradient", "digest": digest, "starts": self.starts.tolist(),
            "done": _finite([asdict(s) for s in self.done]), "history": _finite(self.history),
            "evaluations": self.evaluations, "first_stage": _finite(self.first_stage),
        }, allow_nan=False)


def _finite(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    if isinstance(value, np.ndarray):
        return _finite(value.tolist())
    if isinstance(value, float | np.floating):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


def stage_digest(digest: str, stage: str) -> str:
    """The identity of one stage of a run (the hybrid's GA keeps its own checkpoint)."""
    return hashlib.sha256(f"{digest}:{stage}".encode()).hexdigest()


def first_start(space: DesignSpace, scenario: Any) -> np.ndarray:
    """The design's own start: each scalar at the scenario's value (clipped into its box;
    the box's middle where the scenario has no single number there), each table at its
    ``start``."""
    from robotprint.scenario import field_value

    x = 0.5 * (space.lower + space.upper)
    for i in space.scalar_columns:
        try:
            value = field_value(scenario, space.names[i])
        except (KeyError, IndexError, TypeError):
            continue
        if isinstance(value, int | float) and not isinstance(value, bool):
            x[i] = min(max(float(value), space.lower[i]), space.upper[i])
    for spec in space.arrays:
        x[spec.columns] = spec.start
    return x


def planned_starts(space: DesignSpace, scenario: Any, count: int, seed: int) -> np.ndarray:
    """(count, d): :func:`first_start`, then uniform random designs in the box."""
    rng = np.random.default_rng(seed)
    rest = space.lower + space.width * rng.random((count - 1, space.size))
    return np.concatenate([first_start(space, scenario)[None], rest])


def run_gradient(problem: Problem, design: Design, seed: int,
                 starts: np.ndarray | None = None, checkpoint: str | Path | None = None,
                 resume: bool = False, digest: str = "",
                 first_stage: dict[str, Any] | None = None,
                 on_evaluation: Callable[[int, float], None] | None = None) -> GradientResult:
    """Bounded quasi-Newton from several starts with the exact gradient.

    Parameters
    ----------
    problem : Problem
        A full-model problem (or a :class:`~robotprint.parallel.Distributed` one).
    design : Design
        Its ``gradient`` settings are used.
    seed : int
        Seeds the random starts.
    starts : (k, d), optional
        Where to start (default: :func:`planned_starts` with ``gradient.starts``).
    checkpoint : path, optional
        JSON file written atomically after every start.
    resume : bool
        Continue from ``checkpoint`` if it exists.
    digest : str
        Identifies design, target, seed and optimizer; another's checkpoint is refused.
    first_stage : dict, optional
        The hybrid's first stage, kept in the checkpoint.
    on_evaluation : callable, optional
        Called with (evaluations so far, best Pi so far).
    """
    settings = design.spec.gradient
    space = design.space
    inner = getattr(problem, "problem", problem)
    derivatives = Derivatives(inner)
    if starts is None:
        starts = planned_starts(space, design.scenario, settings.starts, seed)
    starts = np.atleast_2d(np.asarray(starts, dtype=float))
    state = _State(starts, first_stage=first_stage)
    if resume and checkpoint is not None and Path(checkpoint).exists():
        state = read_gradient_checkpoint(checkpoint, digest, space.size, starts)
    begun = time.perf_counter() - (state.history["wall_time"][-1]
                                   if state.history["wall_time"] else 0.0)
    best = min((s.cost_after for s in state.done), default=np.inf)
    for index in range(len(state.done), starts.shape[0]):
        history = {c: list(v) for c, v in state.history.items()}
        record, best = _one_start(derivatives, inner, space, settings, starts[index], index,
                                  history, state.evaluations, best, begun, on_evaluation)
        state.done.append(record)
        state.history = history
        state.evaluations += record.evaluations
        if checkpoint is not None:
            atomic.write_text(checkpoint, state.to_json(digest))
    order = np.argsort([s.cost_after for s in state.done], kind="stable")
    designs = np.array([state.done[i].design for i in order])
    costs = np.array([state.done[i].cost_after for i in order])
    return GradientResult(designs, costs, state.done,
                          {c: np.asarray(v) for c, v in state.history.items()},
                          state.evaluations, state.first_stage)


def _one_start(derivatives: Derivatives, problem: Problem, space: DesignSpace, settings: Any,
               x0: np.ndarray, index: int, history: dict[str, list[float]],
               evaluations: int, best: float, begun: float,
               on_evaluation: Callable[[int, float], None] | None
               ) -> tuple[GradientStart, float]:
    lower, width = space.lower, space.width
    seen = {"count": 0, "iteration": 0, "best": np.inf, "x": np.array(x0, dtype=float),
            "first": np.nan}

    def note(x: np.ndarray, pi: float, value: float) -> None:
        """One evaluation into ``seen`` and the history; raises _Reached at the tolerance."""
        seen["count"] += 1
        if seen["count"] == 1:
            seen["first"] = pi
        if pi < seen["best"]:
            seen["best"], seen["x"] = pi, x
        overall = min(best, seen["best"])
        for column, entry in zip(GRADIENT_COLUMNS, (
                evaluations + seen["count"], index, seen["iteration"], pi, overall, value,
                time.perf_counter() - begun), strict=True):
            history[column].append(entry)
        if on_evaluation is not None:
            on_evaluation(evaluations + seen["count"], overall)
        if pi < settings.tolerance:
            raise _Reached

    def objective(u: np.ndarray) -> tuple[float, np.ndarray]:
        x = lower + width * np.clip(u, 0.0, 1.0)
        pi, value, gradient = derivatives.cost_gradient(x, settings.objective)
        note(x, pi, value)
        if not (np.isfinite(value) and np.all(np.isfinite(gradient))):
            return 1e300, np.zeros_like(u)
        return value, gradient * width

    def iterated(*_: Any) -> None:
        seen["iteration"] += 1

    u0 = np.clip((np.asarray(x0, dtype=float) - lower) / width, 0.0, 1.0)
    bounds = [(0.0, 1.0)] * space.size
    limit = next((a for a in space.arrays if a.total is not None), None)
    message = ""
    try:
        if settings.method == "least_squares":
            if limit is not None:
                raise InputError("gradient.method: least_squares keeps only the bounds; a "
                                 "total-charge limit needs lbfgsb (which then runs SLSQP)")
            message = _least_squares(derivatives, problem, space, settings, u0, seen, note)
        elif limit is None:
            found = minimize(objective, u0, jac=True, method="L-BFGS-B", bounds=bounds,
                             callback=iterated,
                             options={"maxiter": settings.max_iterations, "ftol": 0.0,
                                      "gtol": 1e-14, "maxcor": settings.memory,
                                      "maxfun": 4 * settings.max_iterations})
            message = str(found.message)
        else:
            found = minimize(objective, u0, jac=True, method="SLSQP", bounds=bounds,
                             constraints=[_total_limit(space, limit)], callback=iterated,
                             options={"maxiter": settings.max_iterations, "ftol": 1e-16})
            message = str(found.message)
    except _Reached:
        message = f"Pi below gradient.tolerance = {settings.tolerance:g}"
    record = GradientStart(start=[float(v) for v in x0], design=[float(v) for v in seen["x"]],
                           cost_before=float(seen["first"]), cost_after=float(seen["best"]),
                           iterations=int(seen["iteration"]), evaluations=int(seen["count"]),
                           message=message)
    return record, min(best, seen["best"])


def _least_squares(derivatives: Derivatives, problem: Problem, space: DesignSpace,
                   settings: Any, u0: np.ndarray, seen: dict[str, Any],
                   note: Callable[[np.ndarray, float, float], None]) -> str:
    """Bounded least squares on the residuals with their exact Jacobian; each design's
    residuals and Jacobian come from one kernel call. Each evaluation is an iteration;
    ``note(design, pi, squares)`` records it (see :func:`_one_start`).

    The solver is the refinement's Levenberg-Marquardt iteration
    (:func:`robotprint.design.refine.bounded_least_squares`), not SciPy's
    ``least_squares``: its sums run in a fixed order, so its steps are the same bits on
    every CPU, where SciPy's went through the BLAS kernels OpenBLAS picks per CPU.
    """
    lower, width = space.lower, space.width
    target = problem.target
    count = target.shape[0]
    total = pi_denominator(target)
    scale = np.sqrt(count) / total  # residuals whose sum of squares is `squares`
    last: dict[str, Any] = {"u": None}

    def evaluate(u: np.ndarray) -> None:
        if last["u"] is not None and np.array_equal(u, last["u"]):
            return
        x = lower + width * np.clip(u, 0.0, 1.0)
        found = derivatives.jacobians(x[None])
        problem.evaluations += 1
        landing = found.landing[0]
        miss = landing - target
        last.update(u=np.array(u), residuals=scale * miss.ravel(),
                    jacobian=scale * found.jacobian[0].reshape(-1, space.size) * width)
        seen["iteration"] = seen["count"]
        note(x, scaled_miss(landing, target, total), float(np.sum((scale * miss) ** 2)))

    def residuals(u: np.ndarray) -> np.ndarray:
        evaluate(u)
        return last["residuals"]

    def jacobian(u: np.ndarray, _: np.ndarray) -> np.ndarray:
        evaluate(u)
        return last["jacobian"]

    _, _, reason = bounded_least_squares(residuals, jacobian, u0, settings.max_iterations)
    if reason != "the evaluations are spent":
        return reason
    spent = f"gradient.max_iterations = {settings.max_iterations}"
    repeated = settings.max_iterations - seen["count"]
    if repeated <= 0:
        return f"{spent} evaluations spent"
    # near a minimum more damping can leave a trial step the same bits as the last one,
    # which the solver counts and `evaluate` does not run again
    steps = settings.max_iterations - 1
    return (f"{spent} evaluations spent (the start and {steps} trial "
            f"{'step' if steps == 1 else 'steps'}), {seen['count']} of them run: {repeated} "
            f"{'step was' if repeated == 1 else 'steps were'} the same as the one before, whose "
            "evaluation served")


def _total_limit(space: DesignSpace, spec: Any) -> dict[str, Any]:
    """``sum |q_p| <= total`` in the unit coordinates, as SLSQP's linear inequality
    (scaled by the limit); the bounds of the table do not change sign."""
    columns = np.arange(space.size)[spec.columns]
    sign = -1.0 if space.upper[columns[0]] <= 0.0 else 1.0
    low, wide = space.lower[columns], space.width[columns]
    jacobian = np.zeros(space.size)
    jacobian[columns] = -sign * wide / spec.total

    def margin(u: np.ndarray) -> float:
        return float(1.0 - sign * np.sum(low + wide * u[columns]) / spec.total)

    return {"type": "ineq", "fun": margin, "jac": lambda u: jacobian}


def total_charge(space: DesignSpace, x: np.ndarray) -> float | None:
    """sum |q_p| (C) of a design's charge table, or None without one."""
    spec = space.array("bed.pixel_charge")
    return None if spec is None else float(np.abs(np.asarray(x)[spec.columns]).sum())


# ---- checkpoints ---------------------------------------------------------------------------
def read_gradient_checkpoint(path: str | Path, digest: str, dims: int,
                             starts: np.ndarray | None = None,
                             words: Words = CLI) -> _State:
    """Read and check a gradient checkpoint of a design of ``dims`` parameters, whose
    starts, if given, must be ``starts`` (``words`` name ``out`` and ``resume`` in
    messages).

    Raises
    ------
    InputError
        Missing, unreadable, not valid JSON, another run's, or inconsistent.
    """
    path = Path(path)
    data = _read_json(path, words)

    def refuse(what: str) -> InputError:
        return InputError(f"checkpoint: '{path}' {what}; remove it or run without "
                          f"{words.given('resume')}")

    if data.get("kind") != "gradient":
        raise refuse("is not a gradient checkpoint")
    if data.get("digest") != digest:
        raise refuse("was made for another design, target, seed or optimizer")
    try:
        planned = np.array(data["starts"], dtype=float)
        if planned.ndim != 2 or not np.isfinite(planned).all():
            raise ValueError("starts must be a table of finite numbers")
        if planned.shape[1] != dims:
            raise ValueError(f"its starts have {planned.shape[1]} parameters, the design "
                             f"{dims}")
        if starts is not None and (planned.shape != starts.shape
                                   or not np.array_equal(planned, starts)):
            raise ValueError("its starts are not this run's")
        done = [GradientStart(**{**s, "cost_before": _number(s["cost_before"]),
                                 "cost_after": _number(s["cost_after"])})
                for s in data["done"]]
        if len(done) > planned.shape[0] or any(len(s.design) != planned.shape[1]
                                               for s in done):
            raise ValueError("its finished starts do not fit its starts")
        history = data["history"]
        if not isinstance(history, dict) or set(history) != set(GRADIENT_COLUMNS):
            raise ValueError("history must have the columns " + ", ".join(GRADIENT_COLUMNS))
        lengths = {len(v) for v in history.values()}
        if len(lengths) != 1:
            raise ValueError("history columns differ in length")
        history = {c: [np.inf if v is None else float(v) for v in history[c]]
                   for c in GRADIENT_COLUMNS}
        evaluations = data["evaluations"]
        if not isinstance(evaluations, int) or evaluations != sum(s.evaluations for s in done):
            raise ValueError("evaluations do not add up")
        first = data.get("first_stage")
        if first is not None and not isinstance(first, dict):
            raise ValueError("first_stage must be a table")
        if first is not None:  # the hybrid's gradient starts from its designs
            population = np.array(first["population"], dtype=float)
            if (population.ndim != 2 or population.shape[1] != planned.shape[1]
                    or not np.isfinite(population).all()):
                raise ValueError("first_stage's population must be a table of finite designs")
            if len([_number(c) for c in first["costs"]]) != population.shape[0]:
                raise ValueError("first_stage's costs do not fit its population")
    except (KeyError, TypeError, ValueError, OverflowError) as exc:
        raise refuse(f"is inconsistent ({exc})") from None
    return _State(planned, done, history, evaluations, first)


def _number(value: Any) -> float:
    if value is None:
        return float("inf")
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise TypeError("costs must be numbers")
    return float(value)


def _read_json(path: Path, words: Words) -> dict[str, Any]:
    text = checkpoint_text(path, words)

    def no_constants(name: str) -> float:
        raise ValueError(f"{name} is not allowed")

    try:
        data = json.loads(text, parse_constant=no_constants)
    except ValueError as exc:
        raise InputError(f"checkpoint: '{path}' is not a valid checkpoint ({exc}); remove "
                         f"it or run without {words.given('resume')}") from None
    if not isinstance(data, dict):
        raise InputError(f"checkpoint: '{path}' is not a valid checkpoint (not a JSON "
                         f"object); remove it or run without {words.given('resume')}")
    return data


def checkpoint_kind(path: str | Path) -> str | None:
    """``"gradient"`` for a gradient checkpoint, ``"ga"`` for another JSON object (the
    GA's), None when there is no readable checkpoint."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if not isinstance(data, dict):
        return None
    return "gradient" if data.get("kind") == "gradient" else "ga"


def describe_checkpoint(path: str | Path, digest: str, design: Design, optimizer: str,
                        seed: int, words: Words = CLI) -> str:
    """One line on where a resumed gradient or hybrid run continues. It checks the file
    as the run will (the starts, the first stage's bounds), so that a run it lets through
    does not fail on its checkpoint; ``words`` name ``out`` and ``resume`` in its
    messages."""
    path = Path(path)
    space = design.space
    if optimizer == "hybrid" and checkpoint_kind(path) == "ga":
        columns = space.scalar_columns
        state = read_checkpoint(path, stage_digest(digest, "first"),
                                design.spec.ga.population, columns.size,
                                (space.lower[columns], space.upper[columns]), words)
        ga = design.spec.ga
        ended = state.generation >= ga.generations or state.costs[0] < ga.tolerance
        return (f"resuming from {path}: the first stage's generation {state.generation} of "
                f"{ga.generations} done (best Pi {state.costs[0]:.3e}); "
                + ("its GA had ended: continuing with the gradient" if ended
                   else f"continuing with generation {state.generation + 1}"))
    if optimizer == "gradient":
        starts = planned_starts(space, design.scenario, design.spec.gradient.starts, seed)
    else:
        first = read_gradient_checkpoint(path, digest, space.size, words=words).first_stage
        if first is None:  # the hybrid writes it before its gradient's first checkpoint
            raise InputError(f"checkpoint: '{path}' holds no first stage, which a hybrid "
                             f"run's does; remove it or run without {words.given('resume')}")
        starts = hybrid_starts(design, first)
    state = read_gradient_checkpoint(path, digest, space.size, starts, words)
    best = min((s.cost_after for s in state.done), default=np.inf)
    count = state.starts.shape[0]
    then = (f"continuing with start {len(state.done) + 1}" if len(state.done) < count
            else "every start had ended: the results are written again")
    return (f"resuming from {path}: {len(state.done)} of {count} gradient starts done "
            f"({state.evaluations} evaluations, best Pi {best:.3e}); {then}")


# ---- the hybrid -------------------------------------------------------------------------------
class Subspace(Problem):
    """The problem restricted to some columns, the others held at ``fixed`` values."""

    def __init__(self, problem: Problem, columns: np.ndarray, fixed: np.ndarray) -> None:
        self.problem = problem
        self.columns = np.asarray(columns, dtype=np.int64)
        self.fixed = np.asarray(fixed, dtype=float)
        full = problem.space
        self.space = DesignSpace(tuple(full.names[i] for i in self.columns),
                                 full.lower[self.columns], full.upper[self.columns])
        self.target, self.denominator = problem.target, problem.denominator
        self.design = problem.design
        self.last_pruned = np.zeros(0, dtype=bool)

    def lift(self, designs: np.ndarray) -> np.ndarray:
        """Designs of the subspace (n, k) as designs of the whole space (n, d)."""
        designs = np.atleast_2d(designs)
        out = np.tile(self.fixed, (designs.shape[0], 1))
        out[:, self.columns] = designs
        return out

    @property
    def evaluations(self) -> int:
        return self.problem.evaluations

    @evaluations.setter
    def evaluations(self, value: int) -> None:
        self.problem.evaluations = value

    def evaluate(self, designs: np.ndarray, bound: float | None = None) -> np.ndarray:
        costs = self.problem.evaluate(self.lift(designs), bound=bound)
        self.last_pruned = self.problem.last_pruned
        return costs

    def landing(self, design: np.ndarray) -> np.ndarray:
        return self.problem.landing(self.lift(design)[0])

    def residuals(self, design: np.ndarray) -> np.ndarray:
        return self.problem.residuals(self.lift(design)[0])


def run_first_stage(problem: Problem, design: Design, seed: int,
                    checkpoint: str | Path | None, resume: bool, digest: str,
                    on_generation: Callable[[Any], None] | None = None) -> dict[str, Any]:
    """The hybrid's first stage: the GA or CMA-ES on the scalar parameters, every table at
    its start. Returns its population (lifted to all parameters), costs, GA history and
    evaluations."""
    from robotprint.design.baselines import run_cma
    space = design.space
    base = first_start(space, design.scenario)
    columns = space.scalar_columns
    if columns.size == 0:
        cost = float(problem.evaluate(base[None])[0])
        return {"population": base[None].tolist(), "costs": [cost], "history": {},
                "method": "none (no scalar parameters)", "evaluations": 1}
    sub = Subspace(problem, columns, base)
    settings = design.spec.ga
    if design.spec.hybrid.first == "ga":
        found = run_ga(sub, settings, seed, checkpoint=checkpoint, resume=resume,
                       digest=stage_digest(digest, "first"), on_generation=on_generation)
        population, costs = found.exact_strings()  # a lower bound starts nothing
        return {"population": sub.lift(population).tolist(), "costs": costs.tolist(),
                "history": {k: v.tolist() for k, v in found.history.items()},
                "method": "ga", "evaluations": int(found.evaluations)}
    found = run_cma(sub, seed, tolerance=settings.tolerance,
                    max_evaluations=settings.population * settings.generations)
    return {"population": sub.lift(found.design[None]).tolist(), "costs": [found.cost],
            "history": {}, "method": "cma", "evaluations": int(found.evaluations)}


def hybrid_starts(design: Design, first: dict[str, Any]) -> np.ndarray:
    """(k, d): the gradient's starts after the first stage, its best distinct designs (at
    most ``gradient.starts``)."""
    from robotprint.design.refine import distinct

    population = np.array(first["population"], dtype=float)
    costs = np.array([np.inf if c is None else c for c in first["costs"]], dtype=float)
    return population[distinct(population, costs, design.spec.gradient.starts,
                               design.space.width)]


def run_hybrid(problem: Problem, design: Design, seed: int,
               checkpoint: str | Path | None = None, resume: bool = False, digest: str = "",
               on_generation: Callable[[Any], None] | None = None,
               on_evaluation: Callable[[int, float], None] | None = None) -> GradientResult:
    """The first stage (:func:`run_first_stage`), then the gradient on every parameter from
    its best distinct designs (at most ``gradient.starts``)."""

    first = None
    kind = checkpoint_kind(checkpoint) if (resume and checkpoint is not None) else None
    if kind == "gradient":
        first = read_gradient_checkpoint(checkpoint, digest, design.space.size).first_stage
    if first is None:
        first = run_first_stage(problem, design, seed, checkpoint, resume and kind == "ga",
                                digest, on_generation)
    return run_gradient(problem, design, seed, starts=hybrid_starts(design, first),
                        checkpoint=checkpoint, resume=resume and kind == "gradient",
                        digest=digest, first_stage=first, on_evaluation=on_evaluation)
