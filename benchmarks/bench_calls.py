"""The GA's integration calls on every core: this checkout against another one.

A pruned GA on the full model (`assignment-wide`) integrates its designs in stages of a
few hundred to a few thousand droplets: 3543 calls in the `assignment-wide` run, half of
them under 1000 droplets. This benchmark times such calls, wall time on every core
(``integrate(..., threads=None)``), in two interpreters side by side, one per version
(this checkout, and the package in ``--baseline SRC``), asked in turn call by call (which
goes first alternates), as :mod:`bench_versions` does for one thread. The droplets are
those of a pruning stage: every 32nd release of the assignment's design (94), and the
same repeated for 2, 4, 12 and 32 designs (a design's droplets are the same bits alone
or in a batch).

Run: python benchmarks/bench_calls.py --baseline ../old/src [--rounds 3] [--repeat 15]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys

from bench_versions import paired_rounds  # the same alternation

SIZES = (1, 2, 4, 12, 32)  # designs of 94 droplets

CHILD = """
import sys, time
import numpy as np
from robotprint.design.space import load_design
from robotprint.integrate import Droplets, get_scheme, integrate, settings_for
from robotprint.physics.kinematics import release_states
from robotprint.physics.model import pack
sc = load_design("assignment-wide").scenario
model = pack(sc, thermal=False)
times = sc.release_times()[::32]
initial = release_states(sc.arm, times, sc.extrusion.velocity, sc.droplet.initial_temperature)
limit = sc.end_time() - times
settings, scheme = settings_for(sc.numerics), get_scheme(sc.numerics.scheme)
calls = {}
for n in SIZES:
    calls[n] = Droplets(np.tile(initial, (n, 1)), np.tile(limit, n),
                        np.zeros(n * times.size, np.int64))
    integrate(model, scheme, calls[n], settings)
print("ready", flush=True)
for line in sys.stdin:
    drops = calls[int(line)]
    start = time.perf_counter()
    out = integrate(model, scheme, drops, settings)
    print(time.perf_counter() - start, int(out.steps.sum()), flush=True)
""".replace("SIZES", repr(SIZES))


def start(source: str | None) -> subprocess.Popen:
    """An interpreter of one version, warmed up and waiting for call sizes."""
    env = dict(os.environ)
    if source is not None:
        env["PYTHONPATH"] = source
    child = subprocess.Popen([sys.executable, "-c", CHILD], env=env, text=True,
                             stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    if child.stdout.readline().strip() != "ready":
        raise RuntimeError("a benchmark interpreter failed to start")
    return child


def ask(child: subprocess.Popen, designs: int) -> tuple[float, int]:
    """Wall seconds and droplet-steps of one call in ``child``."""
    child.stdin.write(f"{designs}\n")
    child.stdin.flush()
    wall, steps = child.stdout.readline().split()
    return float(wall), int(steps)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", metavar="SRC", required=True,
                        help="another checkout's src folder")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--repeat", type=int, default=15)
    args = parser.parse_args()
    sources = {"this": None, "baseline": args.baseline}
    steps: dict[int, int] = {}

    def wall(child: subprocess.Popen, size: int) -> float:
        seconds, steps[size] = ask(child, size)
        return seconds

    best, pairs = paired_rounds(lambda name: start(sources[name]), wall, SIZES, args.rounds,
                                args.repeat)
    print(f"assignment-wide, seed scheme, {os.cpu_count()} threads, wall time: median over "
          f"{args.rounds} rounds of the least of {args.repeat} calls, the versions in turn")
    print("droplets | this | baseline | this / baseline | paired median (quartiles) | "
          "this, ns per droplet-step")
    for size in SIZES:
        this = statistics.median(best["this"][size])
        base = statistics.median(best["baseline"][size])
        q = statistics.quantiles(pairs[size], n=4)
        print(f"{94 * size:5d} | {1e3 * this:.2f} ms | {1e3 * base:.2f} ms | {this / base:.3f} | "
              f"{q[1]:.3f} ({q[0]:.3f}-{q[2]:.3f}) | {1e9 * this / steps[size]:.1f}")


if __name__ == "__main__":
    main()
