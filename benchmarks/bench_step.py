"""Where a `seed` step of the full model spends its time, per droplet-step.

The wide-bounds design's central run (`assignment-wide` at the assignment's own design,
the middle of its box: 3000 droplets, 100 pixels, `seed` scheme, single-precision field,
heat terms off as in the GA's evaluations) is integrated whole, on one thread, and two of
its laws are timed alone, each in a compiled loop over the states the run visits (every
10th step of every droplet, one droplet's states after another):

- the pixel sum (:func:`robotprint.physics.coulomb.field_at_many` in float32, over
  blocks of points as large as the driver's, :func:`robotprint.integrate.block_size`);
- the same sum compiled with LLVM's fast-math flags (no NaN or infinity, no signed
  zeros, approximate functions and reciprocals, fused multiply-adds), which replace the
  square root and the division by an approximate reciprocal square root and a Newton
  step: what the sum would gain by giving up the last bits (its largest error against
  the float64 sum is printed for both);
- Chow's drag (:func:`robotprint.physics.drag.chow`: Re, the band, a ``pow`` where
  1 <= Re <= 400). Its cost depends on the design: a state in the ``pow`` band costs
  several times one in the C_D = 0.5 band, and designs of the box spend from a fifth to
  nearly three quarters of their states in it;

what the whole step costs beyond the two is the rest: the driver (stage inputs, the
Euler update, the checks and bookkeeping), gravity, the field's float32 conversions and
the laws' parameter reads. Last, the whole model on every core, for the
threads' speed-up. The cases run in turn, round after round, in one process; each figure
is the least of all its calls.

Run: python benchmarks/bench_step.py [--rounds 5] [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from numba import njit

from robotprint.design.space import load_design
from robotprint.integrate import Droplets, block_size, get_scheme, integrate, settings_for
from robotprint.physics.coulomb import field_at_many
from robotprint.physics.drag import chow, pack_chow
from robotprint.physics.kinematics import release_states
from robotprint.physics.materials import droplet_properties
from robotprint.physics.model import pack

#: The fast-math flags of the approximate sum (LLVM's; "reassoc" left out, so that each
#: point's sum keeps the pixel order).
FAST_MATH = {"nnan", "ninf", "nsz", "arcp", "afn", "contract"}
field_at_many_fast = njit(error_model="numpy", fastmath=FAST_MATH)(field_at_many.py_func)


def blocks_of(kernel):
    """A compiled loop of ``kernel`` (a pixel sum) over blocks of points."""

    # Not cached on disk: Numba would not notice a change of the package's laws it calls.
    @njit
    def field_blocks(x, y, z, block, pixels, softening2, ex, ey, ez):
        """The pixel sum at the points, ``block`` a call (their count a multiple of it);
        returns a checksum."""
        total = np.float32(0.0)
        for lo in range(0, x.shape[0], block):
            kernel(x[lo:lo + block], y[lo:lo + block], z[lo:lo + block], block, pixels,
                   softening2, ex, ey, ez)
            total += ex[0] + ey[block - 1] + ez[block // 2]
        return total

    return field_blocks


field_blocks = blocks_of(field_at_many)
field_blocks_fast = blocks_of(field_at_many_fast)


def largest_error(kernel, x, y, z, pixels32, pixels, softening2):
    """Largest |E - E_64| / |E_64| of a float32 sum over the points (float64 sum as
    reference)."""
    n = x.shape[0]
    e32 = [np.zeros(n + 8, np.float32) for _ in range(3)]
    e64 = [np.zeros(n + 8) for _ in range(3)]
    pad = [np.concatenate([a, np.zeros(8, a.dtype)]) for a in (x, y, z)]
    kernel(*pad, n, pixels32, np.float32(softening2), *e32)
    field_at_many(*(a.astype(float) for a in pad), n, pixels, float(softening2), *e64)
    error = np.sqrt(sum((a[:n] - b[:n]) ** 2 for a, b in zip(e32, e64, strict=True)))
    return float(np.max(error / np.sqrt(sum(b[:n] ** 2 for b in e64))))


@njit
def drag_all(states, p):
    """Chow's drag at every state; returns a checksum."""
    total = 0.0
    for i in range(states.shape[0]):
        s = states[i]
        ax, ay, az = chow(s[0], s[1], s[2], s[3], s[4], s[5], p)
        total += ax + ay + az
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    scenario = load_design("assignment-wide").scenario
    model = pack(scenario, thermal=False)
    times = scenario.release_times()
    initial = release_states(scenario.arm, times, scenario.extrusion.velocity,
                             scenario.droplet.initial_temperature)
    drops = Droplets(initial, scenario.end_time() - times, np.zeros(times.size, np.int64))
    settings, scheme = settings_for(scenario.numerics), get_scheme(scenario.numerics.scheme)
    whole = integrate(model, scheme, drops, settings)
    steps = int(whole.steps.sum())
    per_step = int(whole.evaluations.sum()) / steps  # field and drag calls a step: 1
    recorded = integrate(model, scheme, drops,
                         settings_for(scenario.numerics, 10 * scenario.numerics.dt))
    states = np.concatenate([recorded.samples[i, :n]
                             for i, n in enumerate(recorded.sample_count)])
    block = block_size(times.size, 1)
    points = states.shape[0] // block * block
    x, y, z = (np.ascontiguousarray(states[:points, j], dtype=np.float32) for j in range(3))
    pixels32 = model.arrays.pixels_single
    softening2 = np.float32(model.arrays.softening2)
    e = [np.empty(block, np.float32) for _ in range(3)]
    p = tuple(pack_chow(scenario, droplet_properties(scenario.droplet, scenario.material)))
    cases = {
        "whole step, 1 thread": (lambda: integrate(model, scheme, drops, settings, threads=1),
                                 steps),
        "pixel sum (100 pixels, float32)": (
            lambda: field_blocks(x, y, z, block, pixels32, softening2, *e), points / per_step),
        "pixel sum, fast-math": (
            lambda: field_blocks_fast(x, y, z, block, pixels32, softening2, *e),
            points / per_step),
        "Chow's drag": (lambda: drag_all(states, p), states.shape[0] / per_step),
        "whole step, every core": (lambda: integrate(model, scheme, drops, settings), steps),
    }
    for call, _ in cases.values():
        call()  # compiles
    best = dict.fromkeys(cases, np.inf)
    for _ in range(args.rounds):
        for name, (call, _) in cases.items():
            for _ in range(args.repeat):
                start = time.perf_counter()
                call()
                best[name] = min(best[name], time.perf_counter() - start)
    ns = {name: 1e9 * best[name] / count for name, (_, count) in cases.items()}
    whole = ns["whole step, 1 thread"]
    print(f"assignment-wide, seed scheme, {os.cpu_count()} cores: wall ns per droplet-step "
          f"(laws: per state, over {states.shape[0]} visited states), least of "
          f"{args.rounds * args.repeat} calls")
    print("part | ns per droplet-step | share of the whole step on 1 thread")
    for name in cases:
        print(f"{name} | {ns[name]:.1f} | {ns[name] / whole:.3f}")
    rest = whole - ns["pixel sum (100 pixels, float32)"] - ns["Chow's drag"]
    print(f"the driver and the rest | {rest:.1f} | {rest / whole:.3f}")
    for name, kernel in (("float32", field_at_many), ("fast-math", field_at_many_fast)):
        error = largest_error(kernel, x, y, z, pixels32, model.arrays.pixels, softening2)
        print(f"pixel sum, {name}: largest |E - E_float64| / |E_float64| {error:.2e}")
    print(f"every core runs {whole / ns['whole step, every core']:.2f} x one thread")


if __name__ == "__main__":
    main()
