"""Full-model inverse design at scale.

1. The `assignment-full` design (assignment scenario, full model, seed scheme, five
   parameters, section 2.2's GA: 20 strings, 4 parents, 4 children, 12 new, 200
   generations, restart every 30) on a target made from Table 3.1's design: wall time
   and Pi, on all local cores.
2. What the two speed-ups change: the single-precision field against direct summation
   in double precision (landing points), and pruning against evaluating every string
   (the same GA choices, fewer droplets integrated). Direct double-precision evaluation
   of all the run's designs is timed on a sample and scaled to the run's count.
3. Scaling: designs per second serially, on threads, on local processes and on a Dask
   LocalCluster with 1 and 2 workers; the per-task overhead of Dask; the efficiency
   expected on N nodes from those figures.

Run: python benchmarks/bench_scale.py [--skip-run]
"""

from __future__ import annotations

import sys
import time

import numpy as np

import robotprint as rp
from robotprint.design.problem import FullModelProblem
from robotprint.design.space import load_design
from robotprint.parallel import Distributed, make_executor

TRUTH = np.array([0.2, -0.2, 10.0, -1.2, -8e-5])  # Table 3.1


def designs_per_second(problem, executor, designs, repeat=2):
    wrapped = Distributed(problem, executor)
    wrapped.evaluate(designs[:2])  # warm up workers (import, load the compiled cache)
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        wrapped.evaluate(designs)
        best = min(best, time.perf_counter() - start)
    return designs.shape[0] / best


def main() -> None:
    design = load_design("assignment-full")
    target = rp.simulate(design.space.apply(design.scenario, TRUTH)).landing_position
    if "--skip-run" not in sys.argv:
        start = time.perf_counter()
        result = rp.optimize(design, target, seed=0)
        wall = time.perf_counter() - start
        print(f"1. assignment-full GA, seed 0: Pi = {result.cost:.3e} (GA alone "
              f"{result.cost_before_refinement:.3e}), {result.evaluations} evaluations, "
              f"{wall:.1f} s on {__import__('os').cpu_count()} cores")
        pruned = int(result.history["pruned"].sum())
        print(f"   strings dropped early by pruning: {pruned} of "
              f"{int(result.history['evaluations'][-1]) - 20}")
    # 2. approximations
    double = design.scenario.with_overrides({"numerics.field_precision": "double"})
    single = rp.simulate(design.scenario).landing_position
    exact = rp.simulate(double).landing_position
    diff = np.linalg.norm(single - exact, axis=1)
    converged = rp.simulate(double.with_overrides({"numerics.scheme": "dopri5",
                                                   "numerics.tolerance": 1e-13}))
    scheme_error = np.linalg.norm(exact - converged.landing_position, axis=1)
    print(f"2. single-precision field vs direct double summation: landing median "
          f"{np.median(diff):.1e} m, max {diff.max():.1e} m; (the seed scheme itself is "
          f"{np.median(scheme_error):.1e} m from the converged solution)")
    rng = np.random.default_rng(1)
    sample = design.space.lower + design.space.width * rng.random((32, 5))
    plain = design.with_settings(ga={"prune": False})
    from robotprint.design.space import Design

    slow = Design(plain.spec, double, plain.space)
    slow_problem = FullModelProblem(slow, target)
    fast_problem = FullModelProblem(design, target)
    threads = make_executor("threads")
    t_slow = 1 / designs_per_second(slow_problem, threads, sample, repeat=1)
    t_fast = 1 / designs_per_second(fast_problem, threads, sample, repeat=1)
    print(f"   per design, all cores: double {1e3 * t_slow:.1f} ms, single {1e3 * t_fast:.1f} ms"
          f" ({t_slow / t_fast:.2f} x); the run's 3204 designs in double precision without"
          f" pruning: about {3204 * t_slow:.0f} s")
    # 3. scaling
    print("3. designs per second (32 random designs a batch, full model, single precision):")
    rates = {}
    for name, workers in (("serial", 1), ("threads", 2), ("processes", 1), ("processes", 2),
                          ("dask", 1), ("dask", 2)):
        executor = make_executor(name, workers)
        try:
            rates[(name, workers)] = designs_per_second(fast_problem, executor, sample)
            if name == "dask":
                client = executor.client
                client.submit(sum, [1], pure=False).result()
                start = time.perf_counter()
                for _ in range(50):
                    client.submit(sum, [1], pure=False).result()
                overhead = (time.perf_counter() - start) / 50
                rates[("dask-overhead", workers)] = overhead
        finally:
            executor.close()
        print(f"   {name:9s} {workers} worker(s): {rates[(name, workers)]:6.1f} designs/s")
    overhead = rates[("dask-overhead", 2)]
    per_design = 1 / rates[("serial", 1)]
    print(f"   Dask round trip of an empty task: {1e3 * overhead:.1f} ms; one design on one "
          f"core: {1e3 * per_design:.1f} ms")
    # A generation's batch is cut into one task per worker and waits for the slowest:
    # time = ceil(batch / cores) * per_design + overhead, against batch * per_design / cores.
    for batch in (16, 256):
        line = []
        for nodes in (1, 4, 16, 64):
            cores = 2 * nodes
            ideal = batch * per_design / cores
            actual = np.ceil(batch / cores) * per_design + overhead
            line.append(f"{nodes} nodes {ideal / actual:.2f}")
        print(f"   expected efficiency, {batch} strings a generation, 2-core nodes: "
              + ", ".join(line))

if __name__ == "__main__":
    main()
