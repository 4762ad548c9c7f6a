"""The many-body template: droplets stepped together in the run's global time.

Droplets that feel each other (``physics.interactions``) or come to rest on each other
(``physics.deposition = "stack"``) are not independent, so they cannot each be followed
in its own flight time as :mod:`robotprint.integrate.driver` does. This file is the
second template of :mod:`robotprint.integrate.compose`: the composed per-droplet laws
(``flight_rates``, ``bed_rates``) take the place of the marked block, exactly as in the
driver, and the functions below lift the pair laws to the system:

- :func:`stage`: one stage of a Runge-Kutta step for every droplet in flight at once:
  the stage inputs, the bed's pixel field and the composed laws, then the Coulomb field
  of the other droplets and of the deposits (:func:`robotprint.physics.interactions.direct_field`,
  when the sum is direct) and the contact forces (:func:`robotprint.physics.contact.contact_force`);
- :func:`settle`: after the step, each droplet's events: a non-finite state, the first
  contact with the bed or a deposit inside the step (located on the step's cubic Hermite
  path), coming to rest, leaving the domain;
- :func:`deposit_rates`: the heat balance of the deposits: the composed on-bed laws,
  conduction into the bed for those that touch it and between touching deposits.

The step loop itself, which chooses direct or fast sums and keeps the lists of droplets
in flight and at rest, is :mod:`robotprint.integrate.many`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from robotprint.integrate.driver import (
    STATE,
    combine,
    mark_stages_below_bed,
    row_list,
    stage_inputs,
)
from robotprint.integrate.recording import record_samples
from robotprint.integrate.standins import bed_rates, flight_rates  # noqa: F401
from robotprint.physics.contact import contact_force
from robotprint.physics.coulomb import bed_field, field_scratch
from robotprint.physics.interactions import direct_field
from robotprint.physics.thermal import conduction

# >>> composed model: compose.py puts the laws of the registered submodels here, summed
# slot by slot, in place of the stand-ins imported above.
# <<< composed model


@njit(cache=True, error_model="numpy")
def scratch(size, pixels):
    """Work arrays of :func:`stage` for up to ``size`` droplets in flight."""
    return field_scratch(size, pixels), row_list(size)


@njit(cache=True, error_model="numpy")
def stage(s, count, state, k, a, h, inputs, groups, model, single, work, radius, contacts,
          deposits, grid, below):
    """Stage ``s`` of a step of the droplets in flight ``state[:count]`` into ``k[:, s]``.

    Parameters
    ----------
    s : int, the stage
    count : int, droplets in flight
    state : (n, 7), their states at the step's start
    k : (n, stages, 7), the stage derivatives (``k[:, :s]`` filled)
    a : (stages, stages), the tableau
    h : (n,) s, the step (the same for all)
    inputs : (n, 7), written: the stage's states
    groups : (n,) int64, parameter groups
    model : ModelArrays
    single : bool, the pixel sum in float32
    work : from :func:`scratch`
    radius : float, m
    contacts : (on, pair, fixed, bed, reach_bed, inv_mass): contact forces, if on
    deposits : (x, y, z, q, count): the deposits' centres and charges over 4 pi eps
    grid : the deposits' cell lists (:func:`grid_insert`)
    below : (n, 1 + 7), written: the first stage of the step whose input lies below the
        bed, for :func:`settle` (:func:`robotprint.integrate.driver.mark_stages_below_bed`)

    The Coulomb field of the other droplets is added by :func:`pair_accelerations`.
    """
    fw, todo = work[0], work[1]
    if s == 0:
        current = state
        for c in range(count):
            below[todo[c], 0] = 0.0
    else:
        stage_inputs(count, todo, state, k, a, s, h, inputs)
        mark_stages_below_bed(count, todo, inputs, a, s, below)
        current = inputs
    codes, table, offsets, factor = model.codes, model.flight, model.flight_offsets, \
        model.field_factor
    bx, by, bz = bed_field(count, todo, current, model.pixels, model.pixels_single,
                           model.softening2, single, model.field_tree, fw)
    flight_rates(count, todo, current, 0, groups, bx, by, bz, codes, table, offsets, factor,
                 k, s)
    on, pair, fixed, bed, reach_bed, inv_mass = contacts
    if on:
        contact_rates(count, current, k, s, radius, pair, fixed, bed, reach_bed, inv_mass,
                      deposits, grid)


@njit(cache=True, nogil=True, error_model="numpy")
def pair_accelerations(lo, hi, count, current, k, s, groups, charge, qm, deposits, scale,
                       radius, ids, peak):
    """Add q/m times the Coulomb field of every droplet in flight (``current[:count]``) and
    every deposit into ``k[i, s, 3:6]`` for the targets i in lo .. hi - 1.

    ``charge``, ``qm``: (G,) each group's charge over 4 pi eps (V m) and charge over mass
    (C/kg); ``deposits``: (x, y, z, q, n), charges over 4 pi eps times their weights;
    ``scale``: the deposits' common factor at this stage's time (their decay);
    ``peak[ids[i]]`` keeps the largest such acceleration of each droplet (m/s^2). Each
    target's sum runs in source order, so how the targets are cut changes no bit.
    """
    tx = np.empty(count)
    ty = np.empty(count)
    tz = np.empty(count)
    sq = np.empty(count)
    for i in range(count):
        tx[i] = current[i, 0]
        ty[i] = current[i, 1]
        tz[i] = current[i, 2]
        sq[i] = charge[groups[i]]
    size = hi - lo
    ex = np.zeros(size)
    ey = np.zeros(size)
    ez = np.zeros(size)
    r2 = radius * radius
    direct_field(tx[lo:hi], ty[lo:hi], tz[lo:hi], tx, ty, tz, sq, r2, ex, ey, ez)
    dx, dy, dz, dq, n = deposits
    if n > 0:
        ux = np.zeros(size)
        uy = np.zeros(size)
        uz = np.zeros(size)
        direct_field(tx[lo:hi], ty[lo:hi], tz[lo:hi], dx[:n], dy[:n], dz[:n], dq[:n], r2, ux,
                     uy, uz)
        for i in range(size):
            ex[i] += scale * ux[i]
            ey[i] += scale * uy[i]
            ez[i] += scale * uz[i]
    for i in range(size):
        f = qm[groups[lo + i]]
        k[lo + i, s, 3] += f * ex[i]
        k[lo + i, s, 4] += f * ey[i]
        k[lo + i, s, 5] += f * ez[i]
        magnitude = abs(f) * np.sqrt(ex[i] * ex[i] + ey[i] * ey[i] + ez[i] * ez[i])
        if magnitude > peak[ids[lo + i]]:
            peak[ids[lo + i]] = magnitude


@njit(cache=True, error_model="numpy")
def finish_step(count, todo, state, k, b, h, new):
    """The step's end ``new[:count]`` from the stage derivatives (the driver's
    :func:`robotprint.integrate.driver.combine`, which has no Python entry point)."""
    combine(count, todo, state, k, b, h, new)


@njit(cache=True, error_model="numpy")
def contact_rates(count, state, k, s, radius, pair, fixed, bed, reach_bed, inv_mass,
                  deposits, grid):
    """Add the contact accelerations of droplets in flight (with each other, the deposits
    and the bed) into ``k[:, s, 3:6]``."""
    reach = 2.0 * radius
    dx, dy, dz, _, n = deposits
    head, nxt, x0, inv_cell, cells = grid
    for i in range(count):
        x, y, z = state[i, 0], state[i, 1], state[i, 2]
        vx, vy, vz = state[i, 3], state[i, 4], state[i, 5]
        # the bed: the offset from the droplet's foot point on the plane
        fx, fy, fz = contact_force(0.0, max(y, 1e-12 * reach_bed), 0.0, vx, vy, vz, reach_bed,
                                   bed)
        for j in range(count):
            if j == i:
                continue
            ox = x - state[j, 0]
            oy = y - state[j, 1]
            oz = z - state[j, 2]
            if ox * ox + oy * oy + oz * oz >= reach * reach:
                continue
            cx, cy, cz = contact_force(ox, oy, oz, vx - state[j, 3], vy - state[j, 4],
                                       vz - state[j, 5], reach, pair)
            fx += cx
            fy += cy
            fz += cz
        if n > 0:
            ci = _cell(x, x0, inv_cell, cells)
            cj = _cell(z, x0, inv_cell, cells)
            for a in range(max(ci - 1, 0), min(ci + 2, cells)):
                for b in range(max(cj - 1, 0), min(cj + 2, cells)):
                    d = head[a * cells + b]
                    while d >= 0:
                        cx, cy, cz = contact_force(x - dx[d], y - dy[d], z - dz[d], vx, vy, vz,
                                                   reach, fixed)
                        fx += cx
                        fy += cy
                        fz += cz
                        d = nxt[d]
        k[i, s, 3] += fx * inv_mass
        k[i, s, 4] += fy * inv_mass
        k[i, s, 5] += fz * inv_mass


@njit(error_model="numpy", inline="always")
def _cell(x, x0, inv_cell, cells):
    c = int(np.floor((x - x0) * inv_cell))
    return min(max(c, 0), cells - 1)


@njit(cache=True, error_model="numpy")
def grid_insert(d, x, z, grid):
    """Put deposit ``d`` at (x, z) into the cell lists ``grid = (head, next, x0, 1/cell,
    cells)`` (cells x cells squares of side ``cell`` from x0 in x and z; the outermost
    squares also hold what lies beyond)."""
    head, nxt, x0, inv_cell, cells = grid
    c = _cell(x, x0, inv_cell, cells) * cells + _cell(z, x0, inv_cell, cells)
    nxt[d] = head[c]
    head[c] = d


@njit(error_model="numpy", inline="always")
def _hermite(start, end, i, h, s, out):
    h00 = (1.0 + 2.0 * s) * (1.0 - s) ** 2
    h10 = s * (1.0 - s) ** 2
    h01 = s * s * (3.0 - 2.0 * s)
    h11 = s * s * (s - 1.0)
    for j in range(3):
        out[j] = (h00 * start[i, j] + h10 * h * start[i, 3 + j] + h01 * end[i, j]
                  + h11 * h * end[i, 3 + j])


@njit(error_model="numpy")
def _gap(point, level, radius, deposits, partner):
    """How far from touching (<= 0: touching) a droplet centred at ``point`` is: from the
    bed (partner -1, centre height over ``level``) or from deposit ``partner``."""
    if partner < 0:
        return point[1] - level
    dx, dy, dz, _, _ = deposits
    ox = point[0] - dx[partner]
    oy = point[1] - dy[partner]
    oz = point[2] - dz[partner]
    return np.sqrt(ox * ox + oy * oy + oz * oz) - 2.0 * radius


@njit(cache=True, error_model="numpy")
def first_contact(start, end, i, h, level, radius, deposits, grid, stack):
    """The first instant inside the step at which droplet i touches the bed or (``stack``)
    a deposit, on the step's cubic Hermite path.

    The path is sampled a quarter of a radius apart (so no deposit is passed over); the
    deposits that can be touched are those of the cells around the path within 2R of its
    bounding sphere; the first sample that touches brackets the instant, found by
    bisection to 1e-14 of the step.

    Returns (fraction of the step in [0, 1], partner): partner -1 is the bed, >= 0 a
    deposit; (-1.0, -2) when it touches nothing.
    """
    dx, dy, dz, _, n = deposits
    head, nxt, x0, inv_cell, cells = grid
    length = 0.0
    for j in range(3):
        length += (end[i, j] - start[i, j]) ** 2
    samples = max(4, int(np.sqrt(length) / (0.25 * radius)) + 1) if radius > 0.0 else 4
    path = np.empty((samples + 1, 3))
    for m in range(samples + 1):
        _hermite(start, end, i, h, m / samples, path[m])
    lo = np.empty(3)
    hi = np.empty(3)
    for j in range(3):
        lo[j] = path[:, j].min()
        hi[j] = path[:, j].max()
    if lo[1] > level and not (stack and n > 0):
        return -1.0, -2
    candidates = np.empty(0, dtype=np.int64)
    if stack and n > 0:
        reach = 2.0 * radius
        centre = 0.5 * (lo + hi)
        bound = 0.5 * np.sqrt(((hi - lo) ** 2).sum()) + reach
        a0, a1 = _cell(lo[0] - reach, x0, inv_cell, cells), _cell(hi[0] + reach, x0, inv_cell,
                                                                   cells)
        b0, b1 = _cell(lo[2] - reach, x0, inv_cell, cells), _cell(hi[2] + reach, x0, inv_cell,
                                                                   cells)
        found = np.empty(16, dtype=np.int64)
        size = 0
        for a in range(a0, a1 + 1):
            for b in range(b0, b1 + 1):
                d = head[a * cells + b]
                while d >= 0:
                    if ((dx[d] - centre[0]) ** 2 + (dy[d] - centre[1]) ** 2
                            + (dz[d] - centre[2]) ** 2 <= bound * bound):
                        if size == found.shape[0]:
                            grown = np.empty(2 * size, dtype=np.int64)
                            grown[:size] = found
                            found = grown
                        found[size] = d
                        size += 1
                    d = nxt[d]
        candidates = found[:size]
    point = np.empty(3)
    best_s = -1.0
    best_p = -2
    for m in range(1, samples + 1):
        for c in range(-1, candidates.shape[0]):
            p = -1 if c < 0 else candidates[c]
            if _gap(path[m], level, radius, deposits, p) > 0.0:
                continue
            below, above = (m - 1) / samples, m / samples
            if _gap(path[m - 1], level, radius, deposits, p) <= 0.0:
                above = below
            for _ in range(60):
                if above - below <= 1e-14:
                    break
                mid = 0.5 * (below + above)
                _hermite(start, end, i, h, mid, point)
                if _gap(point, level, radius, deposits, p) <= 0.0:
                    above = mid
                else:
                    below = mid
            if best_p == -2 or above < best_s:
                best_s, best_p = above, p
        if best_p != -2:
            return best_s, best_p
    return best_s, best_p


@njit(error_model="numpy")
def _quiet(i, count, new, k, limits, radius, deposits, rest_speed, rest_accel):
    """Droplet i touches the bed, a deposit or another droplet, moves slower than
    ``rest_speed`` and accelerates less than ``rest_accel`` (at the step's start)."""
    speed2 = new[i, 3] ** 2 + new[i, 4] ** 2 + new[i, 5] ** 2
    accel2 = k[i, 0, 3] ** 2 + k[i, 0, 4] ** 2 + k[i, 0, 5] ** 2
    if speed2 >= rest_speed * rest_speed or accel2 >= rest_accel * rest_accel:
        return False
    if new[i, 1] < limits:
        return True
    dx, dy, dz, _, n = deposits
    reach2 = 4.0 * radius * radius
    for d in range(n):
        if (new[i, 0] - dx[d]) ** 2 + (new[i, 1] - dy[d]) ** 2 + (new[i, 2] - dz[d]) ** 2 < reach2:
            return True
    for j in range(count):
        if j != i and (new[i, 0] - new[j, 0]) ** 2 + (new[i, 1] - new[j, 1]) ** 2 + (
                new[i, 2] - new[j, 2]) ** 2 < reach2:
            return True
    return False


@njit(error_model="numpy")
def _neighbours_quiet(i, count, new, quiet, code, radius):
    """Every droplet in flight that touches droplet i is quiet too (a droplet at rest on a
    moving one would not be in equilibrium)."""
    reach2 = 4.0 * radius * radius
    for j in range(count):
        if j != i and (new[i, 0] - new[j, 0]) ** 2 + (new[i, 1] - new[j, 1]) ** 2 + (
                new[i, 2] - new[j, 2]) ** 2 < reach2 and not quiet[j]:
            return False
    return True


@njit(cache=True, error_model="numpy")
def settle(count, state, new, k, h, limits, level, radius, deposits, grid, stack, locate,
           rest, rest_speed, rest_accel, calm, needed, radius2_domain, out_state, code,
           partner, below):
    """After a step: what became of each droplet in flight.

    With ``rest``, a droplet comes to rest once it has been quiet (touching, slower than
    ``rest_speed``, accelerating less than ``rest_accel``) for ``needed`` steps in a row
    (``calm`` counts them), which spans a contact's period: a droplet passing through its
    equilibrium in an oscillation is quiet for an instant only.

    ``code[i]``: -1 flies on (``new[i]`` is its state), 0 came to rest (its resting state in
    ``out_state[i]``, at fraction ``out_state[i, 7]`` of the step, on ``partner[i]``: -1
    the bed, >= 0 a deposit, -3 where it came to rest in contact), 2 left the domain,
    3 failed (a non-finite state, or with ``rest`` a centre below the bed's plane, sunk
    deeper than its radius: the contact is too soft for its landing, and the pixels'
    field there is not the bed's; ``out_state[i]`` keeps the step's start).

    A step whose path touches nothing but which evaluated a stage below the bed
    (``below[i, 0]`` > 0, from :func:`stage`), beside a pixel whose field there is huge
    and points back up, is looked at again on the cubic Hermite path from its start to
    that stage's input state, over the stage's fraction of the step: the whole step's end
    may have been thrown far from where the droplet met the bed.
    """
    point = np.empty(3)
    reached = np.ascontiguousarray(below[:, 1:])  # the same layout as new
    quiet = np.zeros(count, dtype=np.bool_)
    if rest:
        for i in range(count):
            quiet[i] = _quiet(i, count, new, k, limits, radius, deposits, rest_speed, rest_accel)
            calm[i] = calm[i] + 1 if quiet[i] else 0
    for i in range(count):
        partner[i] = -2
        finite = True
        for j in range(STATE):
            if not np.isfinite(new[i, j]):
                finite = False
        if not finite or (rest and new[i, 1] < level - radius):
            for j in range(STATE):
                out_state[i, j] = state[i, j]
            out_state[i, STATE] = 0.0
            code[i] = 3
            continue
        code[i] = -1
        if locate:
            end, span = new, 1.0
            s, p = first_contact(state, end, i, h, level, radius, deposits, grid, stack)
            if p == -2 and below[i, 0] > 0.0:
                end, span = reached, below[i, 0]
                s, p = first_contact(state, end, i, span * h, level, radius, deposits, grid,
                                     stack)
            if p != -2:
                _hermite(state, end, i, span * h, s, point)
                for j in range(3):
                    out_state[i, j] = point[j]
                for j in range(3, STATE):
                    out_state[i, j] = (1.0 - s) * state[i, j] + s * end[i, j]
                if p == -1:
                    out_state[i, 1] = level
                out_state[i, STATE] = s * span
                code[i] = 0
                partner[i] = p
                continue
        if rest and calm[i] >= needed and _neighbours_quiet(i, count, new, quiet, code, radius):
            for j in range(STATE):
                out_state[i, j] = new[i, j]
            out_state[i, STATE] = 1.0
            code[i] = 0
            partner[i] = -3
            continue
        if new[i, 0] ** 2 + new[i, 1] ** 2 + new[i, 2] ** 2 > radius2_domain:
            for j in range(STATE):
                out_state[i, j] = new[i, j]
            out_state[i, STATE] = 1.0
            code[i] = 2


@njit(cache=True, error_model="numpy")
def record(count, start, end, ids, t0, t1, release, interval, samples, sample_count):
    """Record the states of droplets ``ids[:count]`` at flight times in (t0 - release,
    t1 - release] (:func:`robotprint.integrate.recording.record_samples`)."""
    for i in range(count):
        d = ids[i]
        sample_count[d] = record_samples(start, end, i, t0 - release[d], t1 - release[d],
                                         interval, samples, d, sample_count[d])


@njit(cache=True, error_model="numpy")
def deposit_rates(n, theta, position, groups, model, on_bed, pairs, pair_count, g_bed,
                  g_pair, theta_bed, k, s):
    """dtheta/dt (K/s) of the deposits ``theta[:n]`` (n, 1) into ``k[:, s, 0]``: the composed
    on-bed laws (``model`` without conduction), conduction into the bed for those that touch
    it (``on_bed``) and between the touching pairs ``pairs[:pair_count]``."""
    todo = row_list(n)
    bed_rates(n, todo, theta, position, groups, model.codes, model.bed, model.bed_offsets, k, s)
    for i in range(n):
        if on_bed[i]:
            k[i, s, 0] += conduction(theta[i, 0], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                     (g_bed, theta_bed))
    for c in range(pair_count):
        i = pairs[c, 0]
        j = pairs[c, 1]
        ti = theta[i, 0]
        tj = theta[j, 0]
        k[i, s, 0] += conduction(ti, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, (g_pair, tj))
        k[j, s, 0] += conduction(tj, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, (g_pair, ti))


@njit(cache=True, error_model="numpy")
def deposit_step(n, theta, position, groups, model, on_bed, pairs, pair_count, g_bed, g_pair,
                 theta_bed, a, b, h, k, tmp):
    """Advance the deposits' temperatures ``theta[:n]`` (n, 1) by one step of the tableau,
    each by its own length ``h[i]`` (s)."""
    todo = row_list(n)
    deposit_rates(n, theta, position, groups, model, on_bed, pairs, pair_count, g_bed, g_pair,
                  theta_bed, k, 0)
    for s in range(1, b.shape[0]):
        stage_inputs(n, todo, theta, k, a, s, h, tmp)
        deposit_rates(n, tmp, position, groups, model, on_bed, pairs, pair_count, g_bed,
                      g_pair, theta_bed, k, s)
    combine(n, todo, theta, k, b, h, tmp)
    for i in range(n):
        theta[i, 0] = tmp[i, 0]
