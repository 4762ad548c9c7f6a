"""Forward-model speed of this checkout against another one, measured the same way.

Each round starts two interpreters side by side, one per version (this checkout, and the
package in ``--baseline SRC``, another checkout's ``src`` folder); each loads the
`assignment` preset (3000 droplets, 100 pixels, Chow drag), warms up (compiling or loading
the kernels) and then simulates it on one thread whenever asked. The two are asked in
turn, call by call, for the `seed` and `dopri5` schemes, so a change in the machine's
speed falls on both alike; a round reports the least CPU time of ``--repeat`` calls per
version. The medians over rounds (fresh interpreters each) and their ratios are printed,
and the median (with quartiles) of the ratios of the two calls of each pair: the two are
made one after the other (which goes first alternates), so a pair's ratio is the figure
least moved by a machine whose speed changes from second to second.
CPU time of one thread is used rather than wall time: on a shared machine it moves far
less.

Run: python benchmarks/bench_versions.py --baseline ../old/src [--rounds 5] [--verbose]
     [--no-field]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from collections.abc import Callable, Sequence
from typing import Any

SCHEMES = ("seed", "dopri5")

CHILD = """
import sys, time
import robotprint as rp
field = sys.argv[1] == "field"
scenarios = {s: rp.load_scenario("assignment", ["numerics.scheme=" + s]) for s in SCHEMES}
for sc in scenarios.values():
    rp.simulate(sc, threads=1, field=field)
print("ready", flush=True)
for line in sys.stdin:
    sc = scenarios[line.strip()]
    start = time.process_time()
    rp.simulate(sc, threads=1, field=field)
    print(time.process_time() - start, flush=True)
""".replace("SCHEMES", repr(SCHEMES))


def start(source: str | None, field: bool = True) -> subprocess.Popen:
    """An interpreter of one version, warmed up and waiting for scheme names."""
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    if source is not None:
        env["PYTHONPATH"] = source
    child = subprocess.Popen([sys.executable, "-c", CHILD, "field" if field else "no-field"],
                             env=env, text=True, stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    if child.stdout.readline().strip() != "ready":
        raise RuntimeError("a benchmark interpreter failed to start")
    return child


def ask(child: subprocess.Popen, scheme: str) -> float:
    """CPU seconds of one simulation in ``child``."""
    child.stdin.write(scheme + "\n")
    child.stdin.flush()
    return float(child.stdout.readline())


def paired_rounds(start_child: Callable[[str], subprocess.Popen],
                  ask_child: Callable[[subprocess.Popen, Any], float], keys: Sequence[Any],
                  rounds: int, repeat: int) -> tuple[dict, dict]:
    """Time ``ask_child`` on the two versions in turn, for every key.

    Each round starts one interpreter a version (``start_child("this")``,
    ``start_child("baseline")``) and asks each ``repeat`` times a key, the two in turn,
    which goes first alternating so that an order effect cancels. Returns ``least``
    ({version: {key: [the least time of each round]}}) and ``pairs`` ({key: [this /
    baseline of each pair of calls]}).
    """
    names = ("this", "baseline")
    least: dict[str, dict[Any, list[float]]] = {n: {k: [] for k in keys} for n in names}
    pairs: dict[Any, list[float]] = {k: [] for k in keys}
    for _ in range(rounds):
        children = {name: start_child(name) for name in names}
        try:
            for key in keys:
                times: dict[str, list[float]] = {n: [] for n in names}
                for index in range(repeat):
                    for name in names if index % 2 == 0 else names[::-1]:
                        times[name].append(ask_child(children[name], key))
                for name in names:
                    least[name][key].append(min(times[name]))
                pairs[key] += [a / b for a, b in zip(times["this"], times["baseline"],
                                                     strict=True)]
        finally:
            for child in children.values():
                child.stdin.close()
                child.wait()
    return least, pairs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", metavar="SRC", required=True,
                        help="another checkout's src folder")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--repeat", type=int, default=9)
    parser.add_argument("--verbose", action="store_true", help="print every round")
    parser.add_argument("--no-field", action="store_true",
                        help="switch the pixel field off (simulate(field=False))")
    args = parser.parse_args()
    names = ("this", "baseline")
    sources = {"this": None, "baseline": args.baseline}
    figures, pairs = paired_rounds(lambda name: start(sources[name], not args.no_field), ask,
                                   SCHEMES, args.rounds, args.repeat)
    which = "assignment preset" + (", field off" if args.no_field else "")
    print(f"{which}, 1 thread, CPU s: median over {args.rounds} rounds of the "
          f"least of {args.repeat} calls, the versions called in turn")
    for scheme in SCHEMES:
        this = statistics.median(figures["this"][scheme])
        base = statistics.median(figures["baseline"][scheme])
        print(f"{scheme:7s} this {this:.4f}  baseline {base:.4f}  this / baseline "
              f"{this / base:.3f}")
        quartiles = statistics.quantiles(pairs[scheme], n=4)
        print(f"        paired calls: median this / baseline {quartiles[1]:.3f} (quartiles "
              f"{quartiles[0]:.3f}-{quartiles[2]:.3f}, {len(pairs[scheme])} pairs)")
        if args.verbose:
            for name in names:
                print(f"        {name:8s} rounds: "
                      + " ".join(f"{t:.4f}" for t in figures[name][scheme]))


if __name__ == "__main__":
    main()
