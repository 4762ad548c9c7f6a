"""Exact derivatives of a design's landing points and cost, for gradient-based design.

:class:`Derivatives` turns the free parameters of a full-model design into directions
of the sensitivity kernel (:mod:`robotprint.integrate.sensitivities`):

- the arm (``arm.base[i]``, ``arm.link_lengths[i]``, ``arm.initial_angles[i]``,
  ``arm.rates[i]``) and ``extrusion.velocity[i]`` act through the release states, whose
  derivatives come from complex-step evaluations of the arm's own law
  (:func:`robotprint.physics.kinematics.tip_offset`, :func:`~robotprint.physics.
  kinematics.tip_velocity`), exact to rounding;
- the values of a charge table (``bed.pixel_charge[z][x]``) and of a relaxed mask
  (``bed.pixel_mask[z][x]``, which multiplies the pixel charge) act through their
  pixel's charge: the field is linear in it, so the kernel uses the pixel's own field;
- any other scalar (``bed.pixel_charge`` as one number, ``fields.electric_field[i]``,
  ``fields.magnetic_field[i]``, ``fields.magnetic_gradient[i][j]``, ``air.velocity[i]``,
  ``fields.gravity[i]``, ...) acts through the parameters the submodels pack from the
  scenario; their derivatives in the value are taken by a fourth-order central
  difference of the packing, exact to rounding where the packing is affine in the value
  (all of those named here) and within about 1e-10 (relative) otherwise. A value that
  moves the pixels (``bed.size``, ``bed.softening_length``) has no derivative here.

The cost's gradient follows from the Jacobian: for Pi,
``dPi = sum_i (r_gen_i - r_des_i) . dr_gen_i / (|r_gen_i - r_des_i| sum_i |r_des_i|)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from robotprint.design.cost import pi_denominator
from robotprint.design.problem import FullModelProblem
from robotprint.design.space import Design
from robotprint.errors import InputError
from robotprint.integrate import Droplets, get_scheme, settings_for
from robotprint.integrate.compose import refuse_laws_that_do_not_compile
from robotprint.integrate.many import many_body
from robotprint.integrate.sensitivities import (
    TEMPLATE,
    Tangents,
    check_scheme,
    integrate_tangents,
)
from robotprint.physics.coulomb import empty_tree
from robotprint.physics.electrostatics import EPSILON_0
from robotprint.physics.kinematics import tip_offset, tip_velocity
from robotprint.physics.model import Model, ModelArrays, pack
from robotprint.physics.registry import composition
from robotprint.scenario import Scenario, field_value

#: Scalars that act only through the release states (exact complex-step derivatives).
KINEMATIC = {"arm.base": 0, "arm.link_lengths": 1, "arm.initial_angles": 2, "arm.rates": 3,
             "extrusion.velocity": 4}
#: The complex step of the release states' derivatives (relative to each value).
STEP = 1e-20
#: The relative step of the fourth-order difference of the packed parameters.
PACK_STEP = 1e-4


def cost_gradient(landing: np.ndarray, jacobian: np.ndarray, target: np.ndarray,
                  objective: str = "pi") -> tuple[float, float, np.ndarray]:
    """Pi, the objective and the objective's gradient for one design.

    Parameters
    ----------
    landing : (N, 3) m
    jacobian : (N, 3, d), m per unit of each parameter
    target : (N, 3) m
    objective : {"pi", "squares"}
        ``pi`` is Pi itself; ``squares`` is N sum |r_gen - r_des|^2 / (sum |r_des|)^2, a
        smooth objective equal to Pi^2 where every droplet misses by the same distance
        (and never below it).

    Returns
    -------
    pi : float
    value : float
    gradient : (d,) per unit of each parameter
    """
    miss = landing - target
    distance = np.linalg.norm(miss, axis=1)
    total = pi_denominator(target)
    pi = float(distance.sum() / total)
    if objective == "pi":
        unit = np.divide(miss, distance[:, None], out=np.zeros_like(miss),
                         where=distance[:, None] > 0)
        return pi, pi, np.einsum("ij,ijk->k", unit, jacobian) / total
    if objective == "squares":
        count = landing.shape[0]
        value = float(count * np.sum(miss * miss) / total**2)
        return pi, value, 2.0 * count * np.einsum("ij,ijk->k", miss, jacobian) / total**2
    raise InputError(f"gradient.objective: '{objective}' is not squares | pi")


@dataclass
class Jacobians:
    """Landing points and their derivatives for a batch of G designs.

    Attributes
    ----------
    landing : (G, N, 3) m, the last positions (on y = 0 for those landed)
    jacobian : (G, N, 3, d), m per unit of each parameter
    flight_time : (G, N) s
    dflight_time : (G, N, d), s per unit of each parameter
    status : (G, N) int8, :mod:`robotprint.integrate.status` codes
    """

    landing: np.ndarray
    jacobian: np.ndarray
    flight_time: np.ndarray
    dflight_time: np.ndarray
    status: np.ndarray


def check_derivatives(design: Design) -> None:
    """Refuse a design whose derivatives :class:`Derivatives` cannot compute, in one line
    naming the field: before a run, so that a gradient optimizer or a hybrid stops before
    anything is written (the hybrid before its first stage).

    Raises
    ------
    InputError
        Not the full model, droplets that interact, the pixels' softening as a
        parameter, a scheme with a landing clamp, a single-precision field, or a user's law
        that does not compile for complex numbers.
    """
    if design.spec.objective.model != "full":
        raise InputError("optimizer: derivatives need the full model (objective.model "
                         "= 'full')")
    scenario = design.scenario
    if many_body(scenario):
        raise InputError("optimizer: derivatives follow droplets that fly alone; "
                         "physics.interactions = 'coulomb' or physics.deposition = "
                         "'stack' needs the ga or cma optimizer")
    if "bed.softening_length" in design.space.names:
        raise InputError("parameters.bed.softening_length: has no derivative here; fix "
                         "it, or use the ga or cma optimizer")
    check_scheme(get_scheme(scenario.numerics.scheme), settings_for(scenario.numerics))
    refuse_laws_that_do_not_compile(composition([scenario.physics.model_dump()]), TEMPLATE)


class Derivatives:
    """Exact derivatives of a full-model problem's landing points and cost.

    Parameters
    ----------
    problem : FullModelProblem
        Its design's scheme must locate the landing (``dopri5``, ``rk4``), with the
        field in double precision.

    Raises
    ------
    InputError
        A scheme with a landing clamp, a single-precision field, a free parameter
        that moves the pixels or sets their softening, or droplets that interact.
    """

    def __init__(self, problem: FullModelProblem) -> None:
        if not isinstance(problem, FullModelProblem):
            raise InputError("optimizer: derivatives need the full model (objective.model "
                             "= 'full')")
        check_derivatives(problem.design)
        self.problem = problem
        self.space = problem.space
        self.scenario = problem.design.scenario
        self.positions, _ = _pixels(self.scenario)
        self.evaluations = 0

    # ---- the batch ---------------------------------------------------------------------
    def jacobians(self, designs: np.ndarray, threads: int | None = None) -> Jacobians:
        """Landing points and their Jacobians of designs (G, d), in one kernel call."""
        designs = np.atleast_2d(np.asarray(designs, dtype=float))
        problem = self.problem
        cases = [self.space.apply(self.scenario, x) for x in designs]
        models = [pack(c, thermal=False, laws=problem.model.composition) for c in cases]
        model = _stacked(models, self.positions)
        weights = np.stack([_pixels(c)[1] for c in cases])
        count, d = problem.times.size, self.space.size
        initial = np.empty((len(cases), count, 7))
        dinitial = np.zeros((len(cases), count, 7, d))
        dflight = np.zeros((len(cases), model.arrays.flight.shape[1], d))
        dfactor = np.zeros((len(cases), d))
        entries: list[tuple[int, int, np.ndarray]] = []
        for g, case in enumerate(cases):
            initial[g] = _release(case, problem.times)
        for j, name in enumerate(self.space.names):
            entry = self._pixel_entries(j, name, designs, cases)
            if entry is not None:
                entries += entry
                continue
            field, index = _kinematic(name)
            if field is not None:
                for g, case in enumerate(cases):
                    dinitial[g, :, :, j] = _release_derivative(case, problem.times, field,
                                                               index)
                continue
            for g, case in enumerate(cases):
                dflight[g, :, j], dfactor[g, j], dinitial[g, :, :, j] = self._packed(
                    case, name, models[g], weights[g])
        if self.positions.shape[0] == 0:
            entries = []  # the field is off: the charges do nothing
        tangents = _tangents(weights, dfactor, dflight, entries, self.positions.shape[0],
                             len(cases))
        droplets = Droplets(initial.reshape(-1, 7), np.tile(problem.time_limit, len(cases)),
                            np.repeat(np.arange(len(cases)), count))
        out, dout = integrate_tangents(model, problem.scheme, droplets,
                                       dinitial.reshape(-1, 7, d), tangents, problem.settings,
                                       problem.threads if threads is None else threads)
        self.evaluations += len(cases)
        shape = (len(cases), count)
        return Jacobians(out.final[:, :3].reshape(*shape, 3),
                         dout.final[:, :3].reshape(*shape, 3, d),
                         out.flight_time.reshape(shape), dout.flight_time.reshape(*shape, d),
                         out.status.reshape(shape))

    def cost_gradient(self, design: np.ndarray,
                      objective: str = "pi") -> tuple[float, float, np.ndarray]:
        """Pi, the objective and its gradient (d,) at one design (see :func:`cost_gradient`)."""
        found = self.jacobians(np.asarray(design, dtype=float)[None])
        self.problem.evaluations += 1
        return cost_gradient(found.landing[0], found.jacobian[0], self.problem.target,
                             objective)

    # ---- directions ---------------------------------------------------------------------
    def _pixel_entries(self, column: int, name: str, designs: np.ndarray,
                       cases: list[Scenario]) -> list[tuple[int, int, np.ndarray]] | None:
        """Sparse derivatives (pixel, direction, d weight per group) of a table's value or
        of the pixel charge that a relaxed mask multiplies; None for other parameters."""
        space = self.space
        scale = 1.0 / (4.0 * math.pi * EPSILON_0)
        for spec in space.arrays:
            if spec.columns.start <= column < spec.columns.stop:
                z, x = divmod(column - spec.first, spec.n)
                pixel = z + x * spec.n  # the pixels' order (MATLAB's meshgrid(:))
                if not spec.is_mask:
                    return [(pixel, column, np.full(len(cases), scale))]
                base = [self._mask_base(x_, spec.n)[z, x] for x_ in designs]
                return [(pixel, column, scale * np.array(base))]
        mask = space.array("bed.pixel_mask")
        if name == "bed.pixel_charge" and mask is not None:
            n = mask.n
            values = designs[:, mask.columns].reshape(len(cases), n, n)
            return [(z + x * n, column, scale * values[:, z, x]) for z in range(n)
                    for x in range(n)]
        return None

    def _mask_base(self, design: np.ndarray, n: int) -> np.ndarray:
        """The charge (n, n) C that a relaxed mask multiplies, for one design."""
        if "bed.pixel_charge" in self.space.names:
            return np.full((n, n), design[self.space.names.index("bed.pixel_charge")])
        return np.broadcast_to(np.asarray(self.scenario.bed.pixel_charge, dtype=float), (n, n))

    def _packed(self, case: Scenario, name: str, model: Model,
                weights: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """d(packed parameters), d(field factor) and d(release states) in one scalar,
        by a fourth-order central difference of the packing."""
        value = float(field_value(case, name))
        step = PACK_STEP * max(abs(value), 1e-300) if value != 0.0 else PACK_STEP
        rows, factors, states = [], [], []
        for k in (2, 1, -1, -2):
            try:
                moved = case.with_overrides({name: value + k * step})
            except InputError as exc:
                raise InputError(f"parameters.{name}: its derivative needs the scenario "
                                 f"valid within {2 * step:.3g} of {value:.6g} ({exc})") from None
            other = pack(moved, thermal=False, laws=model.composition)
            positions, w = _pixels(moved)
            if not (np.array_equal(positions, self.positions) and np.array_equal(w, weights)
                    and np.array_equal(other.arrays.codes, model.arrays.codes)):
                raise InputError(f"parameters.{name}: moves or recharges the pixels, which "
                                 "the derivatives do not follow; fix it, or use the GA or "
                                 "CMA-ES")
            rows.append(other.arrays.flight[0])
            factors.append(other.arrays.field_factor[0])
            states.append(_release(moved, self.problem.times))
        weights4 = np.array([-1.0, 8.0, -8.0, 1.0]) / (12.0 * step)

        def difference(values: list[Any]) -> Any:
            return sum(w * v for w, v in zip(weights4, values, strict=True))

        return difference(rows), float(difference(factors)), difference(states)


# ---- helpers ------------------------------------------------------------------------------
def _kinematic(name: str) -> tuple[str | None, int]:
    field, _, index = name.partition("[")
    if field in KINEMATIC and index.endswith("]") and index[:-1].isdigit():
        return field, int(index[:-1])
    return None, -1


def _pixels(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """Every pixel that is on, charged or not: positions (P, 3) m and charges over 4 pi eps
    relative to the charge scale (P,) V m/C, computed as
    :func:`robotprint.physics.coulomb.pixel_array` computes them (which leaves out the
    pixels of zero charge; their derivative matters here)."""
    positions = scenario.pixel_positions()
    n = scenario.bed.pixels
    mask = (np.ones(n * n, dtype=bool) if scenario.bed.pixel_mask is None
            else np.asarray(scenario.bed.pixel_mask, dtype=bool).ravel(order="F"))
    weights = (scenario.pixel_charges() if isinstance(scenario.bed.pixel_charge, list)
               else np.ones(n * n))
    if scenario.physics.electric == "off":
        return np.zeros((0, 3)), np.zeros(0)
    return positions[mask], weights[mask] / (4.0 * math.pi * EPSILON_0)


def _stacked(models: list[Model], positions: np.ndarray) -> Model:
    """The designs' models as the groups of one, with every pixel that is on."""
    first = models[0].arrays
    for other in models[1:]:
        if not (np.array_equal(other.arrays.codes, first.codes)
                and other.arrays.flight.shape == first.flight.shape):
            raise InputError("designs: every design of a batch must choose the same submodels")
    pixels = np.zeros((4, positions.shape[0]))
    pixels[:3] = positions.T
    pixels = np.ascontiguousarray(pixels)
    arrays = ModelArrays(
        codes=first.codes,
        flight=np.concatenate([m.arrays.flight for m in models]),
        flight_offsets=first.flight_offsets,
        bed=np.concatenate([m.arrays.bed for m in models]),
        bed_offsets=first.bed_offsets,
        field_factor=np.concatenate([m.arrays.field_factor for m in models]),
        pixels=pixels, pixels_single=pixels.astype(np.float32),
        softening2=first.softening2, field_tree=empty_tree())  # every pixel summed directly
    return Model(models[0].composition, arrays)


def _tangents(weights: np.ndarray, dfactor: np.ndarray, dflight: np.ndarray,
              entries: list[tuple[int, int, np.ndarray]], pixels: int, groups: int) -> Tangents:
    columns = np.flatnonzero(np.any(dflight != 0.0, axis=(0, 2))).astype(np.int64)
    entries = sorted(entries, key=lambda e: (e[0], e[1]))
    pixel = np.array([e[0] for e in entries], dtype=np.int64)
    start = np.searchsorted(pixel, np.arange(pixels + 1)).astype(np.int64)
    coefficient = (np.stack([e[2] for e in entries], axis=1) if entries
                   else np.zeros((groups, 0)))
    return Tangents(weights, dfactor, dflight, columns, start,
                    np.array([e[1] for e in entries], dtype=np.int64), coefficient)


def _release(scenario: Scenario, times: np.ndarray) -> np.ndarray:
    from robotprint.physics.kinematics import release_states

    return release_states(scenario.arm, times, scenario.extrusion.velocity,
                          scenario.droplet.initial_temperature)


def _release_derivative(scenario: Scenario, times: np.ndarray, field: str,
                        index: int) -> np.ndarray:
    """d(release states)/d(value) (N, 7) of one kinematic value, by a complex step through
    the arm's law (as :func:`robotprint.physics.kinematics.dispenser_state` evaluates it)."""
    arm = scenario.arm
    values = [np.asarray(v, dtype=complex) for v in (arm.base, arm.link_lengths,
                                                     arm.initial_angles, arm.rates,
                                                     scenario.extrusion.velocity)]
    which = values[KINEMATIC[field]]
    step = STEP * max(abs(which[index].real), 1.0)
    which[index] += 1j * step
    base, lengths, angles, rates, extrusion = values
    theta = angles[None, :] + rates[None, :] * times[:, None]
    cos, sin = np.cos(theta), np.sin(theta)
    trig = cos[:, 0], sin[:, 0], cos[:, 1], sin[:, 1], cos[:, 2], sin[:, 2]
    position = np.stack(tip_offset(*lengths, *trig), axis=-1) + base
    velocity = np.stack(tip_velocity(*lengths, *rates, *trig), axis=-1) + extrusion
    out = np.zeros((times.size, 7))
    out[:, :3] = position.imag / step
    out[:, 3:6] = velocity.imag / step
    return out

