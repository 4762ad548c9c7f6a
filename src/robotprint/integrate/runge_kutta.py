"""Explicit Runge-Kutta schemes with the landing instant located inside the step.

``rk4``: the classical fourth-order method at the fixed step ``numerics.dt``.
``dopri5``: Dormand and Prince's 5(4) pair with adaptive steps (local error below
``numerics.tolerance`` in position and velocity, 1000 times that in K), first same as
last. Both follow each droplet in its own flight time (the model is autonomous).

Landing: when a step ends with y <= 0, the step is retaken from its start with the size
sigma that puts the droplet on y = 0, found by safeguarded Newton iteration on
``y(sigma)`` with ``dy/dsigma = vy``; the landing state is that partial step, so the
landing point is as accurate as any step of the scheme.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from robotprint.engine import STATE_SIZE, rates
from robotprint.integrate.recording import record_samples
from robotprint.integrate.status import FAILED, LANDED, LEFT_DOMAIN, NOT_LANDED, RELEASED_BELOW_BED
from robotprint.physics.layout import DOMAIN_R2

# Butcher tableaux: rows of A, weights b, error weights e = b - b_hat.
RK4_A = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 1.0]])
RK4_B = np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6])

DP_A = np.array(
    [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1 / 5, 0.0, 0.0, 0.0, 0.0, 0.0],
        [3 / 40, 9 / 40, 0.0, 0.0, 0.0, 0.0],
        [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0, 0.0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0, 0.0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0.0],
    ]
)
DP_B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
DP_E = np.array([71 / 57600, 0.0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40])

ORDERS = {"rk4": 4, "dopri5": 5}


@njit(cache=True, error_model="numpy")
def _step(state, h, a, b, k, factor, params, pixels, work, tmp, out):
    """One explicit RK step of size h from ``state``; k[0] must hold f(state).

    Writes the new state into ``out`` and the stages into k[1:].
    """
    stages = b.shape[0]
    for s in range(1, stages):
        for j in range(STATE_SIZE):
            acc = 0.0
            for m in range(s):
                acc += a[s, m] * k[m, j]
            tmp[j] = state[j] + h * acc
        rates(tmp, factor, params, pixels, work, k[s])
    for j in range(STATE_SIZE):
        acc = 0.0
        for m in range(stages):
            acc += b[m] * k[m, j]
        out[j] = state[j] + h * acc
    return stages - 1


@njit(cache=True, error_model="numpy")
def _land(state, h, a, b, k, factor, params, pixels, work, tmp, out):
    """Retake the step from ``state`` with the size that ends on y = 0.

    On entry ``out`` holds the full step (y <= 0). Returns (sigma, evaluations) and
    leaves the landing state, with y set to 0, in ``out``.
    """
    lo, hi = 0.0, h
    y_lo, y_hi = state[1], out[1]
    sigma = h * y_lo / (y_lo - y_hi) if y_lo > y_hi else h
    evals = 0
    used = sigma
    for _ in range(60):
        evals += _step(state, sigma, a, b, k, factor, params, pixels, work, tmp, out)
        used = sigma
        g = out[1]
        if g > 0.0:
            lo = sigma
        else:
            hi = sigma
        if abs(g) <= 1e-14 or hi - lo <= 1e-15 * h:
            break
        vy = out[4]
        trial = sigma - g / vy if vy != 0.0 else 0.5 * (lo + hi)
        if not (lo < trial < hi):
            trial = 0.5 * (lo + hi)
        sigma = trial
    out[1] = 0.0
    return used, evals


@njit(cache=True, error_model="numpy", parallel=True)
def run_rk4(
    initial,
    time_limit,
    field_factor,
    dt,
    tolerance,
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
    """Integrate every droplet with classical RK4 at the fixed step ``dt``."""
    for i in prange(initial.shape[0]):
        _drive(
            i,
            False,
            RK4_A,
            RK4_B,
            initial,
            time_limit,
            field_factor,
            dt,
            tolerance,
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


@njit(cache=True, error_model="numpy", parallel=True)
def run_dopri5(
    initial,
    time_limit,
    field_factor,
    dt,
    tolerance,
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
    """Integrate every droplet with adaptive Dormand-Prince 5(4)."""
    for i in prange(initial.shape[0]):
        _drive(
            i,
            True,
            DP_A,
            DP_B,
            initial,
            time_limit,
            field_factor,
            dt,
            tolerance,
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
def _error_norm(state, new, k, h, tolerance):
    """Max over components of |local error| / (atol + rtol |y|); theta gets 1000 x tol."""
    worst = 0.0
    for j in range(STATE_SIZE):
        e = 0.0
        for m in range(DP_E.shape[0]):
            e += DP_E[m] * k[m, j]
        e = abs(h * e)
        atol = tolerance * 1000.0 if j == STATE_SIZE - 1 else tolerance
        scale = atol + tolerance * max(abs(state[j]), abs(new[j]))
        ratio = e / scale
        if not ratio <= worst:  # also catches NaN
            worst = ratio if ratio == ratio else np.inf
    return worst


@njit(cache=True, error_model="numpy")
def _drive(
    i,
    adaptive,
    a,
    b,
    initial,
    time_limit,
    field_factor,
    dt,
    tolerance,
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
    work = np.empty((3, pixels.shape[1]))
    stages = b.shape[0] + (1 if adaptive else 0)
    k = np.empty((stages, STATE_SIZE))
    tmp = np.empty(STATE_SIZE)
    new = np.empty(STATE_SIZE)
    state = initial[i].copy()
    limit = time_limit[i]
    factor = field_factor[i]
    tau = 0.0
    h = dt
    n = 0
    evals = 0
    count = 0
    code = NOT_LANDED
    if record_interval > 0.0:
        count = record_samples(
            state, state, state[3:6], state[3:6], 0.0, 0.0, record_interval, samples[i], count
        )
    if state[1] <= 0.0:
        state[1] = 0.0
        code = RELEASED_BELOW_BED
    else:
        rates(state, factor, params, pixels, work, k[0])
        evals += 1
        while True:
            if tau >= limit * (1.0 - 1e-15):
                code = NOT_LANDED
                break
            if n >= max_steps:
                code = FAILED
                break
            last = tau + h >= limit
            step = limit - tau if last else h
            evals += _step(state, step, a, b, k, factor, params, pixels, work, tmp, new)
            if adaptive:
                rates(new, factor, params, pixels, work, k[stages - 1])
                evals += 1
                err = _error_norm(state, new, k, step, tolerance)
                if not np.isfinite(err):
                    h = 0.25 * step
                    if h < 1e-14 * max(tau, 1e-3):
                        code = FAILED
                        break
                    continue
                growth = min(5.0, max(0.2, 0.9 * err**-0.2)) if err > 0.0 else 5.0
                if err > 1.0:
                    h = step * min(1.0, growth)
                    if h < 1e-14 * max(tau, 1e-3):
                        code = FAILED
                        break
                    continue
                h = step * growth
            finite = True
            for j in range(STATE_SIZE):
                if not np.isfinite(new[j]):
                    finite = False
            if not finite:
                code = FAILED
                break
            n += 1
            if new[1] <= 0.0:
                sigma, extra = _land(state, step, a, b, k, factor, params, pixels, work, tmp, new)
                evals += extra
                if record_interval > 0.0:
                    count = record_samples(
                        state,
                        new,
                        state[3:6],
                        new[3:6],
                        tau,
                        tau + sigma,
                        record_interval,
                        samples[i],
                        count,
                    )
                tau += sigma
                state[:] = new
                code = LANDED
                break
            if record_interval > 0.0:
                count = record_samples(
                    state,
                    new,
                    state[3:6],
                    new[3:6],
                    tau,
                    tau + step,
                    record_interval,
                    samples[i],
                    count,
                )
            tau = limit if last else tau + step
            state[:] = new
            if adaptive:
                k[0] = k[stages - 1]
            else:
                rates(state, factor, params, pixels, work, k[0])
                evals += 1
            if state[0] ** 2 + state[1] ** 2 + state[2] ** 2 > params[DOMAIN_R2]:
                code = LEFT_DOMAIN
                break
    final[i] = state
    flight_time[i] = tau
    status[i] = code
    steps[i] = n
    evaluations[i] = evals
    sample_count[i] = count
