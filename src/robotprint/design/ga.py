"""The course module's genetic algorithm (after Zohdi), checkpointed.

1. S random strings, uniform in the search box.
2. Evaluate; rank by cost.
3. Keep the top P parents; they are not evaluated again (so the best cost never rises).
4. Mate adjacent pairs (1, 2), (3, 4), ...: each pair makes two children,
   ``Phi p_i + (1 - Phi) p_{i+1}`` and ``Phi' p_{i+1} + (1 - Phi') p_i``, with a fresh
   Phi per component (uniform in ``ga.mating_range``; beyond [0, 1] it mutates;
   children are then clipped to the original bounds).
5. Fill the population with S - P - C fresh random strings from the current box.
   With ``ga.prune`` a string is dropped as soon as its partial cost exceeds the worst
   parent's (it cannot become a parent), which leaves every choice of the GA unchanged.
6. Repeat until the best cost is below TOL or G generations have been evaluated.
Option: every ``restart_every`` generations, rescale the box around the best string
(half-width times ``restart_shrink``, clipped to the original bounds).

All randomness comes from one ``numpy.random.Generator`` seeded by the user: the same seed
gives the same result. After each generation the state (population, costs, RNG state,
box, history, a hash of the design and target) is written atomically to a JSON
checkpoint; :func:`run_ga` with ``resume=True`` continues from it and ends exactly as an
uninterrupted run would.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robotprint import atomic
from robotprint.design.problem import Problem
from robotprint.errors import InputError
from robotprint.outdir import CLI, MANIFEST, Words

HISTORY_COLUMNS = ("generation", "best", "mean_parents", "mean_population", "evaluations",
                   "pruned", "wall_time")


@dataclass
class GAState:
    """Everything a generation hands to the next (and to a checkpoint)."""

    generation: int
    population: np.ndarray  # (S, d), ranked
    costs: np.ndarray  # (S,), ascending
    lower: np.ndarray  # current search box
    upper: np.ndarray
    rng_state: dict[str, Any]
    evaluations: int
    history: dict[str, list[float]] = field(default_factory=dict)
    best_of_generation: list[list[float]] = field(default_factory=list)
    #: (S,) whether each cost is exact (False: a string dropped early, its cost a lower
    #: bound); None where not known (a checkpoint written before it was kept)
    exact: np.ndarray | None = None

    def to_json(self, digest: str) -> str:
        """The state as JSON text; an infinite cost (a design that cannot be scored) is
        written as null, so the text is valid JSON (no NaN or Infinity)."""
        costs = [float(c) if np.isfinite(c) else None for c in self.costs]
        return json.dumps({
            "digest": digest, "generation": self.generation,
            "population": self.population.tolist(), "costs": costs,
            "lower": self.lower.tolist(), "upper": self.upper.tolist(),
            "rng_state": self.rng_state, "evaluations": self.evaluations,
            "history": _json_safe(self.history),
            "best_of_generation": _json_safe(self.best_of_generation),
            "exact": None if self.exact is None else [bool(e) for e in self.exact],
        }, allow_nan=False)

    @classmethod
    def from_json(cls, text: str, digest: str, size: int | None = None,
                  dims: int | None = None, where: str = "checkpoint",
                  bounds: tuple[np.ndarray, np.ndarray] | None = None,
                  words: Words = CLI) -> GAState:
        """Read and check a checkpoint's text.

        Parameters
        ----------
        text : str
        digest : str
            Must equal the checkpoint's (same design, target, seed, optimizer).
        size, dims : int, optional
            The population size S and the number of parameters d it must have.
        where : str
            How to name the checkpoint in messages (its path).
        bounds : (lower (d,), upper (d,)), optional
            The design's bounds: every string and the search box must lie within them.
        words : Words, optional
            How messages name ``resume`` (the command line's flag, or the Python argument).

        Raises
        ------
        InputError
            Broken or truncated JSON, NaN or infinities, missing or inconsistent
            fields, another design's checkpoint.
        """
        def refuse(what: str) -> InputError:
            return InputError(f"checkpoint: {where} {what}; remove it or run without "
                              f"{words.given('resume')}")

        def no_constants(name: str) -> float:
            raise ValueError(f"{name} is not allowed")

        try:
            data = json.loads(text, parse_constant=no_constants)
        except ValueError as exc:
            raise refuse(f"is not a valid checkpoint ({exc})") from None
        if not isinstance(data, dict):
            raise refuse("is not a valid checkpoint (not a JSON object)")
        if data.get("digest") != digest:
            raise refuse("was made for another design, target or seed")
        try:
            state = cls._checked(data, size, dims, bounds)
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise refuse(f"is inconsistent ({exc})") from None
        return state

    @classmethod
    def _checked(cls, data: dict[str, Any], size: int | None, dims: int | None,
                 bounds: tuple[np.ndarray, np.ndarray] | None = None) -> GAState:
        generation, evaluations = data["generation"], data["evaluations"]
        if not (_is_int(generation) and generation >= 1):
            raise ValueError("generation must be a whole number >= 1")
        population = np.array(data["population"], dtype=float)
        raw_costs = data["costs"]
        if not isinstance(raw_costs, list):
            raise ValueError("costs must be a list")
        costs = np.array([np.inf if c is None else c for c in raw_costs], dtype=float)
        lower, upper = np.array(data["lower"], dtype=float), np.array(data["upper"], dtype=float)
        if population.ndim != 2 or costs.shape != (population.shape[0],):
            raise ValueError("population and costs do not match")
        if size is not None and population.shape[0] != size:
            raise ValueError(f"it holds {population.shape[0]} strings, the GA has {size}")
        if dims is not None and (population.shape[1] != dims or lower.shape != (dims,)
                                 or upper.shape != (dims,)):
            raise ValueError(f"its designs do not have the design's {dims} parameters")
        if not (np.isfinite(population).all() and np.isfinite(lower).all()
                and np.isfinite(upper).all()) or np.isnan(costs).any():
            raise ValueError("it holds non-finite numbers")
        if np.any(np.diff(costs) < 0) or np.any(lower > upper):
            raise ValueError("its costs are not ranked or its box is inverted")
        if np.any(costs < 0):
            raise ValueError("it holds negative costs (Pi >= 0)")
        if bounds is not None:
            low, high = (np.asarray(b, dtype=float) for b in bounds)
            slack = 1e-12 * np.maximum(high - low, np.abs(high) + np.abs(low))
            if np.any(population < low - slack) or np.any(population > high + slack):
                raise ValueError("it holds designs outside the design's bounds")
            if np.any(lower < low - slack) or np.any(upper > high + slack):
                raise ValueError("its search box is outside the design's bounds")
        if not (_is_int(evaluations) and evaluations >= population.shape[0]):
            raise ValueError("evaluations must be a whole number >= the population")
        history = data["history"]
        if not isinstance(history, dict) or set(history) != set(HISTORY_COLUMNS):
            raise ValueError("history must have the columns " + ", ".join(HISTORY_COLUMNS))
        for column, values in history.items():
            if not isinstance(values, list) or len(values) != generation:
                raise ValueError(f"history.{column} must have one entry per generation")
            if not all(v is None or (isinstance(v, int | float) and not isinstance(v, bool))
                       for v in values):
                raise ValueError(f"history.{column} must hold numbers")
        history = {c: [np.inf if v is None else v for v in history[c]] for c in HISTORY_COLUMNS}
        best = data["best_of_generation"]
        if not isinstance(best, list) or len(best) != generation or not all(
                isinstance(row, list) for row in best):
            raise ValueError("best_of_generation must have one entry per generation")
        best = [[np.inf if v is None else float(v) for v in row] for row in best]
        rng_state = data["rng_state"]
        try:
            np.random.default_rng(0).bit_generator.state = rng_state
        except (TypeError, ValueError, KeyError) as exc:
            raise ValueError(f"rng_state is not a PCG64 state ({exc})") from None
        exact = data.get("exact")  # absent from checkpoints written before it was kept
        if exact is not None:
            if not (isinstance(exact, list) and len(exact) == population.shape[0]
                    and all(isinstance(e, bool) for e in exact)):
                raise ValueError("exact must be a list of true or false, one per string")
            exact = np.array(exact, dtype=bool)
        return cls(generation=generation, population=population, costs=costs, lower=lower,
                   upper=upper, rng_state=rng_state, evaluations=evaluations,
                   history=history, best_of_generation=best, exact=exact)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def read_checkpoint(path: str | Path, digest: str, size: int | None = None,
                    dims: int | None = None,
                    bounds: tuple[np.ndarray, np.ndarray] | None = None,
                    words: Words = CLI) -> GAState:
    """Read a GA checkpoint file and check it (see :meth:`GAState.from_json`; ``words``
    name ``out`` and ``resume`` in messages).

    Raises
    ------
    InputError
        Missing, a folder, not UTF-8 text, or anything :meth:`GAState.from_json` refuses.
    """
    path = Path(path)
    return GAState.from_json(checkpoint_text(path, words), digest, size, dims,
                             where=f"'{path}'", bounds=bounds, words=words)


def checkpoint_text(path: Path, words: Words = CLI) -> str:
    """The text of a checkpoint file (of any optimizer); ``words`` name ``out`` and
    ``resume`` in messages.

    Raises
    ------
    InputError
        Missing, a folder, unreadable, or not UTF-8 text.
    """
    if path.is_dir():
        raise InputError(f"checkpoint: '{path}' is a folder, not a checkpoint file; remove "
                         f"it or choose another {words.out}")
    try:
        return path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        folder = path.parent
        again = (f"with {words.given('force')} instead" if (folder / MANIFEST).is_file()
                 else "without it")
        raise InputError(f"checkpoint: '{path}' does not exist, so {words.given('resume')} "
                         f"has nothing to continue; run {again} to start afresh") from None
    except OSError as exc:
        raise InputError(f"checkpoint: cannot read '{path}': {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise InputError(f"checkpoint: '{path}' is not a valid checkpoint (binary data, "
                         f"not JSON text); remove it or run without {words.given('resume')}"
                         ) from None


@dataclass
class GAResult:
    """The outcome of a GA run: the final ranked population and the history.

    ``exact`` (S,) marks the costs that are exact; the others are the lower bounds of
    strings dropped early (``ga.prune``), which cannot rank among the parents. The
    checkpoint keeps it, so a run resumed after its last generation ends as it would
    have; from a checkpoint written before it was kept, only the parents' are known exact.
    """

    population: np.ndarray
    costs: np.ndarray
    history: dict[str, np.ndarray]
    evaluations: int
    generations: int
    top_history: np.ndarray  # (generations, 4): costs of the top four each generation
    exact: np.ndarray

    def exact_strings(self) -> tuple[np.ndarray, np.ndarray]:
        """The ranked strings whose costs are exact, (k, d), and those costs, (k,): the
        designs that may start a refinement or a gradient stage, or be listed."""
        return self.population[self.exact], self.costs[self.exact]


def run_ga(
    problem: Problem,
    settings: Any,
    seed: int,
    checkpoint: str | Path | None = None,
    resume: bool = False,
    digest: str = "",
    on_generation: Callable[[GAState], None] | None = None,
) -> GAResult:
    """Run the module's GA on a problem.

    Parameters
    ----------
    problem : Problem
    settings : robotprint.design.space.GASettings
    seed : int
        Seed of the ``numpy.random.Generator`` (PCG64).
    checkpoint : path, optional
        JSON file written atomically after every generation.
    resume : bool
        Continue from ``checkpoint`` if it exists.
    digest : str
        Identifies design, target and seed; a checkpoint with another digest is refused.
    on_generation : callable, optional
        Called with the state after every generation (progress bars).
    """
    space = problem.space
    size, parents = settings.population, settings.parents
    children = settings.child_count
    rng = np.random.default_rng(seed)
    start = time.perf_counter()
    state = None
    if resume and checkpoint is not None and Path(checkpoint).exists():
        state = read_checkpoint(checkpoint, digest, size, space.size,
                                (space.lower, space.upper))
        rng.bit_generator.state = state.rng_state
        start -= state.history["wall_time"][-1] if state.history.get("wall_time") else 0.0
    if state is None:
        population = space.lower + space.width * rng.random((size, space.size))
        costs = problem.evaluate(population)
        state = _ranked(GAState(1, population, costs, space.lower.copy(), space.upper.copy(),
                                {}, size, {c: [] for c in HISTORY_COLUMNS}, [],
                                np.ones(size, dtype=bool)))
        _record(state, parents, start, rng)
        _save(state, checkpoint, digest)
        if on_generation:
            on_generation(state)
    while state.generation < settings.generations and state.costs[0] >= settings.tolerance:
        population = _breed(state, parents, children, size, settings, rng, space)
        dropped = np.zeros(size - parents, dtype=bool)
        if settings.prune:
            fresh, dropped = _evaluate_pruned(problem, population, state.costs, parents,
                                              children)
        else:
            fresh = problem.evaluate(population[parents:])
        pruned = int(dropped.sum())
        costs = np.concatenate([state.costs[:parents], fresh])
        state = _ranked(GAState(state.generation + 1, population, costs, state.lower,
                                state.upper, {}, state.evaluations + fresh.size, state.history,
                                state.best_of_generation,
                                np.concatenate([np.ones(parents, dtype=bool), ~dropped])))
        if settings.restart_every and state.generation % settings.restart_every == 0:
            half = 0.5 * (state.upper - state.lower) * settings.restart_shrink
            best = state.population[0]
            state.lower = np.maximum(space.lower, best - half)
            state.upper = np.minimum(space.upper, best + half)
        _record(state, parents, start, rng, pruned)
        _save(state, checkpoint, digest)
        if on_generation:
            on_generation(state)
    history = {k: np.asarray(v) for k, v in state.history.items()}
    exact = state.exact
    if exact is None:  # an older checkpoint resumed after its last generation: the
        # parents' costs are exact
        exact = np.arange(size) < parents
    return GAResult(state.population, state.costs, history, state.evaluations,
                    state.generation, np.asarray(state.best_of_generation), exact)


def _evaluate_pruned(problem: Problem, population: np.ndarray, costs: np.ndarray,
                     parents: int, children: int) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate children, then fresh strings, each against the tightest exact bound;
    returns their costs and which were dropped early (their costs lower bounds).

    A string can become a parent only if its cost is below the P-th best cost known so
    far in this generation: first the parents', then the parents' and children's.
    """
    bound = float(costs[parents - 1])
    kids = problem.evaluate(population[parents:parents + children], bound=bound)
    dropped = np.asarray(problem.last_pruned, dtype=bool)
    bound = float(np.sort(np.concatenate([costs[:parents], kids]))[parents - 1])
    fresh = problem.evaluate(population[parents + children:], bound=bound)
    dropped = np.concatenate([dropped, np.asarray(problem.last_pruned, dtype=bool)])
    return np.concatenate([kids, fresh]), dropped


def _ranked(state: GAState) -> GAState:
    order = np.argsort(state.costs, kind="stable")
    state.population, state.costs = state.population[order], state.costs[order]
    if state.exact is not None:
        state.exact = state.exact[order]
    return state


def _record(state: GAState, parents: int, start: float, rng: np.random.Generator,
            pruned: int = 0) -> None:
    h = state.history
    h["generation"].append(state.generation)
    h["best"].append(float(state.costs[0]))
    h["mean_parents"].append(float(np.mean(state.costs[:parents])))
    h["mean_population"].append(float(np.mean(state.costs)))
    h["evaluations"].append(state.evaluations)
    h["pruned"].append(pruned)
    h["wall_time"].append(time.perf_counter() - start)
    state.best_of_generation.append([float(c) for c in state.costs[:4]])
    state.rng_state = rng.bit_generator.state


def _breed(state: GAState, parents: int, children: int, size: int, settings: Any,
           rng: np.random.Generator, space: Any) -> np.ndarray:
    top = state.population[:parents]
    low, high = settings.mating_range
    kids = np.empty((children, space.size))
    for pair in range(children // 2):
        a, b = top[2 * pair], top[2 * pair + 1]
        phi_1 = rng.uniform(low, high, space.size)
        phi_2 = rng.uniform(low, high, space.size)
        kids[2 * pair] = phi_1 * a + (1 - phi_1) * b
        kids[2 * pair + 1] = phi_2 * b + (1 - phi_2) * a
    kids = np.clip(kids, space.lower, space.upper)
    fresh = state.lower + (state.upper - state.lower) * rng.random(
        (size - parents - children, space.size))
    return np.concatenate([top, kids, fresh])


def _save(state: GAState, checkpoint: str | Path | None, digest: str) -> None:
    if checkpoint is not None:
        atomic.write_text(checkpoint, state.to_json(digest))
