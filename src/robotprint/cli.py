"""The ``robotprint`` command line.

Bad input ends with one line ``robotprint: error: <field>: <what is wrong>`` on stderr
and exit status 2, before anything is written (not even the output folder). A command
interrupted with Ctrl-C ends at once with exit status 130 and one line saying so (for
``optimize``: where the checkpoint is and the command that continues the run); ended by
SIGTERM (``kill``, a batch system's limit), the same, with exit status 143.

Output folders hold one run each (see :mod:`robotprint.outdir`): ``manifest.json``
lists the run's files, a second run into the same folder needs ``--force`` (which
removes the first run's files) or, for ``optimize``, ``--resume``, and a lock keeps two
runs from writing into one folder at once.

Each command imports what only it needs (the compiled model, SciPy, Matplotlib) when it
runs, so that ``robotprint --help``, ``--version`` and a refused input answer at once.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import re
import shlex
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from robotprint import __version__, atomic
from robotprint.errors import DrawingError, InputError
from robotprint.outdir import OutputFolder, command_line
from robotprint.scenario import (
    MAX_SAMPLES,
    check_memory,
    design_names,
    load_scenario,
    parse_override,
    preset_names,
)

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    help="Simulate and inverse-design electrified free-form robotic 3D printing.",
)

#: Seeds are whole numbers in [0, MAX_SEED].
MAX_SEED = 2**32 - 1
#: Most workers an executor may start.
MAX_WORKERS = 1024

SetOption = Annotated[
    list[str] | None,
    typer.Option("--set", metavar="KEY=VALUE",
                 help="override a scenario field: section.key=value or "
                      "section.key[i]=value (value in TOML syntax); repeat for more"),
]
ForceOption = Annotated[bool, typer.Option(
    "--force", help="replace the files of an earlier run in --out (they are removed first)")]


def _version(value: bool) -> None:
    if value:
        typer.echo(f"robotprint {__version__}")
        raise typer.Exit(0)


@app.callback()
def _root(
    version: Annotated[bool, typer.Option(
        "--version", callback=_version, is_eager=True,
        help="print the version and exit")] = False,
) -> None:
    """Simulate and inverse-design electrified free-form robotic 3D printing."""


def _fail(message: str) -> None:
    typer.echo(f"robotprint: error: {message}", err=True)
    raise typer.Exit(2)


def _warn(message: str) -> None:
    typer.echo(f"robotprint: warning: {message}", err=True)


def _check_seed(seed: int) -> None:
    if not 0 <= seed <= MAX_SEED:
        raise InputError(f"--seed: must be a whole number in [0, {MAX_SEED}] (got {seed})")


def _echo_summary(prefix: str, summary: dict) -> None:
    from robotprint.results import outcomes_text

    outcomes = outcomes_text(summary["outcomes"])
    landed = ("none landed, so no mean flight time or spread"
              if summary["mean_flight_time"] is None else
              f"mean flight time {summary['mean_flight_time']:.4f} s; "
              f"spread {summary['spread']:.4f} m")
    typer.echo(
        f"{prefix}: {summary['droplets']} droplets ({outcomes}); "
        f"on the bed {100 * summary['on_bed_fraction']:.1f}%; {landed}; "
        f"wall time {summary['wall_time']:.3f} s"
    )


# ---- running the work: interruptible, with the output folder held ----------------------------
def _work(task: Callable[[], Any], folder: Any = None,
          interrupted: Callable[[], str] | None = None, writes: Path | None = None) -> Any:
    """Run ``task`` in a worker thread, holding ``folder`` (an OutputFolder) meanwhile.
    ``writes``: the file the run writes when it has no folder (an error there is a
    failure to write it, elsewhere to use something).

    The main thread only waits, so Ctrl-C is handled at once even while a compiled kernel
    runs for minutes: the folder's manifest is marked ``interrupted``, one line says what
    was interrupted (``interrupted()`` adds how to continue), and the process ends with
    status 130. Every file is written atomically, so none is left half-written.
    """
    box: dict[str, Any] = {}

    def target() -> None:
        try:
            box["value"] = task()
        except BaseException as exc:  # handed to the main thread
            box["error"] = exc

    if folder is not None:
        try:
            folder.acquire()
        except OSError as exc:
            _fail(f"--out: cannot write into '{folder.path}': {exc.strerror or exc}")
    worker = threading.Thread(target=target, name="robotprint-work", daemon=True)
    default = signal.getsignal(signal.SIGTERM)
    try:
        # only while the work runs: before, nothing is held and SIGTERM's default (143)
        # is right; a KeyboardInterrupt raised in an import could be swallowed there
        signal.signal(signal.SIGTERM, _terminated)
        worker.start()
        while worker.is_alive():
            worker.join(0.1)
    except KeyboardInterrupt:
        # the worker may be writing a checkpoint: the line below names the one kept
        atomic.freeze()
        detail = ""
        try:
            detail = interrupted() if interrupted is not None else ""
        finally:
            if folder is not None:
                try:
                    folder.finish("interrupted")
                except Exception:  # the lock must go even if the manifest cannot be written
                    folder.release()
        typer.echo(f"robotprint: interrupted{': ' + detail if detail else ''}", err=True)
        sys.stdout.flush()
        sys.stderr.flush()
        _silence()  # the one line above is the last: the worker may still print
        _stop_children()
        atomic.freeze()  # again: remove what a writer under way has made meanwhile
        os._exit(_STOP[0])
    signal.signal(signal.SIGTERM, default)
    error = box.get("error")
    if error is not None:
        if folder is not None:
            if isinstance(error, InputError):
                folder.abandon()
            else:
                folder.finish("failed")
        if isinstance(error, InputError):
            _fail(str(error))
        if isinstance(error, OSError):  # a full disk, a folder that went away, a tool
            where = f"'{error.filename}': " if error.filename else ""
            path = Path(os.fspath(error.filename)).resolve() if error.filename else None
            inside = path is not None and (
                path.is_relative_to(folder.path.resolve()) if folder is not None else
                writes is not None and path.parent == writes.resolve().parent)  # or its temp
            verb = "cannot write" if inside or error.filename is None else "cannot use"
            typer.echo(f"robotprint: error: {verb} {where}{error.strerror or error}",
                       err=True)
            raise typer.Exit(1)
        if isinstance(error, DrawingError):
            kept = f"; the results written before it are in '{folder.path}'" if folder else ""
            typer.echo(f"robotprint: error: {error}{kept}", err=True)
            raise typer.Exit(1)
        raise error
    if folder is not None:
        folder.finish("complete")
    return box.get("value")


def _silence() -> None:
    """Point this process's stdout and stderr at /dev/null (file descriptors 1 and 2)."""
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        os.dup2(null, 2)
    except OSError:
        pass


def _stop_children() -> None:
    """Terminate the worker processes this process started (a process pool, a Dask
    LocalCluster's nannies), which would otherwise outlive an interrupted run."""
    from robotprint import parallel

    logging.disable(logging.CRITICAL)  # Dask would log the workers it loses
    parallel.STOPPING.set()
    for _ in range(2):  # a second pass for a worker started meanwhile
        children = multiprocessing.active_children()
        for child in children:
            child.terminate()
        for child in children:
            child.join(timeout=2)


def _folder(out: Path, force: bool = False, resume: bool = False,
            identity: str | None = None, outputs: tuple[str, ...] = (),
            adopt: tuple[str, ...] = ()) -> Any:
    folder = OutputFolder(out, force=force, resume=resume, identity=identity, adopt=adopt,
                          outputs=outputs)
    folder.check()
    return folder


# ---- commands ------------------------------------------------------------------------------
@app.command()
def simulate(
    scenario: Annotated[str, typer.Argument(
        metavar="SCENARIO", help="a preset name or a scenario TOML file")],
    out: Annotated[Path, typer.Option("--out", metavar="FOLDER", help="folder for the results")],
    overrides: SetOption = None,
    scheme: Annotated[str | None, typer.Option(metavar="NAME", help="dopri5 | rk4 | seed")] = None,
    no_field: Annotated[bool, typer.Option(
        "--no-field", help="switch the pixel field off")] = False,
    figures: Annotated[bool, typer.Option(help="write the pattern and tool-path figures")] = True,
    compare: Annotated[bool, typer.Option(help="also run without the field; side-by-side")] = True,
    animation: Annotated[str | None, typer.Option(
        "--animate", metavar="FORMAT", help="write an animation: mp4 or gif")] = None,
    export: Annotated[list[str] | None, typer.Option(
        metavar="FORMAT", help="also export: vtk (ParaView series), mat (MATLAB)")] = None,
    frames: Annotated[int | None, typer.Option(
        metavar="N", help="frames of the animation and of the VTK series, 2 to 10000 "
        "(default: 25 per second of the run, kept within 2 to 400); needs --animate or "
        "--export vtk")] = None,
    force: ForceOption = False,
) -> None:
    """Simulate a printer: where every droplet lands, when, and how hot.

    Prints, with and without the field, the droplets by outcome, the share on the bed,
    the mean flight time and the spread: the RMS distance of the landed droplets from
    their mean landing point, m.
    """
    from robotprint.forward import (
        crowding_warning,
        diverged_warning,
        no_landing_warning,
        short_flight_warning,
        unstable_step_warning,
    )
    from robotprint.runs import ANIMATIONS, EXPORTS, recording_interval, write_simulation

    try:
        sc = load_scenario(scenario, overrides or [])
        if scheme is not None:
            if any(parse_override(o)[0].replace(" ", "") == "numerics.scheme"
                   for o in overrides or []):
                raise InputError("--scheme: numerics.scheme is given by --set too; give one "
                                 "of them")
            sc = sc.with_overrides({"numerics.scheme": scheme})
        exports = set(export or [])
        if not exports <= set(EXPORTS):
            raise InputError(f"--export: '{sorted(exports - set(EXPORTS))[0]}' is not vtk | mat")
        if animation not in (None, *ANIMATIONS):
            raise InputError(f"--animate: '{animation}' is not mp4 | gif")
        if frames is not None and not 2 <= frames <= 10_000:
            raise InputError(f"--frames: must be a whole number in [2, 10000] (got {frames})")
        if frames is not None and not (animation or "vtk" in exports):
            raise InputError("--frames: sets the frames of --animate and of --export vtk; "
                             "give one of them")
        record = recording_interval(sc) if animation or "vtk" in exports else 0.0
        both = compare and not no_field and sc.physics.electric != "off"
        check_memory(sc, record_interval=record, runs=2 if both else 1)
        folder = _folder(out, force, outputs=("result.npz", "scenario.toml"))
    except InputError as exc:
        _fail(str(exc))
        return

    def task() -> None:
        results = write_simulation(sc, out, field=not no_field, compare=compare,
                                   figures=figures, exports=exports, animation=animation,
                                   frames=frames)
        for result, name in zip(results, ("field on" if not no_field else "field off",
                                          "field off"), strict=False):
            _echo_summary(name, result.summary())
        if results[0].deposits is not None:  # many-body: the printed structure
            d = results[0].deposits.summary()
            if d["deposits"]:
                typer.echo(f"structure: {d['deposits']} deposits in {d['layers']} layers, "
                           f"top {1e3 * d['max_height']:.3f} mm, {d['touching_pairs']} "
                           f"touching pairs, charge {d['mean_charge']:.3g} C each (mean)")
        # a step too long, or a flight that diverged, is the cause where none lands
        unstable, diverged = unstable_step_warning(sc), diverged_warning(results[0])
        for line in (unstable, diverged, short_flight_warning(results[0]),
                     "" if unstable or diverged else no_landing_warning(results[0]),
                     crowding_warning(results[0])):
            if line:
                _warn(line)
        failed = results[0].summary()["outcomes"].get("integration failed", 0)
        if failed:
            from robotprint.integrate.status import FAILED_CAUSES

            _warn(f"{failed} droplets could not be integrated ({FAILED_CAUSES}); they are "
                  "reported as 'integration failed'")

    _work(task, folder, lambda: f"simulate stopped; '{out}' holds no complete results")
    typer.echo(f"wrote {out}/")


@app.command()
def target(
    scenario: Annotated[str, typer.Argument(
        metavar="SCENARIO", help="a preset name or a scenario TOML file, or 'course': the "
        "course's Part 2 file from the design that made it")],
    out: Annotated[Path, typer.Option(
        "--out", metavar="FILE", help="target file: .mat (course format), .npz, .csv")],
    overrides: SetOption = None,
    model: Annotated[str | None, typer.Option(
        metavar="NAME", help="freefall (closed form) | full (time-stepped); default full, "
        "and freefall for 'course'")] = None,
    shape: Annotated[str | None, typer.Option(
        metavar="NAME", help="square | circle: every loop of the print moved onto a square "
        "(or a circle) of the same area about the same centre, a pattern the arm alone "
        "cannot print (full model)")] = None,
    force: Annotated[bool, typer.Option(
        "--force", help="replace the file --out names if it exists")] = False,
) -> None:
    """Write a target pattern from a known design (the landing points in release order)."""
    from robotprint import io

    try:
        io.check_target_path(out)
        if (out.exists() or out.is_symlink()) and not force:
            raise InputError(f"--out: '{out}' exists; give another file name, or --force to "
                             "replace it")
        if scenario == "course":
            if overrides:
                raise InputError("--set: the course target is fixed (the design that made the "
                                 "course's file); drop --set, or name a scenario instead")
            if model not in (None, "freefall"):
                raise InputError("--model: the course's file was made by the freefall model")
            sc, model = io.course_scenario(), "freefall"
        else:
            sc = load_scenario(scenario, overrides or [])
            model = model or "full"
        if model not in ("freefall", "full"):
            raise InputError(f"--model: '{model}' is not freefall | full")
        if shape is not None:
            from robotprint.design.shapes import SHAPES

            if shape not in SHAPES:
                raise InputError(f"--shape: '{shape}' is not {' | '.join(SHAPES)}")
            if model != "full":
                raise InputError("--shape: a shaped target follows the full model's print; "
                                 "drop --model freefall")
        if model == "freefall" and not sc.fields.gravity[1] < 0:
            raise InputError("fields.gravity: free fall needs a downward g_y < 0")
        if model == "full":
            check_memory(sc)
    except InputError as exc:
        _fail(str(exc))
        return

    def task() -> Any:
        if model == "freefall":
            from robotprint.freefall import freefall_landing

            points = freefall_landing(sc)
        else:
            from robotprint.forward import simulate as run

            result = run(sc)
            if not result.landed.all():
                raise InputError(f"scenario: {int((~result.landed).sum())} droplets did not "
                                 "land; a target needs every droplet on the bed")
            points = result.landing_position
            if shape is not None:
                from robotprint.design.shapes import shaped_target

                points = shaped_target(sc, shape, landing=points)
        if not np.isfinite(points).all():
            raise InputError("scenario: the landing points are not finite; a target needs "
                             "every droplet on the bed")
        meta = {"scenario": sc.to_dict(), "model": model}
        if shape is not None:
            meta["shape"] = shape
        io.save_target(points, out, meta=meta)
        return points

    points = _work(task, None, lambda: f"target stopped; '{out}' was not written", writes=out)
    typer.echo(f"wrote {out} ({points.shape[0]} droplets, {model} model)")


@app.command()
def optimize(
    design: Annotated[str, typer.Argument(
        metavar="DESIGN", help="a design preset (robotprint presets lists them: part2, "
        "section2.2, assignment-full, assignment-wide, bed-square) or a "
        "design TOML file")],
    target: Annotated[Path, typer.Option(
        metavar="FILE", help="target pattern: .mat with ri, .npz, .csv")],
    out: Annotated[Path, typer.Option("--out", metavar="FOLDER", help="folder for the results")],
    seed: Annotated[int, typer.Option(
        metavar="N", help=f"random seed in [0, {MAX_SEED}]; same seed, same result")] = 0,
    resume: Annotated[bool, typer.Option(
        "--resume", help="continue the run in --out from its checkpoint.json (ga, gradient, "
        "hybrid)")] = False,
    force: ForceOption = False,
    population: Annotated[int | None, typer.Option(
        metavar="S", help="strings per generation S (ga.population)")] = None,
    parents: Annotated[int | None, typer.Option(
        metavar="P", help="parents kept P (ga.parents); ga.children stays as the design "
        "file says (its default is P) unless --children is given")] = None,
    children: Annotated[int | None, typer.Option(
        metavar="C", help="children per generation (ga.children): even, at most P")] = None,
    mating_range: Annotated[tuple[float, float] | None, typer.Option(
        metavar="LOW HIGH", help="Phi uniform in [LOW, HIGH] (ga.mating_range), within "
        "[-1, 2]; beyond [0, 1] it mutates")] = None,
    generations: Annotated[int | None, typer.Option(
        metavar="G", help="at most G generations")] = None,
    tol: Annotated[float | None, typer.Option(
        metavar="TOL", help="stop below this cost")] = None,
    refine: Annotated[bool | None, typer.Option(
        "--refine/--no-refine", help="refine the best designs (as the design file's "
        "[refine] says)")] = None,
    optimizer: Annotated[str, typer.Option(
        metavar="NAME", help="ga | cma | de | gradient (bounded quasi-Newton with exact "
        "gradients) | hybrid (ga or cma on the scalars, then gradient)")] = "ga",
    executor: Annotated[str | None, typer.Option(
        metavar="NAME", help="where designs are evaluated: serial | threads | processes | "
        "dask (default threads; dask when --dask-scheduler is given)")] = None,
    workers: Annotated[int | None, typer.Option(
        metavar="N", help="workers (default: all cores)")] = None,
    dask_scheduler: Annotated[str | None, typer.Option(
        metavar="ADDRESS", help="address of a running Dask scheduler; implies --executor "
        "dask (without it, dask starts a LocalCluster)")] = None,
    overrides: SetOption = None,
) -> None:
    """Inverse design: find the parameters that print a target pattern."""
    from robotprint.design.optimize import (
        NOT_RESUMABLE,
        OPTIMIZERS,
        OUTPUTS,
        RESUMABLE,
        check_cma_dimensions,
        resume_point,
        run_identity,
    )
    from robotprint.design.space import load_design
    from robotprint.io import load_target, read_target_meta

    checkpoint = out / "checkpoint.json"
    try:
        _check_seed(seed)
        if optimizer not in OPTIMIZERS:
            raise InputError(f"--optimizer: '{optimizer}' is not {' | '.join(OPTIMIZERS)}")
        if resume and optimizer not in RESUMABLE:
            raise InputError(f"--resume: {NOT_RESUMABLE}")
        executor = _executor(executor, dask_scheduler)
        if workers is not None and not 1 <= workers <= MAX_WORKERS:
            raise InputError(f"--workers: must be a whole number in [1, {MAX_WORKERS}] "
                             f"(got {workers})")
        loaded = load_design(design, overrides or [])
        _check_ga_only(optimizer, loaded, parents=parents, children=children,
                       mating_range=mating_range)
        loaded = _ga_settings(loaded, population, parents, children, mating_range,
                              generations, tol, refine)
        if optimizer == "cma":  # here to name the option; the others' checks come first
            check_cma_dimensions(loaded, optimizer, "--optimizer")
        points = load_target(target, loaded.scenario.release_times().size)
        meta = read_target_meta(target)
        identity = run_identity(loaded, points, seed, optimizer)
        folder = _folder(out, force, resume, identity, outputs=OUTPUTS, adopt=OUTPUTS)
        state = None
        resuming = None
        if resume:
            found = resume_point(checkpoint, identity, loaded, optimizer, seed)
            state, resuming = (None, found) if isinstance(found, str) else (found, None)
    except InputError as exc:
        _fail(str(exc))
        return
    for line in _unused_overrides(loaded, overrides or [], optimizer, design):
        _warn(line)
    if state is not None:
        ga = loaded.spec.ga
        below, spent = state.costs[0] < ga.tolerance, state.generation >= ga.generations
        if below or spent:
            asks = [*(["a lower --tol"] if below else []),
                    *(["more --generations"] if spent else [])]
            then = f"the GA had ended (give {' and '.join(asks)} to go on)"
        else:
            then = f"continuing with generation {state.generation + 1}"
        typer.echo(f"resuming from {checkpoint}: generation {state.generation} of "
                   f"{ga.generations} done ({state.evaluations} evaluations, best "
                   f"Pi {state.costs[0]:.3e}); {then}")
    if resuming is not None:
        typer.echo(resuming)

    def task() -> Any:
        from robotprint.design.optimize import optimize as run

        return run(loaded, points, seed=seed, out=folder, resume=resume, optimizer=optimizer,
                   progress=True, executor=executor, workers=workers,
                   scheduler=dask_scheduler, target_meta=meta)

    def interrupted() -> str:
        typed = [w for w in shlex.split(command_line()) if w not in ("--resume", "--force")]
        afresh = shlex.join([*typed, "--force"])  # the folder now holds this run's manifest
        if optimizer not in RESUMABLE:
            return (f"optimize ({optimizer}) stopped; it keeps no checkpoint, run it again: "
                    f"{afresh}")
        held = _checkpoint_contents(checkpoint, loaded, optimizer)
        if held is None:
            what = "generation" if optimizer == "ga" else "stage or start"
            return (f"optimize stopped before its first {what} ended; nothing to resume, "
                    f"run it again: {afresh}")
        return (f"optimize stopped; {checkpoint} holds {held}; continue with: "
                f"{shlex.join([*typed, '--resume'])}")

    result = _work(task, folder, interrupted)
    typer.echo(f"best: {_best_values(result.design, loaded.space, out)}")
    if optimizer == "gradient":
        before = f"at the first start {result.cost_before_refinement:.3e}"
    elif optimizer == "hybrid":
        before = f"after the first stage {result.cost_before_refinement:.3e}"
    elif result.refinements:
        before = f"before refinement {result.cost_before_refinement:.3e}"
    else:
        before = "no refinement"
    resumed = result.resumed_evaluations
    this_run = f" ({result.evaluations - resumed} in this run)" if resumed else ""
    typer.echo(f"cost Pi = {result.cost:.3e} ({before}); "
               f"{result.evaluations} evaluations{this_run} in {result.wall_time:.2f} s "
               f"({result.designs_per_second:.0f} designs/s, {executor}); wrote {out}/")
    for line in result.warnings:
        _warn(line)


def _best_values(design: dict[str, float], space: Any, out: Path) -> str:
    """The best design for the console: each scalar's value; a table by its range, its
    every entry being in best.json."""
    from robotprint.design.space import element_names

    parts = []
    for name, value in design.items():
        table = space.table_of(name)
        if table is None:
            parts.append(f"{name} = {value:.10g}")
        elif name.endswith("[0][0]"):
            entries = np.array([design[entry] for entry in element_names(table.name, table.n)])
            parts.append(f"{table.name}: {entries.size} entries from {entries.min():.4g} to "
                         f"{entries.max():.4g} (each in {out / 'best.json'})")
    return ", ".join(parts)


def _unused_overrides(design: Any, overrides: list[str], optimizer: str,
                      name: str) -> list[str]:
    """A warning for each ``--set`` of a free parameter whose value the optimizer does not
    read as given: a table's (the gradient and hybrid optimizers start it from its
    ``start``, the others search its box), a scalar's but for the gradient optimizer,
    whose first start is the value clipped into the box. ``name``: the design as given
    on the command line."""
    from robotprint.design.space import free_parameters_overridden
    from robotprint.scenario import design_names, field_value

    space = design.space
    where = "the design's [parameters]" + (f" (the preset's file: robotprint show {name})"
                                           if name in design_names() else "")
    hold = f"to hold it, take it out of {where}"
    lines = []
    for key, names in free_parameters_overridden(space, overrides):
        table = space.table_of(names[0])
        if table is not None:
            how = (f"the table starts from its start, {table.start:g}"
                   if optimizer in ("gradient", "hybrid") else
                   f"--optimizer {optimizer} searches its box")
            lines.append(f"--set {key}: {table.name} is a free parameter of this design and "
                         f"no optimizer reads the value given ({how}); {hold}")
            continue
        columns = [space.names.index(n) for n in names]
        values = [field_value(design.scenario, n) for n in names]
        low, high = space.lower[columns], space.upper[columns]
        outside = "; ".join(f"{n} = {v:g} lies outside [{lo:g}, {hi:g}]" for n, v, lo, hi in
                            zip(names, values, low, high, strict=True)
                            if isinstance(v, float) and not lo <= v <= hi)
        if optimizer == "gradient":
            if outside:
                lines.append(f"--set {key}: {outside}, so the gradient optimizer's first "
                             "start clips it into the box")
            continue
        free = ", ".join(f"{n} in [{lo:g}, {hi:g}]" for n, lo, hi in
                         zip(names, low, high, strict=True))
        what = ("the value given" if names == [key]
                else f"its value for {'it' if len(names) == 1 else 'them'}")
        if optimizer == "hybrid":
            how = ("--optimizer hybrid's first stage searches the box and its gradient stage "
                   f"starts from that stage's designs, so neither reads {what}")
        else:
            clipped = f" clipped into the box ({outside})" if outside else ""
            how = (f"--optimizer {optimizer} searches the box and does not read {what} (the "
                   f"gradient optimizer starts from it{clipped})")
        lines.append(f"--set {key}: the design searches {free}; {how}; {hold}")
    return lines


def _executor(executor: str | None, scheduler: str | None) -> str:
    from robotprint.parallel import EXECUTORS

    if scheduler is not None:
        if not scheduler.strip():
            raise InputError("--dask-scheduler: give the scheduler's address, such as "
                             "tcp://10.0.0.1:8786")
        if executor not in (None, "dask"):
            raise InputError(f"--dask-scheduler: an address means the dask executor; drop "
                             f"--executor {executor} or the address")
        return "dask"
    executor = executor or "threads"
    if executor not in EXECUTORS:
        raise InputError(f"--executor: '{executor}' is not {' | '.join(EXECUTORS)}")
    return executor


def _ga_settings(loaded: Any, population: int | None, parents: int | None,
                 children: int | None, mating_range: tuple[float, float] | None,
                 generations: int | None, tol: float | None, refine: bool | None) -> Any:
    """The design with the command line's GA settings; says which flag is at fault."""
    settings: dict[str, Any] = {"population": population, "parents": parents,
                                "children": children, "generations": generations,
                                "tolerance": tol}
    if mating_range is not None:
        settings["mating_range"] = tuple(mating_range)
    try:
        return loaded.with_settings(ga=settings, refine={"enabled": refine})
    except InputError as exc:
        ga = loaded.spec.ga
        if (parents is not None and children is None and ga.children is not None
                and "ga.children:" in str(exc)):  # not of P itself, nor of S
            raise InputError(
                f"--parents: {parents} with the design's ga.children = {ga.children}: "
                f"{exc}; give --children too (an even number at most {parents})") from None
        raise


def _check_ga_only(optimizer: str, loaded: Any, **given: Any) -> None:
    """Refuse the GA's breeding flags (``--parents``, ``--children``, ``--mating-range``)
    under an optimizer that runs no GA, which would ignore them."""
    runs_ga = optimizer == "ga" or (optimizer == "hybrid" and loaded.spec.hybrid.first == "ga")
    flags = [f"--{name.replace('_', '-')}" for name, value in given.items() if value is not None]
    if flags and not runs_ga:
        which = (f"--optimizer {optimizer}" if optimizer != "hybrid"
                 else "--optimizer hybrid with hybrid.first = 'cma'")
        raise InputError(f"{flags[0]}: sets how the GA breeds, and {which} runs no GA; "
                         "drop it, or use --optimizer ga")


def _checkpoint_generation(path: Path) -> int | None:
    try:
        return int(json.loads(path.read_text(encoding="utf-8"))["generation"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _checkpoint_contents(path: Path, loaded: Any, optimizer: str) -> str | None:
    """What a checkpoint holds, in words (None if there is none yet)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict):
        return None
    if data.get("kind") == "gradient":
        done = data.get("done", [])
        return f"{len(done)} of {len(data.get('starts', []))} gradient starts"
    generation = _checkpoint_generation(path)
    if generation is None:
        return None
    stage = "the first stage's " if optimizer == "hybrid" else ""
    return f"{stage}generation {generation} of {loaded.spec.ga.generations}"


@app.command()
def reproduce(
    out: Annotated[Path, typer.Option(
        "--out", metavar="FOLDER", help="folder for report.html, report.md, figures/ and tables/")],
    target: Annotated[Path | None, typer.Option(
        metavar="FILE", help="Part 2 target (the course's robotprint_data.mat; "
        "`robotprint target course` writes it); made from a known design if absent")] = None,
    quick: Annotated[bool, typer.Option(
        "--quick", help="small budgets, for a fast check (the report says so)")] = False,
    seed: Annotated[int, typer.Option(
        metavar="N", help="random seed of the GA runs and the study")] = 0,
    force: ForceOption = False,
) -> None:
    """Reproduce the module: every figure and table, measured, in one report."""
    try:
        _check_seed(seed)
        if target is not None:
            from robotprint.io import load_target

            load_target(target, 3000)
        folder = _folder(out, force, outputs=("report.md", "report.html"))
    except InputError as exc:
        _fail(str(exc))
        return
    if quick:
        typer.echo("quick run: reduced budgets (fewer generations, samples and frames); its "
                   "numbers check the pipeline, they are not the module's results")

    def task() -> Any:
        from robotprint.report import reproduce as run

        return run(out, target=target, quick=quick, seed=seed)

    md, page = _work(task, folder, lambda: f"reproduce stopped; '{out}' holds no report")
    typer.echo(f"wrote {page} and {md}" + (" (quick run)" if quick else ""))


@app.command()
def tolerance(
    scenario: Annotated[str, typer.Argument(
        metavar="SCENARIO", help="a preset name or a scenario TOML file")],
    out: Annotated[Path, typer.Option("--out", metavar="FOLDER", help="folder for the results")],
    overrides: SetOption = None,
    samples: Annotated[int, typer.Option(
        metavar="N", help=f"perturbed prints per setting, 2 to {MAX_SAMPLES}")] = 40,
    angle_noise: Annotated[float, typer.Option(
        metavar="RAD", help="initial angle error, std, rad, in [0, 1]")] = 0.01,
    rate_noise: Annotated[float, typer.Option(
        metavar="FRACTION", help="relative rate error, std, in [0, 1]")] = 0.02,
    extrusion_noise: Annotated[float, typer.Option(
        metavar="FRACTION", help="relative extrusion velocity error, std, in [0, 1]")] = 0.05,
    seed: Annotated[int, typer.Option(metavar="N", help="random seed")] = 0,
    force: ForceOption = False,
) -> None:
    """Monte Carlo over robot inaccuracy, with and without the charged bed."""
    from robotprint.tolerance import check_arguments

    try:
        sc = load_scenario(scenario, overrides or [])
        _check_seed(seed)
        check_arguments(sc, samples, angle_noise, rate_noise, extrusion_noise)
        folder = _folder(out, force, outputs=("tolerance.json", "tolerance.csv"))
    except InputError as exc:
        _fail(str(exc))
        return

    def task() -> Any:
        from robotprint.runs import write_tolerance
        from robotprint.tolerance import tolerance_study

        study = tolerance_study(sc, samples=samples, angle_noise=angle_noise,
                                rate_noise=rate_noise, extrusion_noise=extrusion_noise,
                                seed=seed)
        write_tolerance(study, out)
        return study

    study = _work(task, folder, lambda: f"tolerance stopped; '{out}' holds no complete study")
    s = study.summary()
    for setting in ("with", "without"):
        typer.echo(f"{setting} the charged bed: median Pi {s[setting]['pi_median']:.3g}, "
                   f"median deviation {s[setting]['deviation_median_m']:.3g} m, on the bed "
                   f"{100 * s[setting]['on_bed_mean']:.0f}%")
    failed = sum(study.failed.values())
    if failed:
        from robotprint.integrate.status import FAILED_CAUSES

        _warn(f"{failed} droplets of the {2 * (samples + 1)} prints could not be integrated "
              f"({FAILED_CAUSES}); the study scores them at their last finite states "
              "(tolerance.json: failed_droplets)")
    typer.echo(f"wrote {out}/ ({study.wall_time:.1f} s)")


@app.command()
def presets() -> None:
    """List the scenario and design presets."""
    typer.echo("scenarios: " + ", ".join(preset_names()))
    typer.echo("designs:   " + ", ".join(design_names()))
    typer.echo("targets:   course (robotprint target course --out robotprint_data.mat)")


@app.command()
def show(
    scenario: Annotated[str, typer.Argument(
        metavar="SCENARIO", help="a scenario preset or TOML file, or a design preset")],
    overrides: SetOption = None,
) -> None:
    """Print the fully resolved scenario as TOML, or a design preset's file."""
    from robotprint.scenario import UnknownPresetError, read_toml

    try:
        if scenario in design_names() and not Path(scenario).exists():
            if overrides:
                raise InputError("--set: a design preset is shown as its file; to see its "
                                 "scenario with --set, show the scenario it names")
            typer.echo(read_toml(scenario, kind="design")[1].rstrip("\n"))
            return
        typer.echo(load_scenario(scenario, overrides or []).to_toml())
    except UnknownPresetError as exc:  # show takes a design preset too: name both kinds
        _fail(str(UnknownPresetError(exc.name, exc.kind, ("scenario", "design"))
                  if exc.name == scenario else exc))
    except InputError as exc:
        _fail(str(exc))


def _unreadable(names: list[str], count: int, integer: bool) -> str | None:
    """The first value given on the command line to the option of ``names`` (its long and
    short forms), which takes ``count`` values, that is not a number (an integer if
    ``integer``); None if none is found."""
    args = sys.argv[1:]
    for i, arg in enumerate(args):
        name, equals, value = arg.partition("=")
        if name in names:
            for word in [value] if equals else args[i + 1:i + 1 + count]:
                try:
                    int(word) if integer else float(word)
                except ValueError:
                    return word
    return None


def _usage_line(exc: Any) -> str:
    """One line for a command-line usage error (a wrong option, a missing value)."""
    text = " ".join(exc.format_message().split())
    match = re.match(r"Invalid value for '([^']+)': (.*)", text)
    if match:
        option, why = match.group(1).split("/")[0], match.group(2)
        kind = re.search(r"unable to parse string as an? (number|integer)", why)
        if kind:  # typer's words, and without the value: say which token it was
            integer = kind.group(1) == "integer"
            param = getattr(exc, "param", None)
            names = list(getattr(param, "opts", None) or [option])
            given = _unreadable(names, max(1, getattr(param, "nargs", 1) or 1), integer)
            why = ("must be a whole number" if integer else "must be a number") + (
                f" (got '{given}')" if given is not None else "")
        text = f"{option}: {why}"
    match = re.match(r"Missing option '([^']+)'", text)
    if match:
        text = f"{match.group(1).split('/')[0]}: is required"
    match = re.match(r"Missing argument '([^']+)'", text)
    if match:
        text = f"{match.group(1)}: is required"
    ctx = getattr(exc, "ctx", None)
    where = "robotprint"
    if ctx is not None and ctx.parent is not None and ctx.info_name:
        where += f" {ctx.info_name}"
    else:  # an error while parsing a subcommand's options carries no context
        commands = {c.name or c.callback.__name__ for c in app.registered_commands}
        named = [a for a in sys.argv[1:] if a in commands]
        if named:
            where += f" {named[0]}"
    return f"{text} (see {where} --help)"


def _click_exceptions() -> tuple[type, type]:
    """(ClickException, NoArgsIsHelpError) of the click that typer uses (recent typers
    carry their own copy of click)."""
    try:
        from typer._click import exceptions
    except ImportError:  # pragma: no cover - a typer that uses click itself
        from click import exceptions
    no_args = getattr(exceptions, "NoArgsIsHelpError", ())
    return exceptions.ClickException, no_args or type("Never", (Exception,), {})


#: The exit status of a command whose work was stopped: 130 for Ctrl-C, 143 for SIGTERM.
_STOP = [130]


def _terminated(signum: int, frame: Any) -> None:
    """SIGTERM while a command's work runs (:func:`_work`) ends it as Ctrl-C does (the
    manifest marked, the checkpoint named, no file half-written, the lock released), with
    exit status 128 + 15."""
    _STOP[0] = 128 + signum
    raise KeyboardInterrupt


def main() -> None:
    """Entry point of the console script."""
    import warnings

    # NumPy's overflow warnings from the model are two lines each; a run reports what
    # they mean itself (droplets marked "integration failed", costs that are infinite)
    warnings.filterwarnings("ignore", category=RuntimeWarning, module=r"robotprint\.")
    # multiprocessing's resource tracker (a process of its own, started with these
    # options) reports the semaphores of workers ended by Ctrl-C as it cleans them up
    sys.warnoptions.append("ignore:resource_tracker:UserWarning")
    click_exception, no_args_is_help = _click_exceptions()
    try:
        code = app(standalone_mode=False)
    except no_args_is_help as exc:
        typer.echo(exc.ctx.get_help())
        sys.exit(0)
    except click_exception as exc:
        typer.echo(f"robotprint: error: {_usage_line(exc)}", err=True)
        sys.exit(2)
    except typer.Abort:
        typer.echo("robotprint: interrupted", err=True)
        sys.exit(130)
    except InputError as exc:  # raised deeper than a command's own checks
        typer.echo(f"robotprint: error: {exc}", err=True)
        sys.exit(2)
    if code == 130:  # Ctrl-C before the work began: nothing was written
        typer.echo("robotprint: interrupted (nothing was written)", err=True)
    sys.exit(code if isinstance(code, int) else 0)
