"""The many-body driver: every droplet in the run's global time, released on the clock.

With ``physics.interactions = "coulomb"`` or ``physics.deposition = "stack"`` droplets
are no longer independent. :func:`run_many` steps all droplets in flight together with
the scheme's Runge-Kutta tableau at one fixed step h (``numerics.dt``, or a tenth of the
contact time sqrt(m_eff / k) when droplets move on contact, ``contact.capture = "rest"``;
h divides dt so that releases fall on steps; an adaptive scheme's tableau is used at that
fixed step, without its error control). Each stage (:func:`robotprint.integrate.system.stage`)
evaluates the composed per-droplet laws, the bed's pixel field, the Coulomb field of the
other droplets in flight and of the deposits, and the contact forces, for all droplets in
flight at once. The pair field is summed directly or by the fast multipole method,
whichever :func:`robotprint.physics.interactions.choose_method` says is cheaper for the
stage's counts.

After each step (:func:`robotprint.integrate.system.settle`): a droplet whose step
touches the bed (point: its centre reaches y = 0; stack: its lowest point reaches the
bed, centre at y = R) or an earlier deposit (stack: centres 2R apart) sticks at the
first instant of contact, located on the step's cubic Hermite path
(``contact.capture = "contact"``), or moves on under the contact forces until it is at
rest (``"rest"``); a non-finite state fails the droplet, which keeps its last finite
state; one farther than ``numerics.domain_radius`` has left. A deposit keeps its charge,
``q exp(-(t - t_landed) / tau)`` with ``tau = bed.deposit_charge_decay`` (forever when
absent), and acts on every later droplet.

Deposited droplets cool on the bed. With ``point`` deposition nothing couples them, so
their temperatures follow the independent on-bed balance after the run, as without
interactions (:meth:`robotprint.results.Result.temperatures_at`). With ``stack`` the
deposits form a network: every :data:`THERMAL_STEP` the temperatures of all deposits
advance together by classical RK4 on the composed on-bed laws, conduction into the bed
for those that touch it and conduction between touching deposits (a new deposit joins at
the next update, advanced from its landing).
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from robotprint.errors import InputError
from robotprint.integrate.compose import kernels
from robotprint.integrate.containers import Outcome
from robotprint.integrate.schemes import get_scheme
from robotprint.integrate.status import FAILED, LANDED, LEFT_DOMAIN, NOT_LANDED, RELEASED_BELOW_BED
from robotprint.physics.contact import pack_contact
from robotprint.physics.coulomb import field_kind
from robotprint.physics.electrostatics import EPSILON_0
from robotprint.physics.interactions import choose_method, fmm_field
from robotprint.physics.materials import droplet_properties
from robotprint.physics.model import Model, pack

#: Interval of the deposits' joint thermal update (stack), s. RK4 on their balance
#: (relaxation rates of a few per second) is exact to about 1e-8 K at this step.
THERMAL_STEP = 0.01

#: Direct sums of at least this many pairs are shared among threads.
PARALLEL_PAIRS = 4_000_000

#: capture = rest: steps in a row a droplet must be quiet to come to rest; the step is a
#: tenth of sqrt(m_eff / k), so this spans more than a contact's period 2 pi sqrt(m_eff / k).
CALM_STEPS = 80

#: Touching, for conduction: centres at most 2R (1 + this) apart, or at most R (1 + this)
#: above the bed.
TOUCH = 1e-3


@dataclass
class ManyOutcome:
    """What the many-body driver gives back.

    Attributes
    ----------
    outcome : Outcome
        As the independent driver's: the state at rest (``final``), flight times,
        statuses, steps, evaluations, samples.
    partner : (N,) int64
        What a deposit came to rest on: -1 the bed, i >= 0 deposit i (release order),
        -3 at rest in contact (capture = rest), -2 not deposited.
    on_bed : (N,) bool
        Deposits that touch the bed.
    charge : (N,) C
        Each droplet's charge at the end of the run.
    temperature : (N,) K or None
        Stack: the deposits' temperatures at the end of the run (from the network);
        point: None (the independent on-bed balance applies).
    step : float
        The global step h, s.
    sums : dict
        How many stage sums each method took (``direct``, ``fmm``).
    pairs : (P, 2) int64
        Touching deposits (stack).
    peak : (N,) m/s^2
        The largest acceleration each droplet got from the other droplets and the
        deposits (Coulomb) in flight.
    """

    outcome: Outcome
    partner: np.ndarray
    on_bed: np.ndarray
    charge: np.ndarray
    temperature: np.ndarray | None
    step: float
    sums: dict[str, int] = field(default_factory=dict)
    pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int64))
    peak: np.ndarray = field(default_factory=lambda: np.zeros(0))


def many_body(scenario: Any) -> bool:
    """Whether a scenario needs the many-body driver."""
    return (scenario.physics.interactions != "off"
            or scenario.physics.deposition != "point")


#: Most sub-steps of a contact in one dt (capture = rest); a stiffer contact is refused.
MAX_CONTACT_SUBSTEPS = 1e6


def global_step(scenario: Any) -> float:
    """The many-body step h, s: dt, or dt / ceil(dt / contact step) with capture = rest.

    Raises
    ------
    InputError
        When a contact would need more than :data:`MAX_CONTACT_SUBSTEPS` sub-steps of a
        dt (or its step is not a number), naming ``contact.stiffness`` or, for the Hertz
        law, ``contact.youngs_modulus``.
    """
    dt = float(scenario.numerics.dt)
    if scenario.physics.deposition == "stack" and scenario.contact.capture == "rest":
        props = droplet_properties(scenario.droplet, scenario.material)
        substeps = dt / pack_contact(scenario, props.mass).step
        if not substeps <= MAX_CONTACT_SUBSTEPS:
            name = "youngs_modulus" if scenario.contact.law == "hertz" else "stiffness"
            value = getattr(scenario.contact, name)
            if not math.isfinite(substeps):
                raise InputError(f"contact.{name}: {value:g} makes a contact whose time step "
                                 "is not a number; give a value nearer the default")
            raise InputError(
                f"contact.{name}: {value:g} needs {substeps:.3g} sub-steps of each dt = "
                f"{dt:g} s to follow a contact, more than {MAX_CONTACT_SUBSTEPS:g}; give a "
                "softer contact or a smaller dt")
        return dt / max(1, math.ceil(substeps))  # a contact too soft to resolve: one step
    return dt


def run_many(scenario: Any, initial: np.ndarray, release_time: np.ndarray, end_time: float,
             field_on: bool = True, record_interval: float = 0.0, model: Model | None = None,
             method: str = "auto", threads: int | None = None) -> ManyOutcome:
    """Integrate droplets released at ``release_time`` from ``initial`` together.

    Parameters
    ----------
    scenario : Scenario
    initial : (N, 7)
        x, y, z (m), vx, vy, vz (m/s), theta (K) at release.
    release_time : (N,) s
        Rounded to the global step.
    end_time : float
        The run ends then, s.
    field_on : bool
        False switches the pixel field off.
    record_interval : float
        If > 0, record states at this flight-time interval, s.
    model : Model, optional
        The packed physics (one group), if already at hand.
    method : {"auto", "direct", "fmm"}
        How the pair field is summed (``auto``: the cheaper, per stage).
    threads : int, optional
        Threads for the direct sums (default: every core). Results do not depend on it.

    Returns
    -------
    ManyOutcome
    """
    model = model or pack(scenario, field_on=field_on)
    if model.groups != 1:
        raise ValueError("model: the many-body driver takes one parameter group (one design)")
    single = scenario.numerics.field_precision == "single"
    compiled = kernels(model.composition, template="system",
                       field=field_kind(model.arrays, single))
    props = droplet_properties(scenario.droplet, scenario.material)
    radius, mass = props.radius, props.mass
    interactions = scenario.physics.interactions == "coulomb"
    stack = scenario.physics.deposition == "stack"
    rest = stack and scenario.contact.capture == "rest"
    numerics = scenario.numerics
    tab = get_scheme(numerics.scheme).tableau
    a, b = tab.a, tab.b
    stages = b.size
    nodes = a.sum(axis=1)
    h = global_step(scenario)
    total = int(round(end_time / h))
    count = initial.shape[0]
    initial = np.ascontiguousarray(initial, dtype=float)
    release_time = np.asarray(release_time, dtype=float)
    release_step = np.rint(release_time / h).astype(np.int64)
    order = np.argsort(release_step, kind="stable")
    tau = scenario.bed.deposit_charge_decay

    out = Outcome.empty(count, _capacity(release_time, end_time, record_interval))
    out.status[:] = NOT_LANDED
    out.steps[:] = 0
    out.evaluations[:] = 0
    partner_of = np.full(count, -2, dtype=np.int64)
    on_bed = np.zeros(count, dtype=bool)
    landed_at = np.full(count, np.nan)

    # droplets in flight (compact), and their scratch
    state = np.empty((count, 7))
    ids = np.empty(count, dtype=np.int64)
    groups = np.zeros(count, dtype=np.int64)
    k = np.zeros((count, stages, 7))
    inputs = np.empty((count, 7))
    below = np.zeros((count, 8))  # the first stage of a step evaluated below the bed
    new = np.empty((count, 7))
    steps_h = np.full(count, h)
    after = np.empty((count, 8))
    code = np.empty(count, dtype=np.int64)
    calm = np.zeros(count, dtype=np.int64)
    partner = np.empty(count, dtype=np.int64)
    work = compiled.scratch(count, model.arrays.pixels)
    todo = np.arange(count, dtype=np.uint64)  # lists of rows are unsigned (see driver)
    flying = 0

    # deposits, in the order they came to rest
    dep = [np.zeros(count) for _ in range(4)]  # x, y, z, charge over 4 pi eps (weighted)
    dep_id = np.empty(count, dtype=np.int64)
    deposited = 0
    reference = 0.0  # the deposits' charges hold q exp((t_landed - reference) / tau)
    q_scaled = props.charge / (4.0 * math.pi * EPSILON_0) if interactions else 0.0
    charge = np.array([q_scaled])
    qm = np.array([props.charge / mass])
    extent = max(scenario.bed.size, 2.0 * float(np.max(np.abs(initial[:, [0, 2]]),
                                                        initial=0.0)) + 4.0 * radius)
    cell = max(2.0 * radius, extent / 2048.0)
    cells = int(math.ceil(extent / cell)) + 2
    grid = (np.full(cells * cells, -1, dtype=np.int64), np.full(count, -1, dtype=np.int64),
            -0.5 * cells * cell, 1.0 / cell, cells)
    pairs = np.zeros((12 * count + 16, 2), dtype=np.int64)  # grown if need be (_touching)
    pair_count = 0
    if stack:
        contact = pack_contact(scenario, mass)
        contacts = (rest, contact.pair, contact.fixed, contact.bed, radius, 1.0 / mass)
    else:
        off = (0.0, 0.0, 0.0, 0.0, 0.0)
        contacts = (False, off, off, off, radius, 1.0 / mass)
    level = radius if stack else 0.0
    gravity = float(np.linalg.norm(scenario.fields.gravity))
    rest_accel = 1e-3 * max(gravity, 1e-300)
    domain2 = float(numerics.domain_radius) ** 2
    sums = {"direct": 0, "fmm": 0}
    peak = np.zeros(count)  # the largest pair acceleration each droplet felt, m/s^2

    # the deposits' heat network (stack)
    thermal = stack
    theta = np.zeros((count, 1))
    position = np.zeros((count, 3))
    joined = np.zeros(count)  # when each deposit's temperature was last advanced
    rk4 = get_scheme("rk4").tableau
    bare, g_bed = _without_conduction(model)
    thermal_every = max(1, int(round(THERMAL_STEP / h)))
    th_k = np.zeros((count, rk4.b.size, 1))
    th_tmp = np.zeros((count, 1))
    th_groups = np.zeros(count, dtype=np.int64)

    def advance_heat(now: float) -> None:
        if deposited == 0:
            return
        n = deposited
        step = now - joined[:n]
        compiled.deposit_step(n, theta, position, th_groups, bare, on_bed_d[:n], pairs,
                              pair_count, g_bed, 0.5 * g_bed, float(scenario.bed.temperature),
                              rk4.a, rk4.b, step, th_k, th_tmp)
        joined[:n] = now

    on_bed_d = np.zeros(count, dtype=bool)
    pointer = 0
    pool = _Pool(threads)
    for n in range(total):
        t = n * h
        while pointer < count and release_step[order[pointer]] <= n:
            i = order[pointer]
            pointer += 1
            if initial[i, 1] <= 0.0:
                out.final[i] = initial[i]
                out.final[i, 1] = 0.0
                out.flight_time[i] = 0.0
                out.status[i] = RELEASED_BELOW_BED
                continue
            state[flying] = initial[i]
            ids[flying] = i
            calm[flying] = 0
            flying += 1
            if record_interval > 0:
                out.sample_count[i] = 0
                compiled.record(1, initial[i:i + 1], initial[i:i + 1], ids[flying - 1:flying],
                                release_time[i], release_time[i], release_time,
                                record_interval, out.samples, out.sample_count)
        if thermal and n % thermal_every == 0:
            advance_heat(t)
        if flying == 0:
            if pointer >= count and not thermal:
                break
            continue
        deposits = (dep[0], dep[1], dep[2], dep[3], deposited)
        for s in range(stages):
            scale = 1.0
            if tau is not None:
                scale = math.exp(-(t + nodes[s] * h - reference) / tau)
            use = "direct"
            if interactions:
                use = method if method != "auto" else choose_method(flying, flying + deposited)
                sums[use] += 1
            compiled.stage(s, flying, state, k, a, steps_h, inputs, groups, model.arrays,
                           single, work, radius, contacts, deposits, grid, below)
            if interactions and use == "direct":
                current = state if s == 0 else inputs
                pool.run(lambda lo, hi, s=s, c=current, d=deposits, f=scale, nf=flying: (
                    compiled.pair_accelerations(lo, hi, nf, c, k, s, groups, charge, qm, d, f,
                                                radius, ids, peak)), flying, flying + deposited)
            elif interactions and use == "fmm":
                current = state if s == 0 else inputs
                points = current[:flying, :3]
                sources = np.concatenate([points, np.column_stack(
                    [dep[0][:deposited], dep[1][:deposited], dep[2][:deposited]])])
                strengths = np.concatenate([np.full(flying, q_scaled),
                                            scale * dep[3][:deposited]])
                accel = qm[0] * fmm_field(points, sources, strengths, radius)
                k[:flying, s, 3:6] += accel
                live = ids[:flying]
                peak[live] = np.maximum(peak[live], np.linalg.norm(accel, axis=1))
        compiled.finish_step(flying, todo, state, k, b, steps_h, new)
        compiled.settle(flying, state, new, k, h, radius, level, radius, deposits, grid, stack,
                        not rest, rest, scenario.contact.rest_speed, rest_accel, calm,
                        CALM_STEPS, domain2, after, code, partner, below)
        live = ids[:flying]
        out.steps[live] += 1
        out.evaluations[live] += stages
        if record_interval > 0:
            going = np.flatnonzero(code[:flying] == -1)
            if going.size:
                compiled.record(going.size, state[going], new[going], live[going], t, t + h,
                                release_time, record_interval, out.samples, out.sample_count)
        done = np.flatnonzero(code[:flying] != -1)
        for r in done:
            i = ids[r]
            c = code[r]
            at = t + after[r, 7] * h
            out.final[i] = after[r, :7]
            out.flight_time[i] = at - release_time[i] if c != 3 else t - release_time[i]
            if record_interval > 0 and c != 3:
                compiled.record(1, state[r:r + 1], after[r:r + 1], ids[r:r + 1], t, at,
                                release_time, record_interval, out.samples, out.sample_count)
            if c == 0:
                out.status[i] = LANDED
                landed_at[i] = at
                d = deposited
                deposited += 1
                dep[0][d], dep[1][d], dep[2][d] = after[r, 0], after[r, 1], after[r, 2]
                if tau is not None and (at - reference) / tau > 600.0:
                    # keep the weights in range: fold the decay so far into them
                    dep[3][:d] *= math.exp(-(at - reference) / tau)
                    reference = at
                dep[3][d] = q_scaled * (math.exp((at - reference) / tau) if tau else 1.0)
                dep_id[d] = i
                p = partner[r]
                partner_of[i] = dep_id[p] if p >= 0 else p
                if stack:
                    compiled.grid_insert(d, after[r, 0], after[r, 2], grid)
                    on_bed_d[d] = after[r, 1] <= radius * (1.0 + TOUCH)
                    pairs, pair_count = _touching(d, dep, grid, radius, pairs, pair_count)
                    theta[d, 0] = after[r, 6]
                    position[d] = after[r, :3]
                    joined[d] = at
                else:
                    on_bed_d[d] = True
            else:
                out.status[i] = LEFT_DOMAIN if c == 2 else FAILED
        keep = np.flatnonzero(code[:flying] == -1)
        if done.size:
            state[:keep.size] = new[keep]
            ids[:keep.size] = ids[keep]
            calm[:keep.size] = calm[keep]
        else:
            state[:flying] = new[:flying]
        flying = keep.size
        over = np.flatnonzero(out.steps[ids[:flying]] >= numerics.max_steps)
        if over.size:
            for r in over:
                out.final[ids[r]] = state[r]
                out.flight_time[ids[r]] = t + h - release_time[ids[r]]
                out.status[ids[r]] = FAILED
            keep = np.setdiff1d(np.arange(flying), over)
            state[:keep.size] = state[keep]
            ids[:keep.size] = ids[keep]
            calm[:keep.size] = calm[keep]
            flying = keep.size
    pool.close()
    for r in range(flying):  # still in the air at the end
        i = ids[r]
        out.final[i] = state[r]
        out.flight_time[i] = end_time - release_time[i]
        out.status[i] = NOT_LANDED
    unreleased = order[pointer:]
    if unreleased.size:  # released at or after the end: in the dispenser
        out.final[unreleased] = initial[unreleased]
        out.flight_time[unreleased] = 0.0
    if thermal:
        advance_heat(end_time)
    charge_now = np.full(count, props.charge)
    landed = np.flatnonzero(np.isfinite(landed_at))
    if tau is not None:
        # math.exp, not NumPy's: its AVX-512 loop differs in the last bits between CPUs
        charge_now[landed] *= [math.exp(-(end_time - t) / tau) for t in landed_at[landed]]
    on_bed[dep_id[:deposited]] = on_bed_d[:deposited]
    temperature = None
    if thermal:
        temperature = out.final[:, 6].copy()
        temperature[dep_id[:deposited]] = theta[:deposited, 0]
    touching = pairs[:pair_count].copy()
    touching = dep_id[touching] if pair_count else touching
    return ManyOutcome(out, partner_of, on_bed, charge_now, temperature, h, sums, touching,
                       peak)


class _Pool:
    """Threads that share the direct pair sums of a stage by ranges of targets.

    Small sums (below :data:`PARALLEL_PAIRS` pairs) run on the calling thread: a hand-off
    costs tens of microseconds.
    """

    def __init__(self, threads: int | None) -> None:
        self.threads = max(1, threads or os.cpu_count() or 1)
        self.executor = (ThreadPoolExecutor(self.threads - 1, thread_name_prefix="robotprint")
                         if self.threads > 1 else None)

    def run(self, task, targets: int, sources: int) -> None:
        if self.executor is None or targets * sources < PARALLEL_PAIRS or targets < 2:
            task(0, targets)
            return
        edges = np.linspace(0, targets, self.threads + 1).astype(int)
        futures = [self.executor.submit(task, int(lo), int(hi))
                   for lo, hi in zip(edges[1:-1], edges[2:], strict=True)]
        task(int(edges[0]), int(edges[1]))
        for future in futures:
            future.result()

    def close(self) -> None:
        if self.executor is not None:
            self.executor.shutdown()


def _capacity(release_time: np.ndarray, end_time: float, interval: float) -> int:
    if interval <= 0 or release_time.size == 0:
        return 0
    return int(np.ceil((end_time - float(np.min(release_time))) / interval)) + 2


def _touching(d: int, dep: list, grid: tuple, radius: float, pairs: np.ndarray,
              count: int) -> tuple[np.ndarray, int]:
    """Add the pairs (d, e) of deposits that touch the new deposit d; return the pairs
    (the same array, or a longer copy when it was full) and their count.

    A sphere touches at most 12 others without overlapping, but droplets that land in the
    same step do not see each other and may overlap, so a deposit can touch more."""
    head, nxt, x0, inv_cell, cells = grid
    x, y, z = dep[0][d], dep[1][d], dep[2][d]
    reach2 = (2.0 * radius * (1.0 + TOUCH)) ** 2
    ci = min(max(int(math.floor((x - x0) * inv_cell)), 0), cells - 1)
    cj = min(max(int(math.floor((z - x0) * inv_cell)), 0), cells - 1)
    for a in range(max(ci - 1, 0), min(ci + 2, cells)):
        for b in range(max(cj - 1, 0), min(cj + 2, cells)):
            e = head[a * cells + b]
            while e >= 0:
                if e != d and ((dep[0][e] - x) ** 2 + (dep[1][e] - y) ** 2
                               + (dep[2][e] - z) ** 2) <= reach2:
                    if count == pairs.shape[0]:
                        pairs = np.concatenate([pairs, np.zeros_like(pairs)])
                    pairs[count] = (d, e)
                    count += 1
                e = nxt[e]
    return pairs, count


def _without_conduction(model: Model) -> tuple[Any, float]:
    """The model's arrays with the conduction slot off, and its coefficient K A_c / (d m C)
    (1/s; 0 when conduction is off): the driver applies conduction per contact."""
    arrays = model.arrays
    names = model.composition.names
    if "conduction" not in names:
        return arrays, 0.0
    slot = names.index("conduction")
    if arrays.codes[slot] == 0:
        return arrays, 0.0
    coefficient = float(arrays.bed[0, arrays.bed_offsets[slot]])
    codes = arrays.codes.copy()
    codes[slot] = 0
    return arrays._replace(codes=codes), coefficient
