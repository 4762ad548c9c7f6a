"""Could the bed's field be extrapolated along each droplet's path, not summed every step?

A study for issue 10 ("Fields at scale"): on a 10 x 10 bed the pixel sum is the largest
part of a `seed` step, and it is near the vector units' limit (``bench_step.py``). The
field a droplet meets changes smoothly along its path while it is high above the bed, so
one could sum the pixels at only every k-th step of a droplet (and at every step below a
height h, where the pixels' own structure shows) and, in between, extrapolate the field
in time from the last ``order + 1`` summed values (Lagrange's polynomial through them).

This script does not change the integration. It integrates the wide-bounds design's
central run (`assignment-wide` at the assignment's own design: 3000 droplets, `seed`
scheme, every step recorded), sums the field in float64 at the state each step starts
from (`seed` evaluates it there, once a step), and replays the rule on those states: for
each (order, k, h) it prints the share of the steps that would still sum the pixels and
the field's error at the others, |E_extrapolated - E| / |E| (largest, 99th percentile,
RMS). The share bounds what the rule could save of the pixel sum; the error says whether
it could keep the landing points within the issue's 1e-7 m.

For that scale the script prints two readings of the field error that 1e-7 m allows.
One scales the whole field by 1 + eps (the pixel charge scaled, double precision): an
error along E, the same at every step (1e-7 m over the landing points' shift per unit
eps). The other is the float32 sum's: its largest error at these states over the shift
it gives, for errors that change sign from pixel to pixel and step to step. Neither is a
bound for the extrapolation's errors, which are smooth along a path. Last, it names the
cheapest rule within each reading, and the most accurate of the rules cheap enough to
meet a step budget: at most
``--share`` of the steps summed (default 0.266: on the figures of ``docs/benchmarks.md``,
a 63.3 ns step of which the pixel sum is 33.1 ns must come down to 39 ns, so the sum
may keep 1 - 24.3 / 33.1 of its cost).

Run: python benchmarks/study_extrapolation.py
"""

from __future__ import annotations

import argparse

import numpy as np
from numba import njit

import robotprint as rp
from robotprint.design.space import load_design
from robotprint.integrate import Droplets, get_scheme, integrate, settings_for
from robotprint.physics.coulomb import field_at_many
from robotprint.physics.kinematics import release_states
from robotprint.physics.model import pack

ORDERS = (2, 3, 4, 6, 8)
EVERY = (2, 3, 4, 6, 8, 12)
HEIGHTS = (0.05, 0.1, 0.2, 0.3)  # m above the bed


@njit(cache=False)
def replay(field, height, starts, order, every, near):
    """Replay the rule on recorded paths.

    ``field`` (N, 3) V/m and ``height`` (N,) m at every recorded state, droplet d's
    ``starts[d]:starts[d + 1]``, the last its landing (no step starts there). Returns the
    count of summed steps and the relative errors of the extrapolated ones (NaN-padded
    (N,) array).
    """
    errors = np.full(height.shape[0], np.nan)
    history = np.empty(height.shape[0], np.int64)
    summed = 0
    for d in range(starts.shape[0] - 1):
        a, b = starts[d], starts[d + 1]
        held = 0  # summed steps high above the bed since the droplet last came near
        for g in range(a, b - 1):
            if height[g] < near or held < order + 1 or g - history[held - 1] >= every:
                summed += 1
                if height[g] < near:
                    held = 0
                else:
                    history[held] = g
                    held += 1
                continue
            ex, ey, ez = 0.0, 0.0, 0.0
            for i in range(held - order - 1, held):
                w = 1.0
                for j in range(held - order - 1, held):
                    if j != i:
                        w *= (g - history[j]) / (history[i] - history[j])
                ex += w * field[history[i], 0]
                ey += w * field[history[i], 1]
                ez += w * field[history[i], 2]
            norm = np.sqrt(field[g, 0] ** 2 + field[g, 1] ** 2 + field[g, 2] ** 2)
            errors[g] = np.sqrt((ex - field[g, 0]) ** 2 + (ey - field[g, 1]) ** 2
                                + (ez - field[g, 2]) ** 2) / norm
    return summed, errors


def landing_shift(reference: np.ndarray, other) -> float:
    """Largest distance between the ``reference`` landing points (N, 3) m and those of a
    run of the scenario ``other`` (m)."""
    landing = rp.simulate(other).landing_position
    return float(np.nanmax(np.linalg.norm(landing - reference, axis=1)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--share", type=float, default=0.266,
                        help="largest share of steps summed that meets the step budget")
    args = parser.parse_args()
    scenario = load_design("assignment-wide").scenario
    double = scenario.with_overrides({"numerics.field_precision": "double"})

    def scaled(eps: float):
        return double.with_overrides({"bed.pixel_charge": (1 + eps) * scenario.bed.pixel_charge})

    reference = rp.simulate(double).landing_position
    shifts = {eps: landing_shift(reference, scaled(eps)) for eps in (1e-7, 1e-6, 1e-5)}
    single_shift = landing_shift(reference, scenario)
    along = 1e-7 / (shifts[1e-6] / 1e-6)
    print("landing points against the float64 sum, largest shift: the float32 sum "
          f"{single_shift:.2e} m; "
          + "; ".join(f"the field x (1 + {eps:g}) {shift:.2e} m" for eps, shift in shifts.items())
          + f"; so 1e-7 m allows a field error of {along:.2e} of |E| along E")
    model = pack(scenario, thermal=False)
    times = scenario.release_times()
    initial = release_states(scenario.arm, times, scenario.extrusion.velocity,
                             scenario.droplet.initial_temperature)
    drops = Droplets(initial, scenario.end_time() - times, np.zeros(times.size, np.int64))
    run = integrate(model, get_scheme("seed"), drops,
                    settings_for(scenario.numerics, scenario.numerics.dt))
    states = np.concatenate([run.samples[i, :n, :3] for i, n in enumerate(run.sample_count)])
    starts = np.concatenate([[0], np.cumsum(run.sample_count)]).astype(np.int64)
    count = states.shape[0]
    steps = count - times.size
    x, y, z = (np.zeros(count + 8) for _ in range(3))
    x[:count], y[:count], z[:count] = states.T
    e = [np.zeros(count + 8) for _ in range(3)]
    field_at_many(x, y, z, count, model.arrays.pixels, float(model.arrays.softening2), *e)
    field = np.stack([c[:count] for c in e], axis=1)
    x32, y32, z32 = (np.asarray(c, np.float32) for c in (x, y, z))
    e32 = [np.zeros(count + 8, np.float32) for _ in range(3)]
    field_at_many(x32, y32, z32, count, model.arrays.pixels_single,
                  np.float32(model.arrays.softening2), *e32)
    single_error = float(np.max(np.linalg.norm(np.stack([c[:count] for c in e32], axis=1)
                                               - field, axis=1) / np.linalg.norm(field, axis=1)))
    cancelling = 1e-7 * single_error / single_shift
    print(f"the float32 sum errs by up to {single_error:.2e} of |E| at these states; by its "
          f"shift, 1e-7 m allows {cancelling:.2e} of errors that cancel as its do")
    height = states[:, 1] - float(model.arrays.pixels[1].max())
    begins = np.ones(count, bool)
    begins[starts[1:] - 1] = False  # a droplet's landing state begins no step
    print(f"assignment-wide at its centre: {times.size} droplets, {steps} steps; "
          + ", ".join(f"{np.mean(height[begins] < h):.3f} of them start below {h} m"
                      for h in HEIGHTS))
    print("order | every k-th step | below h (m) | share summed | largest error | "
          "99th percentile | RMS")
    rows = []
    for order in ORDERS:
        for every in EVERY:
            for near in HEIGHTS:
                summed, errors = replay(field, height, starts, order, every, near)
                errors = errors[~np.isnan(errors)]
                rows.append((order, every, near, summed / steps, errors.max(),
                             np.quantile(errors, 0.99), np.sqrt(np.mean(errors ** 2))))
                print(" | ".join(f"{v}" for v in rows[-1][:3]) + f" | {rows[-1][3]:.3f} | "
                      + " | ".join(f"{v:.2e}" for v in rows[-1][4:]))

    def named(row) -> str:
        return (f"order {row[0]}, k = {row[1]}, h = {row[2]} m: {row[3]:.3f} of the steps "
                f"summed, largest error {row[4]:.2e}, RMS {row[6]:.2e}")

    for allowed in (along, cancelling):
        within = [row for row in rows if row[4] <= allowed]
        if within:
            print(f"cheapest within {allowed:.2e} at its largest: "
                  + named(min(within, key=lambda row: row[3])))
    cheap = [row for row in rows if row[3] <= args.share]
    if cheap:
        print(f"summing at most {args.share} of the steps, the least largest error: "
              + named(min(cheap, key=lambda row: row[4])) + "; the least RMS: "
              + named(min(cheap, key=lambda row: row[6])))


if __name__ == "__main__":
    main()
