"""The driver: one loop that moves droplets from release to landing with any scheme.

The driver owns everything the schemes share; a scheme is a stepper, a Runge-Kutta
tableau with its order and error estimate (:mod:`robotprint.integrate.schemes`). For
every droplet i, independently of the others (the model is autonomous and droplets do
not interact, so each is followed in its own flight time):

- it starts from ``initial[i]`` at flight time 0; one released at y <= 0 is put on the
  bed at once (status ``released below the bed``);
- at the start of each step it stops, in this order, for the time limit
  ``time_limit[i]``, (``clamp`` landing: for being at y <= 0, put on y = 0 where it
  is,) and for ``max_steps`` accepted steps;
- it takes the step: the stages of the tableau, then the new state; an adaptive scheme
  accepts the step if the error estimate is within ``tolerance`` and picks the next
  size, else retries smaller (a step that underflows fails the droplet);
- a new state that is not finite fails the droplet, which keeps its last finite state:
  no NaN or infinity leaves the driver;
- (``locate`` landing:) a step that ends at y <= 0 is retaken from its start with the
  size sigma that ends on y = 0, found by safeguarded Newton iteration on y(sigma) with
  dy/dsigma = vy (bisection once :data:`NEWTON_TRIALS` trials have not converged); the
  landing state is that partial step, with y = 0 exactly. A step that ends above the bed
  but evaluated one of its stages at y <= 0 (beside a pixel, whose field there is huge
  and points back up: a fixed step could throw the droplet metres away) is searched the
  same way over its part up to that stage; it lands if a partial step reaches the bed,
  and if none does the search's last partial step is the step taken;
- a droplet farther than ``domain_radius`` from the origin has left the domain;
- once its block is done, a droplet that landed too hot for its cooling on the bed to be
  followed (:func:`fail_too_hot`) is failed;
- with ``record_interval > 0`` the states at flight times 0, interval, 2 interval, ...
  are recorded (cubic Hermite within each step).

Droplets go through this in blocks of consecutive releases, and every operation works on
the block's droplets at once: the stage inputs, the pixel field (one vectorised sum,
:func:`robotprint.physics.coulomb.field_at_many`), the right-hand side, the new states and
their error estimates. A droplet's arithmetic does not depend on its block or on the
thread that runs it, so results are the same bits however the work is split.

This file is compiled once per composition of laws (:mod:`robotprint.integrate.compose`):
the marked block below is replaced by the composed right-hand side, so the laws inline
into the stepping, and the whole is cached on disk.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from robotprint.integrate.recording import record_samples
from robotprint.integrate.standins import bed_rates, flight_rates  # noqa: F401
from robotprint.integrate.status import FAILED, LANDED, LEFT_DOMAIN, NOT_LANDED, RELEASED_BELOW_BED
from robotprint.jit import compiled_inline, compiled_only
from robotprint.physics.coulomb import bed_field, field_scratch

STATE = 7

#: Newton trials of the landing search before it bisects: where the pixel's field changes
#: the path within the step, the end velocity is a poor slope dy/dsigma and Newton's
#: trials can circle the root.
NEWTON_TRIALS = 20
#: Trials in all: bisection then narrows any bracket to 1e-15 of the step.
LANDING_TRIALS = NEWTON_TRIALS + 60

#: Longest step of the on-bed cooling, s (it relaxes over 0.1-1 s; RK4 is exact to
#: about 1e-9 K at this step).
BED_STEP = 2e-3

# >>> composed model: compose.py puts the laws of the registered submodels here, summed
# slot by slot, in place of the stand-ins imported above.
# <<< composed model


# Every operation below takes whole arrays and a list of rows (``todo[:count]``): in
# compiled code a row view, or an array passed to an inlined function, costs atomic
# reference counts, and a call per droplet costs its arguments' copies. Counts, stage
# numbers, flags and status codes are passed as typed values (ONE, ZERO, np.bool_, _LANDED,
# ...), never as literals: Numba compiles a function again for every literal argument.
# Rows are unsigned (``row_list``, np.uint64): Numba indexes with a signed integer through
# a test for a negative index, which on every access of these loops made up about a tenth
# of a `seed` step; a droplet's index is ``lo + np.int64(r)`` (uint64 plus int64 would be
# a float in Numba).
ZERO = np.int64(0)
ONE = np.int64(1)
_LANDED, _NOT_LANDED, _LEFT_DOMAIN, _FAILED, _RELEASED_BELOW_BED = (
    np.int64(code) for code in (LANDED, NOT_LANDED, LEFT_DOMAIN, FAILED, RELEASED_BELOW_BED))


# ---- Runge-Kutta arithmetic, written once ----------------------------------------------------
@compiled_only
def stage_inputs(count, todo, state, k, a, s, h, out):
    """``out[r] = state[r] + h[r] sum_{m < s} a[s, m] k[r, m]`` for r in todo[:count], s >= 1."""
    a0 = a[s, 0]
    for c in range(count):
        r = todo[c]
        hr = h[r]
        for j in range(state.shape[1]):
            acc = a0 * k[r, 0, j]  # the sum in order of m, from its first term
            for m in range(1, s):
                acc += a[s, m] * k[r, m, j]
            out[r, j] = state[r, j] + hr * acc


@compiled_only
def combine(count, todo, state, k, b, h, out):
    """``out[r] = state[r] + h[r] sum_m b[m] k[r, m]``: the new states."""
    # A droplet's state is summed with its width known while compiling: the loop over the
    # 7 components is unrolled. With the width read at run time, each row went through a
    # vector-or-scalar choice of the vectoriser (most of this function's time in a `seed`
    # step; the run 4 % faster without it, the field off). A deposit's state (width 1)
    # takes the other branch.
    if state.shape[1] == STATE:
        _combine_rows(count, todo, state, k, b, h, out, STATE)
    else:
        _combine_rows(count, todo, state, k, b, h, out, state.shape[1])


@compiled_inline
def _combine_rows(count, todo, state, k, b, h, out, width):
    """:func:`combine` for states of ``width`` components."""
    b0 = b[0]
    for c in range(count):
        r = todo[c]
        hr = h[r]
        for j in range(width):
            acc = b0 * k[r, 0, j]
            for m in range(1, b.shape[0]):
                acc += b[m] * k[r, m, j]
            out[r, j] = state[r, j] + hr * acc


@compiled_only
def error_norms(count, todo, state, new, k, h, tolerance, weights, out):
    """Max over components of |local error| / (atol + rtol |y|), theta with 1000 x tol."""
    for c in range(count):
        r = todo[c]
        out[r] = error_norm(r, state, new, k, h, tolerance, weights)[0]


@compiled_only
def error_norm(r, state, new, k, h, tolerance, weights):
    """(norm, component) of row r's error estimate, for droplets' states: the largest of
    |local error| / (atol + rtol max(|y_old|, |y_new|)) over the components and the
    component that attains it (-1 if none exceeds 0); inf, for a NaN, makes the step fail."""
    last = STATE - 1
    worst = 0.0
    pick = -1
    for j in range(STATE):
        e = 0.0
        for m in range(weights.shape[0]):
            e += weights[m] * k[r, m, j]
        e = abs(h[r] * e)
        atol = tolerance * 1000.0 if j == last else tolerance
        scale = atol + tolerance * max(abs(state[r, j]), abs(new[r, j]))
        ratio = e / scale
        if not ratio <= worst:  # also catches NaN
            worst = ratio if ratio == ratio else np.inf
            pick = j
    return worst, pick


@compiled_only
def step_control(e):
    """What the step-size controller makes of an error norm ``e``: (accepted, factor,
    dfactor/de); the next step is ``factor`` times this one.

    Accepted (e <= 1): ``min(5, max(0.2, 0.9 e^-1/5))``, 5 for e = 0; rejected: the same
    capped at 1, or 1/4 for a norm that is not finite (its slope then 0).
    """
    if not np.isfinite(e):
        return False, 0.25, 0.0
    accepted = e <= 1.0
    high = 5.0 if accepted else 1.0
    if e == 0.0:
        return accepted, high, 0.0
    g = 0.9 * e**-0.2
    factor = min(high, max(0.2, g))
    slope = -0.2 * g / e if 0.2 < g < high else 0.0
    return accepted, factor, slope


# ---- the pixel field and the right-hand side ----------------------------------------------
@compiled_inline
def field_rates(count, todo, state, first, groups, m, single, work, k, stage):
    """d(state)/dt of droplets ``state[todo[:count]]`` into ``k[r, stage]``, the bed's field
    summed for all of them at once (``m``: :func:`_unpack`; ``single``: the precision of
    the sum, see :func:`robotprint.physics.coulomb.bed_field`; ``work``: field scratch)."""
    codes, table, offsets, factor, pixels, pixels32, softening2, tree = m
    ex, ey, ez = bed_field(count, todo, state, pixels, pixels32, softening2, single, tree,
                           work)
    flight_rates(count, todo, state, first, groups, ex, ey, ez, codes, table, offsets, factor,
                 k, stage)


@compiled_only
def _unpack(model):
    return (model.codes, model.flight, model.flight_offsets, model.field_factor, model.pixels,
            model.pixels_single, model.softening2, model.field_tree)


# ---- landing ------------------------------------------------------------------------------------
@compiled_only
def _one_step(todo, state, h, a, b, k, first, groups, m, single, work, tmp, out):
    """One whole step of the droplet ``todo[0]``; k[r, 0] must hold f(state[r])."""
    stages = b.shape[0]
    for s in range(1, stages):
        stage_inputs(ONE, todo, state, k, a, s, h, tmp)
        field_rates(ONE, todo, tmp, first, groups, m, single, work, k, s)
    combine(ONE, todo, state, k, b, h, out)
    return stages - 1


@compiled_only
def _locate_landing(row, state, h, a, b, k, first, groups, m, work, tmp, out, below):
    """Retake the step from ``state[row]`` with the size that ends on y = 0.

    On entry ``out[row]`` holds the whole step and ``h[row]`` its size; the step ends at
    y <= 0, or ``below[row]`` names the first of its stages evaluated at y <= 0
    (:func:`mark_stages_below_bed`). Returns (sigma, evaluations, landed) and, landed,
    leaves the landing state, with y set to 0, in ``out[row]``; not landed (no partial
    step reached the bed), ``out[row]`` holds the last trial, a step of sigma s that
    ends above the bed. The pixel field is summed in double precision here.
    """
    todo = np.full(1, row)
    size = np.zeros(state.shape[0])
    sigma, lo, hi, reached = landing_bracket(state[row, 1], out[row, 1], below[row, 0],
                                             below[row, 2], h[row])
    evals = 0
    used = sigma
    for trial in range(LANDING_TRIALS):
        size[row] = sigma
        # single=None: the field of one point in double precision, the only one of the
        # bed field's ways compiled here
        evals += _one_step(todo, state, size, a, b, k, first, groups, m, None, work, tmp, out)
        used = sigma
        sigma, lo, hi, done, reached = landing_trial(out[row, 1], out[row, 4], sigma, lo, hi,
                                                     h[row], trial, reached)
        if done:
            break
    if reached:
        out[row, 1] = 0.0
    return used, evals, reached


@compiled_only
def mark_stages_below_bed(count, todo, stage, a, s, below):
    """Note the rows in ``todo[:count]`` whose stage ``s`` input ``stage[r]`` lies at
    y <= 0, if no earlier stage of the step did: ``below[r, 0] = c_s``, the stage's
    fraction of the step (sum_m a[s, m]), and ``below[r, 1:]`` that input state;
    ``below[r, 0] = 0`` (set by the caller at each step's start) is none. ``below`` is
    (rows, 1 + STATE)."""
    fraction = 0.0
    for m in range(s):
        fraction += a[s, m]
    for c in range(count):
        r = todo[c]
        if below[r, 0] == 0.0 and stage[r, 1] <= 0.0:
            below[r, 0] = fraction
            for j in range(STATE):
                below[r, 1 + j] = stage[r, j]


@compiled_only
def landing_bracket(y_start, y_end, below_fraction, below_y, full):
    """The landing search's first size, its bracket and whether the step already reached
    the bed: (sigma, lo, hi, reached), sizes in s.

    For a step of ``full`` s from height ``y_start`` > 0 to ``y_end`` (m): the whole step
    when it ends at y <= 0 (reached) or evaluated no stage below the bed
    (``below_fraction`` 0), else its part up to the first stage that was, at height
    ``below_y``; the first size is where the chord to that end crosses y = 0.
    """
    reached = y_end <= 0.0
    if not reached and below_fraction > 0.0:
        y_end, full = below_y, below_fraction * full
    sigma = full * y_start / (y_start - y_end) if y_start > y_end else full
    return sigma, 0.0, full, reached


@compiled_only
def landing_trial(y, vy, sigma, lo, hi, full, trial, reached):
    """Trial number ``trial`` of the landing search, a partial step of ``sigma`` s that
    ended at height ``y`` (m) moving at ``vy`` (m/s): the next size by
    :func:`landing_newton` (Newton for the first :data:`NEWTON_TRIALS` trials, then
    bisection), and ``reached`` once a trial ends at the bed (y <= 1e-14 m). Returns
    (next sigma, lo, hi, done, reached)."""
    reached = reached or y <= 1e-14
    sigma, lo, hi, done = landing_newton(y, vy, sigma, lo, hi, full, trial < NEWTON_TRIALS)
    return sigma, lo, hi, done, reached


@compiled_only
def landing_newton(y, vy, sigma, lo, hi, full, newton):
    """One safeguarded Newton step on y(sigma) = 0 for a step that ends below the bed.

    ``y`` and ``vy`` are the height (m) and vertical velocity (m/s) at the end of the
    partial step of size ``sigma`` (s); ``[lo, hi]`` brackets the root within the whole
    step ``full``. Returns (next sigma, lo, hi, done): done when |y| <= 1e-14 m or the
    bracket is below 1e-15 of the step; a Newton trial outside the bracket, or any trial
    when ``newton`` is False, is bisected.
    """
    if y > 0.0:
        lo = sigma
    else:
        hi = sigma
    if abs(y) <= 1e-14 or hi - lo <= 1e-15 * full:
        return sigma, lo, hi, True
    trial = sigma - y / vy if newton and vy != 0.0 else 0.5 * (lo + hi)
    if not (lo < trial < hi):
        trial = 0.5 * (lo + hi)
    return trial, lo, hi, False


# ---- the block driver ---------------------------------------------------------------------------
@compiled_only
def block_rows(size, dt):
    """The bookkeeping of a block of ``size`` droplets, each starting with the step ``dt``:
    (clocks, alive, fresh, active, todo, stopped).

    clocks = (tau, h, step, last, n, evals, limit_steps): flight time reached (s), the
    next step to try (s), the step being taken (s), whether it ends on the time limit,
    steps taken, right-hand-side evaluations, (clamp schemes:) the time limit in steps;
    alive: still in flight; fresh: ``k[r, 0]`` holds f(state[r]); active (at first every
    row, see :func:`start_checks`), todo, stopped: lists of rows.
    """
    clocks = (np.zeros(size), np.full(size, dt), np.zeros(size), np.zeros(size, np.bool_),
              np.zeros(size, np.int64), np.zeros(size, np.int64), np.zeros(size, np.int64))
    return (clocks, np.zeros(size, np.bool_), np.zeros(size, np.bool_), row_list(size),
            np.empty(size, np.uint64), np.empty(size, np.uint64))


@compiled_only
def row_list(size):
    """The rows 0 .. size - 1, as the unsigned integers every list of rows holds."""
    return np.arange(size).astype(np.uint64)


@compiled_only
def start_checks(lo, live, alive, clamp, state, clocks, time_limit, max_steps, dt, out,
                 active, stopped):
    """The checks at the start of a step for the block's droplets in flight, and the size
    of the step each takes.

    The rows checked are those of ``active[:live]`` still ``alive``: the rows that took the
    last step (at first, every row). Going through these rather than all the block's rows
    keeps finished droplets out of the loop, and its branches predictable.

    A droplet stops, in this order, for its time limit, (``clamp``: for being at y <= 0,
    put on y = 0 where it is,) and for ``max_steps`` steps taken; it is finished
    (:func:`finish`) and its row listed in ``stopped``. The others are listed in
    ``active`` (in place, in the same order) with ``step`` set (and ``last``: the step ends
    on the time limit).
    ``clocks`` is (tau, h, step, last, n, evals, limit_steps) of the block's rows. Returns
    the two counts.
    """
    tau, h, step, last, n, evals, limit_steps = clocks
    count = ZERO
    stops = ZERO
    for c in range(live):
        r = active[c]
        if not alive[r]:
            continue
        i = lo + np.int64(r)
        code = -1
        if clamp:
            if n[r] > limit_steps[r]:
                code = _NOT_LANDED
            elif state[r, 1] <= 0.0:
                state[r, 1] = 0.0
                code = _LANDED
            elif n[r] >= max_steps:
                code = _FAILED
            step[r] = dt
        else:
            limit = time_limit[i]
            if tau[r] >= limit * (1.0 - 1e-15):
                tau[r] = limit  # a partial step (see _locate_landing) may end a hair short
                code = _NOT_LANDED
            elif n[r] >= max_steps:
                code = _FAILED
            last[r] = tau[r] + h[r] >= limit
            step[r] = limit - tau[r] if last[r] else h[r]
        if code >= 0:
            finish(i, state, r, tau[r], n[r], evals[r], code, out, alive)
            stopped[stops] = r
            stops += 1
        else:
            active[count] = r
            count += 1
    return count, stops


@compiled_only
def finite_row(values, r):
    """Whether every component of the droplet's state ``values[r]`` is finite."""
    # zero if every component is finite, NaN if any is not; summed as a tree, so the
    # seven terms do not wait on each other
    d = (values[r, 0] - values[r, 0]) + (values[r, 1] - values[r, 1])
    e = (values[r, 2] - values[r, 2]) + (values[r, 3] - values[r, 3])
    f = (values[r, 4] - values[r, 4]) + (values[r, 5] - values[r, 5])
    return (d + e) + (f + (values[r, 6] - values[r, 6])) == 0.0


@compiled_only
def finish(i, state, row, flight_time, steps, evaluations, code, out, alive):
    """Droplet ``i`` (row ``row`` of the block) stops with ``state[row]`` and status ``code``:
    its outcome is written and it leaves the block's droplets in flight (``alive``)."""
    final, flight, status, step_count, evaluation_count, _, _ = out
    for j in range(STATE):
        final[i, j] = state[row, j]
    flight[i] = flight_time
    status[i] = code
    step_count[i] = steps
    evaluation_count[i] = evaluations
    alive[row] = False


@compiled_only
def first_stages(count, active, fresh, fsal, todo, evals):
    """The rows of ``active[:count]`` whose first stage is still to be evaluated, and how
    many: all of them (``active`` itself) for a scheme without FSAL; for an FSAL scheme
    those whose first stage was not carried over from the last step (not ``fresh``),
    listed in ``todo``, their evaluations counted here."""
    if not fsal:
        return active, count
    todo_count = ZERO
    for c in range(count):
        r = active[c]
        if not fresh[r]:
            todo[todo_count] = r
            todo_count += 1
            evals[r] += 1
    return todo, todo_count


@compiled_only
def _run_block(lo, hi, drops, m, tab, locate, settings, out):
    # locate: tab's, passed on its own because Numba decides `is None` branches while
    # compiling only on a function's own arguments (see Tableau); a clamp scheme takes
    # fixed steps, so `locate is not None and adaptive` leaves out the step control too
    initial, time_limit, groups = drops
    a, b, weights, adaptive, fsal, _ = tab
    dt, tolerance, max_steps, interval, radius2, single, cancel = settings
    samples, sample_count = out.samples, out.sample_count
    size = hi - lo
    stages = b.shape[0]
    width = stages + 1 if fsal else stages
    record = interval > 0.0
    state = np.empty((size, STATE))
    new = np.empty((size, STATE))
    stage = np.empty((size, STATE))
    k = np.empty((size, width, STATE))
    err = np.zeros(size)
    below = np.zeros((size, 1 + STATE))  # the first stage of a step evaluated below the bed
    clocks, alive, fresh, active, todo, stopped = block_rows(size, dt)
    tau, h, step, last, n, evals, limit_steps = clocks
    work = field_scratch(size, m[4])
    for c in range(size):
        r = active[c]
        i = lo + np.int64(r)
        for j in range(STATE):
            state[r, j] = initial[i, j]
        sample_count[i] = 0
        if record:
            sample_count[i] = record_samples(state, state, r, 0.0, 0.0, interval, samples, i,
                                             ZERO)
        if state[r, 1] <= 0.0:
            state[r, 1] = 0.0
            finish(i, state, r, 0.0, ZERO, ZERO, _RELEASED_BELOW_BED, out, alive)
        else:
            alive[r] = True
            limit_steps[r] = int(round(time_limit[i] / dt))
    live = size
    while True:
        if cancel[0] != 0:
            return
        # 1. the checks at the start of a step, and its size
        count = start_checks(lo, live, alive, locate is None, state, clocks, time_limit,
                             max_steps, dt, out, active, stopped)[0]
        live = count
        if count == 0:
            break
        # 2. the stages, each for the whole block at once
        # (one call of the right-hand side for every stage: each call site is a copy of the
        # composed laws in the compiled code)
        first_rows, first_count = first_stages(count, active, fresh, fsal, todo, evals)
        if locate is not None:
            for c in range(count):
                below[active[c], 0] = 0.0
        for s in range(width):
            if s == 0:
                rows, rows_count, at = first_rows, first_count, state
            elif s < stages:
                stage_inputs(count, active, state, k, a, s, step, stage)
                if locate is not None:
                    mark_stages_below_bed(count, active, stage, a, s, below)
                rows, rows_count, at = active, count, stage
            else:  # first same as last: the next step's first stage, at the new state
                combine(count, active, state, k, b, step, new)
                rows, rows_count, at = active, count, new
            field_rates(rows_count, rows, at, lo, groups, m, single, work, k, s)
        if not fsal:
            combine(count, active, state, k, b, step, new)
        for c in range(count):
            evals[active[c]] += width - 1 if fsal else width
        if locate is not None and adaptive:
            error_norms(count, active, state, new, k, step, tolerance, weights, err)
        # 3. accept or retry, check, land, record, move on
        for c in range(count):
            r = active[c]
            i = lo + np.int64(r)
            if locate is not None and adaptive:
                accepted, factor, _ = step_control(err[r])
                h[r] = step[r] * factor
                if not accepted:
                    if h[r] < 1e-14 * max(tau[r], 1e-3):
                        finish(i, state, r, tau[r], n[r], evals[r], _FAILED, out, alive)
                    continue
            if not finite_row(new, r):
                finish(i, state, r, tau[r], n[r], evals[r], _FAILED, out, alive)
                continue
            n[r] += 1
            t0 = tau[r]
            cut = 0.0  # > 0: the step taken is this part of the step, s
            if locate is None:
                tau[r] = n[r] * dt
                t1 = tau[r]
            else:
                if new[r, 1] <= 0.0 or below[r, 0] > 0.0:
                    sigma, extra, landed = _locate_landing(r, state, step, a, b, k, lo, groups,
                                                           m, work, stage, new, below)
                    evals[r] += extra
                    if landed and not finite_row(new, r):  # a trial that cannot be integrated
                        finish(i, state, r, tau[r], n[r], evals[r], _FAILED, out, alive)
                        continue
                    if landed:
                        if record:
                            sample_count[i] = record_samples(state, new, r, t0, t0 + sigma,
                                                             interval, samples, i,
                                                             sample_count[i])
                        finish(i, new, r, t0 + sigma, n[r], evals[r], _LANDED, out, alive)
                        continue
                    if not finite_row(new, r):
                        finish(i, state, r, tau[r], n[r], evals[r], _FAILED, out, alive)
                        continue
                    cut = sigma  # no partial step reached the bed: the last one is taken
                if cut > 0.0:
                    tau[r] = t0 + cut
                    t1 = tau[r]
                else:
                    tau[r] = time_limit[i] if last[r] else t0 + step[r]
                    t1 = t0 + step[r]
            if record:
                sample_count[i] = record_samples(state, new, r, t0, t1, interval, samples, i,
                                                 sample_count[i])
            if adaptive:  # a fixed step moves every row on: the arrays swap below
                for j in range(STATE):
                    state[r, j] = new[r, j]
            if fsal and cut == 0.0:  # the whole step's last stage is the next one's first
                for j in range(STATE):
                    k[r, 0, j] = k[r, stages, j]
            fresh[r] = fsal and cut == 0.0
            if new[r, 0] ** 2 + new[r, 1] ** 2 + new[r, 2] ** 2 > radius2:
                finish(i, new, r, tau[r], n[r], evals[r], _LEFT_DOMAIN, out, alive)
        if not adaptive:  # every row still in flight took its step: new is the state
            state, new = new, state


@njit(cache=True, nogil=True, error_model="numpy")
def run_blocks(first, last, block, drops, model, tab, settings, out):
    """Integrate the droplets of blocks ``first .. last - 1`` (``block`` droplets each).

    A droplet that lands too hot for its cooling on the bed to be followed
    (:func:`fail_too_hot`) is failed.

    Parameters
    ----------
    first, last, block : int
    drops : Droplets
    model : ModelArrays
    tab : Tableau
    settings : Settings
    out : Outcome, written
    """
    count = drops.initial.shape[0]
    m = _unpack(model)
    for blk in range(first, last):
        if settings.cancel[0] != 0:
            return
        lo, hi = blk * block, min(count, (blk + 1) * block)
        _run_block(lo, hi, drops, m, tab, tab.locate, settings, out)
        fail_too_hot(lo, hi, out.final, out.status, drops.group, model)


# ---- on the bed ----------------------------------------------------------------------------------
@compiled_only
def fail_too_hot(lo, hi, final, status, groups, model):
    """Fail the droplets ``lo .. hi - 1`` that landed too hot to be followed on the bed.

    RK4 at steps of :data:`BED_STEP` follows a landed droplet's cooling while the step
    times the rate's slope d(dtheta/dt)/dtheta stays below 2.5 (its limit is about 2.79).
    The slope is largest at the landing temperature, where it is estimated by a forward
    difference of 1e-6 max(|theta|, 1) K. A droplet landing so hot that radiation makes
    the slope larger (thousands of K), or whose rate is not finite, is failed.

    Parameters
    ----------
    lo, hi : int
    final : (N, 7) landing states: x, y, z (m), ..., theta (K)
    status : (N,) int8, status codes; those ``LANDED`` are judged, written
    groups : (N,) int64
    model : ModelArrays
    """
    count = 0
    for i in range(lo, hi):
        count += status[i] == _LANDED
    if count == 0:
        return
    theta = np.empty((2, count, 1))  # theta, then theta + delta
    where = np.empty((count, 3))
    group = np.empty(count, dtype=np.int64)
    delta = np.empty(count)
    c = 0
    for i in range(lo, hi):
        if status[i] == _LANDED:
            delta[c] = 1e-6 * max(abs(final[i, 6]), 1.0)
            theta[0, c, 0] = final[i, 6]
            theta[1, c, 0] = final[i, 6] + delta[c]
            for j in range(3):
                where[c, j] = final[i, j]
            group[c] = groups[i]
            c += 1
    k = np.empty((count, 2, 1))  # the rate at theta (stage 0) and at theta + delta (1)
    rows = row_list(count)
    for s in range(2):
        bed_rates(count, rows, theta[s], where, group, model.codes, model.bed,
                  model.bed_offsets, k, np.int64(s))
    c = 0
    for i in range(lo, hi):
        if status[i] == _LANDED:
            rate = k[c, 0, 0]
            slope = (k[c, 1, 0] - rate) / delta[c]
            if not (np.isfinite(slope) and np.isfinite(rate) and abs(slope) * BED_STEP < 2.5):
                status[i] = _FAILED
            c += 1


@njit(cache=True, nogil=True, error_model="numpy")
def bed_coolable(theta, position, group, model, out):
    """Whether :func:`fail_too_hot` keeps droplets landed with ``theta`` (n,) K at
    ``position`` (n, 3) m, into ``out`` (n,) bool."""
    count = theta.shape[0]
    final = np.zeros((count, STATE))
    status = np.empty(count, dtype=np.int8)
    for i in range(count):
        for j in range(3):
            final[i, j] = position[i, j]
        final[i, 6] = theta[i]
        status[i] = _LANDED
    fail_too_hot(ZERO, count, final, status, group, model)
    for i in range(count):
        out[i] = status[i] == _LANDED


@njit(cache=True, nogil=True, error_model="numpy")
def bed_temperatures(theta, elapsed, steps, position, group, model, tab, out):
    """Temperature of landed droplets after ``elapsed`` (n,) s on the bed, K.

    Every droplet takes ``steps`` equal steps of the tableau on ``bed_rates``, all of them
    together, but a droplet whose step leaves its temperature unchanged, to the bit, is
    done: the heat balance does not depend on time, so each further step would repeat
    that one. With conduction into the bed a droplet gets there within about 10 s, with
    convection or radiation alone within minutes, so beyond that a longer settling time
    costs nothing more, with the same bits.

    Parameters
    ----------
    theta : (n,) K at landing
    elapsed : (n,) s, >= 0
    steps : int, >= 0
    position : (n, 3) m, where each rests
    group : (n,) int64
    model : ModelArrays
    tab : Tableau (a fixed-step scheme)
    out : (n,) K, written
    """
    codes, table, offsets = model.codes, model.bed, model.bed_offsets
    a, b = tab.a, tab.b
    count = theta.shape[0]
    todo = row_list(count)
    h = elapsed / max(steps, 1)
    k = np.empty((count, b.shape[0], 1))
    now = np.empty((count, 1))
    tmp = np.empty((count, 1))
    for r in range(count):  # loops, not slices: a slice copy compiles a shape check
        now[r, 0] = theta[r]
    moving = count
    for _ in range(steps):
        if moving == 0:
            break
        bed_rates(moving, todo, now, position, group, codes, table, offsets, k, ZERO)
        for s in range(1, b.shape[0]):
            stage_inputs(moving, todo, now, k, a, s, h, tmp)
            bed_rates(moving, todo, tmp, position, group, codes, table, offsets, k, s)
        combine(moving, todo, now, k, b, h, tmp)
        kept = 0
        for c in range(moving):
            r = todo[c]
            if tmp[r, 0] != now[r, 0]:
                now[r, 0] = tmp[r, 0]
                todo[kept] = r
                kept += 1
        moving = kept
    for r in range(count):
        out[r] = now[r, 0]


@njit(cache=True, nogil=True, error_model="numpy")
def rates_many(states, group, model, out):
    """d(state)/dt (n, 7) of droplets in flight at states (n, 7), each its own field sum."""
    count = states.shape[0]
    k = np.empty((count, 1, STATE))
    todo = np.empty(1, dtype=np.uint64)
    m = _unpack(model)
    work = field_scratch(1, model.pixels)
    for i in range(count):
        todo[0] = i
        field_rates(ONE, todo, states, ZERO, group, m, None, work, k, ZERO)
        for j in range(STATE):
            out[i, j] = k[i, 0, j]
