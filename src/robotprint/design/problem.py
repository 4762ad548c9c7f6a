"""The evaluation contract: a batch of designs (n, d) in, costs (n,) out.

Every optimizer (the module's GA, CMA-ES, differential evolution, the refinement) talks to
a :class:`Problem` and nothing else:

- ``evaluate(designs)``: costs Pi (n,) of designs (n, d), in one batch;
- ``landing(design)``: the landing points (N, 3) m of one design;
- ``residuals(design)``: ``landing - target`` flattened (3N,), for least squares;
- ``evaluations``: how many designs have been evaluated so far.

:class:`FreefallProblem` uses the closed form (compiled, parallel over designs);
:class:`FullModelProblem` runs the time-stepped model of any scenario and scheme.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from robotprint.design.cost import pi_denominator, scaled_miss
from robotprint.design.space import Design, DesignSpace
from robotprint.errors import InputError
from robotprint.freefall import freefall_costs, landing_from_release
from robotprint.integrate import Droplets, Outcome, get_scheme, integrate, settings_for
from robotprint.integrate.many import many_body, run_many
from robotprint.io import checked_target
from robotprint.physics.coulomb import pixel_array
from robotprint.physics.kinematics import dispenser_state, release_states
from robotprint.physics.materials import droplet_properties
from robotprint.physics.model import Model, pack, pack_groups, with_field_factors

_VECTORS = {"arm.base": 0, "arm.link_lengths": 1, "arm.initial_angles": 2, "arm.rates": 3,
            "extrusion.velocity": 4}


def _split(name: str) -> tuple[str, int] | None:
    field, _, index = name.partition("[")
    if field in _VECTORS and index.endswith("]") and index[:-1].isdigit():
        return field, int(index[:-1])
    return None


def _scored(costs: np.ndarray) -> np.ndarray:
    """Costs with NaN (a design that cannot be scored) replaced by +inf, so that such a
    design ranks last instead of breaking the ranking."""
    costs = np.asarray(costs, dtype=float)
    return np.where(np.isnan(costs), np.inf, costs)


class Problem:
    """Base class: bookkeeping shared by every objective (see the module docstring)."""

    def __init__(self, design: Design, target: np.ndarray) -> None:
        self.target = checked_target(target, design.scenario.release_times().size)
        self.denominator = pi_denominator(self.target)
        self.design = design
        self.space: DesignSpace = design.space
        self.evaluations = 0
        self.last_pruned = np.zeros(0, dtype=bool)

    def evaluate(self, designs: np.ndarray, bound: float | None = None) -> np.ndarray:
        """Costs (n,) of designs (n, d).

        ``bound`` lets an objective drop designs early whose cost exceeds it (see
        :class:`FullModelProblem`); ``self.last_pruned`` (n,) marks them.
        """
        designs = np.atleast_2d(np.asarray(designs, dtype=float))
        self.evaluations += designs.shape[0]
        self.last_pruned = np.zeros(designs.shape[0], dtype=bool)
        return _scored(self._costs(designs))

    def _costs(self, designs: np.ndarray) -> np.ndarray:
        return np.array([scaled_miss(self.landing(x), self.target, self.denominator)
                         for x in designs])

    def landing(self, design: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def residuals(self, design: np.ndarray) -> np.ndarray:
        """landing - target, flattened (3N,), m."""
        self.evaluations += 1
        return (self.landing(design) - self.target).ravel()

    def residuals_many(self, designs: np.ndarray) -> np.ndarray:
        """landing - target of designs (k, d), (k, 3N), m: each row as :meth:`residuals`
        gives it (the full model integrates the batch in one call)."""
        designs = np.atleast_2d(np.asarray(designs, dtype=float))
        self.evaluations += designs.shape[0]
        return (self.landings(designs) - self.target[None]).reshape(designs.shape[0], -1)

    def landings(self, designs: np.ndarray) -> np.ndarray:
        """Landing points (k, N, 3) m of designs (k, d)."""
        return np.stack([self.landing(x) for x in designs])

    def kinematic_arrays(self, designs: np.ndarray) -> list[np.ndarray]:
        """Per-design base, link lengths, angles, rates, extrusion: five (n, 3) arrays."""
        sc = self.design.scenario
        defaults = [sc.arm.base, sc.arm.link_lengths, sc.arm.initial_angles, sc.arm.rates,
                    sc.extrusion.velocity]
        arrays = [np.tile(np.asarray(v, dtype=float), (designs.shape[0], 1)) for v in defaults]
        for column, name in enumerate(self.space.names):
            split = _split(name)
            if split is not None:
                arrays[_VECTORS[split[0]]][:, split[1]] = designs[:, column]
        return arrays


class FreefallProblem(Problem):
    """Closed-form free fall (gravity alone), Part 2 of the assignment."""

    def __init__(self, design: Design, target: np.ndarray) -> None:
        super().__init__(design, target)
        times = design.scenario.release_times()
        self.first_time = float(times[0])
        self.time_step = float(times[1] - times[0]) if times.size > 1 else 1.0
        self.gravity = np.asarray(design.scenario.fields.gravity, dtype=float)
        if not self.gravity[1] < 0:
            raise InputError("fields.gravity: free fall needs a downward g_y < 0")

    def _costs(self, designs: np.ndarray) -> np.ndarray:
        base, lengths, angles, rates, extrusion = self.kinematic_arrays(designs)
        out = np.empty(designs.shape[0])
        freefall_costs(base, lengths, angles, rates, extrusion, self.gravity, self.first_time,
                       self.time_step, self.target, out)
        return out

    def landing(self, design: np.ndarray) -> np.ndarray:
        """Landing points (N, 3) m by the closed form (NumPy)."""
        base, lengths, angles, rates, extrusion = (
            a[0] for a in self.kinematic_arrays(np.atleast_2d(design)))
        arm = SimpleNamespace(base=base, link_lengths=lengths, initial_angles=angles,
                              rates=rates)
        position, velocity = dispenser_state(arm, self.design.scenario.release_times())
        landing, _ = landing_from_release(position, velocity + extrusion, self.gravity)
        return landing


class FullModelProblem(Problem):
    """The time-stepped model of the design's scenario and scheme.

    A whole batch of designs is integrated in one call of the compiled driver: each
    design is a parameter group of one packed model (:func:`robotprint.physics.model.pack_groups`)
    and its droplets name it. Parameters of the arm, the extrusion and a single
    ``bed.pixel_charge`` go straight into the initial states and the field factor; any
    other parameter (``fields.electric_field[0]``, ``air.velocity[2]``, ...) through a
    validated scenario per design. A droplet that does not land counts with its last
    position, so such designs score badly rather than vanish. Temperatures do not enter
    the cost (the thermal model is one-way coupled), so the heat terms are off.

    With a ``bound`` (see :meth:`evaluate`), droplets are integrated in stages of growing
    size, spread evenly over the release order (1/32, 1/32, 1/32, 1/32, 1/16, 1/16, 1/8,
    1/8, 1/4, 1/4 of them),
    and a design is dropped as soon as its partial cost exceeds the bound: the partial
    sum over some droplets is a lower bound of Pi, so such a design cannot rank below
    the bound. Designs that are not dropped get exactly the cost of a one-pass evaluation.

    A many-body scenario (``physics.interactions`` or ``physics.deposition = "stack"``)
    is evaluated design by design with the many-body driver
    (:func:`robotprint.integrate.many.run_many`): its droplets are not independent, so
    neither batching droplets of several designs nor pruning on a subset of droplets
    applies (``bound`` is ignored).
    """

    STAGES = (1, 1, 1, 1, 2, 2, 4, 4, 8, 8)  # in 32ths of the droplets

    def __init__(self, design: Design, target: np.ndarray, threads: int | None = None) -> None:
        super().__init__(design, target)
        self.threads = threads
        sc = design.scenario
        self.fast = all(_split(n) is not None or n == "bed.pixel_charge"
                        for n in self.space.names)
        self.fast = self.fast and not isinstance(sc.bed.pixel_charge, list)
        self.model = pack(sc, thermal=False)
        self.scheme = get_scheme(sc.numerics.scheme)
        self.settings = settings_for(sc.numerics)
        self.times = sc.release_times()
        self.time_limit = sc.end_time() - self.times
        self.charge_column = (self.space.names.index("bed.pixel_charge")
                              if "bed.pixel_charge" in self.space.names else None)
        props = droplet_properties(sc.droplet, sc.material)
        self.charge_over_mass = props.charge / props.mass
        self.order = self._stage_order(self.times.size)
        self.many = many_body(sc)

    @staticmethod
    def _stage_order(count: int) -> list[np.ndarray]:
        """Droplet indices of each stage: bit-reversed residues mod 32, so every stage
        samples the whole print evenly."""
        key = np.array([int(f"{i % 32:05b}"[::-1], 2) for i in range(count)])
        order = np.argsort(key * count + np.arange(count), kind="stable")
        edges = np.cumsum([0, *FullModelProblem.STAGES]) * count // 32
        return [order[a:b] for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]

    def evaluate(self, designs: np.ndarray, bound: float | None = None) -> np.ndarray:
        """Costs (n,) of designs (n, d).

        With ``bound``, a design whose cost exceeds it may be dropped early; its entry is
        then a lower bound of its cost, above ``bound``, and ``self.last_pruned`` marks it.
        """
        designs = np.atleast_2d(np.asarray(designs, dtype=float))
        self.evaluations += designs.shape[0]
        costs = np.empty(designs.shape[0])
        pruned = np.zeros(designs.shape[0], dtype=bool)
        if self.many:
            for row, x in enumerate(designs):
                landing = self.outcome(x).final[:, :3]
                costs[row] = scaled_miss(landing, self.target, self.denominator)
            self.last_pruned = pruned
            return _scored(costs)
        for rows, initial, model in self._batches(designs):
            costs[rows], pruned[rows] = self._costs_of(initial, model, bound)
        self.last_pruned = pruned
        return _scored(costs)

    def _costs_of(self, initial: np.ndarray, model: Model,
                  bound: float | None) -> tuple[np.ndarray, np.ndarray]:
        """Costs and pruned flags of designs given their initial states (n, N, 7) and a
        model with one group per design."""
        n = initial.shape[0]
        distance = np.zeros((n, self.times.size))
        alive = np.ones(n, dtype=bool)
        stages = self.order if bound is not None else [np.arange(self.times.size)]
        for index in stages:
            live = np.flatnonzero(alive)
            if live.size == 0:
                break
            droplets = Droplets(initial[live[:, None], index[None, :]].reshape(-1, 7),
                                np.tile(self.time_limit[index], live.size),
                                np.repeat(live, index.size))
            out = integrate(model, self.scheme, droplets, self.settings, self.threads)
            landing = out.final[:, :3].reshape(live.size, index.size, 3)
            distance[live[:, None], index[None, :]] = np.linalg.norm(
                self.target[index] - landing, axis=-1)
            if bound is not None:
                partial = distance[live].sum(axis=1) / self.denominator
                alive[live[partial > bound]] = False
        return distance.sum(axis=1) / self.denominator, ~alive

    def _batches(self, designs: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, Model]]:
        """Designs (n, d) as (rows, initial states (k, N, 7), model with k groups): all in
        one batch, or one by one when they change the bed's pixels or its softening."""
        if self.fast:
            return [(np.arange(designs.shape[0]), *self._kinematic_batch(designs))]
        cases = [self.space.apply(self.design.scenario, x) for x in designs]
        initial = np.stack([release_states(c.arm, self.times, c.extrusion.velocity,
                                           c.droplet.initial_temperature) for c in cases])
        first = cases[0]
        pixels = pixel_array(first)
        if all(np.array_equal(pixel_array(c), pixels)
               and c.bed.softening_length == first.bed.softening_length for c in cases):
            model = pack_groups(cases, thermal=False, laws=self.model.composition)
            return [(np.arange(len(cases)), initial, model)]
        return [(np.array([i]), initial[i:i + 1],
                 pack(c, thermal=False, laws=self.model.composition))
                for i, c in enumerate(cases)]

    def _kinematic_batch(self, designs: np.ndarray) -> tuple[np.ndarray, Model]:
        """States and model of designs that set only the arm, the extrusion and a uniform
        pixel charge: no scenario per design, the charge through the field factor."""
        base, lengths, angles, rates, extrusion = self.kinematic_arrays(designs)
        arms = SimpleNamespace(base=base, link_lengths=lengths, initial_angles=angles,
                               rates=rates)
        sc = self.design.scenario
        initial = release_states(arms, self.times, extrusion, sc.droplet.initial_temperature)
        factors = np.full(designs.shape[0], self.model.arrays.field_factor[0])
        if self.charge_column is not None and self.model.arrays.field_factor[0] != 0.0:
            factors = self.charge_over_mass * designs[:, self.charge_column]
        return initial, with_field_factors(self.model, factors)

    def landing(self, design: np.ndarray) -> np.ndarray:
        """Landing points (N, 3) m by time stepping."""
        return self.outcome(design).final[:, :3]

    def landings(self, designs: np.ndarray) -> np.ndarray:
        """Landing points (k, N, 3) m of designs (k, d), integrated as one batch (each
        design's the same bits as alone: droplets are integrated independently)."""
        designs = np.atleast_2d(np.asarray(designs, dtype=float))
        if self.many:  # droplets that interact: each design on the many-body driver
            return np.stack([self.landing(x) for x in designs])
        out = np.empty((designs.shape[0], self.times.size, 3))
        for rows, initial, model in self._batches(designs):
            droplets = Droplets(initial.reshape(-1, 7), np.tile(self.time_limit, rows.size),
                                np.repeat(np.arange(rows.size), self.times.size))
            final = integrate(model, self.scheme, droplets, self.settings, self.threads).final
            out[rows] = final[:, :3].reshape(rows.size, self.times.size, 3)
        return out

    def outcome(self, design: np.ndarray) -> Outcome:
        """The driver's output for one design (see :mod:`robotprint.integrate.driver`)."""
        if self.many:
            case = self.space.apply(self.design.scenario, np.asarray(design, dtype=float))
            initial = release_states(case.arm, self.times, case.extrusion.velocity,
                                     case.droplet.initial_temperature)
            return run_many(case, initial, self.times, case.end_time(),
                            model=pack(case, thermal=False, laws=self.model.composition),
                            threads=self.threads).outcome
        _, initial, model = self._batches(np.atleast_2d(np.asarray(design, dtype=float)))[0]
        droplets = Droplets(initial[0], self.time_limit, np.zeros(self.times.size, np.int64))
        return integrate(model, self.scheme, droplets, self.settings, self.threads)


def make_problem(design: Design, target: np.ndarray, threads: int | None = None) -> Problem:
    """The problem for a design's objective (``freefall`` or ``full``)."""
    if design.spec.objective.model == "freefall":
        return FreefallProblem(design, target)
    return FullModelProblem(design, target, threads=threads)
