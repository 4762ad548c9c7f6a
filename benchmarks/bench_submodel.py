"""A user's submodel against the built-in law of the same arithmetic, in one process.

Registers, as a user would, a copy of the uniform gravity and a copy of Chow's drag
(the same arithmetic as the built-in laws, written outside the package), then times the
`assignment` preset (3000 droplets, 100 pixels) with the built-in options and with the
user's, on one thread, for the `seed` and `dopri5` schemes. The built-in run's kernels
carry the default laws only; the user's carry every registered law (as any choice other
than a default does), so the ratio measures what choosing a user's law costs a user.
Also checks that the landing points agree (they are the same arithmetic).

Run: python benchmarks/bench_submodel.py
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

import robotprint as rp


@njit(error_model="numpy")
def my_gravity(x, y, z, vx, vy, vz, p):
    return p[0], p[1], p[2]


@njit(error_model="numpy")
def my_chow(x, y, z, vx, vy, vz, p):
    ux, uy, uz = p[0] - vx, p[1] - vy, p[2] - vz
    speed = np.sqrt(ux * ux + uy * uy + uz * uz)
    rho, mu, radius = p[3], p[4], p[5]
    reynolds = 2.0 * radius * rho * speed / mu
    if reynolds < 1.0:
        k = 6.0 * mu * p[6] / radius
    else:
        if reynolds <= 400.0:
            cd = 24.0 / reynolds**0.646
        elif reynolds <= 3e5:
            cd = 0.5
        elif reynolds <= 2e6:
            cd = 0.000366 * reynolds**0.4275
        else:
            cd = 0.18
        k = 0.5 * rho * cd * speed * p[6]
    return k * ux, k * uy, k * uz


def pack_gravity(scenario, droplet):
    return scenario.fields.gravity


def pack_chow(scenario, droplet):
    air, radius = scenario.air, droplet.radius
    return [*air.velocity, air.density, air.viscosity, radius,
            np.pi * radius**2 / droplet.mass, 0.0]


def best_of(scenario, scheme: str, field: bool = True, repeat: int = 7) -> float:
    """Least CPU time of ``repeat`` one-thread simulations, s."""
    times = []
    for _ in range(repeat):
        start = time.process_time()
        rp.simulate(scenario, scheme=scheme, field=field, threads=1)
        times.append(time.process_time() - start)
    return min(times)


def main() -> None:
    rp.register_force("gravity", "my-uniform", my_gravity, pack_gravity, 3, replace=True)
    rp.register_force("drag", "my-chow", my_chow, pack_chow, 8, replace=True)
    base = rp.load_scenario("assignment")
    mine = base.with_overrides({"physics.gravity": "my-uniform", "physics.drag": "my-chow"})
    print("assignment preset, 3000 droplets, 100 pixels, one thread, best of 7 (CPU time)")
    for scheme in ("seed", "dopri5"):
        for sc in (base, mine):
            rp.simulate(sc, scheme=scheme, threads=1)  # compile or load
        builtin = best_of(base, scheme)
        user = best_of(mine, scheme)
        a = rp.simulate(base, scheme=scheme).landing_position
        b = rp.simulate(mine, scheme=scheme).landing_position
        print(f"{scheme:7s} built-in {builtin:.4f} s, user's {user:.4f} s: ratio "
              f"{user / builtin:.3f} (landing points differ by at most "
              f"{np.abs(a - b).max():.1e} m)")
    # the field off: the laws are then most of the work
    for scheme in ("seed", "dopri5"):
        builtin = best_of(base, scheme, field=False)
        user = best_of(mine, scheme, field=False)
        print(f"{scheme:7s} field off: built-in {builtin:.4f} s, user's {user:.4f} s: ratio "
              f"{user / builtin:.3f}")


if __name__ == "__main__":
    main()
