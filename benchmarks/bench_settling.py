"""Final temperatures after a long settling time.

After the last release the printed droplets rest on the bed for ``numerics.settling_time``;
``Result.final_temperature`` follows each one's cooling there by RK4 at steps of at most
2 ms, and a droplet whose step leaves its temperature unchanged, to the bit, stops
stepping (the on-bed balance does not depend on time). Times the final temperatures of
the `assignment` preset's 3000 droplets (`seed` scheme) for settling times from 1 s to
1e6 s, each against the 1 s one in the same process, and the temperatures' spread; then
the same without conduction into the bed, where convection and radiation alone take
minutes to bring a drop to its fixed point.

Run: python benchmarks/bench_settling.py
"""

from __future__ import annotations

import time

import numpy as np

import robotprint as rp
from robotprint.integrate import bed_temperatures

SETTLING = (1.0, 10.0, 100.0, 1e3, 1e4, 1e6)  # s


CASES = {"assignment": [], "assignment, conduction off": ["physics.conduction='off'"]}


def main() -> None:
    for name, extra in CASES.items():
        settle(name, extra)


def settle(name: str, extra: list[str]) -> None:
    """Times and prints the final temperatures of one case at each settling time."""
    sc = rp.load_scenario("assignment", overrides=["numerics.scheme='seed'", *extra])
    result = rp.simulate(sc)  # landings do not depend on the settling time
    landed = result.landed
    theta = result.landing_temperature[landed]
    where = result.landing_position[landed]
    bed_temperatures(result.model, theta[:1], np.zeros(1), where[:1])  # compiled first
    baseline = None
    print(f"{name}, seed: {landed.sum()} droplets landed by {result.landing_time.max():.3f} s")
    for settling in SETTLING:
        end = sc.numerics.duration + settling
        elapsed = end - result.landing_time[landed]
        best = np.inf
        for _ in range(3):
            start = time.perf_counter()
            final = bed_temperatures(result.model, theta, elapsed, where)
            best = min(best, time.perf_counter() - start)
        baseline = baseline or best
        print(f"settling {settling:8.0e} s: {best:7.3f} s ({best / baseline:5.2f} x the 1 s one), "
              f"final temperatures {final.min():.9f} to {final.max():.9f} K")


if __name__ == "__main__":
    main()
