"""The GA's integration calls by size: what share of its droplet-steps each size takes,
and at what wall time per droplet-step.

The `assignment-wide` design's GA (seed 0, threads executor on every core, pruning, no
refinement) for its first ``--generations`` generations, on a target made from the
assignment's design, as in :mod:`bench_pipeline`. Every call of the compiled integration
from the design problem is timed (wall time) with its droplets and steps; the calls are
grouped by their droplets. If every step cost what the largest calls' do, the GA would
take the printed fraction of its time: the most that larger calls could win.

Run: python benchmarks/bench_ga_calls.py [--generations 60]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import robotprint as rp
import robotprint.design.problem as problem_module
from robotprint.design.space import load_design

TRUTH = np.array([0.2, -0.2, 10.0, -1.2, -8e-5])  # the assignment's design
BANDS = (0, 200, 400, 800, 1600, 3200, None)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=60)
    args = parser.parse_args()
    design = load_design("assignment-wide")
    target = rp.simulate(design.space.apply(design.scenario, TRUTH)).landing_position
    calls = []
    original = problem_module.integrate

    def timed(*a, **k):
        start = time.perf_counter()
        out = original(*a, **k)
        calls.append((out.steps.size, int(out.steps.sum()), time.perf_counter() - start))
        return out

    problem_module.integrate = timed
    try:
        start = time.perf_counter()
        result = rp.optimize(design, target, seed=0, refine_best=False,
                             ga={"generations": args.generations})
        wall = time.perf_counter() - start
    finally:
        problem_module.integrate = original
    droplets, steps, seconds = (np.array(c, dtype=float) for c in zip(*calls, strict=True))
    print(f"{args.generations} generations, {result.evaluations} evaluations in {wall:.1f} s: "
          f"{len(calls)} calls, {steps.sum():.3e} droplet-steps, {seconds.sum():.1f} s in the "
          f"calls ({1e9 * seconds.sum() / steps.sum():.1f} ns per droplet-step)")
    print("droplets in the call | share of the droplet-steps | ns per droplet-step")
    for low, high in zip(BANDS[:-1], BANDS[1:], strict=True):
        pick = (droplets >= low) & (droplets < (np.inf if high is None else high))
        if pick.any():
            label = f"{low}-{high}" if high is not None else f"{low} and more"
            print(f"{label} | {steps[pick].sum() / steps.sum():.3f} | "
                  f"{1e9 * seconds[pick].sum() / steps[pick].sum():.1f}")
    largest = droplets >= BANDS[-2]
    if largest.any():
        best = seconds[largest].sum() / steps[largest].sum()
        print(f"at the largest calls' cost the calls would take "
              f"{best * steps.sum() / seconds.sum():.2f} of their time")


if __name__ == "__main__":
    main()
