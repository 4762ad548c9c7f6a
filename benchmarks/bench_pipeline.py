"""The full-model design pipeline on a user's own wide-bounds design.

The `assignment-wide` design (the assignment's full model, seed scheme, single-precision
field, pruning; five parameters from 0 to twice Table 3.1's values; section 2.2's GA
settings; least-squares refinement) on a target made from Table 3.1's design:

1. end to end on the threads executor (or ``--executor NAME``: processes, dask, with 2
   workers): wall time, the GA's and the refinement's, Pi, designs per second of the GA;
2. where the time goes: the droplet-steps the run integrates, and the kernel's cost per
   droplet-step on one thread with the field, without it, and without drag;
3. designs per second (32 random designs of the box a batch, no pruning) on the serial,
   threads, processes and Dask executors.

Run: python benchmarks/bench_pipeline.py [--skip-run] [--skip-executors] [--executor NAME]
"""

from __future__ import annotations

import sys
import time

import numpy as np

import robotprint as rp
import robotprint.design.problem as problem_module
from bench_field import kernel_time  # the same measurement
from robotprint.design.problem import FullModelProblem
from robotprint.design.space import load_design
from robotprint.parallel import Distributed, make_executor

TRUTH = np.array([0.2, -0.2, 10.0, -1.2, -8e-5])  # the assignment's design


def per_step(sc, field: bool, repeat: int = 5) -> float:
    """Kernel CPU time per droplet-step (ns) on one thread, best of ``repeat``."""
    best, steps, _ = kernel_time(sc, repeat, field)
    return 1e9 * best / steps


def main() -> None:
    design = load_design("assignment-wide")
    target = rp.simulate(design.space.apply(design.scenario, TRUTH)).landing_position
    if "--skip-run" not in sys.argv:
        counted = {"droplets": 0, "steps": 0}
        original = problem_module.integrate

        def counting(*args, **kwargs):
            out = original(*args, **kwargs)
            counted["droplets"] += out.steps.size
            counted["steps"] += int(out.steps.sum())
            return out

        problem_module.integrate = counting
        name = sys.argv[sys.argv.index("--executor") + 1] if "--executor" in sys.argv else "threads"
        workers = None if name == "threads" else 2
        start = time.perf_counter()
        result = rp.optimize(design, target, seed=0, executor=name, workers=workers)
        wall = time.perf_counter() - start
        problem_module.integrate = original
        ga_wall = float(result.history["wall_time"][-1])
        ga_evaluations = int(result.history["evaluations"][-1])
        print(f"1. assignment-wide, seed 0, {name}: {wall:.1f} s end to end (GA {ga_wall:.1f} s, "
              f"{ga_evaluations / ga_wall:.1f} designs/s; refinement {wall - ga_wall:.1f} s); "
              f"Pi {result.cost:.3e} (GA alone {result.cost_before_refinement:.3e}); "
              f"{result.evaluations} evaluations, {int(result.history['pruned'].sum())} "
              "strings dropped early")
        print(f"   Pi exactly {result.cost!r}; design {result.design}")
        if name in ("serial", "threads"):  # counted in this process: workers elsewhere'
            # steps (processes, Dask) are not seen here, only the refinement's in-process few
            print(f"   integrated {counted['droplets']} droplets, {counted['steps']:.3e} "
                  f"droplet-steps: {1e9 * wall / counted['steps']:.1f} ns of wall time each")
    sc = design.scenario
    full = per_step(sc, True)
    no_field = per_step(sc, False)
    bare = per_step(sc.with_overrides({"physics.drag": "off"}), False)
    print(f"2. kernel per droplet-step, one thread: {full:.1f} ns with the single-precision "
          f"field, {no_field:.1f} ns without it, {bare:.1f} ns without drag either (so the field "
          f"{full - no_field:.1f} ns, drag {no_field - bare:.1f} ns, the rest {bare:.1f} ns)")
    if "--skip-executors" in sys.argv:
        return
    rng = np.random.default_rng(1)
    sample = design.space.lower + design.space.width * rng.random((32, design.space.size))
    plain = FullModelProblem(design.with_settings(ga={"prune": False}), target)
    print("3. designs per second (32 random designs a batch, no pruning):")
    for name, workers in (("serial", 1), ("threads", 2), ("processes", 2), ("dask", 2)):
        executor = make_executor(name, workers)
        try:
            wrapped = Distributed(plain, executor)
            wrapped.evaluate(sample[:2])  # start the workers, load the kernels
            best = np.inf
            for _ in range(2):
                start = time.perf_counter()
                wrapped.evaluate(sample)
                best = min(best, time.perf_counter() - start)
        finally:
            executor.close()
        print(f"   {name:9s} {workers} worker(s): {sample.shape[0] / best:6.1f} designs/s")


if __name__ == "__main__":
    main()
