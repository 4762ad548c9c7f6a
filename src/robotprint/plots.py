"""Every figure the package draws: patterns, tool paths, comparisons, temperatures,
convergence, deposition snapshots, fault-tolerance histograms.

Each function returns a :class:`matplotlib.figure.Figure` built without pyplot, so no
backend is switched: a script saves it with :func:`save`, a notebook shows it as it is.
Top-down views put x across and z up; every colour bar says what its colours mean.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import LogLocator, MaxNLocator, NullFormatter

from robotprint import atomic
from robotprint.errors import DrawingError
from robotprint.physics.kinematics import arm_joints

if TYPE_CHECKING:  # pragma: no cover
    from robotprint.results import Result
    from robotprint.tolerance import ToleranceStudy


def new_figure(**kwargs: Any) -> Figure:
    """A figure with an Agg canvas (so it can be drawn and saved without pyplot)."""
    fig = Figure(**kwargs)
    FigureCanvasAgg(fig)
    return fig


#: Colour map of the pixel charge: diverging, centred at 0 (red +, blue -).
CHARGE_CMAP = "RdBu_r"


def field_acts(scenario: Any, field_on: bool = True) -> bool:
    """Whether the pixels' field acts on the droplets (the run's switch and the
    scenario's ``physics.electric``)."""
    return bool(field_on) and scenario.physics.electric != "off"


def draw_bed(ax: Axes, scenario: Any, three_d: bool = False, field_on: bool = True,
             colorbar: bool = True) -> Any:
    """Draw the bed boundary and its pixels; return the pixels' colour artist or None.

    Pixels that are on are filled diamonds; a table of per-pixel charges
    (``bed.pixel_charge`` as an n x n table) colours them by charge with a diverging
    colour map centred at 0 C (blue negative, red positive) and, with ``colorbar``, a
    colour bar "pixel charge [C]"; one charge for every pixel is magenta, its value in
    the legend. Pixels that are off
    are hollow grey diamonds. When the field does not act (``field_on`` False or
    ``physics.electric = "off"``) every pixel is drawn hollow and pale, labelled
    "pixels (field off)": no "charged pixels" entry appears in the legend.
    """
    pos, charge = scenario.pixel_positions(), scenario.pixel_charges()
    half = scenario.bed.size / 2
    on = charge != 0
    edge = np.array([[-half, -half], [half, -half], [half, half], [-half, half], [-half, -half]])
    x, z = pos[:, 0], pos[:, 2]

    def scatter(mask: np.ndarray, **kwargs: Any) -> Any:
        if three_d:
            return ax.scatter(x[mask], z[mask], 0 * x[mask], **kwargs)
        return ax.scatter(x[mask], z[mask], zorder=3, **kwargs)

    if three_d:
        ax.plot(edge[:, 0], edge[:, 1], 0 * edge[:, 0], "k-", lw=1, label="bed boundary")
    else:
        ax.plot(edge[:, 0], edge[:, 1], "k-", lw=1, label="bed boundary")
    size = 14 if three_d else 18
    if not field_acts(scenario, field_on):
        scatter(np.ones_like(on), marker="D", s=size, facecolors="none", edgecolors="0.75",
                label="pixels (field off)")
        return None
    art = None
    if isinstance(scenario.bed.pixel_charge, list) and on.any() and np.ptp(charge[on]) > 0:
        limit = float(np.max(np.abs(charge[on])))
        art = scatter(on, marker="D", s=size, c=charge[on], cmap=CHARGE_CMAP, vmin=-limit,
                      vmax=limit, edgecolors="0.2", linewidths=0.4,
                      label="charged pixels (colour: charge)")
        if colorbar:
            bar = ax.figure.colorbar(art, ax=ax, shrink=0.8, pad=0.02)
            bar.set_label("pixel charge [C]", fontsize=8)
            bar.ax.tick_params(labelsize=7)
    elif on.any():
        value = float(charge[on][0])
        scatter(on, marker="D", s=size, c="m", edgecolors="0.2", linewidths=0.4,
                label=f"charged pixels ({value:.3g} C each)")
    if (~on).any():
        scatter(~on, marker="D", s=size, facecolors="none", edgecolors="0.5",
                label="pixels off")
    return art


def _legend_below(ax: Axes, columns: int = 3) -> None:
    """The legend under the axes, outside the pixels and the pattern."""
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=columns, fontsize=7,
              frameon=False)


def pattern(result: Result, ax: Axes | None = None, color: str = "flight_time",
            title: str | None = None, fit: bool = False) -> Figure:
    """Top-down (z-x) view of where the droplets landed, coloured by flight time (s), or
    by ``color="landing_temperature"`` or ``"final_temperature"`` (K), over the bed.

    With ``fit`` the axes fit the landed pattern (with a margin) rather than the bed
    and the pattern together.
    """
    fig = ax.figure if ax is not None else new_figure(figsize=(6.6, 6.0), layout="constrained")
    ax = ax or fig.add_subplot()
    landed = result.landed
    pos = result.landing_position[landed]
    values = getattr(result, color)[landed]
    label = {"flight_time": "droplet flight time [s]",
             "final_temperature": "droplet temperature at the end [K]",
             "landing_temperature": "droplet landing temperature [K]"}.get(color, color)
    draw_bed(ax, result.scenario, field_on=result.field_on)
    cmap = "viridis" if color == "flight_time" else "inferno"
    art = ax.scatter(pos[:, 0], pos[:, 2], c=values, s=6, cmap=cmap, zorder=4,
                     label="landed droplets (colour: " + label.split(" [")[0] + ")")
    bar = fig.colorbar(art, ax=ax, shrink=0.8, pad=0.02)
    bar.set_label(label, fontsize=8)
    bar.ax.tick_params(labelsize=7)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    if fit and pos.size:
        lo, hi = pos.min(axis=0), pos.max(axis=0)
        centre = (lo + hi) / 2
        half = max(float(np.max(hi - lo)) / 2 * 1.12, 1e-4)
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[2] - half, centre[2] + half)
    ax.set_aspect("equal", adjustable="box")
    ax.xaxis.set_major_locator(MaxNLocator(nbins=6))
    ax.yaxis.set_major_locator(MaxNLocator(nbins=6))
    summary = result.summary()
    ax.set_title(title or f"{result.scenario.name}: {landed.sum()} of {result.count} landed, "
                 f"{100 * summary['on_bed_fraction']:.0f}% on the bed", fontsize=9)
    _legend_below(ax, columns=2)
    return fig


def toolpath(result: Result) -> Figure:
    """3D tool path of the dispenser (start and end marked) with the printed pattern and
    its first and last droplet."""
    fig = new_figure(figsize=(8.2, 6.4))
    ax = fig.add_subplot(projection="3d")
    path = result.release_position
    ax.plot(path[:, 0], path[:, 2], path[:, 1], "r-", lw=1, label="dispenser tool path")
    ax.scatter(*path[0, [0, 2, 1]], c="g", s=50, marker="o", label="tool path start")
    ax.scatter(*path[-1, [0, 2, 1]], c="k", s=50, marker="s", label="tool path end")
    landed = np.flatnonzero(result.landed)
    pos = result.landing_position
    ax.scatter(pos[landed, 0], pos[landed, 2], pos[landed, 1], s=3, c="tab:orange",
               alpha=0.6, label="printed pattern")
    if landed.size:
        ax.scatter(*pos[landed[0], [0, 2, 1]], c="lime", s=60, marker="*", label="first droplet")
        ax.scatter(*pos[landed[-1], [0, 2, 1]], c="purple", s=60, marker="*",
                   label="last droplet")
    draw_bed(ax, result.scenario, three_d=True, field_on=result.field_on, colorbar=False)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(nbins=4))
    ax.tick_params(labelsize=7)
    ax.set_xlabel("x [m]", labelpad=6)
    ax.set_ylabel("z [m]", labelpad=6)
    ax.set_zlabel("y [m]", labelpad=4)
    ax.view_init(elev=30, azim=-60)
    ax.legend(loc="center left", bbox_to_anchor=(1.04, 0.5), fontsize=7, frameon=False)
    ax.set_title(f"{result.scenario.name}: tool path and pattern", fontsize=9)
    fig.subplots_adjust(left=0.02, right=0.72, bottom=0.05, top=0.95)
    return fig


def comparison(with_field: Result, without_field: Result,
               names: tuple[str, str] = ("with the charged bed", "without the charged bed"),
               ) -> Figure:
    """Two patterns side by side, by default with and without the charged bed; each panel
    fits its own pattern (the axes are not shared: the two patterns differ in size).
    ``names``: what each panel is, the start of its title."""
    fig = new_figure(figsize=(12.5, 6.2), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, res, name in zip(axes, (with_field, without_field), names, strict=True):
        s = res.summary()
        landed = ("none landed" if s["spread"] is None else
                  f"spread {s['spread']:.3f} m, mean flight time {s['mean_flight_time']:.3f} s")
        pattern(res, ax=ax, fit=True,
                title=f"{name}: {100 * s['on_bed_fraction']:.0f}% on the bed"
                f"\n{landed}")
    return fig


def side_by_side(results: list[Result], titles: list[str]) -> Figure:
    """Top-down patterns of several prints side by side, each over its own bed (the
    pixels drawn as in :func:`pattern`)."""
    fig = new_figure(figsize=(5.2 * len(results), 5.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(results)))
    for ax, res, title in zip(axes, results, titles, strict=True):
        pattern(res, ax=ax, title=title)
    return fig


def landing_temperatures(results: list[Result], names: list[str]) -> Figure:
    """Landing temperatures: each result's pattern coloured by the temperature at which
    each droplet reached the bed (K), and their histograms (one colour per result)."""
    fig = new_figure(figsize=(5.2 * (len(results) + 1), 5.4), layout="constrained")
    axes = fig.subplots(1, len(results) + 1)
    colours = ["tab:blue", "tab:red", "tab:green"]
    for ax, res, name in zip(axes, results, names, strict=False):
        pattern(res, ax=ax, color="landing_temperature", fit=True,
                title=f"{name}: landing temperature")
    hist = axes[-1]
    everything = np.concatenate([r.landing_temperature[r.landed] for r in results])
    edges = np.histogram_bin_edges(everything, bins=40) if everything.size else 10
    for res, name, colour in zip(results, names, colours, strict=False):
        values = res.landing_temperature[res.landed]
        if values.size:
            hist.hist(values, bins=edges, alpha=0.6, color=colour,
                      label=f"{name} (median {np.median(values):.1f} K)")
    hist.xaxis.set_major_locator(MaxNLocator(nbins=5))
    hist.set_xlabel("landing temperature [K]")
    hist.set_ylabel("droplets")
    hist.set_title("distribution of landing temperatures", fontsize=9)
    hist.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13), frameon=False)
    return fig


def temperature_table(results: list[Result], names: list[str]) -> list[list[str]]:
    """Rows of a landing-temperature table: min, median, mean and max of the landing
    temperature of the landed droplets, and their mean temperature at the end (K)."""
    rows = []
    for res, name in zip(results, names, strict=True):
        values = res.landing_temperature[res.landed]
        if not values.size:
            rows.append([name, "-", "-", "-", "-", "-"])
            continue
        final = res.final_temperature[res.landed]
        rows.append([name, f"{values.min():.1f}", f"{np.median(values):.1f}",
                     f"{values.mean():.1f}", f"{values.max():.1f}", f"{final.mean():.1f}"])
    return rows


TEMPERATURE_HEADER = ["", "min landing [K]", "median landing [K]", "mean landing [K]",
                      "max landing [K]", "mean at the end of the run [K]"]


@contextmanager
def drawing(name: str) -> Iterator[None]:
    """Turn Matplotlib's failure to draw (its ticks or layout overflow, as for coordinates
    near the largest float) into a :class:`DrawingError` naming the figure's file."""
    try:
        # Matplotlib's own overflow warnings would precede the one line of the error
        with np.errstate(over="ignore", invalid="ignore"):
            yield
    except (ValueError, ArithmeticError) as exc:
        raise DrawingError(f"cannot draw '{name}' (Matplotlib: {type(exc).__name__}: "
                           f"{exc}), perhaps for coordinates too large to plot") from exc


def save(fig: Figure, path: str | Path, dpi: int = 120) -> Path:
    """Save a figure atomically (the format follows the suffix).

    Raises
    ------
    DrawingError
        If Matplotlib cannot draw it (its ticks or layout overflow); nothing is written.
    """
    path = Path(path)
    with drawing(path.name):
        if fig.get_layout_engine() is not None:
            fig.canvas.draw()  # a first pass: constrained layout settles over two draws
        with atomic.atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    return path


def convergence(history: dict[str, np.ndarray], title: str = "GA convergence",
                refined: float | None = None) -> Figure:
    """Cost of the best design, mean of the parents and mean of the population per
    generation; with ``refined``, the cost after the refinement as a marker and a dotted
    line at the last generation, labelled "after refinement". Where strings were dropped
    early (``history["pruned"]``), their costs are lower bounds, and so is the
    population's mean: its label says so."""
    fig = new_figure(figsize=(6.4, 4.6), layout="constrained")
    ax = fig.subplots()
    gen = history["generation"]
    pruned = np.any(np.asarray(history.get("pruned", [0])) > 0)
    ax.semilogy(gen, history["best"], "b-", label="best design")
    ax.semilogy(gen, history["mean_parents"], "g-", label="mean of parents")
    ax.semilogy(gen, history["mean_population"], "r-",
                label="mean of population" + (" (a lower bound: strings dropped early "
                                              "count their partial cost)" if pruned else ""))
    _cost_axes(ax, gen[-1], refined, history["best"])
    ax.set_title(title, fontsize=9)
    return fig


def _cost_axes(ax: Axes, last_generation: float, refined: float | None,
               best: np.ndarray) -> None:
    """Axes of a cost-per-generation plot: integer generations, a log cost, a grid, the
    legend, and the refined cost (when given and finite) at the last generation."""
    if refined is not None and np.isfinite(refined):
        _mark_refined(ax, last_generation, refined, best)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True, nbins=8))
    ax.set_xlabel("generation")
    ax.set_ylabel("cost Pi")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="best")


def _mark_refined(ax: Axes, generation: float, refined: float, best: np.ndarray) -> None:
    """The cost after the refinement at the last generation: a star and a dotted line (a
    cost of 0, which a log axis cannot show, as a triangle at the bottom)."""
    positive = np.asarray(best)[np.asarray(best) > 0]
    if refined > 0:
        ax.axhline(refined, color="k", ls=":", lw=1)
        ax.semilogy([generation], [refined], "k*", ms=11,
                    label=f"after refinement (Pi = {refined:.3g})")
    elif positive.size:
        ax.semilogy([generation], [positive.min() / 10], "kv", ms=9,
                    label="after refinement (Pi = 0, drawn at the bottom)")


def pattern_over_target(generated: np.ndarray, target: np.ndarray, scenario: Any = None,
                        title: str = "best design over the target") -> Figure:
    """Top-down view of a generated pattern (N, 3) over the target (N, 3)."""
    fig = new_figure(figsize=(6.4, 6.0), layout="constrained")
    ax = fig.subplots()
    if scenario is not None:
        draw_bed(ax, scenario)
    ax.plot(target[:, 0], target[:, 2], "b-", lw=2.5, alpha=0.5, label="target")
    ax.plot(generated[:, 0], generated[:, 2], "r--", lw=1, label="best design")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.xaxis.set_major_locator(MaxNLocator(nbins=6))
    ax.yaxis.set_major_locator(MaxNLocator(nbins=6))
    _legend_below(ax)
    ax.set_title(title, fontsize=9)
    return fig


def gradient_convergence(history: dict[str, np.ndarray],
                         first_stage: dict[str, np.ndarray] | None = None,
                         title: str = "gradient convergence") -> Figure:
    """Pi at every evaluation of the gradient optimizer (dots, one colour per start) and
    the best so far (blue line), against evaluations; with ``first_stage`` (a GA history),
    the hybrid's first stage before it (green), the gradient's evaluations counted after
    the first stage's."""
    fig = new_figure(figsize=(6.4, 4.6), layout="constrained")
    ax = fig.subplots()
    offset = 0.0
    if first_stage is not None and len(first_stage.get("evaluations", ())):
        ax.semilogy(first_stage["evaluations"], first_stage["best"], "g-",
                    label="first stage (GA on the scalars): best")
        offset = float(first_stage["evaluations"][-1])
    evaluations = np.asarray(history["evaluation"], dtype=float) + offset
    starts = np.asarray(history["start"], dtype=int)
    pi = np.asarray(history["pi"], dtype=float)
    for start in np.unique(starts):
        here = starts == start
        ax.semilogy(evaluations[here], pi[here], ".", ms=3, alpha=0.6,
                    label=f"start {start + 1}: Pi at each evaluation")
    ax.semilogy(evaluations, history["best"], "b-", lw=1.5, label="best so far")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True, nbins=8))
    ax.set_xlabel("evaluations (cost and gradient)" if offset == 0 else
                  "evaluations (first stage, then cost and gradient)")
    ax.set_ylabel("cost Pi")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    ax.set_title(title, fontsize=9)
    return fig


def optimizers_compared(progress: dict[str, dict[str, np.ndarray]],
                        title: str = "optimizers on the same problem") -> Figure:
    """The best Pi so far of several optimizers against wall time (left) and evaluations
    (right); ``progress`` maps a name to ``OptimizeResult.progress``."""
    fig = new_figure(figsize=(9.0, 4.0), layout="constrained")
    axes = fig.subplots(1, 2, sharey=True)
    for name, trace in progress.items():
        for ax, key in zip(axes, ("wall_time", "evaluations"), strict=True):
            ax.semilogy(trace[key], trace["best"], "-", lw=1.5, label=name)
    axes[0].set_xlabel("wall time [s]")
    axes[1].set_xlabel("evaluations (a gradient's evaluation counted once)")
    axes[0].set_ylabel("best cost Pi so far")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
    axes[1].legend(fontsize=8, loc="best")
    fig.suptitle(title, fontsize=9)
    return fig


def charge_map(scenario: Any, landing: np.ndarray | None = None,
               target: np.ndarray | None = None, title: str = "pixel charges",
               ax: Axes | None = None) -> Figure:
    """The bed's pixel charges as a map (top-down, x across, z up; a diverging colour map
    centred at 0 C: blue negative, red positive), optionally with the target (grey line)
    and a printed pattern (black dots) over it."""
    if ax is None:
        fig = new_figure(figsize=(6.0, 5.4), layout="constrained")
        ax = fig.subplots()
    else:
        fig = ax.figure
    n, half = scenario.bed.pixels, scenario.bed.size / 2
    charge = scenario.pixel_charges().reshape(n, n, order="F")  # [z][x]
    spacing = scenario.bed.size / (n - 1) if n > 1 else scenario.bed.size
    limit = float(np.max(np.abs(charge))) or 1.0
    edge = half + spacing / 2
    image = ax.imshow(charge, origin="lower", extent=(-edge, edge, -edge, edge),
                      cmap=CHARGE_CMAP, vmin=-limit, vmax=limit, interpolation="nearest")
    bar = fig.colorbar(image, ax=ax, shrink=0.85, pad=0.02)
    bar.set_label("pixel charge [C]", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    if target is not None:
        ax.plot(target[:, 0], target[:, 2], "-", color="0.4", lw=2, alpha=0.7, label="target")
    if landing is not None:
        ax.plot(landing[:, 0], landing[:, 2], "k.", ms=2, label="printed")
    if target is not None or landing is not None:
        _legend_below(ax, columns=2)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    return fig


def top_four(history: dict[str, np.ndarray], top_history: np.ndarray,
             refined: float | None = None) -> Figure:
    """The best design's cost per generation (red) and the mean of the top four designs
    (green); with ``refined``, the cost after the refinement (black star)."""
    fig = new_figure(figsize=(6.5, 4.3), layout="constrained")
    ax = fig.subplots()
    gen = history["generation"]
    ax.semilogy(gen, history["best"], "r-", label="best design")
    ax.semilogy(gen, np.asarray(top_history).mean(axis=1), "g-", label="mean of the top four")
    _cost_axes(ax, gen[-1], refined, history["best"])
    return fig


def snapshots(result: Result, times: Any, title: str) -> Figure:
    """The print at several times (six at most): droplets in flight and on the bed in 3D,
    coloured by temperature (K, from the bed's to the robot's), the arm drawn in grey.
    The result must have recorded trajectories."""
    sc = result.scenario
    fig = new_figure(figsize=(13, 8))
    lo_t, hi_t = sc.bed.temperature, sc.droplet.initial_temperature
    half = sc.bed.size / 2
    art = None
    times = np.asarray(times, dtype=float).ravel()
    order = np.argsort(times, kind="stable")
    cooled = dict(zip(order.tolist(), (theta for _, theta in
                                       result.temperatures_along(times[order])), strict=True))
    for k, t in enumerate(times):
        ax = fig.add_subplot(2, 3, k + 1, projection="3d")
        present, pos = result.positions_at(float(t))
        theta = cooled[k]
        art = ax.scatter(pos[present, 0], pos[present, 2], pos[present, 1], s=5,
                         c=theta[present], cmap="coolwarm", vmin=lo_t, vmax=hi_t)
        arm = arm_joints(sc.arm, min(float(t), sc.numerics.duration))
        ax.plot(arm[:, 0], arm[:, 2], arm[:, 1], "o-", color="0.3", lw=2)
        draw_bed(ax, sc, three_d=True, field_on=result.field_on, colorbar=False)
        ax.set_xlim(-half, half)
        ax.set_ylim(-half, half)
        ax.set_zlim(0, max(float(np.max(result.release_position[:, 1])), 0.1))
        ax.set_title(f"t = {t:.3g} s", fontsize=9)
        ax.set_xlabel("x [m]", fontsize=7)
        ax.set_ylabel("z [m]", fontsize=7)
        ax.set_zlabel("y [m]", fontsize=7)
        ax.tick_params(labelsize=6)
        for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
            axis.set_major_locator(MaxNLocator(nbins=4))
    bar = fig.colorbar(art, ax=fig.axes, shrink=0.6)
    bar.set_label("droplet temperature [K]", fontsize=8)
    fig.suptitle(title, fontsize=10)
    return fig


def zoom(result: Result) -> Figure:
    """The landed droplets near the charged pixels, coloured by their temperature at the
    end of the run (K)."""
    sc = result.scenario
    fig = new_figure(figsize=(6.5, 6.0), layout="constrained")
    ax = fig.subplots()
    draw_bed(ax, sc, field_on=result.field_on)
    landed = result.landed
    pos = result.landing_position[landed]
    art = ax.scatter(pos[:, 0], pos[:, 2], c=result.final_temperature[landed], s=8,
                     cmap="coolwarm", vmin=sc.bed.temperature,
                     vmax=sc.droplet.initial_temperature, zorder=4,
                     label="landed droplets (colour: temperature at the end)")
    on = sc.pixel_positions()[sc.pixel_charges() != 0]
    pad = 0.15 * sc.bed.size
    points = np.concatenate([pos, on]) if on.size else pos
    if points.size:
        lo, hi = points.min(0) - pad, points.max(0) + pad
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[2], hi[2])
    ax.set_aspect("equal")
    fig.colorbar(art, ax=ax).set_label("droplet temperature at the end of the run [K]",
                                       fontsize=8)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2,
              frameon=False)
    ax.set_title("zoom on the electrified pattern at the end of the run", fontsize=9)
    return fig


def tolerance(study: ToleranceStudy) -> Figure:
    """Histograms of Pi and of the deviation from the unperturbed print, with and without
    the bed (blue: with the charged bed, red: without)."""
    fig = new_figure(figsize=(11, 4.4), layout="constrained")
    axes = fig.subplots(1, 2)
    colours = {"with": "tab:blue", "without": "tab:red"}
    panels = ((study.pi, "Pi against the unperturbed print"),
              (study.deviation, "RMS deviation from the unperturbed print [m]"))
    for ax, (values, label) in zip(axes, panels, strict=True):
        lo = min(v.min() for v in values.values())
        hi = max(v.max() for v in values.values())
        bins = np.geomspace(max(lo, 1e-12), hi * 1.0001, 25) if lo > 0 else 25
        for s in ("with", "without"):
            ax.hist(values[s], bins=bins, alpha=0.6, color=colours[s],
                    label=f"{s} the charged bed (median {np.median(values[s]):.3g})")
        if lo > 0:
            ax.set_xscale("log")
            decades = np.log10(hi / max(lo, 1e-300))
            ax.xaxis.set_major_locator(LogLocator(subs=(1.0,) if decades > 1.5 else
                                                  (1.0, 2.0, 5.0), numticks=6))
            ax.xaxis.set_minor_locator(LogLocator(subs="auto", numticks=12))
            ax.xaxis.set_minor_formatter(NullFormatter())
        else:
            ax.xaxis.set_major_locator(MaxNLocator(nbins=5))
        ax.yaxis.set_major_locator(MaxNLocator(integer=True, nbins=6))
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=1,
                  frameon=False)
    fig.suptitle(f"{study.scenario.name}: {study.samples} perturbed prints (angles "
                 f"{study.angle_noise:g} rad, rates {100 * study.rate_noise:g} %, extrusion "
                 f"{100 * study.extrusion_noise:g} %)", fontsize=9)
    return fig


# ---- many-body printing: the printed structure -------------------------------------------
def _deposits(result: Result):
    if result.deposits is None:
        raise ValueError("result: this figure needs a many-body run (physics.interactions "
                         "or physics.deposition = 'stack')")
    return result.deposits


def structure(result: Result, color: str = "height", ax: Axes | None = None,
              title: str | None = None) -> Figure:
    """The printed structure in 3D: every deposit at its resting centre, coloured by its
    height (mm, ``color="height"``) or its temperature at the end (K, ``"temperature"``).
    Axes in mm; the vertical axis is stretched so that layers show."""
    d = _deposits(result)
    fig = ax.figure if ax is not None else new_figure(figsize=(6.6, 5.4), layout="constrained")
    ax = ax or fig.add_subplot(projection="3d")
    pos = d.position[d.landed] * 1e3
    if color == "height":
        values, label, cmap = d.height[d.landed] * 1e3, "deposit height [mm]", "viridis"
    else:
        values, label, cmap = d.temperature[d.landed], "deposit temperature at the end [K]", \
            "inferno"
    art = ax.scatter(pos[:, 0], pos[:, 2], pos[:, 1], c=values, s=4, cmap=cmap,
                     depthshade=False)
    bar = fig.colorbar(art, ax=ax, shrink=0.7, pad=0.08)
    bar.set_label(label, fontsize=8)
    bar.ax.tick_params(labelsize=7)
    ax.set_xlabel("x [mm]", fontsize=8)
    ax.set_ylabel("z [mm]", fontsize=8)
    ax.set_zlabel("y [mm]", fontsize=8)
    ax.tick_params(labelsize=7)
    s = d.summary()
    ax.set_title(title or f"{result.scenario.name}: {s.get('deposits', 0)} deposits, "
                 f"{s.get('layers', 0)} layers, top {1e3 * s.get('max_height', 0):.2f} mm",
                 fontsize=9)
    return fig


def layers(result: Result, count: int = 4) -> Figure:
    """The structure layer by layer, top-down (x across, z up): the first ``count``
    layers (0 on the bed), each deposit coloured by its temperature at the end (K)."""
    d = _deposits(result)
    layer = d.layer
    shown = [k for k in range(int(layer.max()) + 1)][:count] if d.landed.any() else []
    fig = new_figure(figsize=(3.0 * max(len(shown), 1) + 1.0, 3.4), layout="constrained")
    axes = fig.subplots(1, max(len(shown), 1), squeeze=False)[0]
    landed = d.landed
    lo = float(d.temperature[landed].min()) if landed.any() else 0.0
    hi = float(d.temperature[landed].max()) if landed.any() else 1.0
    art = None
    pos = d.position * 1e3
    for ax, k in zip(axes, shown, strict=False):
        mine = layer == k
        art = ax.scatter(pos[mine, 0], pos[mine, 2], c=d.temperature[mine], s=5,
                         cmap="inferno", vmin=lo, vmax=max(hi, lo + 1e-9))
        ax.set_title(f"layer {k}: {int(mine.sum())} deposits", fontsize=8)
        ax.set_xlabel("x [mm]", fontsize=8)
        ax.set_aspect("equal", adjustable="datalim")
        ax.tick_params(labelsize=7)
    axes[0].set_ylabel("z [mm]", fontsize=8)
    if art is not None:
        bar = fig.colorbar(art, ax=list(axes), shrink=0.8)
        bar.set_label("deposit temperature at the end [K]", fontsize=8)
    return fig


def deposit_charge(result: Result, bins: int = 60, name: str | None = None) -> Figure:
    """The deposited charge on the bed, top-down: the deposits' charge at the end of the
    run per unit area of the bed, C/m^2, on a bins x bins grid over the deposits; the
    title gives the total, and the part inside the pixel square. ``name``: the run's, for
    the title (default: its scenario's)."""
    d = _deposits(result)
    fig = new_figure(figsize=(6.0, 5.2), layout="constrained")
    ax = fig.add_subplot()
    pos = d.position[d.landed]
    if pos.size:
        lo, hi = pos[:, [0, 2]].min(axis=0), pos[:, [0, 2]].max(axis=0)
        half = max(float(np.max(hi - lo)) / 2 * 1.05, 1e-3)
        centre = (lo + hi) / 2
        edges_x = np.linspace(centre[0] - half, centre[0] + half, bins + 1)
        edges_z = np.linspace(centre[1] - half, centre[1] + half, bins + 1)
        total, _, _ = np.histogram2d(pos[:, 0], pos[:, 2], [edges_x, edges_z],
                                     weights=d.charge[d.landed])
        area = (edges_x[1] - edges_x[0]) * (edges_z[1] - edges_z[0])
        art = ax.pcolormesh(edges_x, edges_z, total.T / area, cmap="magma", shading="flat")
        bar = fig.colorbar(art, ax=ax, shrink=0.8)
        bar.set_label("deposited charge [C/m^2]", fontsize=8)
        ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("z [m]")
    half = result.scenario.bed.size / 2
    inside = d.landed & (np.abs(d.position[:, 0]) <= half) & (np.abs(d.position[:, 2]) <= half)
    ax.set_title(f"{name or result.scenario.name}: charge on the bed at the end\n"
                 f"{d.charge[d.landed].sum():.3g} C in all, {d.charge[inside].sum():.3g} C "
                 "inside the pixel square", fontsize=9)
    return fig


def height_over_time(results: list[Result], names: list[str], points: int = 200) -> Figure:
    """The structure's highest point (mm) against time (s), one line per result."""
    fig = new_figure(figsize=(6.2, 3.8), layout="constrained")
    ax = fig.add_subplot()
    for result, name in zip(results, names, strict=True):
        d = _deposits(result)
        times = np.linspace(0.0, result.scenario.end_time(), points)
        ax.plot(times, 1e3 * d.height_profile(times), label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("highest deposit [mm]")
    ax.set_title("Height of the printed structure over time", fontsize=9)
    ax.legend(fontsize=8)
    return fig


def landing_shift(reference: Result, other: Result, name: str) -> Figure:
    """How far each droplet's landing point moves (m, log scale) from ``reference`` to
    ``other``, as a histogram over the droplets that landed in both."""
    both = reference.landed & other.landed
    shift = np.linalg.norm(other.landing_position - reference.landing_position, axis=1)[both]
    fig = new_figure(figsize=(6.2, 3.6), layout="constrained")
    ax = fig.add_subplot()
    positive = shift[shift > 0]
    if positive.size:
        edges = np.logspace(np.log10(positive.min()), np.log10(positive.max()) + 1e-9, 40)
        ax.hist(positive, bins=edges, color="C0")
        ax.set_xscale("log")
    ax.set_xlabel("landing shift [m]")
    ax.set_ylabel("droplets")
    ax.set_title(f"{name}: median {np.median(shift) if shift.size else 0:.2g} m, max "
                 f"{shift.max() if shift.size else 0:.2g} m", fontsize=9)
    return fig
