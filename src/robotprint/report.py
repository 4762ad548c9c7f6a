"""``robotprint reproduce``: every figure and table of the module, measured, in one report.

Writes ``report.md`` with its figures in ``figures/``, a self-contained ``report.html``
(figures embedded) and its tables as CSV files in ``tables/``, section by section:

1. The module's worked example: deposition snapshots coloured by temperature with and
   without the charged bed, and a zoom on the electrified pattern.
2. The worked example's design search: the GA on its full model, its convergence and its
   best designs (up to ten).
3. The assignment's Part 1 on its printer: the pattern, the tool path, why the pattern
   looks as it does and what the charged bed changes, from measured numbers.
4. The assignment's Part 2 on the given target (the course's file) or on one it makes.
5. The errata that change numbers, each with its effect measured.
6. A fault-tolerance study (Monte Carlo over robot inaccuracy).
7. A large bed (64 x 64 pixels) that prints what a 10 x 10 bed cannot, and the fast field
   solver against the direct sum on it.
8. Many-body printing: the assignment's printer with interactions and deposited charge,
   droplets charged near their Rayleigh limit, and a ring printed ten times.
9. Designing the bed: 100 pixel charges found by exact gradients make the arm's circle
   print squares, against CMA-ES and the GA on the same problem.

Every number in the text is computed by this run; nothing is fixed prose.
"""

from __future__ import annotations

import base64
import csv
import html
import importlib
import io
import json
import platform
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import robotprint as rp
from robotprint import atomic, plots
from robotprint.animate import animate
from robotprint.forward import droplet_spacing
from robotprint.freefall import DERIVATION
from robotprint.integrate.status import FAILED
from robotprint.physics.electrostatics import EPSILON_0
from robotprint.progress import Progress
from robotprint.results import outcomes_text
from robotprint.tolerance import tolerance_study

TRUTH_EXAMPLE = {"arm.rates[0]": 10.0, "arm.rates[1]": 1.0, "arm.rates[2]": 10.0,
                 "extrusion.velocity[1]": -1.0, "bed.pixel_charge": -1e-7}


@dataclass
class Report:
    """Blocks of a report, rendered to Markdown and to self-contained HTML."""

    folder: Path
    blocks: list[tuple[str, Any]] = field(default_factory=list)
    figures: int = 0
    links: dict[str, str] = field(default_factory=dict)  # text in paragraphs -> its URL

    def heading(self, text: str, level: int = 2) -> None:
        self.blocks.append(("h", (level, text)))

    def text(self, text: str) -> None:
        self.blocks.append(("p", text))

    def table(self, header: list[str], rows: list[list[Any]]) -> None:
        self.blocks.append(("table", (header, rows)))

    def code(self, text: str) -> None:
        self.blocks.append(("pre", text))

    def figure(self, fig: Any, name: str, caption: str) -> None:
        self.figures += 1
        path = self.folder / "figures" / f"{self.figures:02d}-{name}.png"
        plots.save(fig, path, dpi=100)
        self.blocks.append(("img", (path, caption)))

    def image(self, path: Path, caption: str) -> None:
        """An image written elsewhere (an animation), renamed to carry its figure number."""
        self.figures += 1
        numbered = path.with_name(f"{self.figures:02d}-{path.name}")
        path.replace(numbered)
        self.blocks.append(("img", (numbered, caption)))

    def markdown(self) -> str:
        out = []
        for kind, value in self.blocks:
            if kind == "h":
                out.append("#" * value[0] + " " + value[1])
            elif kind == "p":
                for text, url in self.links.items():
                    value = value.replace(text, f"[{text}]({url})")
                out.append(value)
            elif kind == "pre":
                out.append("```\n" + value.rstrip() + "\n```")
            elif kind == "table":
                header, rows = value
                out.append("| " + " | ".join(header) + " |\n|" + "---|" * len(header))
                out[-1] += "".join("\n| " + " | ".join(str(c) for c in r) + " |" for r in rows)
            elif kind == "img":
                path, caption = value
                rel = path.relative_to(self.folder).as_posix()
                out.append(f"![{caption}]({rel})\n\n*{caption}*")
        return "\n\n".join(out) + "\n"

    def html(self) -> str:
        body = []
        for kind, value in self.blocks:
            if kind == "h":
                body.append(f"<h{value[0]}>{html.escape(value[1])}</h{value[0]}>")
            elif kind == "p":
                text = html.escape(value)
                for name, url in self.links.items():
                    text = text.replace(html.escape(name),
                                        f'<a href="{html.escape(url)}">{html.escape(name)}</a>')
                body.append(f"<p>{text}</p>")
            elif kind == "pre":
                body.append(f"<pre>{html.escape(value)}</pre>")
            elif kind == "table":
                header, rows = value
                head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
                cells = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r)
                                + "</tr>" for r in rows)
                body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{cells}</tbody>"
                            "</table>")
            elif kind == "img":
                path, caption = value
                mime = "image/gif" if path.suffix == ".gif" else "image/png"
                data = base64.b64encode(path.read_bytes()).decode()
                body.append(f'<figure><img src="data:{mime};base64,{data}" '
                            f'alt="{html.escape(caption)}"><figcaption>{html.escape(caption)}'
                            "</figcaption></figure>")
        style = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;"
                 "line-height:1.45}img{max-width:100%}table{border-collapse:collapse;"
                 "margin:1em 0}td,th{border:1px solid #bbb;padding:3px 8px;font-size:90%}"
                 "figure{margin:1.5em 0}figcaption{font-style:italic;font-size:90%}"
                 "pre{background:#f4f4f4;padding:.8em;overflow-x:auto}")
        return ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>robotprint report"
                f"</title><style>{style}</style></head><body>{''.join(body)}</body></html>\n")

    def tables(self) -> dict[str, str]:
        """The report's tables as CSV, in its order.

        Returns
        -------
        dict of str to str
            File name (``NN-<the heading above the table>.csv``, ``NN-table.csv`` under a
            heading with no ASCII letter or digit) to CSV text: the header, then the rows,
            each cell as the report prints it.
        """
        out: dict[str, str] = {}
        heading = "report"
        for kind, value in self.blocks:
            if kind == "h":
                heading = value[1]
            elif kind == "table":
                slug = re.sub(r"[^a-z0-9]+", "-", heading.lower()).strip("-")[:48].strip("-")
                slug = slug or "table"
                text = io.StringIO()
                csv.writer(text, lineterminator="\n").writerows([value[0], *value[1]])
                out[f"{len(out) + 1:02d}-{slug}.csv"] = text.getvalue()
        return out

    def write(self) -> tuple[Path, Path]:
        """Write report.md, report.html and the tables as CSV files in ``tables/``
        (:meth:`tables`); returns (report.md, report.html)."""
        for name, text in self.tables().items():
            atomic.write_text(self.folder / "tables" / name, text)
        md, page = self.folder / "report.md", self.folder / "report.html"
        atomic.write_text(md, self.markdown())
        atomic.write_text(page, self.html())
        return md, page


def _documentation_links() -> dict[str, str]:
    """Links for the pages of docs/ the report names, when the package runs from a clone
    of its repository (the pages beside it); an installed package names them as text."""
    source = Path(rp.__file__).resolve().parents[2] / "docs"
    pages = (source / f"{page}.md" for page in ("errata", "physics", "scenario"))
    return {f"docs/{p.name}": p.as_uri() for p in pages if p.is_file()}


def _fmt(x: float, digits: int = 3) -> str:
    return f"{x:.{digits}g}"


def reproduce(out: str | Path, target: str | Path | None = None, quick: bool = False,
              progress: bool = True, seed: int = 0) -> tuple[Path, Path]:
    """Run everything and write the report; returns (report.md, report.html).

    Parameters
    ----------
    out : folder for the report, its figures and its tables (``tables/``, CSV)
    target : path, optional
        Target for Part 2 (the course's ``robotprint_data.mat``); made from a known
        design when absent.
    quick : bool
        Small budgets (for tests): fewer generations, samples and frames.
    """
    folder = Path(out)
    (folder / "figures").mkdir(parents=True, exist_ok=True)
    report = Report(folder, links=_documentation_links())
    started = time.perf_counter()
    timings: list[tuple[str, float]] = []
    steps = [("worked example", _section_example), ("design search", _section_ga),
             ("Part 1", _part1), ("Part 2", _part2), ("errata", _errata),
             ("fault tolerance", _tolerance), ("large bed", _large_bed),
             ("many-body printing", _many_body), ("bed design", _bed_design)]
    report.heading("robotprint: the module reproduced", 1)
    report.text(f"Made by robotprint {rp.__version__} on "
                f"{platform.node() or 'this machine'} ({platform.processor() or platform.machine()}"
                f", Python {platform.python_version()}), {time.strftime('%Y-%m-%d %H:%M')}. "
                "Every number below is computed by this run; its tables are also in "
                "`tables/`, a CSV file each, numbered in order.")
    if quick:
        report.text("**Quick run** (`robotprint reproduce --quick`): reduced budgets (fewer "
                    "GA generations, no refinement in the design search, fewer Monte Carlo samples "
                    "and animation frames). Its numbers check the pipeline; they are not the "
                    "module's results. Run without `--quick` for those.")
    context = {"target": target, "quick": quick, "seed": seed}
    bar = Progress(len(steps), "report", unit="section", enabled=progress)
    for k, (name, step) in enumerate(steps):
        t0 = time.perf_counter()
        step(report, context)
        timings.append((name, time.perf_counter() - t0))
        bar.update(k + 1, done=name)
    bar.close()
    report.heading("Run time" + (" (quick run)" if quick else ""))
    report.table(["section", "wall time [s]"], [[n, f"{t:.1f}"] for n, t in timings]
                 + [["total", f"{time.perf_counter() - started:.1f}"]])
    return report.write()


# ---- the worked example -------------------------------------------------------------------
#: The surface tension the report's Rayleigh limits take, N/m (a molten metal's).
RAYLEIGH_TENSION = 0.6


def rayleigh_limit(radius: float, tension: float = RAYLEIGH_TENSION) -> float:
    """The Rayleigh limit of a droplet, C: 8 pi (eps_0 gamma R^3)^(1/2), the charge beyond
    which its own repulsion beats its surface tension ``tension`` (N/m); ``radius`` in m."""
    return 8 * np.pi * np.sqrt(EPSILON_0 * tension * radius**3)


def _section_example(report: Report, context: dict) -> None:
    sc = rp.load_scenario("example")
    record = sc.end_time() / 300
    with_field = rp.simulate(sc, record_interval=record)
    without = rp.simulate(sc, field=False, record_interval=record)
    context["example"] = (with_field, without)
    T = sc.numerics.duration
    times = [0.0, T / 6, T / 3, T / 2, 2 * T / 3, T]
    report.heading("1. The worked example: deposition with and without the charged bed")
    a, b = with_field.summary(), without.summary()
    charge = rp.droplet_properties(sc).charge
    limit = rayleigh_limit(sc.droplet.radius)
    report.text(
        f"The worked example's printer ({sc.release_times().size} droplets over T = {T:g} s, dt = "
        f"{sc.numerics.dt:g} s, one droplet every {sc.numerics.release_interval} steps; the "
        "values the module leaves out are stated in the `example` preset and docs/errata.md). "
        "With the charged "
        f"bed {100 * a['on_bed_fraction']:.0f}% of the droplets land on the bed "
        f"(spread {a['spread']:.3f} m, mean flight time {a['mean_flight_time']:.3f} s; the "
        "spread is the RMS distance of the landed droplets from their mean landing point); "
        f"without it {100 * b['on_bed_fraction']:.0f}% (spread {b['spread']:.3f} m, mean "
        f"flight time {b['mean_flight_time']:.3f} s). Robot 400 K, bed 300 K. Each droplet "
        f"carries {charge:.3g} C, the module's charge density taken as given: "
        f"{abs(charge) / limit:.0f} times the Rayleigh limit of a droplet of its radius "
        f"({limit:.2g} C for a surface tension of {RAYLEIGH_TENSION:g} N/m, a molten "
        "metal's), beyond which a real droplet would break up.")
    report.figure(plots.snapshots(with_field, times, "WITH the charged bed: deposition, coloured "
                             "by temperature"), "fig2-4-with-field",
                  "Deposition at t = 0, T/6, T/3, T/2, 2T/3, T with the charged "
                  f"bed. Colour: each droplet's temperature, K (blue {sc.bed.temperature:g} K, "
                  f"the bed's, to red {sc.droplet.initial_temperature:g} K, the release "
                  "temperature); grey: the arm; magenta diamonds: the charged pixels, hollow "
                  "diamonds: pixels off")
    report.figure(plots.zoom(with_field), "fig2-5-zoom",
                  "Zoom on the droplets deposited on the electrified pattern. "
                  "Colour: each droplet's temperature at the end of the run, K (blue cool, "
                  "red hot); magenta diamonds: the charged pixels, hollow: pixels off")
    report.figure(plots.snapshots(without, times, "WITHOUT the charged bed"), "fig2-6-no-field",
                  "The same print without the charged bed. Colour: each "
                  "droplet's temperature, K, as with the bed; pale hollow diamonds: the "
                  "pixels, whose field is off")
    _landing_temperatures(report, [with_field, without],
                          ["with the charged bed", "without the charged bed"],
                          "the worked example",
                          "example")


def _landing_temperatures(report: Report, results: list, names: list[str], what: str,
                          tag: str) -> None:
    """The landing temperatures in words, a table and a figure."""
    sc = results[0].scenario
    words = []
    for res, name in zip(results, names, strict=True):
        values = res.landing_temperature[res.landed]
        if not values.size:
            words.append(f"{name[0].upper() + name[1:]}, no droplet lands")
            continue
        final = res.final_temperature[res.landed]
        inside = res.on_bed[res.landed]
        square = (f"; the {inside.sum()} inside the pixel square reach it at "
                  f"{np.median(values[inside]):.1f} K (median) and end at "
                  f"{final[inside].mean():.1f} K on average" if inside.any() and not inside.all()
                  else "")
        words.append(
            f"{name[0].upper() + name[1:]}, the {values.size} droplets that land reach the "
            f"bed's plane at {np.median(values):.1f} K (median; "
            f"{values.min():.1f} to {values.max():.1f} K), "
            f"{sc.droplet.initial_temperature - np.median(values):.1f} K below their release "
            f"temperature of {sc.droplet.initial_temperature:g} K, and by the end of the run "
            f"they have cooled on the {sc.bed.temperature:g} K bed to {final.mean():.1f} K "
            f"on average{square}")
    report.heading(f"Landing temperatures ({what})", 3)
    report.text(". ".join(words) + ". The bed is the plane y = 0, its pixels' square or not: "
                "a droplet landing beside the square cools into it as one landing on it. "
                f"The air is at {sc.air.temperature:g} K. The table and the figure are of every "
                "droplet that lands.")
    report.table(plots.TEMPERATURE_HEADER, plots.temperature_table(results, names))
    report.figure(plots.landing_temperatures(results, names), f"{tag}-landing-temperature",
                  f"Landing temperatures, {what}: each panel's colour is the temperature at "
                  "which each droplet reached the bed, K (inferno: dark cooler, bright "
                  "hotter; each panel has its own scale); magenta diamonds: charged pixels, "
                  "hollow: off or field off. Right: their distributions (blue: "
                  f"{names[0]}, red: {names[1]})")


# ---- the worked example's design search -----------------------------------------------------
def _section_ga(report: Report, context: dict) -> None:
    design = rp.load_design("section2.2")
    if context["quick"]:
        design = design.with_settings(ga={"generations": 8}, refine={"enabled": False})
    truth = np.array([TRUTH_EXAMPLE[n] for n in design.space.names])
    target = rp.simulate(design.space.apply(design.scenario, truth)).landing_position
    result = rp.optimize(design, target, seed=context["seed"], progress=False)
    ga = design.spec.ga
    report.heading("2. The design search: the GA on the worked example's full model")
    made_by = ", ".join(f"{k} = {v:g}" for k, v in TRUTH_EXAMPLE.items())
    refine = design.spec.refine
    polished = sum(r.evaluations for r in result.refinements)
    then = (f"then the best design is polished by {refine.method} ({refine.rounds} "
            f"round(s) of about {refine.max_evaluations} evaluations; {polished} in all)"
            if refine.enabled else "no refinement after it (a quick run)")
    report.text(
        f"Target: the pattern of the design that made the deposition above ({made_by}), "
        f"with the `{design.scenario.numerics.scheme}` scheme. GA: {ga.population} strings, "
        f"{ga.parents} parents, {ga.child_count} children, "
        f"{ga.population - ga.parents - ga.child_count} new per generation, "
        f"{ga.generations} generations, restart every {ga.restart_every}, Phi in "
        f"{list(ga.mating_range)}; {then}. Best Pi = "
        f"{result.cost:.3g} (GA alone {result.cost_before_refinement:.3g}) after "
        f"{result.evaluations} evaluations in {result.wall_time:.1f} s.")
    fig = plots.top_four(result.history, result.top_history,
                         refined=result.cost if result.refinements else None)
    report.figure(fig, "fig2-3-convergence", "Convergence: red: the best design's cost per "
                  "generation; green: the mean of the top four designs; black star and "
                  "dotted line: the cost after the refinement (if it ran)")
    rows = [[i + 1, *(_fmt(values[n], 4) for n in design.space.names), f"{value:.6g}"]
            for i, (values, value) in enumerate(result.top[:10])]
    report.table(["design", *design.space.names, "Pi"], rows)
    report.text(f"The top {len(rows)} designs found, best first: at most 10 of the last "
                "generation's strings and the refinement's designs whose Pi was computed "
                "whole (pruning, `ga.prune`, stops a poor string at a lower bound of its Pi, "
                "which is not listed), each at least 1e-9 of its box from the others in some "
                "parameter. Several may agree to the digits shown: the GA's parents gather "
                "about its best.")
    context["section_ga"] = result


# ---- Part 1 ---------------------------------------------------------------------------------
def _part1(report: Report, context: dict) -> None:
    sc = rp.load_scenario("assignment")
    record = sc.end_time() / 200
    res = rp.simulate(sc, record_interval=record)
    off = rp.simulate(sc, field=False, record_interval=record)
    report.heading("3. Part 1: the full model with electrical forces")
    report.text(f"The assignment's printer (the `assignment` preset): {res.count} droplets, "
                f"10 x 10 pixels of {sc.bed.pixel_charge:g} C, scheme {res.scheme}.")
    report.heading("The pattern, coloured by flight time", 3)
    report.figure(plots.pattern(res), "part1-pattern", "Part 1: the final pattern (z-x). "
                  "Colour: each droplet's flight time, s (dark short, yellow long); magenta "
                  "diamonds: the charged pixels; black: the bed boundary")
    report.heading("The tool path", 3)
    report.figure(plots.toolpath(res), "part1-toolpath", "Part 1: the dispenser's tool "
                  "path (red line; green circle: start, black square: end), the pattern "
                  "(orange), the first (lime star) and last (purple star) droplet, the "
                  "charged pixels (magenta)")
    # item 4 from measured numbers
    props = rp.droplet_properties(sc)
    rel = res.landing_position - res.release_position
    ground = np.linalg.norm(rel[:, [0, 2]], axis=1)
    lp = res.landing_position
    centre = lp.mean(0)
    radius = np.linalg.norm(lp[:, [0, 2]] - centre[[0, 2]], axis=1)
    still = sc.with_overrides({"physics.drag": "off"})  # what the drag alone does
    drag_on = np.linalg.norm(res.landing_position - rp.simulate(still).landing_position,
                             axis=1).mean()
    drag_off = np.linalg.norm(off.landing_position - rp.simulate(still, field=False)
                              .landing_position, axis=1).mean()
    e_release = rp.electric_field(sc, res.release_position)
    f_elec = props.charge * np.linalg.norm(e_release, axis=1)
    f_grav = props.mass * 9.81
    period = 2 * np.pi / abs(sc.arm.rates[2])
    report.heading("Why this pattern", 3)
    report.text(
        f"Link 3 turns at {sc.arm.rates[2]:g} rad/s (a circle of radius "
        f"{sc.arm.link_lengths[2]:g} m every {period:.3f} s) while links 1 and 2 turn slowly "
        f"({sc.arm.rates[0]:g} and {sc.arm.rates[1]:g} rad/s) and move the circle's centre: the "
        f"dispenser draws a drifting circle, {res.count * sc.numerics.dt / period:.1f} turns in "
        f"{sc.numerics.duration:g} s, and the droplets copy it on the bed. The printed loops have "
        f"a mean radius of {radius.mean():.3f} m about ({centre[0]:.3f}, {centre[2]:.3f}) m. "
        f"Each droplet falls from y = {res.release_position[:, 1].min():.3f}-"
        f"{res.release_position[:, 1].max():.3f} m in {res.flight_time.mean():.3f} s on "
        f"average ({res.flight_time.min():.3f}-{res.flight_time.max():.3f} s) and moves "
        f"{ground.mean():.3f} m sideways on the way. At release the pixels pull with "
        f"{f_elec.mean() / f_grav:.2f} times the droplet's weight on average, so the field "
        "is as strong as gravity and shortens the flights.")
    report.heading("With and without the electrical force", 3)
    a, b = res.summary(), off.summary()
    report.table(
        ["", "with the field", "without"],
        [["landed on the bed", f"{100 * a['on_bed_fraction']:.1f}%",
          f"{100 * b['on_bed_fraction']:.1f}%"],
         ["mean flight time [s]", f"{a['mean_flight_time']:.4f}", f"{b['mean_flight_time']:.4f}"],
         ["spread of the pattern [m]", f"{a['spread']:.4f}", f"{b['spread']:.4f}"],
         ["mean displacement by the air drag [m]", f"{drag_on:.4f}", f"{drag_off:.4f}"]])
    shift = np.linalg.norm(res.landing_position - off.landing_position, axis=1)
    report.text(
        f"The charged bed pulls the droplets down and in: flights are "
        f"{100 * (1 - a['mean_flight_time'] / b['mean_flight_time']):.0f}% shorter, the pattern "
        f"is {100 * (1 - a['spread'] / b['spread']):.0f}% tighter, and droplets land "
        f"{shift.mean():.3f} m (median {np.median(shift):.3f} m) from where they land "
        f"without it. The adversary it assists against is the air drag: the wind "
        f"({', '.join(f'{v:g}' for v in sc.air.velocity)}) m/s and the droplets' own speed "
        f"through the air displace each landing by {drag_off:.4f} m on average without the "
        f"field (against the same print in still air without drag) and {drag_on:.4f} m with "
        f"it ({100 * (1 - drag_on / drag_off):.0f}% less): the field shortens the flight, so "
        "the drag has less time to act.")
    report.figure(plots.comparison(res, off), "part1-comparison",
                  "Part 1: final patterns with and without the electrical force; each "
                  "panel fits its own pattern. Colour: each droplet's flight time, s (each "
                  "panel its own scale); magenta diamonds: charged pixels; pale hollow "
                  "diamonds: the pixels with the field off")
    _landing_temperatures(report, [res, off], ["with the field", "without the field"],
                          "Part 1, the assignment", "part1")
    frames = 12 if context["quick"] else 45
    gif = report.folder / "figures" / "part1-animation.gif"
    animate([res, off], gif, frames=frames, fps=8,
            titles=["with the charged bed", "without"], progress=False)
    report.image(gif, "Part 1: the print animated, with and without the field. "
                 "Colour: each droplet's temperature, K (colour bar); grey: the arm; "
                 "magenta diamonds: charged pixels")


# ---- Part 2 ---------------------------------------------------------------------------------
def _part2(report: Report, context: dict) -> None:
    design = rp.load_design("part2")
    if context["target"] is not None:
        target = rp.load_target(context["target"], design.scenario.release_times().size)
        source = f"the given target `{Path(context['target']).name}`"
    else:
        made = {"arm.rates[0]": 15.5, "arm.rates[1]": 15.2, "arm.rates[2]": 6.6,
                "extrusion.velocity[1]": -3.3}
        target = rp.freefall_landing(design.space.apply(design.scenario, np.array(list(
            made.values()))))
        source = ("a target made by the design " + ", ".join(f"{k} = {v:g}" for k, v in
                                                           made.items()))
    if context["quick"]:
        design = design.with_settings(ga={"generations": 10})
    result = rp.optimize(design, target, seed=context["seed"], progress=False)
    ga = design.spec.ga
    report.heading("4. Part 2: the free-fall model with the genetic algorithm")
    report.heading("The closed-form landing", 3)
    report.code(DERIVATION)
    report.heading("GA settings", 3)
    report.table(["setting", "value"], [
        ["strings S", ga.population], ["parents P", ga.parents], ["children", ga.child_count],
        ["new strings per generation", ga.population - ga.parents - ga.child_count],
        ["generations G", ga.generations], ["tolerance TOL", ga.tolerance],
        ["Phi", f"uniform in {list(ga.mating_range)}, fresh per component"],
        *[[f"bounds of {n}", f"[{lo:g}, {hi:g}]"] for n, lo, hi in zip(
            design.space.names, design.space.lower, design.space.upper, strict=True)],
        ["refinement", f"bounded least squares from the {design.spec.refine.starts} best "
                       "distinct designs"],
        ["seed", context["seed"]]])
    report.heading("The best pattern over the target", 3)
    best = np.array([result.design[n] for n in design.space.names])
    history = result.history
    reached = int(history["generation"][np.argmax(history["best"] <= history["best"][-1])])
    stop = (f"below its tolerance TOL = {ga.tolerance:g}" if result.cost_before_refinement
            < ga.tolerance else f"not below its tolerance TOL = {ga.tolerance:g}: its best "
            f"last improved at generation {reached}")
    report.text(f"On {source}: the GA reached Pi = {result.cost_before_refinement:.3g} in "
                f"{len(history['generation'])} generations ({stop}; {result.evaluations} "
                f"evaluations with the refinement, {result.wall_time:.2f} s); the refinement "
                f"took it to Pi = {result.cost:.3g}. Best design: "
                + ", ".join(f"{k} = {v:.10g}" for k, v in result.design.items()) + ".")
    report.figure(plots.pattern_over_target(result.problem.landing(best), target,
                                            design.scenario), "part2-pattern",
                  "Part 2: the best pattern (red dashed) over the target (blue), "
                  "top-down z-x; magenta diamonds: the pixels (unused by the free-fall "
                  "model)")
    report.heading("Convergence", 3)
    report.figure(plots.convergence(result.history,
                                    refined=result.cost if result.refinements else None),
                  "part2-convergence",
                  "Part 2: the cost of the best design (blue), the mean of the parents "
                  "(green) and of the population (red) per generation; black star and "
                  "dotted line: the cost after the refinement")
    report.heading("The best four designs", 3)
    refined = _refined(result, design.space)
    report.table(["rank", *design.space.names, "Pi", "from"],
                 [[i + 1, *(f"{v[n]:.6f}" for n in design.space.names), f"{c:.3e}",
                   "the refinement" if v in refined else "the GA"]
                  for i, (v, c) in enumerate(result.top[:4])])


def _refined(result: Any, space: Any) -> list[dict[str, float]]:
    """The designs the refinement made (a start it could not improve is kept as it is,
    which is the GA's design)."""
    return [space.as_dict(r.design) for r in result.refinements
            if r.cost_after < r.cost_before]


# ---- errata -----------------------------------------------------------------------------------
def _errata(report: Report, context: dict) -> None:
    sc = rp.load_scenario("assignment")
    base = rp.simulate(sc)
    converged = rp.simulate(sc.with_overrides({"numerics.tolerance": 1e-12}))

    def shift(other):
        return np.linalg.norm(other - base.landing_position, axis=1)

    rows = []
    typo = rp.simulate(sc.with_overrides({"physics.drag": "chow-seed-typo"}))
    d = shift(typo.landing_position)
    rows.append(["E7: C_D = Re/24 and 24/Re^0.0646 (the printed code) vs Chow",
                 f"mean landing shift {d.mean():.4f} m (max {d.max():.4f} m); mean flight "
                 f"time {typo.flight_time.mean():.4f} s vs {base.flight_time.mean():.4f} s"])
    props = rp.droplet_properties(sc)
    wrong = (sc.bed.pixel_charge - props.charge) / props.charge  # (q_p - q_i) as a product
    lost = rp.simulate(sc.with_overrides({"bed.pixel_charge": wrong}))
    d = shift(lost.landing_position)[lost.landed]
    outcomes = outcomes_text(lost.summary()["outcomes"])
    failed = lost.status == FAILED
    if d.size:
        effect = (f"mean landing shift {d.mean():.4f} m of the {d.size} that land, mean "
                  f"flight time {lost.flight_time[lost.landed].mean():.3g} s, "
                  f"{100 * lost.on_bed.mean():.0f}% on the bed")
    elif failed.all():
        effect = ("no droplet lands: the stepping cannot follow a force this large (every "
                  f"droplet's integration fails within {lost.flight_time.max():.2g} s of its "
                  "release)")
    else:
        effect = "no droplet lands"
    rows.append(["E5: (q_p - q_i) for q_p q_i in the Coulomb force",
                 f"force x {abs(wrong / sc.bed.pixel_charge):.2g}; {effect}; outcomes: "
                 f"{outcomes} of {lost.count}"])
    times, initial = rp.initial_states(sc)
    flipped = initial.copy()
    extrusion = np.asarray(sc.extrusion.velocity)
    # the EXTRA block's + signs flip the dispenser's own x and z velocity
    flipped[:, [3, 5]] = 2 * extrusion[[0, 2]] - initial[:, [3, 5]]
    out = rp.integrate_droplets(sc, flipped, sc.end_time() - times)
    d = shift(out.final[:, :3])
    rows.append(["E2: + signs in the printed EXTRA block's dispenser velocity",
                 f"mean landing shift {d.mean():.4f} m (max {d.max():.4f} m)"])
    seed = rp.simulate(sc, scheme="seed")
    e_seed = np.linalg.norm(seed.landing_position - converged.landing_position, axis=1)
    e_ours = np.linalg.norm(base.landing_position - converged.landing_position, axis=1)
    rows.append(["E17: the printed solution's clamp-and-Euler stepping (dt = 1e-3 s)",
                 f"landing error vs converged: median {np.median(e_seed):.2e} m, 99th "
                 f"percentile {np.percentile(e_seed, 99):.2e} m (dopri5: median "
                 f"{np.median(e_ours):.1e} m)"])
    absolute = rp.simulate(sc.with_overrides({"air.velocity": [0.0, 0.0, 0.0]}))
    d = shift(absolute.landing_position)
    rows.append(["E6: drag on the relative velocity (what a still-air reading changes)",
                 f"mean landing shift {d.mean():.4f} m if the air's {list(sc.air.velocity)} "
                 "m/s were ignored"])
    report.heading("5. Errata that change numbers, measured")
    report.text("Each row runs the assignment's printer with the printed reading and "
                "compares with the corrected model; each row names its entry in the repository's "
                "docs/errata.md.")
    report.table(["erratum", "effect"], rows)


# ---- fault tolerance ---------------------------------------------------------------------------
def _tolerance(report: Report, context: dict) -> None:
    sc = rp.load_scenario("example")
    samples = 8 if context["quick"] else 40
    study = tolerance_study(sc, samples=samples, seed=context["seed"])
    s = study.summary()
    report.heading("6. Fault tolerance: does the charge forgive the robot?")
    report.text(
        f"{samples} prints of the example with random errors (initial angles "
        f"{study.angle_noise:g} rad, rates {100 * study.rate_noise:g}%, extrusion "
        f"{100 * study.extrusion_noise:g}%, standard deviations), each compared with the "
        f"unperturbed print of the same setting. With the charged bed: median Pi "
        f"{s['with']['pi_median']:.3g}, median RMS deviation "
        f"{s['with']['deviation_median_m']:.3g} m, {100 * s['with']['on_bed_mean']:.0f}% on the "
        f"bed. Without: median Pi {s['without']['pi_median']:.3g}, median deviation "
        f"{s['without']['deviation_median_m']:.3g} m, {100 * s['without']['on_bed_mean']:.0f}% on "
        f"the bed. The charge makes the print "
        f"{s['without']['deviation_median_m'] / max(s['with']['deviation_median_m'], 1e-300):.1f} "
        "times less sensitive to these errors (ratio of median deviations). Pi can still "
        "be higher with the bed: it divides the deviations by the pattern's distance from "
        "the origin, and the charged bed gathers the pattern near it.")
    report.figure(plots.tolerance(study), "tolerance", "Fault tolerance: distributions of Pi "
                  "and of the deviation from the unperturbed print (blue: with the charged "
                  "bed, red: without)")
    report.code(json.dumps(s, indent=2))


# ---- a large bed ------------------------------------------------------------------------------
def _ring_spread(result) -> tuple[float, float, float, float]:
    """Mean radius and RMS radial spread (m) of the landed droplets about the bed's centre,
    their RMS radial spread about the centre of the circle that fits them best (m), and
    that centre's distance from the bed's (m).

    The circle is Kasa's algebraic fit: x^2 + z^2 + D x + E z + F = 0 in least squares,
    centre (-D/2, -E/2); unlike the points' mean, it does not move where the droplets
    crowd on one side of the circle. It needs points around much of the circle (the
    report's prints go round it whole); with fewer than three, NaN.
    """
    pos = result.landing_position[result.landed][:, [0, 2]]
    if len(pos) < 3:
        return (float("nan"),) * 4
    radius = np.hypot(pos[:, 0], pos[:, 1])
    rows = np.column_stack([pos, np.ones(len(pos))])
    d, e, _ = np.linalg.lstsq(rows, -np.sum(pos**2, axis=1), rcond=None)[0]
    centre = -0.5 * np.array([d, e])
    own = np.linalg.norm(pos - centre, axis=1)
    return (float(radius.mean()), float(radius.std()), float(own.std()),
            float(np.hypot(*centre)))


def _large_bed(report: Report, context: dict) -> None:
    sc = rp.load_scenario("large-bed")
    on = int(np.sum(sc.bed.pixel_mask))
    total = sc.bed.pixel_charge * on
    coarse = sc.with_overrides({"bed.pixels": 10, "bed.pattern": "ring"})
    coarse = coarse.with_overrides({"bed.pixel_charge": total / int(np.sum(coarse.bed.pixel_mask))})
    large = rp.simulate(sc)
    small = rp.simulate(coarse)
    bare = rp.simulate(sc, field=False)
    rows = []
    for name, res in (("64 x 64 ring", large), ("10 x 10 ring", small), ("no field", bare)):
        mean, spread, own, off = _ring_spread(res)
        rows.append([name, f"{mean:.4f}", f"{1e3 * spread:.2f}", f"{1e3 * own:.2f}",
                     f"{1e3 * off:.1f}", f"{100 * res.on_bed.mean():.0f}"])
    direct = rp.simulate(sc.with_overrides({"numerics.field_solver": "direct"}))
    first = rp.simulate(sc.with_overrides({"numerics.field_solver": "fast"}))
    fast = rp.simulate(sc.with_overrides({"numerics.field_solver": "fast"}))  # tables built
    gap = np.linalg.norm(fast.landing_position - direct.landing_position, axis=1)
    report.heading("7. A large bed: 64 x 64 pixels")
    report.text(
        f"The `large-bed` preset: {sc.bed.pixels} x {sc.bed.pixels} pixels on a "
        f"{sc.bed.size:g} m bed, the {on} of them on a ring (the `ring` pattern) sharing the "
        f"assignment's total charge {total:.3g} C. The arm's last link sweeps one circle in "
        f"{sc.numerics.duration:g} s a few centimetres above the bed; the ring's field gathers "
        "the circle onto the ring. The same ring on a 10 x 10 bed (its pixels "
        f"{coarse.bed.size / 9:.3f} m apart, {int(np.sum(coarse.bed.pixel_mask))} on, the same "
        "total charge) pulls the circle towards a few pixels instead: a pattern the small bed "
        "cannot print.")
    report.table(["bed", "mean landing radius about the bed's centre [m]",
                  "radial spread about the bed's centre (RMS) [mm]",
                  "radial spread about its own best circle's centre (RMS) [mm]",
                  "that centre's distance from the bed's [mm]", "on the bed [%]"],
                 rows)
    report.text(
        "The spread about the bed's centre is how far the print is from a circle on the "
        "ring's centre; about its own best circle's centre (a least-squares fit), how far "
        "it is from a circle at all. Without the field the arm prints a circle within "
        f"{rows[2][3]} mm (RMS) of one centred {rows[2][4]} mm off the bed's centre; on the "
        f"64 x 64 ring the print lies within {rows[0][2]} mm of a circle on the bed's centre "
        f"({rows[0][3]} mm of its own best circle, centred {rows[0][4]} mm off).")
    report.figure(plots.side_by_side([large, small, bare], [
        f"64 x 64 ring: radial spread {rows[0][2]} mm", f"10 x 10 ring: radial spread "
        f"{rows[1][2]} mm", "no field"]), "large-bed",
        "The large bed's print (left), the same ring on a 10 x 10 bed (middle) and no field "
        "(right), seen from above; the titles' spreads are about the bed's centre. Colour: "
        "each droplet's flight time, s; magenta diamonds: the charged pixels")
    report.text(
        f"The field solvers on this bed ({sc.numerics.scheme}, {large.count} droplets): the "
        f"direct sum {direct.wall_time:.2f} s, the fast solver (`numerics.field_solver = "
        f"\"fast\"`, degree {sc.numerics.field_degree}) {fast.wall_time:.2f} s (its first run "
        f"{first.wall_time:.2f} s, which includes building its tables where this machine had "
        "none cached); their landing "
        f"points differ by {gap.max():.1e} m at most (median {np.median(gap):.1e} m). With "
        f"only {on} pixels on, `auto` keeps the direct sum here; docs/benchmarks.md measures "
        "both solvers on beds of up to 200 x 200 pixels, all on.")


# ---- many-body printing -------------------------------------------------------------------
#: Near the Rayleigh limit of a 1 mm droplet (:func:`rayleigh_limit`: 1.8e-9 C).
RAYLEIGH_CHARGE = 2e-9


def _changes(plain: Any, many: Any) -> dict[str, float]:
    both = plain.landed & many.landed
    shift = np.linalg.norm(many.landing_position - plain.landing_position, axis=1)[both]
    a, b = plain.summary(), many.summary()
    return {"median_shift": float(np.median(shift)) if shift.size else 0.0,
            "max_shift": float(shift.max()) if shift.size else 0.0,
            "spread_without": a["spread"], "spread_with": b["spread"],
            "flight_without": a["mean_flight_time"], "flight_with": b["mean_flight_time"]}


def _many_body(report: Report, context: dict) -> None:
    quick = context["quick"]
    report.heading("8. Many-body printing: droplets that feel each other and stack")
    report.text(
        "Beyond the module: with `physics.interactions = \"coulomb\"` every droplet's charge "
        "acts on every other, in flight and after it has landed (a deposit keeps its charge, "
        "or loses it with `bed.deposit_charge_decay`); with `physics.deposition = \"stack\"` "
        "a droplet comes to rest on the bed or on earlier deposits, so the print grows in "
        "height and the deposits conduct heat to each other and into the bed. All droplets "
        "then step together in the run's time (docs/physics.md).")
    over = ["numerics.scheme=rk4"] + (["numerics.duration=0.2", "numerics.settling_time=0.4"]
                                      if quick else [])
    sc = rp.load_scenario("assignment", over)
    plain = rp.simulate(sc, together=True)  # the same driver, so only the physics differs
    many = rp.simulate(sc.with_overrides({"physics.interactions": "coulomb"}))
    c = _changes(plain, many)
    props = rp.droplet_properties(sc)
    g = float(np.linalg.norm(sc.fields.gravity))
    ratio = many.deposits.peak_interaction[many.landed] / g
    report.heading("The assignment's printer with interactions and deposited charge", 3)
    apart = droplet_spacing(sc)
    report.text(
        f"{many.count} droplets of {props.charge:.3g} C (scheme rk4), leaving the dispenser "
        f"{1e3 * apart:.2g} mm apart, {apart / (2 * sc.droplet.radius):.2g} of their "
        "diameter: they fly inside each other, which point charges do not describe, so "
        "this run tells how weak the assignment's charges are rather than how such "
        "droplets print. The Coulomb "
        f"acceleration a droplet gets from the others and from the deposits is at most "
        f"{ratio.max():.2g} of gravity (median over droplets of each one's largest: "
        f"{np.median(ratio):.2g}), so the print barely changes: landing points move by "
        f"{c['median_shift']:.2g} m (median) and {c['max_shift']:.2g} m at most, the spread "
        f"goes from {c['spread_without']:.6g} m to {c['spread_with']:.6g} m and the mean "
        f"flight time from {c['flight_without']:.6g} s to {c['flight_with']:.6g} s.")
    report.figure(plots.landing_shift(plain, many, "assignment, interactions on vs off"),
                  "many-shift", "How far each droplet's landing point moves when droplets "
                  "interact (histogram over droplets, log scale)")
    # a droplet every 3 ms, more than a diameter apart at release (every step's release
    # puts them inside each other, where point charges do not hold)
    rayleigh = sc.with_overrides({"material.charge_density": [
        0.0, RAYLEIGH_CHARGE / (sc.material.volume_fraction * props.volume)],
        "numerics.release_interval": 3})
    spacing = droplet_spacing(rayleigh)
    alone = rp.simulate(rayleigh, field=False, together=True)
    crowd = rp.simulate(rayleigh.with_overrides({"physics.interactions": "coulomb"}),
                        field=False)
    r = _changes(alone, crowd)
    peak = crowd.deposits.peak_interaction[crowd.landed] / g
    report.heading("Droplets charged near their Rayleigh limit", 3)
    outcomes = "; ".join(
        f"{name}: " + outcomes_text(run.summary()["outcomes"])
        + f", {100 * run.on_bed.mean():.0f}% inside the pixel square"
        for name, run in (("with interactions", crowd), ("without", alone)))
    report.text(
        f"The same printer with droplets of {RAYLEIGH_CHARGE:g} C (near the Rayleigh limit "
        f"of a 1 mm droplet), one every 3 ms ({1e3 * spacing:.2g} mm apart at release, "
        f"{spacing / (2 * sc.droplet.radius):.2g} diameters: the charges are points, which "
        "holds while droplets do not overlap), the bed's "
        "pixels off so that only the droplets' own charges act. "
        f"Their repulsion reaches {np.median(peak):.2g} g (median of each droplet's largest) "
        f"and reshapes the stream: landing points move by {r['median_shift']:.2g} m "
        f"(median), {r['max_shift']:.2g} m at most; the spread goes from "
        f"{r['spread_without']:.4g} m to {r['spread_with']:.4g} m, the mean flight time from "
        f"{r['flight_without']:.4g} s to {r['flight_with']:.4g} s. Outcomes of the "
        f"{crowd.count} droplets, {outcomes}.")
    report.figure(plots.comparison(crowd, alone, ("with interactions", "without interactions")),
                  "many-rayleigh",
                  "Rayleigh-charged droplets, pixels off: with interactions (left) and "
                  "without (right); colour: flight time, s")
    report.figure(plots.deposit_charge(crowd, name="Rayleigh-charged droplets"), "many-charge",
                  "The charge the deposits hold at the end of the run, C per m^2 of bed")
    passes = 2 if quick else 10
    ring = rp.load_scenario("assignment", [
        "arm.rates=[0.0, 0.0, 10.0]", "numerics.release_interval=3", "numerics.scheme=rk4",
        f"numerics.duration={passes * 2 * np.pi / 10.0:.6f}", "physics.deposition=stack",
        "physics.interactions=coulomb", "numerics.settling_time=0.4"])
    built = rp.simulate(ring)
    apart = droplet_spacing(ring)  # the ring's
    s = built.deposits.summary()
    report.heading(f"A ring printed {passes} times", 3)
    report.text(
        f"Only the arm's last link turns (10 rad/s), so the dispenser circles and prints a "
        f"ring every {2 * np.pi / 10:.3f} s, {passes} times over, one droplet every 3 ms "
        f"({1e3 * apart:.2g} mm apart, {apart / (2 * ring.droplet.radius):.2g} diameters), "
        "stacking by capture on contact. "
        f"{s.get('deposits', 0)} deposits in {s.get('layers', 0)} layers, the highest "
        f"{1e3 * s.get('max_height', 0):.2f} mm; {s.get('touching_pairs', 0)} touching pairs "
        f"conduct heat; {s.get('on_bed', 0)} deposits touch the bed; mean temperature at the "
        f"end {s.get('mean_temperature', 0):.1f} K.")
    report.figure(plots.height_over_time([built], [f"ring x {passes}"]), "many-height",
                  "Height of the structure's highest deposit against time, mm")
    report.figure(plots.structure(built), "many-structure", "The printed ring in 3D, each "
                  "deposit coloured by its height, mm")
    report.figure(plots.structure(built, color="temperature"), "many-structure-t",
                  "The printed ring in 3D, coloured by each deposit's temperature at the end, K")
    report.figure(plots.layers(built), "many-layers", "The ring layer by layer (0 on the "
                  "bed), each deposit coloured by its temperature at the end, K")
    report.code(json.dumps({"assignment": c, "rayleigh": r, "ring": s}, indent=2))


# ---- designing the bed -----------------------------------------------------------------------
def _bed_design(report: Report, context: dict) -> None:
    design = rp.load_design("bed-square")
    quick, seed = context["quick"], context["seed"]
    if quick:
        design = design.with_settings(gradient={"max_iterations": 4})
    sc = design.scenario
    target = rp.shaped_target(sc, "square")
    # a short run first, so that no optimizer's time below holds the first compilation
    # of the derivative kernels (tens of seconds on a fresh machine)
    rp.optimize(design.with_settings(gradient={"max_iterations": 1, "starts": 1}), target,
                optimizer="gradient", seed=seed)
    importlib.import_module("cma")  # about a second, which CMA-ES's time should not hold
    best = rp.optimize(design, target, optimizer="gradient", seed=seed)
    problem = best.problem
    space = design.space
    start = np.full(space.size, space.arrays[0].start)
    t0 = time.perf_counter()
    repeats = 5
    for _ in range(repeats):
        problem.evaluate(start[None])
    forward = (time.perf_counter() - t0) / repeats
    no_field = rp.cost(rp.simulate(sc, field=False).landing_position, target)
    # as many forward runs as a one-sided difference Jacobian would need at each of the
    # gradient's evaluations: a budget that no machine's speed changes
    budget = max(40, best.evaluations * (space.size + 1))
    lbfgs = rp.optimize(design.with_settings(gradient={"method": "lbfgsb",
                                                       "max_iterations": 4 if quick else 150}),
                        target, optimizer="gradient", seed=seed)
    cma = rp.optimize(design.with_settings(ga={"population": 20,
                                               "generations": max(2, budget // 20)}),
                      target, optimizer="cma", seed=seed)
    ga = rp.optimize(design.with_settings(ga={"generations": max(2, budget // 16)}), target,
                     optimizer="ga", seed=seed)
    x = np.array([best.design[n] for n in space.names])
    charges = space.table(x, "bed.pixel_charge")
    low, high = space.lower[0], space.upper[0]
    on_limit = np.mean((charges <= low + 1e-9 * (high - low))
                       | (charges >= high - 1e-9 * (high - low)))
    each = best.wall_time / max(best.evaluations, 1)
    report.heading("9. Designing the bed: the charges that print what the arm alone cannot")
    report.text(
        f"The assignment's printer with its arm fixed on one circle (link 3 at "
        f"{sc.arm.rates[2]:g} rad/s, links 1 and 2 still), {sc.droplet_count()} droplets, and a "
        "target that makes every printed loop a square of the same area about the same "
        "centre (`rp.shaped_target(scenario, 'square')`): with constant rates the arm draws "
        f"circles, so it cannot print squares. Its {space.size} pixel charges are free within "
        f"[{low:g}, {high:g}] C, from {space.arrays[0].start:g} C on every pixel, where Pi = "
        f"{best.cost_before_refinement:.4f} (without the field Pi = {no_field:.4f}). The "
        f"gradient optimizer (`bed-square`: bounded least squares on the landing points with "
        f"their exact Jacobian) ends at Pi = {best.cost:.4f} after {best.evaluations} "
        f"evaluations ({best.wall_time:.1f} s); {100 * on_limit:.0f}% of the charges end on "
        f"a limit; the net charge is {charges.sum():.3g} C (the start's "
        f"{space.arrays[0].start * space.size:.3g} C), the sum of the charges' magnitudes "
        f"{np.abs(charges).sum():.3g} C. One evaluation of "
        f"the landing points with their {space.size}-column Jacobian took "
        f"{each:.2f} s, {each / forward:.0f} times one forward evaluation "
        f"({forward * 1e3:.1f} ms). CMA-ES and the GA ran on the same problem with a budget "
        f"of {budget} forward evaluations, as many as a one-sided difference Jacobian "
        f"would take at the gradient's {best.evaluations} evaluations ({space.size + 1} "
        "each), a budget that no machine's speed changes; they run whole generations, "
        "so the counts in the table come near it, and their wall times are there too. "
        "A short gradient run before "
        "them compiled the kernels, so no time here includes a compilation.")
    report.table(["design", "Pi", "evaluations", "wall time [s]"], [
        ["the field off", f"{no_field:.4f}", "1", "-"],
        [f"every pixel {space.arrays[0].start:g} C (the start)",
         f"{best.cost_before_refinement:.4f}", "1", "-"],
        ["gradient: least squares, exact Jacobian", f"{best.cost:.4f}", best.evaluations,
         f"{best.wall_time:.1f}"],
        ["gradient: L-BFGS-B, exact gradient", f"{lbfgs.cost:.4f}", lbfgs.evaluations,
         f"{lbfgs.wall_time:.1f}"],
        ["CMA-ES", f"{cma.cost:.4f}", cma.evaluations, f"{cma.wall_time:.1f}"],
        [f"the GA ({design.spec.ga.population} strings)", f"{ga.cost:.4f}", ga.evaluations,
         f"{ga.wall_time:.1f}"]])
    before = space.apply(sc, start)
    after = space.apply(sc, x)
    report.figure(plots.charge_map(before, problem.landing(start), target,
                                   title=f"before: every pixel {space.arrays[0].start:g} C, Pi = "
                                   f"{best.cost_before_refinement:.4f}"), "bed-before",
                  "Before: the print (black dots) of the uniform bed over the target (grey "
                  "line, every loop a square). Colour: each pixel's charge, C (blue negative, "
                  "red positive)")
    report.figure(plots.charge_map(after, problem.landing(x), target,
                                   title=f"after: the designed charges, Pi = {best.cost:.4f}"),
                  "bed-after", "After: the designed charge map and its print (black dots) "
                  "over the target (grey line). Colour: each pixel's charge, C (blue "
                  "negative, red positive)")
    report.figure(plots.optimizers_compared(
        {"gradient (least squares)": best.progress, "gradient (L-BFGS-B)": lbfgs.progress,
         "CMA-ES": cma.progress, "GA": ga.progress},
        title="the best Pi so far on the same problem"), "bed-optimizers",
        "The best Pi so far of each optimizer against wall time (left) and evaluations "
        "(right; one evaluation of the gradient optimizers gives Pi with its gradient)")
