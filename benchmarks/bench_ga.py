"""Part 2 GA speed: the full budget (S = 100, P = 10, 100 generations, TOL = 0, no
refinement) on the course's file, compiled evaluation against a plain batched NumPy
evaluation of the same designs (the same GA, the same seed, so the same designs).

Run: python benchmarks/bench_ga.py
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import robotprint as rp
from robotprint.design.cost import cost
from robotprint.design.ga import run_ga
from robotprint.design.problem import FreefallProblem
from robotprint.design.space import load_design
from robotprint.freefall import freefall_landing

COURSE_FILE = Path(__file__).resolve().parents[2] / "shared" / "data" / "robotprint_data.mat"


class NumpyFreefall(FreefallProblem):
    """The same objective, batched in plain NumPy: (n, N, 3) patterns, then Pi."""

    def _costs(self, designs: np.ndarray) -> np.ndarray:
        rates, extrusion = designs[:, :3], np.zeros((designs.shape[0], 3))
        extrusion[:, 1] = designs[:, 3]
        return cost(freefall_landing(self.design.scenario, rates, extrusion), self.target)


def main() -> None:
    target = rp.load_target(COURSE_FILE, 3000)
    design = load_design("part2").with_settings(ga={"tolerance": 0.0, "generations": 100})
    run_ga(FreefallProblem(design, target), design.spec.ga, seed=0)  # compile / load cache
    timings = {}
    results = {}
    for name, cls in (("compiled", FreefallProblem), ("numpy", NumpyFreefall)):
        best = np.inf
        for _ in range(3 if name == "compiled" else 1):
            problem = cls(design, target)
            start = time.perf_counter()
            results[name] = run_ga(problem, design.spec.ga, seed=0)
            best = min(best, time.perf_counter() - start)
        timings[name] = best
    same = np.allclose(results["compiled"].costs, results["numpy"].costs, rtol=1e-10)
    evals = results["compiled"].evaluations
    print(f"Part 2 GA, 100 generations, {evals} evaluations of 3000 droplets each")
    print(f"compiled evaluation (all cores): {timings['compiled']:.3f} s "
          f"({evals / timings['compiled']:.0f} designs/s)")
    print(f"plain batched NumPy            : {timings['numpy']:.3f} s "
          f"({evals / timings['numpy']:.0f} designs/s)")
    print(f"speed-up                       : {timings['numpy'] / timings['compiled']:.1f} x")
    print(f"same final population costs    : {same}")
    import numba

    numba.set_num_threads(1)
    problem = FreefallProblem(design, target)
    start = time.perf_counter()
    run_ga(problem, design.spec.ga, seed=0)
    one = time.perf_counter() - start
    print(f"compiled evaluation, 1 thread  : {one:.3f} s "
          f"= {timings['numpy'] / one:.1f} x NumPy")


if __name__ == "__main__":
    main()
