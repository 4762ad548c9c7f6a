"""Part 2 on the course's file: how often the GA alone reaches TOL, and how the seed's GA
(with and without restarts and refinement), CMA-ES and differential evolution compare in
evaluations and wall time to reach Pi < 0.02 and Pi < 1e-6.

Run: python benchmarks/study_part2.py [--seeds 20]   (prints Markdown tables)
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import robotprint as rp
from robotprint.design.baselines import run_cma, run_de
from robotprint.design.ga import run_ga
from robotprint.design.problem import FreefallProblem
from robotprint.design.refine import distinct, refine
from robotprint.design.space import load_design

COURSE_FILE = Path(__file__).resolve().parents[2] / "shared" / "data" / "robotprint_data.mat"
MILESTONES = (0.02, 1e-6)


def ga_run(design, target, seed, refined):
    problem = FreefallProblem(design, target)
    start = time.perf_counter()
    result = run_ga(problem, design.spec.ga, seed)
    reached = {}
    for m in MILESTONES:
        hit = np.flatnonzero(result.history["best"] < m)
        if hit.size:
            reached[m] = (int(result.history["evaluations"][hit[0]]),
                          float(result.history["wall_time"][hit[0]]))
    best = float(result.costs[0])
    if refined:
        picks = distinct(result.population, result.costs, design.spec.refine.starts,
                         design.space.width)
        for record in refine(problem, result.population[picks]):
            best = min(best, record.cost_after)
            if best < 1e-6 and 1e-6 not in reached:
                reached[1e-6] = (problem.evaluations, time.perf_counter() - start)
    return best, reached, problem.evaluations, time.perf_counter() - start


def baseline_run(runner, design, target, seed):
    problem = FreefallProblem(design, target)
    found = runner(problem, seed, tolerance=1e-6, max_evaluations=20000)
    return found.cost, found.reached, found.evaluations, found.wall_time


def cell(runs, milestone):
    hits = [r[1][milestone] for r in runs if milestone in r[1]]
    if not hits:
        return f"0/{len(runs)}", "-", "-"
    evals = np.median([h[0] for h in hits])
    wall = np.median([h[1] for h in hits])
    return f"{len(hits)}/{len(runs)}", f"{evals:.0f}", f"{wall:.3f}"


def main() -> None:
    seeds = int(sys.argv[sys.argv.index("--seeds") + 1]) if "--seeds" in sys.argv else 20
    target = rp.load_target(COURSE_FILE, 3000)
    part2 = load_design("part2")
    ga_run(part2, target, 0, False)  # compile
    alone = [ga_run(part2, target, s, False) for s in range(seeds)]
    below = sum(r[0] < 0.02 for r in alone)
    print(f"GA alone (S = 100, P = 10, TOL = 0.02, G = 100), {seeds} seeds: {below}/{seeds} "
          f"below 0.02; worst final Pi {max(r[0] for r in alone):.4f}, median "
          f"{np.median([r[0] for r in alone]):.4f}")
    refined = [ga_run(part2, target, s, True) for s in range(seeds)]
    print(f"GA + refinement, {seeds} seeds: {sum(r[0] < 1e-6 for r in refined)}/{seeds} below "
          f"1e-6; worst {max(r[0] for r in refined):.2e}")
    print()
    no_tol = part2.with_settings(ga={"tolerance": 1e-6})
    restarts = no_tol.with_settings(ga={"restart_every": 10, "restart_shrink": 0.5})
    configs = [
        ("seed GA", lambda s: ga_run(no_tol, target, s, False)),
        ("seed GA, restarts every 10", lambda s: ga_run(restarts, target, s, False)),
        ("seed GA to TOL 0.02 + refinement", lambda s: ga_run(part2, target, s, True)),
        ("seed GA with restarts to 0.02 + refinement",
         lambda s: ga_run(restarts.with_settings(ga={"tolerance": 0.02}), target, s, True)),
        ("CMA-ES (pycma)", lambda s: baseline_run(run_cma, part2, target, s)),
        ("differential evolution (SciPy)", lambda s: baseline_run(run_de, part2, target, s)),
    ]
    print("| optimizer | reached 0.02 | median evaluations | median wall s | reached 1e-6 "
          "| median evaluations | median wall s |")
    print("|---|---|---|---|---|---|---|")
    for name, run in configs:
        runs = [run(s) for s in range(min(seeds, 10))]
        a, b = cell(runs, 0.02), cell(runs, 1e-6)
        print(f"| {name} | {a[0]} | {a[1]} | {a[2]} | {b[0]} | {b[1]} | {b[2]} |")


if __name__ == "__main__":
    main()
