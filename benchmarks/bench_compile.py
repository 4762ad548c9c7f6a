"""The first run on a fresh clone: how long compiling the kernels takes.

Runs ``robotprint.simulate`` on the `assignment` preset (3000 droplets, 100 pixels, Chow
drag) in a fresh interpreter with empty kernel caches (a temporary ROBOTPRINT_CACHE_DIR
and NUMBA_CACHE_DIR), for the `dopri5` and `seed` schemes, then once more with the caches
filled. Prints the CPU time (user + system, of the child process) and the wall time of
each: cold minus warm is the compilation.

With ``--baseline SRC`` the same runs are made, interleaved, with the package found in
SRC (another checkout's ``src`` folder), and the ratios are printed: the way to check a
change to the compiled core does not make the first run slower. The machine's load moves
single figures by 10-30 %; the interleaved medians of several rounds (the versions'
order alternating) are steadier.

Run: python benchmarks/bench_compile.py [--rounds 3] [--baseline ../old/src]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SCRIPT = """
import robotprint as rp
sc = rp.load_scenario("assignment", ["numerics.scheme={scheme}"])
rp.simulate(sc)
"""


def run(source: str | None, scheme: str, cache: Path) -> tuple[float, float]:
    """CPU and wall seconds of one child interpreter simulating with ``cache``."""
    env = dict(os.environ, ROBOTPRINT_CACHE_DIR=str(cache / "kernels"),
               NUMBA_CACHE_DIR=str(cache / "numba"))
    if source is not None:
        env["PYTHONPATH"] = source
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-c", SCRIPT.format(scheme=scheme)], env=env, check=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--baseline", metavar="SRC", help="another checkout's src folder")
    args = parser.parse_args()
    versions = {"this": None} | ({"baseline": args.baseline} if args.baseline else {})
    figures: dict[tuple[str, str, str], list[tuple[float, float]]] = {}
    for round_ in range(args.rounds):
        for scheme in ("dopri5", "seed"):
            # the order of the versions alternates from round to round, so that whatever
            # the machine carries from one run into the next falls on both
            names = list(versions) if round_ % 2 == 0 else list(versions)[::-1]
            for name in names:
                with tempfile.TemporaryDirectory() as folder:
                    cold = run(versions[name], scheme, Path(folder))
                    warm = run(versions[name], scheme, Path(folder))
                print(f"round {round_ + 1}: {name:9s} {scheme:7s} cold cpu {cold[0]:6.2f} s, "
                      f"warm cpu {warm[0]:6.2f} s", flush=True)
                figures.setdefault((name, scheme, "cold"), []).append(cold)
                figures.setdefault((name, scheme, "warm"), []).append(warm)
    print(f"assignment preset, simulate, fresh interpreter; median of {args.rounds} rounds")
    for (name, scheme, kind), values in figures.items():
        cpu = statistics.median(v[0] for v in values)
        wall = statistics.median(v[1] for v in values)
        print(f"{name:9s} {scheme:7s} {kind}: cpu {cpu:6.2f} s, wall {wall:6.2f} s")
    if args.baseline:
        def cold(name: str, scheme: str) -> float:
            return statistics.median(v[0] for v in figures[(name, scheme, "cold")])

        for scheme in ("dopri5", "seed"):
            print(f"cold cpu, this / baseline, {scheme}: "
                  f"{cold('this', scheme) / cold('baseline', scheme):.2f}")


if __name__ == "__main__":
    main()
