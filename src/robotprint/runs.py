"""One call from a scenario to a result folder: :func:`write_simulation` (and
:func:`write_tolerance` for a fault-tolerance study).

It simulates (with and, to compare, without the charged bed), saves the result
(``result.npz``, ``scenario.toml``) and writes what is asked for: the pattern, tool-path
and comparison figures, a MATLAB ``.mat`` and a ParaView VTK series, an animation. The
command line's ``robotprint simulate`` is this call.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from robotprint import atomic, io, plots
from robotprint.animate import animate
from robotprint.errors import InputError
from robotprint.forward import simulate, unstable_step_warning
from robotprint.integrate.status import FAILED, FAILED_CAUSES
from robotprint.progress import Progress
from robotprint.results import Result
from robotprint.scenario import Scenario
from robotprint.tolerance import SETTINGS, ToleranceStudy

EXPORTS = ("vtk", "mat")
ANIMATIONS = ("mp4", "gif")


def recording_interval(scenario: Scenario) -> float:
    """The flight-time interval (s) at which a run records states for pictures: 400 over
    the whole run, and never finer than the scenario's step."""
    return max(scenario.numerics.dt, scenario.end_time() / 400)


def write_simulation(
    scenario: Scenario,
    out: str | Path,
    field: bool = True,
    compare: bool = True,
    figures: bool = True,
    exports: Iterable[str] = (),
    animation: str | None = None,
    frames: int | None = None,
    threads: int | None = None,
    progress: bool = True,
) -> list[Result]:
    """Simulate a printer and write its result folder.

    Parameters
    ----------
    scenario : Scenario
    out : path
        The folder (made if missing).
    field : bool
        False switches the charged bed off.
    compare : bool
        Also simulate without the charged bed (when it acts) and draw both.
    figures : bool
        Write ``pattern.png``, ``toolpath.png`` and ``comparison.png``; for a many-body
        run also ``structure.png`` (3D, by height), ``structure_temperature.png``,
        ``layers.png`` and ``deposit_charge.png``.
    exports : iterable of {"vtk", "mat"}
        ``vtk/`` (the bed, the landed droplets and a time series) and ``result.mat``.
    animation : {"mp4", "gif"}, optional
        Write ``print.<animation>``.
    frames : int, optional
        Frames of the animation and of the VTK series (default: 25 per second of the run).
    threads : int, optional
    progress : bool
        Show the progress of the VTK frames and the animation.

    Returns
    -------
    list of Result
        The run, and the run without the charged bed when compared.

    Raises
    ------
    InputError
        An unknown export or animation, or a scenario none of whose droplets could be
        integrated (then nothing is written).
    """
    exports = set(exports)
    if not exports <= set(EXPORTS):
        raise InputError(f"--export: '{sorted(exports - set(EXPORTS))[0]}' is not vtk | mat")
    if animation not in (None, *ANIMATIONS):
        raise InputError(f"--animate: '{animation}' is not mp4 | gif")
    out = Path(out)
    record = recording_interval(scenario) if animation or "vtk" in exports else 0.0
    results = [simulate(scenario, field=field, record_interval=record, threads=threads)]
    first = results[0].status
    if first.size and np.all(first == FAILED):  # before the comparison run: no use for it
        unstable = unstable_step_warning(scenario)
        why = f"; {unstable}" if unstable else ""
        raise InputError(f"scenario: no droplet could be integrated ({FAILED_CAUSES}){why}; "
                         "nothing was written")
    if compare and field and scenario.physics.electric != "off":
        results.append(simulate(scenario, field=False, record_interval=record,
                                threads=threads))
    result = results[0]
    result.save(out)
    if figures:
        plots.save(plots.pattern(result), out / "pattern.png")
        plots.save(plots.toolpath(result), out / "toolpath.png")
        if len(results) == 2:
            plots.save(plots.comparison(*results), out / "comparison.png")
        if result.deposits is not None:  # a many-body run: the printed structure
            plots.save(plots.structure(result), out / "structure.png")
            plots.save(plots.structure(result, color="temperature"),
                       out / "structure_temperature.png")
            plots.save(plots.layers(result), out / "layers.png")
            plots.save(plots.deposit_charge(result), out / "deposit_charge.png")
    count = frames or io.default_frames(scenario.end_time())
    if "mat" in exports:
        io.export_matlab(result, out / "result.mat")
    if "vtk" in exports:
        with Progress(count, "VTK frames", unit="frame", enabled=progress) as bar:
            io.export_vtk(result, out / "vtk", frames=count, progress=bar.update)
    if animation:
        titles = ["with the charged bed", "without"][: len(results)]
        animate(results, out / f"print.{animation}", titles=titles, frames=count,
                progress=progress)
    return results


def write_tolerance(study: ToleranceStudy, out: str | Path) -> None:
    """Write a fault-tolerance study to a folder: ``tolerance.json`` (its summary),
    ``tolerance.csv`` (one row per sample: cost Pi, RMS deviation in m and fraction on
    the bed, with and without the charged bed) and ``tolerance.png``."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    atomic.write_text(folder / "tolerance.json", json.dumps(study.summary(), indent=2) + "\n")
    rows = ["sample,pi_with,pi_without,deviation_with_m,deviation_without_m,on_bed_with,"
            "on_bed_without"]
    for i in range(study.samples):
        rows.append(",".join([str(i)] + [repr(float(d[s][i])) for d in (
            study.pi, study.deviation, study.on_bed) for s in SETTINGS]))
    atomic.write_text(folder / "tolerance.csv", "\n".join(rows) + "\n")
    plots.save(plots.tolerance(study), folder / "tolerance.png")
