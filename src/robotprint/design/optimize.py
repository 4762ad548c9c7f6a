"""Inverse design end to end: GA (or CMA-ES, DE), refinement, files and figures.

``optimize`` writes into its output folder (each file atomically):

- ``best.json``: the best design by parameter name, its cost, the cost before refinement;
- ``top.csv``: the best distinct designs with their costs (Part 2 item 5);
- ``history.csv``: generation, best, mean of parents, mean of population, evaluations,
  wall time (Part 2 item 4);
- ``convergence.png`` and ``pattern.png`` (the best pattern over the target, item 3);
- ``checkpoint.json``: the GA's state after the last generation (for ``--resume``).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from robotprint import atomic
from robotprint.design.ga import HISTORY_COLUMNS, run_ga
from robotprint.design.problem import Problem, make_problem
from robotprint.design.refine import Refinement, distinct, refine
from robotprint.design.space import Design, load_design
from robotprint.errors import InputError


@dataclass
class OptimizeResult:
    """What :func:`optimize` found.

    Attributes
    ----------
    design : dict of str to float
        The best design by parameter name.
    cost : float
        Its cost Pi.
    cost_before_refinement : float
        The best cost the optimizer itself reached.
    top : list of (dict, float)
        The best distinct designs and their costs, best first.
    history : dict of str to array
        Per generation (GA only): see :data:`robotprint.design.ga.HISTORY_COLUMNS`.
    refinements : list of Refinement
    evaluations : int
    problem : Problem
    """

    design: dict[str, float]
    cost: float
    cost_before_refinement: float
    top: list[tuple[dict[str, float], float]]
    history: dict[str, np.ndarray]
    refinements: list[Refinement]
    evaluations: int
    problem: Problem
    top_history: np.ndarray | None = None
    wall_time: float = 0.0
    designs_per_second: float = 0.0


def optimize(
    design: Design | str | Path,
    target: np.ndarray | str | Path,
    seed: int = 0,
    out: str | Path | None = None,
    resume: bool = False,
    optimizer: str = "ga",
    refine_best: bool | None = None,
    progress: bool = False,
    threads: int | None = None,
    ga: dict[str, Any] | None = None,
    executor: str | Any = "threads",
    workers: int | None = None,
    scheduler: str | None = None,
) -> OptimizeResult:
    """Find the designs that print a target pattern.

    Parameters
    ----------
    design : Design, or a design preset name or TOML path
    target : (N, 3) array m, or a target file (.mat with ``ri``, .npz, .csv)
    seed : int
        Seed of the random generator: the same seed gives the same result.
    out : path, optional
        Folder for the files (see the module docstring); nothing is written without it.
    resume : bool
        Continue from ``out/checkpoint.json`` (GA only).
    optimizer : {"ga", "cma", "de"}
    refine_best : bool, optional
        Override ``refine.enabled``.
    progress : bool
        Show a progress bar over generations with the current best.
    threads : int, optional
        Threads for the full model's kernels.
    ga : dict, optional
        Overrides of GA settings (population, parents, generations, tolerance, ...).
    executor : {"serial", "threads", "processes", "dask"} or robotprint.parallel.Executor
        Where batches of designs are evaluated (the result does not depend on it).
    workers : int, optional
        Workers of the executor (default: all local cores).
    scheduler : str, optional
        Address of a running Dask scheduler (``executor="dask"``); a LocalCluster if absent.
    """
    from robotprint.io import load_target

    if not isinstance(design, Design):
        design = load_design(design)
    if ga:
        design = design.with_settings(ga=ga)
    if refine_best is not None:
        design = design.with_settings(refine={"enabled": refine_best})
    count = design.scenario.release_times().size
    points = load_target(target, count) if not isinstance(target, np.ndarray) else target
    if points.shape != (count, 3):
        raise InputError(f"target: has {points.shape[0]} droplets, the design releases {count}")
    if optimizer not in ("ga", "cma", "de"):
        raise InputError(f"--optimizer: '{optimizer}' is not ga | cma | de")
    from robotprint.parallel import Executor, make_executor

    own_executor = not isinstance(executor, Executor)
    pool = make_executor(executor, workers, scheduler) if own_executor else executor
    try:
        return _optimize(design, points, seed, out, resume, optimizer, progress, threads, pool)
    finally:
        if own_executor:
            pool.close()


def _optimize(design: Design, points: np.ndarray, seed: int, out: str | Path | None,
              resume: bool, optimizer: str, progress: bool, threads: int | None,
              pool: Any) -> OptimizeResult:
    import time

    from robotprint.parallel import Distributed

    start = time.perf_counter()
    problem = Distributed(make_problem(design, points, threads=threads), pool)
    settings = design.spec.ga
    digest = hashlib.sha256(
        (design.digest() + hashlib.sha256(points.tobytes()).hexdigest() + f"{seed}"
         + optimizer).encode()).hexdigest()
    folder = Path(out) if out is not None else None
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
    history: dict[str, np.ndarray] = {}
    top_history = None
    if optimizer == "ga":
        total = settings.population + (settings.generations - 1) * (
            settings.population - settings.parents)
        bar = _progress(total, progress)
        result = run_ga(problem, settings, seed,
                        checkpoint=folder / "checkpoint.json" if folder else None,
                        resume=resume, digest=digest, on_generation=bar)
        if hasattr(bar, "close"):
            bar.close()
        population, costs = result.population, result.costs
        history, top_history = result.history, result.top_history
        problem.evaluations = result.evaluations  # includes those before a resume
    else:
        from robotprint.design.baselines import run_cma, run_de

        runner = run_cma if optimizer == "cma" else run_de
        found = runner(problem, seed, tolerance=settings.tolerance,
                       max_evaluations=settings.population * settings.generations)
        population, costs = found.design[None], np.array([found.cost])
    cost_ga = float(costs[0])
    refinements: list[Refinement] = []
    candidates, candidate_costs = population, costs
    if design.spec.refine.enabled:
        settings_r = design.spec.refine
        picks = distinct(population, costs, settings_r.starts, design.space.width)
        if settings_r.method == "cma":
            from robotprint.design.refine import polish

            refinements = []
            for i in picks:
                record = polish(problem, population[i], settings_r.max_evaluations,
                                settings_r.sigma, seed)
                for k in range(1, settings_r.rounds):
                    again = polish(problem, record.design, settings_r.max_evaluations,
                                   settings_r.sigma / 2**k, seed + k)
                    record = Refinement(record.start, again.design, record.cost_before,
                                        again.cost_after,
                                        record.evaluations + again.evaluations)
                refinements.append(record)
        else:
            refinements = refine(problem, population[picks], settings_r.max_evaluations,
                                 settings_r.diff_step)
        candidates = np.concatenate([population, [r.design for r in refinements]])
        candidate_costs = np.concatenate([costs, [r.cost_after for r in refinements]])
    order = distinct(candidates, candidate_costs, 10, design.space.width, separation=1e-9)
    top = [(design.space.as_dict(candidates[i]), float(candidate_costs[i])) for i in order]
    wall = time.perf_counter() - start
    outcome = OptimizeResult(design=top[0][0], cost=top[0][1], cost_before_refinement=cost_ga,
                             top=top, history=history, refinements=refinements,
                             evaluations=problem.evaluations, problem=problem.problem,
                             top_history=top_history, wall_time=wall,
                             designs_per_second=problem.evaluations / wall if wall > 0 else 0.0)
    if folder is not None:
        write_outputs(outcome, design, seed, optimizer, folder)
    return outcome


def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    bar = tqdm(total=total, desc="evaluations", unit="design")

    def update(state) -> None:
        bar.n = state.evaluations
        bar.set_postfix(generation=state.generation, best=f"{state.costs[0]:.3e}")
        bar.refresh()

    update.close = bar.close  # type: ignore[attr-defined]
    return update


def write_outputs(result: OptimizeResult, design: Design, seed: int, optimizer: str,
                  folder: Path) -> None:
    """Write best.json, top.csv, history.csv and the figures into ``folder``."""
    from robotprint import plots

    best = {
        "design": result.design,
        "cost": result.cost,
        "cost_before_refinement": result.cost_before_refinement,
        "refined": bool(result.refinements),
        "optimizer": optimizer,
        "model": design.spec.objective.model,
        "scheme": design.scenario.numerics.scheme,
        "seed": seed,
        "generations": int(result.history["generation"][-1]) if result.history else None,
        "evaluations": result.evaluations,
    }
    atomic.write_text(folder / "best.json", json.dumps(best, indent=2) + "\n")
    names = design.space.names
    lines = [",".join(["rank", *names, "cost"])]
    for rank, (values, value) in enumerate(result.top, start=1):
        lines.append(",".join([str(rank), *(repr(values[n]) for n in names), repr(value)]))
    atomic.write_text(folder / "top.csv", "\n".join(lines) + "\n")
    if result.history:
        rows = [",".join(HISTORY_COLUMNS)]
        for i in range(len(result.history["generation"])):
            rows.append(",".join(repr(float(result.history[c][i])) if c not in (
                "generation", "evaluations", "pruned") else str(int(result.history[c][i]))
                for c in HISTORY_COLUMNS))
        atomic.write_text(folder / "history.csv", "\n".join(rows) + "\n")
        plots.save(plots.convergence(result.history, title=f"{design.spec.name}: GA "
                                     f"convergence (S = {design.spec.ga.population}, P = "
                                     f"{design.spec.ga.parents})"), folder / "convergence.png")
    best_x = np.array([result.design[n] for n in names])
    plots.save(plots.pattern_over_target(
        result.problem.landing(best_x), result.problem.target, design.scenario,
        title=f"{design.spec.name}: best design (Pi = {result.cost:.3g}) over the target"),
        folder / "pattern.png")
