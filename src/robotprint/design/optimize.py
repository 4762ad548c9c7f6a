"""Inverse design end to end: GA (or CMA-ES, DE), refinement, files and figures.

``optimize`` keeps its output folder as the command line does (:mod:`robotprint.outdir`:
a manifest of the run's files, a lock while it writes; a folder holding an earlier run
is refused unless ``force=True`` or, for the same run, ``resume=True``) and writes into
it (each file atomically):

- ``best.json``: the best design by parameter name, its cost, the cost before refinement,
  the model (and, for the full model, the scheme) and any warnings (a best design on a
  bound of its search box, a target made by another model or off the bed's plane,
  droplets of the best design that did not land);
- ``top.csv``: the best distinct designs with their costs;
- ``history.csv``: generation, best, mean of parents, mean of population, evaluations,
  pruned (strings dropped early), wall time;
- ``convergence.png`` and ``pattern.png`` (the best pattern over the target);
- ``charges.png``: the best design's charge map, for a design with a table of the bed;
- ``checkpoint.json``: the GA's state after the last generation, or the gradient
  optimizer's after the last start (for ``--resume``);
- ``first-stage.csv``: the hybrid's first stage, when it is the GA (its history).

A relaxed on/off mask is rounded at the end (on where it is at least 1/2) and the rounded
design is evaluated again: it is the result, its relaxed cost is kept beside it.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from robotprint import atomic, plots
from robotprint.design.baselines import run_cma, run_de
from robotprint.design.ga import HISTORY_COLUMNS, GAState, read_checkpoint, run_ga
from robotprint.design.problem import FullModelProblem, Problem, make_problem
from robotprint.design.refine import Refinement, distinct, refine
from robotprint.design.space import Design, load_design
from robotprint.errors import InputError, check_whole_number
from robotprint.integrate.status import FAILED, FAILED_CAUSES, LANDED, NAMES
from robotprint.io import checked_target, json_safe, load_target, read_target_meta
from robotprint.outdir import API, CLI, OutputFolder, Words
from robotprint.parallel import Distributed, Executor, make_executor
from robotprint.progress import Progress

#: Every optimizer ``optimize`` runs.
OPTIMIZERS = ("ga", "cma", "de", "gradient", "hybrid")

#: The files ``optimize`` writes into its folder (a folder of only these, without a
#: manifest, can be resumed as an earlier version's run: see
#: :class:`robotprint.outdir.OutputFolder`).
OUTPUTS = ("best.json", "top.csv", "history.csv", "first-stage.csv", "convergence.png",
           "pattern.png", "charges.png", "checkpoint.json")

#: The optimizers that write a checkpoint, and so can be resumed.
RESUMABLE = ("ga", "gradient", "hybrid")
NOT_RESUMABLE = "only the GA, the gradient optimizer and the hybrid write a checkpoint"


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
        Designs evaluated, each evaluation of the cost with its gradient counted once
        (with a resumed run's, those before it).
    problem : Problem
    top_history : ndarray or None
        The GA's top four costs per generation.
    wall_time : float, s
        This call's time.
    designs_per_second : float
        The designs this call evaluated (not a resumed run's earlier ones) per second of
        ``wall_time``.
    resumed_evaluations : int
        Of ``evaluations``, those a resumed run had done before this call (0 otherwise).
    gradient : robotprint.design.gradient.GradientResult or None
        The gradient optimizer's starts and history (``gradient`` and ``hybrid``).
    cost_relaxed : float or None
        With a relaxed mask: Pi of the best design before its mask was rounded
        (``cost`` is the rounded design's).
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
    resumed_evaluations: int = 0
    warnings: list[str] = field(default_factory=list)
    gradient: Any = None
    cost_relaxed: float | None = None
    trace: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def progress(self) -> dict[str, np.ndarray]:
        """The best Pi so far against evaluations and wall time (s), for any optimizer:
        ``{"evaluations", "wall_time", "best"}`` (for the hybrid, its second stage)."""
        if self.gradient is not None:
            h = self.gradient.history
            return {"evaluations": h["evaluation"], "wall_time": h["wall_time"],
                    "best": h["best"]}
        if self.history:
            return {k: self.history[k] for k in ("evaluations", "wall_time", "best")}
        return self.trace


def optimize(
    design: Design | str | Path,
    target: np.ndarray | str | Path,
    seed: int = 0,
    out: str | Path | OutputFolder | None = None,
    resume: bool = False,
    optimizer: str = "ga",
    refine_best: bool | None = None,
    progress: bool = False,
    threads: int | None = None,
    ga: dict[str, Any] | None = None,
    executor: str | Any = "threads",
    workers: int | None = None,
    scheduler: str | None = None,
    target_meta: dict[str, Any] | None = None,
    force: bool = False,
) -> OptimizeResult:
    """Find the designs that print a target pattern.

    Parameters
    ----------
    design : Design, or a design preset name or TOML path
    target : (N, 3) array m, or a target file (.mat with ``ri``, .npz, .csv)
    seed : int
        Seed of the random generator: the same seed gives the same result.
    out : path or OutputFolder, optional
        Folder for the files (see the module docstring); nothing is written without it.
        A new or empty folder is taken; one holding an earlier run's files (its
        ``manifest.json`` lists them) only with ``force`` or ``resume``; one another run
        is writing into, or a non-empty one without a manifest (but for ``resume``, see
        below), never. An
        :class:`~robotprint.outdir.OutputFolder` is one the caller already holds (the
        command line's): it is written into as it is.
    resume : bool
        Continue the same run (design, target, seed and optimizer) from
        ``out/checkpoint.json`` (GA, gradient and hybrid), also one that an earlier
        version wrote without a manifest (a folder of only :data:`OUTPUTS`).
    optimizer : {"ga", "cma", "de", "gradient", "hybrid"}
        ``gradient``: bounded quasi-Newton with exact gradients from several starts;
        ``hybrid``: the GA or CMA-ES on the scalar parameters, then the gradient on all
        (:mod:`robotprint.design.gradient`).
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
    target_meta : dict, optional
        What the target file records about how it was made (read from ``target`` when it
        is a path); a target made by another model than the design's gives a warning.
    force : bool
        Replace the files of the earlier run in ``out`` (only those its manifest lists);
        needs ``out``.

    Returns
    -------
    OptimizeResult
        ``warnings`` lists, one line each, a best design on a bound of its search box
        (unless Pi = 0), a target made by another model or off the bed's plane, and
        droplets of the best design that did not land (also written to ``best.json``).

    Raises
    ------
    InputError
        Bad input, found before anything is written: the design, the target, the
        optimizer, an ``out`` that may not be written into (see ``out``), a ``resume``
        without ``out``, of an optimizer that keeps no checkpoint, or whose checkpoint is
        missing or of another run; for the gradient optimizer and the hybrid, a design
        whose derivatives cannot be computed
        (:func:`robotprint.design.sensitivity.check_derivatives`).
    """
    check_whole_number("seed", seed, 0)
    check_whole_number("threads", threads, 1, optional=True)
    check_whole_number("workers", workers, 1, optional=True)
    if not isinstance(design, Design):
        design = load_design(design)
    if ga:
        design = design.with_settings(ga=ga)
    if refine_best is not None:
        design = design.with_settings(refine={"enabled": refine_best})
    count = design.scenario.release_times().size
    if isinstance(target, str | os.PathLike):
        target_meta = read_target_meta(target) if target_meta is None else target_meta
        points = load_target(target, count)
    elif isinstance(target, np.ndarray):
        points = checked_target(target, count)
    else:
        raise InputError(f"target: give an (N, 3) array of points (m) or a target file, got "
                         f"{type(target).__name__}")
    if optimizer not in OPTIMIZERS:
        raise InputError(f"optimizer: '{optimizer}' is not {' | '.join(OPTIMIZERS)}")
    if resume and out is None:
        raise InputError("resume: give out, the folder of the run to continue")
    if force and out is None:
        raise InputError("force: give out, the folder whose earlier run to replace")
    if resume and optimizer not in RESUMABLE:
        raise InputError(f"resume: {NOT_RESUMABLE} (optimizer '{optimizer}' keeps none)")
    if optimizer in ("gradient", "hybrid"):  # the hybrid's, before its first stage
        from robotprint.design.sensitivity import check_derivatives

        check_derivatives(design)
    check_cma_dimensions(design, optimizer)
    if isinstance(out, OutputFolder) and not out.locked:
        raise ValueError("out: an OutputFolder must be held by its caller (acquire() it)")
    folder = out if isinstance(out, OutputFolder) else None
    if out is not None and folder is None:
        identity = run_identity(design, points, seed, optimizer)
        folder = OutputFolder(Path(out), force=force, resume=resume, identity=identity,
                              command=f"robotprint.optimize({design.spec.name!r}, seed={seed}, "
                              f"optimizer={optimizer!r}) from Python", words=API,
                              adopt=OUTPUTS, outputs=OUTPUTS)
        folder.check()
        if resume:  # before the folder is taken: a missing or foreign checkpoint is refused
            resume_point(folder.path / "checkpoint.json", identity, design, optimizer, seed,
                         API)
    own_executor = not isinstance(executor, Executor)
    words = out.words if isinstance(out, OutputFolder) else API
    pool = make_executor(executor, workers, scheduler, words) if own_executor else executor

    def run() -> OptimizeResult:
        return _optimize(design, points, seed, None if folder is None else folder.path,
                         resume, optimizer, progress, threads, pool, target_meta or {})

    try:  # a folder of its own is held meanwhile; none, or the caller's, is not
        return run() if folder is None or folder is out else _held(folder, run)
    finally:
        if own_executor:
            pool.close()


def check_cma_dimensions(design: Design, optimizer: str, flag: str = "optimizer") -> None:
    """Refuse CMA-ES where it would search one dimension, which pycma does not support
    (its step-size bounds fail on it); before a run, so nothing is written.

    Parameters
    ----------
    design : Design
    optimizer : str
        One of :data:`OPTIMIZERS`.
    flag : str
        How the optimizer is named in the message: ``"optimizer"`` or ``"--optimizer"``.

    Raises
    ------
    InputError
        ``optimizer = "cma"``, a hybrid whose first stage is CMA-ES on one scalar
        parameter, or a CMA-ES refinement (``refine.method = "cma"``) of one parameter.
    """
    spec, size = design.spec, design.space.size
    why = "needs at least two design parameters (pycma does not support a search in 1-D)"
    if optimizer == "cma" and size == 1:
        raise InputError(f"{flag}: 'cma' {why}; this design has one: use ga or de")
    if optimizer == "hybrid" and spec.hybrid.first == "cma" \
            and design.space.scalar_columns.size == 1:
        raise InputError(f"hybrid.first: 'cma' {why}; this design has one scalar parameter: "
                         "use 'ga'")
    refined = spec.refine.enabled and optimizer in ("ga", "cma", "de")
    if refined and spec.refine.method == "cma" and size == 1:
        raise InputError(f"refine.method: 'cma' {why}; this design has one: use "
                         "'least_squares'")


def resume_point(checkpoint: Path, identity: str, design: Design, optimizer: str,
                 seed: int, words: Words = CLI) -> GAState | str:
    """Check the checkpoint a run resumes from: the GA's state, or for the gradient and
    the hybrid one line on where they continue. ``words`` name ``out`` and ``resume`` in
    its messages (the command line's flags or the Python arguments).

    Raises
    ------
    InputError
        Missing, unreadable, or of another run (design, target, seed or optimizer).
    """
    if optimizer == "ga":
        ga = design.spec.ga
        return read_checkpoint(checkpoint, identity, ga.population, design.space.size,
                               (design.space.lower, design.space.upper), words)
    from robotprint.design.gradient import describe_checkpoint

    return describe_checkpoint(checkpoint, identity, design, optimizer, seed, words)


def _held(folder: OutputFolder, task: Callable[[], OptimizeResult]) -> OptimizeResult:
    """Run ``task()`` holding ``folder``: its manifest ends ``complete``, ``interrupted``
    (Ctrl-C: the checkpoint lets it resume) or ``failed``; a run stopped by bad input
    before writing anything leaves no folder it made."""
    folder.acquire()
    try:
        value = task()
    except InputError:
        folder.abandon()
        raise
    except KeyboardInterrupt:
        folder.finish("interrupted")
        raise
    except BaseException:
        folder.finish("failed")
        raise
    folder.finish("complete")
    return value


#: Marks the runs whose gradient stage is least squares on the project's own solver (since
#: 2026-12-21; SciPy's before): a checkpoint of such a run made before is another run's.
LEAST_SQUARES_SOLVER = "bounded-levenberg-marquardt"


def run_identity(design: Design, points: np.ndarray, seed: int, optimizer: str) -> str:
    """A hash of what makes two runs the same run: the resolved design, the target, the
    seed and the optimizer (a checkpoint or an output folder of another is refused). A GA
    run leaves out its stopping rule, so that it can be resumed with more generations;
    the others keep it (a hybrid's first stage is not extended on resume). A gradient
    stage by least squares adds its solver (:data:`LEAST_SQUARES_SOLVER`)."""
    points = np.ascontiguousarray(points, dtype=float)
    solver = (LEAST_SQUARES_SOLVER if optimizer in ("gradient", "hybrid")
              and design.spec.gradient.method == "least_squares" else "")
    return hashlib.sha256(
        (design.digest(stopping=optimizer != "ga")
         + hashlib.sha256(points.tobytes()).hexdigest() + f"{seed}"
         + optimizer + solver).encode()).hexdigest()


def design_warnings(design: Design, best: dict[str, float],
                    target_meta: dict[str, Any] | None = None,
                    cost: float | None = None,
                    target: np.ndarray | None = None) -> list[str]:
    """One line per reason to doubt a result.

    - The best design sits on a bound of its search box (within 1e-6 of the box's
      width): the optimum may lie outside, so the box should be widened. Not said when
      its ``cost`` (Pi) is 0: nothing outside the box can print the target better.
    - The target records that another model made it (``target_meta["model"]``, as
      :func:`robotprint.io.save_target` stores it) or another scheme: then Pi cannot
      reach 0 even at the design that made it.
    - The ``target`` points (N, 3) m lie off the bed's plane y = 0, their median height
      above a tenth of their median distance from the y axis (a stack of deposits is
      far flatter): a target written with z up, which no landing points can match.
    """
    out = []
    if target is not None:
        height = float(np.median(np.abs(target[:, 1])))
        spread = float(np.median(np.hypot(target[:, 0], target[:, 2])))
        if height > 0.1 * spread:
            out.append(f"the target's points lie off the bed's plane y = 0 (median |y| = "
                       f"{height:.3g} m, median distance from the y axis {spread:.3g} m): "
                       "droplets land on the bed, the x-z plane with y up, so Pi cannot "
                       "reach 0; if the target was written with z up, swap its y and z")
    space = design.space
    on_bound = []
    inside = set(np.arange(space.size)) - set(space.scalar_columns.tolist())
    for column, (name, low, high) in enumerate(zip(space.names, space.lower, space.upper,
                                                   strict=True)):
        if column in inside:
            continue  # a table's bounds are the pixels' limits, often reached
        value = best[name]
        tol = 1e-6 * (high - low)
        if value <= low + tol or value >= high - tol:
            side = "lower" if value <= low + tol else "upper"
            on_bound.append(f"{name} = {value:.6g} on its {side} bound of [{low:g}, {high:g}]")
    if on_bound and cost != 0.0:
        out.append("the best design sits on the bound of its search box (" +
                   "; ".join(on_bound) + "): the optimum may lie outside, widen the bounds")
    meta = target_meta or {}
    made_by = meta.get("model")
    model = design.spec.objective.model
    if isinstance(made_by, str) and made_by != model:
        out.append(f"the target was made by the {made_by} model and this design scores the "
                   f"{model} model, so Pi cannot reach 0; make the target with the {model} "
                   f"model (robotprint target ... --model {model})")
    elif model == "full" and isinstance(meta.get("scenario"), dict):
        scheme = meta["scenario"].get("numerics", {}).get("scheme")
        if isinstance(scheme, str) and scheme != design.scenario.numerics.scheme:
            out.append(f"the target was made with the {scheme} scheme and this design uses "
                       f"{design.scenario.numerics.scheme}, so Pi stops at the schemes' "
                       "difference")
    return out


def best_print_warnings(problem: Any, best: np.ndarray, target: np.ndarray,
                        cost: float) -> list[str]:
    """The warnings on the best design's (d,) print (:func:`scale_warning`,
    :func:`unlanded_warning`, :func:`heat_warning`) for a target (N, 3) m and the
    design's Pi ``cost``.

    The full model runs the design forward once for the first two, as the search did,
    and once with its heat model for the third; the closed form only where
    :func:`scale_warning` needs its landing points.
    """
    full = isinstance(problem, FullModelProblem)
    if not full and not cost > 0.5:
        return []
    run = problem.outcome(best) if full else None
    landing = run.final[:, :3] if full else problem.landing(best)
    lines = [scale_warning(landing, target, cost),
             unlanded_warning(run.status) if full else "",
             heat_warning(problem, best, run.status) if full else ""]
    return [line for line in lines if line]


def heat_warning(problem: FullModelProblem, best: np.ndarray, status: np.ndarray) -> str:
    """One line when droplets of the best design (d,) that the search integrated, (N,)
    ``status`` codes, cannot be integrated with the scenario's heat model on ('' else).

    The search leaves temperatures out, since they do not move the droplets, so a
    droplet whose temperature cannot be followed (drag heating at tens of km/s, a landing
    too hot to cool on the bed) scores as landed, where ``simulate`` fails it.
    """
    from robotprint.forward import simulate  # forward imports the design package

    case = problem.space.apply(problem.design.scenario, np.asarray(best, dtype=float))
    try:
        heated = simulate(case, threads=problem.threads).status
    except Exception as exc:  # a check must not lose the search's result
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return f"the best design could not be run with its heat model on, to check it: {first}"
    lost = int(np.count_nonzero((np.asarray(status) == LANDED) & (heated == FAILED)))
    if lost == 0:
        return ""
    return (f"{lost} of the best design's {heated.size} droplets cannot be integrated with "
            "the heat model on, which the search leaves out (temperatures do not move the "
            "droplets): simulate fails them, their temperatures beyond following (drag "
            "heating, physics.drag_heating, or a landing too hot to cool on the bed)")


def scale_warning(landing: np.ndarray, target: np.ndarray, cost: float) -> str:
    """One line when the target's size is not the printer's, '' otherwise.

    Only where the best design's Pi stays above 0.5: then the target's (N, 3) median
    distance from the y axis is compared with that of the best design's landing points
    (N, 3) m, and a ratio above 10 or below 1/10 is named, a target in other units (mm
    for m) or out of the printer's reach, which no design of the box can print.
    """
    if not cost > 0.5:
        return ""
    landing = np.asarray(landing)
    far = float(np.median(np.hypot(target[:, 0], target[:, 2])))
    near = float(np.median(np.hypot(landing[:, 0], landing[:, 2])))
    if not (np.isfinite(far) and np.isfinite(near)) or near == 0.0 or 0.1 <= far / near <= 10:
        return ""
    return (f"the target lies {far / near:.3g} times as far from the y axis as the best "
            f"design's print (median {far:.3g} m against {near:.3g} m), so Pi = {cost:.3g} "
            "cannot come near 0: is the target in other units (it must be in m), or out of "
            "the printer's reach?")


def unlanded_warning(status: np.ndarray) -> str:
    """One line on the droplets of the full model's best design that did not land, from
    their (N,) status codes ('' if all land; the closed form lands every droplet): Pi
    scores each at its last state, which for a droplet that could not be integrated is
    not a landing point."""
    status = np.asarray(status)
    if (status == LANDED).all():
        return ""
    counts = ", ".join(f"{np.count_nonzero(status == code)} {name}"
                       for code, name in NAMES.items()
                       if code != LANDED and (status == code).any())
    why = f" (integration failed: {FAILED_CAUSES})" if (status == FAILED).any() else ""
    return (f"{np.count_nonzero(status != LANDED)} of the best design's {status.size} "
            f"droplets did not land ({counts}): Pi scores each at its last state{why}")


def _optimize(design: Design, points: np.ndarray, seed: int, out: str | Path | None,
              resume: bool, optimizer: str, progress: bool, threads: int | None,
              pool: Any, target_meta: dict[str, Any]) -> OptimizeResult:
    start = time.perf_counter()
    problem = Distributed(make_problem(design, points, threads=threads), pool)
    settings = design.spec.ga
    digest = run_identity(design, points, seed, optimizer)
    folder = Path(out) if out is not None else None
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
    history: dict[str, np.ndarray] = {}
    top_history = None
    gradient = None
    trace: dict[str, np.ndarray] = {}
    resumed = 0
    if optimizer == "ga":
        total = settings.population + (settings.generations - 1) * (
            settings.population - settings.parents)
        bar = Progress(total, "GA", unit="evaluation", enabled=progress)

        def on_generation(state) -> None:
            bar.update(state.evaluations, generation=state.generation,
                       best=f"{state.costs[0]:.3e}")

        try:
            result = run_ga(problem, settings, seed,
                            checkpoint=folder / "checkpoint.json" if folder else None,
                            resume=resume, digest=digest, on_generation=on_generation)
        finally:
            bar.close()
        population, costs = result.exact_strings()  # no start, no top.csv row for a bound
        history, top_history = result.history, result.top_history
        resumed = result.evaluations - problem.evaluations  # done before a resume
        problem.evaluations = result.evaluations
    elif optimizer in ("gradient", "hybrid"):
        gradient = _run_gradient(problem, design, seed, folder, resume, digest, optimizer,
                                 progress)
        population, costs = gradient.designs, gradient.costs
        first = gradient.first_stage or {}
        if first.get("history"):
            history = {k: np.asarray(v) for k, v in first["history"].items()}
        total = gradient.evaluations + int(first.get("evaluations", 0))
        resumed = total - problem.evaluations
        problem.evaluations = total
    else:
        runner = run_cma if optimizer == "cma" else run_de
        found = runner(problem, seed, tolerance=settings.tolerance,
                       max_evaluations=settings.population * settings.generations)
        population, costs = found.design[None], np.array([found.cost])
        trace = found.trace
    cost_ga = float(costs[0])
    if gradient is not None:  # Pi before the gradient: at its first start (the hybrid's:
        first = gradient.first_stage  # after its first stage)
        cost_ga = (float(np.min(np.array(first["costs"], dtype=float))) if first
                   else float(gradient.starts[0].cost_before))
    refinements: list[Refinement] = []
    candidates, candidate_costs = population, costs
    if design.spec.refine.enabled and gradient is None:
        settings_r = design.spec.refine
        picks = distinct(population, costs, settings_r.starts, design.space.width)
        method = settings_r.method
        budget = len(picks) * settings_r.max_evaluations * (
            settings_r.rounds if method == "cma" else 1)
        bar = Progress(budget, f"refinement ({method})", unit="evaluation",
                       enabled=progress)
        done = [0]

        def tick(count: int) -> None:
            bar.update(done[0] + count)

        try:
            if method == "cma":
                from robotprint.design.refine import polish

                refinements = []
                for i in picks:
                    record = polish(problem, population[i], settings_r.max_evaluations,
                                    settings_r.sigma, seed, progress=tick)
                    done[0] += record.evaluations
                    for k in range(1, settings_r.rounds):
                        again = polish(problem, record.design, settings_r.max_evaluations,
                                       settings_r.sigma / 2**k, seed + k, progress=tick)
                        done[0] += again.evaluations
                        record = Refinement(record.start, again.design, record.cost_before,
                                            again.cost_after,
                                            record.evaluations + again.evaluations)
                    refinements.append(record)
            else:
                refinements = refine(problem, population[picks], settings_r.max_evaluations,
                                     settings_r.diff_step, progress=tick)
        finally:
            bar.close()
        candidates = np.concatenate([population, [r.design for r in refinements]])
        candidate_costs = np.concatenate([costs, [r.cost_after for r in refinements]])
    order = distinct(candidates, candidate_costs, 10, design.space.width, separation=1e-9)
    top = [(design.space.as_dict(candidates[i]), float(candidate_costs[i])) for i in order]
    relaxed = None
    if design.space.array("bed.pixel_mask") is not None:
        relaxed = top[0][1]
        rounded = design.space.rounded(candidates[order[0]])
        top.insert(0, (design.space.as_dict(rounded),
                       float(problem.evaluate(rounded[None])[0])))
    wall = time.perf_counter() - start
    outcome = OptimizeResult(design=top[0][0], cost=top[0][1], cost_before_refinement=cost_ga,
                             top=top, history=history, refinements=refinements,
                             evaluations=problem.evaluations, problem=problem.problem,
                             top_history=top_history, wall_time=wall,
                             designs_per_second=(problem.evaluations - resumed) / wall
                             if wall > 0 else 0.0, resumed_evaluations=resumed,
                             gradient=gradient, cost_relaxed=relaxed, trace=trace)
    outcome.warnings = design_warnings(design, outcome.design, target_meta,
                                       outcome.cost, points)
    best = np.array([outcome.design[n] for n in design.space.names])
    outcome.warnings += best_print_warnings(problem.problem, best, points, outcome.cost)
    if not np.isfinite(outcome.cost):
        outcome.warnings.append("no design could be scored (every cost is infinite): check "
                                "the bounds of the parameters")
    if folder is not None:
        write_outputs(outcome, design, seed, optimizer, folder)
    return outcome


def _run_gradient(problem: Any, design: Design, seed: int, folder: Path | None,
                  resume: bool, digest: str, optimizer: str, progress: bool) -> Any:
    """The gradient optimizer or the hybrid, with a progress bar."""
    from robotprint.design.gradient import run_gradient, run_hybrid

    settings = design.spec.gradient
    # least squares spends at most max_iterations evaluations a start; L-BFGS-B about
    # one more (the start), or more when its line searches backtrack
    total = settings.starts * (settings.max_iterations
                               + (settings.method != "least_squares"))
    bar = Progress(total, optimizer, unit="evaluation", enabled=progress)

    def on_evaluation(count: int, best: float) -> None:
        bar.update(min(count, total), best=f"{best:.3e}")

    checkpoint = folder / "checkpoint.json" if folder else None
    try:
        if optimizer == "gradient":
            return run_gradient(problem, design, seed, checkpoint=checkpoint, resume=resume,
                                digest=digest, on_evaluation=on_evaluation)
        return run_hybrid(problem, design, seed, checkpoint=checkpoint, resume=resume,
                          digest=digest, on_evaluation=on_evaluation)
    finally:
        bar.close()


def write_outputs(result: OptimizeResult, design: Design, seed: int, optimizer: str,
                  folder: Path) -> None:
    """Write best.json, top.csv, history.csv and the figures into ``folder``.

    ``best.json`` is valid JSON: a cost that is not finite is written as null.
    """
    model = design.spec.objective.model
    best: dict[str, Any] = {
        "design": result.design,
        "cost": result.cost,
        "cost_before_refinement": result.cost_before_refinement,
        "refined": bool(result.refinements),
        "optimizer": optimizer,
        "model": model,
    }
    if model == "full":  # the free-fall model is a closed form: no time stepping
        best["scheme"] = design.scenario.numerics.scheme
    best.update({
        "seed": seed,
        "generations": int(result.history["generation"][-1]) if result.history else None,
        "evaluations": result.evaluations,
        "warnings": list(result.warnings),
    })
    if result.cost_relaxed is not None:
        best["cost_relaxed"] = result.cost_relaxed
    from robotprint.design.gradient import total_charge

    charge = total_charge(design.space, np.array([result.design[n] for n in design.space.names]))
    if charge is not None:
        best["total_charge"] = charge
    if result.gradient is not None:
        best["starts"] = [{"cost_before": s.cost_before, "cost_after": s.cost_after,
                           "iterations": s.iterations, "evaluations": s.evaluations,
                           "message": s.message} for s in result.gradient.starts]
    atomic.write_text(folder / "best.json",
                      json.dumps(json_safe(best), indent=2, allow_nan=False) + "\n")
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
        name = "first-stage.csv" if result.gradient is not None else "history.csv"
        atomic.write_text(folder / name, "\n".join(rows) + "\n")
        if result.gradient is None:
            refined = result.cost if result.refinements else None
            plots.save(plots.convergence(result.history, title=f"{design.spec.name}: GA "
                                         f"convergence (S = {design.spec.ga.population}, "
                                         f"P = {design.spec.ga.parents})", refined=refined),
                       folder / "convergence.png")
    if result.gradient is not None:
        from robotprint.design.gradient import GRADIENT_COLUMNS

        history = result.gradient.history
        rows = [",".join(GRADIENT_COLUMNS)]
        for i in range(len(history["evaluation"])):
            rows.append(",".join(str(int(history[c][i])) if c in (
                "evaluation", "start", "iteration") else repr(float(history[c][i]))
                for c in GRADIENT_COLUMNS))
        atomic.write_text(folder / "history.csv", "\n".join(rows) + "\n")
        plots.save(plots.gradient_convergence(
            history, first_stage=result.history or None,
            title=f"{design.spec.name}: {optimizer} convergence"), folder / "convergence.png")
    best_x = np.array([result.design[n] for n in names])
    # the best design's bed, its charge a parameter or not; the free-fall model's pixels
    # do not act, and are drawn so
    shown = design.space.apply(design.scenario, best_x)
    if model == "freefall":
        shown = shown.with_overrides({"physics.electric": "off"})
    plots.save(plots.pattern_over_target(
        result.problem.landing(best_x), result.problem.target, shown,
        title=f"{design.spec.name}: best design (Pi = {result.cost:.3g}) over the target"),
        folder / "pattern.png")
    if design.space.arrays:
        plots.save(plots.charge_map(shown, title=f"{design.spec.name}: the best design's "
                                    "pixel charges"), folder / "charges.png")
