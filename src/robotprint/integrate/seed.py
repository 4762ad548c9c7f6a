"""The seed's time stepping, exactly (ERRATA row 16).

The printed solution releases droplet k at step k (t_k = k dt, the arm advanced first)
and, at every step, first clamps any droplet with y <= 0 to y = 0 and freezes it, then
moves the rest by explicit Euler with the forces at the old state:
``r += dt v;  v += dt F(r_old, v_old) / m``. The run lasts round(1.2 N_d) steps.

Because the model is autonomous, that is the same as following each droplet on its own
from its release: at its n-th step (n = 0, 1, ...) a droplet with y_n <= 0 lands at
flight time n dt, else it moves on, for as long as the run lasts. Temperature moves by
Euler on the same clock. Order 1 (the clamp alone misplaces a drop by up to dt |v|).

The kernel steps blocks of droplets in lockstep (they share the flight-time clock), so
the pixel field of a whole block is summed at once by a loop that vectorises
(:func:`robotprint.physics.coulomb.field_many`).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from robotprint.engine import STATE_SIZE, rates_given_field
from robotprint.integrate.recording import record_samples
from robotprint.integrate.status import FAILED, LANDED, LEFT_DOMAIN, NOT_LANDED, RELEASED_BELOW_BED
from robotprint.physics.coulomb import field_many, field_many_single
from robotprint.physics.layout import DOMAIN_R2, ELECTRIC, FIELD_SINGLE, SOFTENING2

ORDER = 1
BLOCK = 128


@njit(cache=True, error_model="numpy", parallel=True)
def run(
    initial: np.ndarray,
    time_limit: np.ndarray,
    field_factor: np.ndarray,
    dt: float,
    tolerance: float,
    max_steps: int,
    params: np.ndarray,
    pixels: np.ndarray,
    record_interval: float,
    samples: np.ndarray,
    sample_count: np.ndarray,
    final: np.ndarray,
    flight_time: np.ndarray,
    status: np.ndarray,
    steps: np.ndarray,
    evaluations: np.ndarray,
) -> None:
    """Integrate every droplet with the seed's scheme (see :mod:`robotprint.integrate.base`)."""
    n_drops = initial.shape[0]
    n_blocks = (n_drops + BLOCK - 1) // BLOCK
    for blk in prange(n_blocks):
        _run_block(
            blk * BLOCK,
            min(n_drops, (blk + 1) * BLOCK),
            initial,
            time_limit,
            field_factor,
            dt,
            max_steps,
            params,
            pixels,
            record_interval,
            samples,
            sample_count,
            final,
            flight_time,
            status,
            steps,
            evaluations,
        )


@njit(cache=True, error_model="numpy")
def _finish(i, state, n, dt, code, final, flight_time, status, steps, evaluations):
    final[i] = state
    flight_time[i] = n * dt
    status[i] = code
    steps[i] = n
    evaluations[i] = n


@njit(cache=True, error_model="numpy")
def _run_block(
    lo,
    hi,
    initial,
    time_limit,
    field_factor,
    dt,
    max_steps,
    params,
    pixels,
    record_interval,
    samples,
    sample_count,
    final,
    flight_time,
    status,
    steps,
    evaluations,
):
    size = hi - lo
    index = np.empty(size, dtype=np.int64)  # droplet held in each active slot
    limit = np.empty(size, dtype=np.int64)
    factor = np.empty(size)
    states = np.empty((size, STATE_SIZE))
    x = np.empty(size)
    y = np.empty(size)
    z = np.empty(size)
    ex = np.zeros(size)
    ey = np.zeros(size)
    ez = np.zeros(size)
    old = np.empty(STATE_SIZE)
    der = np.empty(STATE_SIZE)
    active = 0
    for i in range(lo, hi):
        state = initial[i].copy()
        count = 0
        if record_interval > 0.0:
            count = record_samples(
                state, state, state[3:6], state[3:6], 0.0, 0.0, record_interval, samples[i], 0
            )
        sample_count[i] = count
        if state[1] <= 0.0:
            state[1] = 0.0
            _finish(
                i, state, 0, dt, RELEASED_BELOW_BED, final, flight_time, status, steps, evaluations
            )
            continue
        index[active] = i
        limit[active] = int(round(time_limit[i] / dt))
        factor[active] = field_factor[i]
        states[active] = state
        active += 1
    n = 0
    electric = params[ELECTRIC] != 0.0
    single = params[FIELD_SINGLE] != 0.0
    while active > 0:
        # 1. the seed's checks at the start of step n: out of time, landed (clamp), tired
        slot = 0
        while slot < active:
            code = -1
            if n > limit[slot]:
                code = NOT_LANDED
            elif states[slot, 1] <= 0.0:
                states[slot, 1] = 0.0
                code = LANDED
            elif n >= max_steps:
                code = FAILED
            if code >= 0:
                _finish(
                    index[slot],
                    states[slot],
                    n,
                    dt,
                    code,
                    final,
                    flight_time,
                    status,
                    steps,
                    evaluations,
                )
                active -= 1
                index[slot] = index[active]
                limit[slot] = limit[active]
                factor[slot] = factor[active]
                states[slot] = states[active]
            else:
                slot += 1
        if active == 0:
            break
        # 2. the pixel field of the whole block at once
        if electric:
            for s in range(active):
                x[s] = states[s, 0]
                y[s] = states[s, 1]
                z[s] = states[s, 2]
            if single:
                field_many_single(x, y, z, active, pixels, params[SOFTENING2], ex, ey, ez)
            else:
                field_many(x, y, z, active, pixels, params[SOFTENING2], ex, ey, ez)
        # 3. explicit Euler with the forces at the old state
        slot = 0
        while slot < active:
            i = index[slot]
            state = states[slot]
            rates_given_field(state, ex[slot], ey[slot], ez[slot], factor[slot], params, der)
            total = 0.0  # non-finite if any component is
            for j in range(STATE_SIZE):
                old[j] = state[j]
                state[j] = old[j] + dt * der[j]
                total += state[j]
            code = -1
            if not np.isfinite(total):
                state[:] = old
                code = FAILED
            else:
                if record_interval > 0.0:
                    sample_count[i] = record_samples(
                        old,
                        state,
                        old[3:6],
                        state[3:6],
                        n * dt,
                        (n + 1) * dt,
                        record_interval,
                        samples[i],
                        sample_count[i],
                    )
                if state[0] ** 2 + state[1] ** 2 + state[2] ** 2 > params[DOMAIN_R2]:
                    code = LEFT_DOMAIN
            if code >= 0:
                _finish(
                    i,
                    state,
                    n + (1 if code == LEFT_DOMAIN else 0),
                    dt,
                    code,
                    final,
                    flight_time,
                    status,
                    steps,
                    evaluations,
                )
                active -= 1
                index[slot] = index[active]
                limit[slot] = limit[active]
                factor[slot] = factor[active]
                states[slot] = states[active]
                ex[slot] = ex[active]
                ey[slot] = ey[active]
                ez[slot] = ez[active]
            else:
                slot += 1
        n += 1
