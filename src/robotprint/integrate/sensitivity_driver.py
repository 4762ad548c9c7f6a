"""The sensitivity driver: the forward driver's stepping, carrying exact derivatives.

A second template of :mod:`robotprint.integrate.compose` (the marked block below is
replaced by the same composed right-hand side as in :mod:`robotprint.integrate.driver`).
It steps the droplets exactly as the forward driver does with a ``locate`` scheme (the
same stage arithmetic, error norm, step-size rule, landing search, limits and statuses, so
the same landing points to the bit) and carries along every state its derivatives with
respect to D design directions (forward sensitivities, forward-mode differentiation of
the discrete scheme):

- a stage's derivative is ``dk = J dY + F_E dE_theta + F_f df + F_p dp``: ``J`` is the
  Jacobian of the composed right-hand side in the state (each column by one complex-step
  evaluation of the same compiled laws, :func:`_law_jacobians`), the field's own
  derivative in the position enters through ``F_E dE/dr`` (complex steps of
  :func:`~robotprint.physics.electrostatics.point_charge`, pixel by pixel), and a
  direction acts through the pixel charges (the field is linear in them: a charge's
  derivative is its pixel's own field, ``point_charge`` with a unit charge), the field
  factor, or the laws' packed parameters (complex steps in the parameter table);
- the step sizes are differentiated too (the error estimate's derivative through the
  controller ``h' = h min(5, max(0.2, 0.9 e^-1/5))``), so the derivative is that of the
  function the forward driver computes, not of an idealised one;
- the landing step of size sigma (``y = 0``) is differentiated with sigma as one more
  direction: ``dsigma = -dy_theta / dy_sigma``, so the landing point's and the landing
  time's derivatives include the landing time's own.

A droplet whose derivatives stop being finite is reported as ``integration failed``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from robotprint.integrate.driver import (
    LANDING_TRIALS,
    STATE,
    block_rows,
    combine,
    error_norm,
    error_norms,
    finish,
    finite_row,
    first_stages,
    landing_bracket,
    landing_trial,
    mark_stages_below_bed,
    stage_inputs,
    start_checks,
    step_control,
)
from robotprint.integrate.standins import bed_rates, flight_rates  # noqa: F401
from robotprint.integrate.status import FAILED, LANDED, LEFT_DOMAIN, RELEASED_BELOW_BED
from robotprint.physics.electrostatics import point_charge

#: Imaginary step of the complex-step derivatives (relative to the perturbed value, or
#: absolute for a state component or a zero): far below any scale of the laws, so the
#: derivative is exact to rounding.
STEP = 1e-20

# >>> composed model: compose.py puts the laws of the registered submodels here, summed
# slot by slot, in place of the stand-ins imported above.
# <<< composed model


@njit(error_model="numpy")
def _scratch(size, directions, groups, columns, table_width):
    """Work arrays of one block (see :func:`_rates`)."""
    d1 = directions + 1
    return (np.empty(size), np.empty(size), np.empty(size),  # the field
            np.zeros((size, 3, 3)),  # dE/dr
            np.zeros((size, 3, d1)),  # dE through the pixel charges
            np.zeros((size, STATE, STATE)),  # J, the field held
            np.zeros((size, STATE, 3)),  # d rates / dE
            np.zeros((size, STATE)),  # d rates / d field factor
            np.zeros((size, STATE, max(columns, 1))),  # d rates / d table column
            np.zeros((size, STATE), dtype=np.complex128),
            np.zeros(size, dtype=np.complex128), np.zeros(size, dtype=np.complex128),
            np.zeros(size, dtype=np.complex128),
            np.zeros((size, 1, STATE), dtype=np.complex128),
            np.zeros((groups, table_width), dtype=np.complex128),
            np.zeros(groups, dtype=np.complex128))


# ---- the pixel field, its position derivative and its charge derivatives --------------------
@njit(error_model="numpy")
def _field(count, todo, state, first, groups, m, sens, tangent, work):
    """The pixels' field at the rows ``todo[:count]`` (each droplet's own pixel charges,
    summed in pixel order as :func:`~robotprint.physics.coulomb.field_at_many` sums them,
    so the same bits); with ``tangent`` also dE/dr and the charges' contributions."""
    pixels, softening2 = m[4], m[5]
    weights, entry_start, entry_direction, entry_coefficient = (
        sens.weights, sens.entry_start, sens.entry_direction, sens.entry_coefficient)
    ex, ey, ez, gradient, charges = work[0], work[1], work[2], work[3], work[4]
    px, py, pz = pixels[0], pixels[1], pixels[2]
    h = STEP
    for c in range(count):
        r = todo[c]
        g = groups[first + np.int64(r)]
        x, y, z = state[r, 0], state[r, 1], state[r, 2]
        sx = 0.0
        sy = 0.0
        sz = 0.0
        if tangent:
            for i in range(3):
                for j in range(3):
                    gradient[r, i, j] = 0.0
                for d in range(charges.shape[2]):
                    charges[r, i, d] = 0.0
        for p in range(px.shape[0]):
            dx = x - px[p]
            dy = y - py[p]
            dz = z - pz[p]
            q = weights[g, p]
            fx, fy, fz = point_charge(dx, dy, dz, q, softening2)
            sx += fx
            sy += fy
            sz += fz
            if not tangent:
                continue
            # the columns of dE/dr, each by a complex step in one coordinate
            cx, cy, cz = point_charge(dx + 1j * h, dy, dz, q, softening2)
            gradient[r, 0, 0] += cx.imag
            gradient[r, 1, 0] += cy.imag
            gradient[r, 2, 0] += cz.imag
            cx, cy, cz = point_charge(dx, dy + 1j * h, dz, q, softening2)
            gradient[r, 0, 1] += cx.imag
            gradient[r, 1, 1] += cy.imag
            gradient[r, 2, 1] += cz.imag
            cx, cy, cz = point_charge(dx, dy, dz + 1j * h, q, softening2)
            gradient[r, 0, 2] += cx.imag
            gradient[r, 1, 2] += cy.imag
            gradient[r, 2, 2] += cz.imag
            if entry_start[p + 1] > entry_start[p]:
                ux, uy, uz = point_charge(dx, dy, dz, 1.0, softening2)  # linear in q
                for e in range(entry_start[p], entry_start[p + 1]):
                    d = entry_direction[e]
                    w = entry_coefficient[g, e]
                    charges[r, 0, d] += w * ux
                    charges[r, 1, d] += w * uy
                    charges[r, 2, d] += w * uz
        ex[c] = sx
        ey[c] = sy
        ez[c] = sz
        if tangent:
            for i in range(3):
                for j in range(3):
                    gradient[r, i, j] /= h


@njit(error_model="numpy")
def _law_jacobians(count, todo, state, first, groups, m, sens, work):
    """Derivatives of the composed right-hand side at the rows ``todo[:count]`` (the field
    in ``work[:3]``), each by complex-step evaluations of the same compiled laws: in the
    state (the field held), in the field, in the field factor, in the table's columns."""
    codes, table, offsets, factor = m[0], m[1], m[2], m[3]
    ex, ey, ez = work[0], work[1], work[2]
    jac, d_field, d_factor, d_column = work[5], work[6], work[7], work[8]
    cstate, cex, cey, cez, ck, ctable, cfactor = (work[9], work[10], work[11], work[12],
                                                  work[13], work[14], work[15])
    h = STEP
    for g in range(table.shape[0]):
        for j in range(table.shape[1]):
            ctable[g, j] = table[g, j]
        cfactor[g] = factor[g]
    columns = sens.columns
    for case in range(STATE + 4 + columns.shape[0]):
        for c in range(count):
            r = todo[c]
            for j in range(STATE):
                cstate[r, j] = state[r, j]
            cex[c] = ex[c]
            cey[c] = ey[c]
            cez[c] = ez[c]
            if case < STATE:
                cstate[r, case] += 1j * h
            elif case == STATE:
                cex[c] += 1j * h
            elif case == STATE + 1:
                cey[c] += 1j * h
            elif case == STATE + 2:
                cez[c] += 1j * h
        step = h
        if case == STATE + 3:
            step = 0.0
            for g in range(factor.shape[0]):
                step = max(step, abs(factor[g]))
            step = h * step if step > 0.0 else h
            for g in range(factor.shape[0]):
                cfactor[g] = factor[g] + 1j * step
        elif case > STATE + 3:
            col = columns[case - STATE - 4]
            step = 0.0
            for g in range(table.shape[0]):
                step = max(step, abs(table[g, col]))
            step = h * step if step > 0.0 else h
            for g in range(table.shape[0]):
                ctable[g, col] = table[g, col] + 1j * step
        flight_rates(count, todo, cstate, first, groups, cex, cey, cez, codes, ctable, offsets,
                     cfactor, ck, first - first)
        for c in range(count):
            r = todo[c]
            for i in range(STATE):
                v = ck[r, 0, i].imag / step
                if case < STATE:
                    jac[r, i, case] = v
                elif case < STATE + 3:
                    d_field[r, i, case - STATE] = v
                elif case == STATE + 3:
                    d_factor[r, i] = v
                else:
                    d_column[r, i, case - STATE - 4] = v
        if case == STATE + 3:
            for g in range(factor.shape[0]):
                cfactor[g] = factor[g]
        elif case > STATE + 3:
            col = columns[case - STATE - 4]
            for g in range(table.shape[0]):
                ctable[g, col] = table[g, col]


@njit(error_model="numpy")
def _rates(count, todo, state, dstate, first, groups, m, sens, tangent, work, k, dk, stage):
    """``k[r, stage] = f(state[r])`` for the rows ``todo[:count]``, and with ``tangent``
    its derivative ``dk[r, stage] (7, D + 1)`` along ``dstate[r]``."""
    codes, table, offsets, factor = m[0], m[1], m[2], m[3]
    _field(count, todo, state, first, groups, m, sens, tangent, work)
    flight_rates(count, todo, state, first, groups, work[0], work[1], work[2], codes, table,
                 offsets, factor, k, stage)
    if not tangent:
        return
    _law_jacobians(count, todo, state, first, groups, m, sens, work)
    gradient, charges, jac, d_field, d_factor, d_column = (work[3], work[4], work[5], work[6],
                                                           work[7], work[8])
    dfactor, dflight, columns = sens.factor, sens.flight, sens.columns
    directions = dfactor.shape[1]
    total = np.empty((STATE, STATE))
    for c in range(count):
        r = todo[c]
        g = groups[first + np.int64(r)]
        for i in range(STATE):
            for j in range(STATE):
                v = jac[r, i, j]
                if j < 3:
                    v += (d_field[r, i, 0] * gradient[r, 0, j] + d_field[r, i, 1]
                          * gradient[r, 1, j] + d_field[r, i, 2] * gradient[r, 2, j])
                total[i, j] = v
        # innermost loops over the directions (contiguous, so they vectorise); zeros of
        # the Jacobian skipped
        d1 = dstate.shape[2]
        for i in range(STATE):
            for d in range(d1):
                dk[r, stage, i, d] = 0.0
            for j in range(STATE):
                t = total[i, j]
                if t != 0.0:
                    for d in range(d1):
                        dk[r, stage, i, d] += t * dstate[r, j, d]
            for n in range(3):
                t = d_field[r, i, n]
                if t != 0.0:
                    for d in range(d1):
                        dk[r, stage, i, d] += t * charges[r, n, d]
            t = d_factor[r, i]
            if t != 0.0:
                for d in range(directions):
                    dk[r, stage, i, d] += t * dfactor[g, d]
            for n in range(columns.shape[0]):
                t = d_column[r, i, n]
                if t != 0.0:
                    for d in range(directions):
                        dk[r, stage, i, d] += t * dflight[g, columns[n], d]


# ---- the Runge-Kutta arithmetic's derivatives ------------------------------------------------
@njit(error_model="numpy")
def _stage_tangents(count, todo, k, dstate, dk, a, s, h, dh, out):
    """Derivative of :func:`~robotprint.integrate.driver.stage_inputs`, h included."""
    for c in range(count):
        r = todo[c]
        for j in range(STATE):
            acc = a[s, 0] * k[r, 0, j]
            for m in range(1, s):
                acc += a[s, m] * k[r, m, j]
            for d in range(dstate.shape[2]):
                out[r, j, d] = dstate[r, j, d] + dh[r, d] * acc
            for m in range(s):
                t = h[r] * a[s, m]
                if t != 0.0:
                    for d in range(dstate.shape[2]):
                        out[r, j, d] += t * dk[r, m, j, d]


@njit(error_model="numpy")
def _combine_tangents(count, todo, k, dstate, dk, b, h, dh, out):
    """Derivative of :func:`~robotprint.integrate.driver.combine`, h included."""
    for c in range(count):
        r = todo[c]
        for j in range(STATE):
            acc = b[0] * k[r, 0, j]
            for m in range(1, b.shape[0]):
                acc += b[m] * k[r, m, j]
            for d in range(dstate.shape[2]):
                out[r, j, d] = dstate[r, j, d] + dh[r, d] * acc
            for m in range(b.shape[0]):
                t = h[r] * b[m]
                if t != 0.0:
                    for d in range(dstate.shape[2]):
                        out[r, j, d] += t * dk[r, m, j, d]


@njit(error_model="numpy")
def _error_tangents(count, todo, state, new, k, dstate, dnew, dk, h, dh, tolerance, weights,
                    err, out):
    """Derivative of :func:`~robotprint.integrate.driver.error_norms` (the component that
    attains the maximum, found with the same arithmetic) into ``out[r]`` (D + 1)."""
    last = state.shape[1] - 1
    for c in range(count):
        r = todo[c]
        for d in range(out.shape[1]):
            out[r, d] = 0.0
        if not np.isfinite(err[r]) or err[r] == 0.0:
            continue
        pick = error_norm(r, state, new, k, h, tolerance, weights)[1]
        if pick < 0:
            continue
        j = pick
        sum_k = 0.0
        for m in range(weights.shape[0]):
            sum_k += weights[m] * k[r, m, j]
        signed = h[r] * sum_k
        sign = 1.0 if signed >= 0.0 else -1.0
        atol = tolerance * 1000.0 if j == last else tolerance
        use_new = abs(new[r, j]) > abs(state[r, j])
        biggest = new[r, j] if use_new else state[r, j]
        scale = atol + tolerance * abs(biggest)
        ratio = abs(signed) / scale
        sign_big = 1.0 if biggest >= 0.0 else -1.0
        for d in range(out.shape[1]):
            t = 0.0
            for m in range(weights.shape[0]):
                t += weights[m] * dk[r, m, j, d]
            d_error = sign * (dh[r, d] * sum_k + h[r] * t)
            d_big = dnew[r, j, d] if use_new else dstate[r, j, d]
            out[r, d] = (d_error - ratio * tolerance * sign_big * d_big) / scale


# ---- landing ------------------------------------------------------------------------------------
@njit(error_model="numpy")
def _one_step(todo, state, dstate, h, dh, a, b, k, dk, first, groups, m, sens, tangent, work,
              tmp, dtmp, out, dout):
    """One whole step of the droplet ``todo[0]``; k[r, 0] (and dk) must hold f(state[r])."""
    stages = b.shape[0]
    one = todo.shape[0]  # not the constant 1, which Numba would compile the callees for anew
    for s in range(1, stages):
        stage_inputs(one, todo, state, k, a, s, h, tmp)
        if tangent:
            _stage_tangents(one, todo, k, dstate, dk, a, s, h, dh, dtmp)
        _rates(one, todo, tmp, dtmp, first, groups, m, sens, tangent, work, k, dk, s)
    combine(one, todo, state, k, b, h, out)
    if tangent:
        _combine_tangents(one, todo, k, dstate, dk, b, h, dh, dout)
    return stages - 1


@njit(error_model="numpy")
def _locate_landing(row, state, dstate, h, dh, a, b, k, dk, first, groups, m, sens, work,
                    tmp, dtmp, out, dout, dsigma, below):
    """The forward driver's landing search (the same iterates, over the same span), then
    the landing step's derivatives with sigma as the extra direction D: ``dsigma[d] =
    -dy_d / dy_sigma``.

    Leaves the landing state (y = 0) and its total derivatives in ``out[row]``,
    ``dout[row]``; returns (sigma, evaluations, landed). Not landed (a step that only
    evaluated a stage below the bed, and no partial step reached it), ``out[row]`` and
    ``dout[row]`` hold the last trial, the step taken, with its derivatives as a fixed
    part sigma / h of the step (``dh``: the step's derivatives).
    """
    todo = np.full(1, row)
    size = np.zeros(state.shape[0])
    dsize = np.zeros((state.shape[0], dstate.shape[2]))
    # flags computed at run time: Numba compiles a callee anew for each constant argument
    with_tangents = dstate.shape[2] > 0
    without = not with_tangents
    sigma, lo, hi, reached = landing_bracket(state[row, 1], out[row, 1], below[row, 0],
                                             below[row, 2], h[row])
    evals = 0
    used = sigma
    for trial in range(LANDING_TRIALS):
        size[row] = sigma
        evals += _one_step(todo, state, dstate, size, dsize, a, b, k, dk, first, groups, m,
                           sens, without, work, tmp, dtmp, out, dout)
        used = sigma
        sigma, lo, hi, done, reached = landing_trial(out[row, 1], out[row, 4], sigma, lo, hi,
                                                     h[row], trial, reached)
        if done:
            break
    size[row] = used
    last = dstate.shape[2] - 1
    if not reached:
        for d in range(last + 1):
            dsize[row, d] = used / h[row] * dh[row, d]
        _one_step(todo, state, dstate, size, dsize, a, b, k, dk, first, groups, m, sens,
                  with_tangents, work, tmp, dtmp, out, dout)
        return used, evals, False
    dsize[row, last] = 1.0
    _one_step(todo, state, dstate, size, dsize, a, b, k, dk, first, groups, m, sens,
              with_tangents, work, tmp, dtmp, out, dout)
    slope = dout[row, 1, last]
    for d in range(last):
        dsigma[d] = -dout[row, 1, d] / slope
        for j in range(STATE):
            dout[row, j, d] += dout[row, j, last] * dsigma[d]
        dout[row, 1, d] = 0.0
    out[row, 1] = 0.0
    return used, evals, True


# ---- the block driver ---------------------------------------------------------------------------
@njit(error_model="numpy")
def _finish(i, state, dstate, row, flight_time, dtau, steps, evaluations, code, out, dout,
            alive):
    """:func:`~robotprint.integrate.driver.finish`, with the derivatives."""
    finish(i, state, row, flight_time, steps, evaluations, code, out, alive)
    _finish_tangents(i, dstate, row, dtau, dout)


@njit(error_model="numpy")
def _finish_tangents(i, dstate, row, dtau, dout):
    """The derivatives of droplet ``i``'s outcome, from row ``row`` of the block."""
    dfinal, dflight = dout
    for j in range(STATE):
        for d in range(dfinal.shape[2]):
            dfinal[i, j, d] = dstate[row, j, d]
    for d in range(dflight.shape[1]):
        dflight[i, d] = dtau[row, d]


@njit(error_model="numpy")
def _finite(dstate, row):
    for j in range(dstate.shape[1]):
        for d in range(dstate.shape[2]):
            if not np.isfinite(dstate[row, j, d]):
                return False
    return True


@njit(error_model="numpy")
def _run_block(lo, hi, drops, dinitial, m, sens, tab, settings, out, dout):
    initial, time_limit, groups = drops
    a, b, weights, adaptive, fsal, locate = tab
    clamp = locate is None
    dt, tolerance, max_steps, _, radius2, _, cancel = settings
    size = hi - lo
    stages = b.shape[0]
    width = stages + 1 if fsal else stages
    directions = dinitial.shape[2]
    d1 = directions + 1  # the last: the landing step's size sigma
    state = np.empty((size, STATE))
    new = np.empty((size, STATE))
    stage = np.empty((size, STATE))
    k = np.empty((size, width, STATE))
    dstate = np.zeros((size, STATE, d1))
    dnew = np.zeros((size, STATE, d1))
    dstage = np.zeros((size, STATE, d1))
    dk = np.zeros((size, width, STATE, d1))
    err = np.zeros(size)
    derr = np.zeros((size, d1))
    below = np.zeros((size, 1 + STATE))  # the first stage of a step evaluated below the bed
    clocks, alive, fresh, active, todo, stopped = block_rows(size, dt)
    tau, h, step, last, n, evals, _ = clocks
    dtau = np.zeros((size, d1))
    dh = np.zeros((size, d1))
    dstep = np.zeros((size, d1))
    dsigma = np.zeros(directions)
    work = _scratch(size, directions, m[1].shape[0], sens.columns.shape[0], m[1].shape[1])
    tangent = d1 > 0  # a flag computed at run time (see _locate_landing)
    for c in range(size):
        r = active[c]
        i = lo + np.int64(r)
        for j in range(STATE):
            state[r, j] = initial[i, j]
            for d in range(directions):
                dstate[r, j, d] = dinitial[i, j, d]
        if state[r, 1] <= 0.0:
            state[r, 1] = 0.0
            for d in range(d1):
                dstate[r, 1, d] = 0.0
            _finish(i, state, dstate, r, tau[r], dtau, n[r], evals[r], RELEASED_BELOW_BED, out,
                    dout, alive)
        else:
            alive[r] = True
    live = size
    while True:
        if cancel[0] != 0:
            return
        # 1. the checks at the start of a step, and its size
        count, stops = start_checks(lo, live, alive, clamp, state, clocks, time_limit,
                                    max_steps, dt, out, active, stopped)
        live = count
        for c in range(stops):
            _finish_tangents(lo + np.int64(stopped[c]), dstate, stopped[c], dtau, dout)
        for c in range(count):
            r = active[c]
            for d in range(d1):
                dstep[r, d] = -dtau[r, d] if last[r] else dh[r, d]
        if count == 0:
            break
        # 2. the stages, each for the whole block at once, with their derivatives
        first_rows, first_count = first_stages(count, active, fresh, fsal, todo, evals)
        for c in range(count):
            below[active[c], 0] = 0.0
        # one call of _rates for every stage, as in the forward driver (s a variable, not
        # a constant: one signature)
        for s in range(width):
            if s == 0:
                rows, rows_count, at, dat = first_rows, first_count, state, dstate
            elif s < stages:
                stage_inputs(count, active, state, k, a, s, step, stage)
                mark_stages_below_bed(count, active, stage, a, s, below)
                _stage_tangents(count, active, k, dstate, dk, a, s, step, dstep, dstage)
                rows, rows_count, at, dat = active, count, stage, dstage
            else:  # first same as last
                combine(count, active, state, k, b, step, new)
                _combine_tangents(count, active, k, dstate, dk, b, step, dstep, dnew)
                rows, rows_count, at, dat = active, count, new, dnew
            _rates(rows_count, rows, at, dat, lo, groups, m, sens, tangent, work, k, dk, s)
        if not fsal:
            combine(count, active, state, k, b, step, new)
            _combine_tangents(count, active, k, dstate, dk, b, step, dstep, dnew)
        for c in range(count):
            evals[active[c]] += width - 1 if fsal else width
        if adaptive:
            error_norms(count, active, state, new, k, step, tolerance, weights, err)
            _error_tangents(count, active, state, new, k, dstate, dnew, dk, step, dstep,
                            tolerance, weights, err, derr)
        # 3. accept or retry, check, land, move on
        for c in range(count):
            r = active[c]
            i = lo + np.int64(r)
            if adaptive:
                accepted, factor, slope = step_control(err[r])
                for d in range(d1):
                    dh[r, d] = dstep[r, d] * factor + step[r] * slope * derr[r, d]
                h[r] = step[r] * factor
                if not accepted:
                    if h[r] < 1e-14 * max(tau[r], 1e-3):
                        _finish(i, state, dstate, r, tau[r], dtau, n[r], evals[r], FAILED,
                                out, dout, alive)
                    continue
            if not finite_row(new, r) or not _finite(dnew, r):
                _finish(i, state, dstate, r, tau[r], dtau, n[r], evals[r], FAILED, out, dout, alive)
                continue
            n[r] += 1
            t0 = tau[r]
            cut = 0.0  # > 0: the step taken is this part of the step, s (as forward)
            if new[r, 1] <= 0.0 or below[r, 0] > 0.0:
                sigma, extra, landed = _locate_landing(r, state, dstate, step, dstep, a, b, k,
                                                       dk, lo, groups, m, sens, work, stage,
                                                       dstage, new, dnew, dsigma, below)
                evals[r] += extra
                if landed and finite_row(new, r) and _finite(dnew, r):
                    for d in range(directions):
                        dtau[r, d] += dsigma[d]
                    _finish(i, new, dnew, r, t0 + sigma, dtau, n[r], evals[r], LANDED, out,
                            dout, alive)
                    continue
                if not finite_row(new, r) or not _finite(dnew, r):
                    _finish(i, state, dstate, r, tau[r], dtau, n[r], evals[r], FAILED, out,
                            dout, alive)
                    continue
                cut = sigma
            if cut > 0.0:
                tau[r] = t0 + cut
                for d in range(d1):
                    dtau[r, d] += cut / step[r] * dstep[r, d]
            else:
                tau[r] = time_limit[i] if last[r] else t0 + step[r]
                for d in range(d1):
                    dtau[r, d] = 0.0 if last[r] else dtau[r, d] + dstep[r, d]
            for j in range(STATE):
                state[r, j] = new[r, j]
                for d in range(d1):
                    dstate[r, j, d] = dnew[r, j, d]
            if fsal and cut == 0.0:
                for j in range(STATE):
                    k[r, 0, j] = k[r, stages, j]
                    for d in range(d1):
                        dk[r, 0, j, d] = dk[r, stages, j, d]
            fresh[r] = fsal and cut == 0.0
            if state[r, 0] ** 2 + state[r, 1] ** 2 + state[r, 2] ** 2 > radius2:
                _finish(i, state, dstate, r, tau[r], dtau, n[r], evals[r], LEFT_DOMAIN, out,
                        dout, alive)


@njit(cache=True, nogil=True, error_model="numpy")
def run_tangent_blocks(first, last, block, drops, dinitial, model, sens, tab, settings, out,
                       dout):
    """Integrate the droplets of blocks ``first .. last - 1`` with their derivatives.

    Parameters
    ----------
    first, last, block : int
    drops : Droplets
    dinitial : (N, 7, D) derivatives of the initial states along the D directions
    model : ModelArrays
        ``pixels`` holds every pixel that may carry a charge (their charges come from
        ``sens.weights``).
    sens : robotprint.integrate.sensitivities.Tangents
    tab : Tableau (a ``locate`` scheme)
    settings : Settings (double-precision field, no recording)
    out : Outcome, written (as the forward driver writes it)
    dout : (dfinal (N, 7, D), dflight_time (N, D)), written
    """
    count = drops.initial.shape[0]
    m = (model.codes, model.flight, model.flight_offsets, model.field_factor, model.pixels,
         model.softening2)
    for blk in range(first, last):
        if settings.cancel[0] != 0:
            return
        _run_block(blk * block, min(count, (blk + 1) * block), drops, dinitial, m, sens, tab,
                   settings, out, dout)
