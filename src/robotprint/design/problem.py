"""The evaluation contract: a batch of designs (n, d) in, costs (n,) out.

Every optimizer (the seed's GA, CMA-ES, differential evolution, the refinement) talks to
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
from typing import Any

import numpy as np

from robotprint.design.cost import cost
from robotprint.design.space import Design, DesignSpace
from robotprint.errors import InputError

_VECTORS = {"arm.base": 0, "arm.link_lengths": 1, "arm.initial_angles": 2, "arm.rates": 3,
            "extrusion.velocity": 4}


def _split(name: str) -> tuple[str, int] | None:
    field, _, index = name.partition("[")
    if field in _VECTORS and index.endswith("]") and index[:-1].isdigit():
        return field, int(index[:-1])
    return None


class Problem:
    """Base class: bookkeeping shared by every objective (see the module docstring)."""

    def __init__(self, design: Design, target: np.ndarray) -> None:
        count = design.scenario.release_times().size
        if target.shape != (count, 3):
            raise InputError(f"target: has {target.shape[0]} droplets, the design releases "
                             f"{count}")
        if not np.linalg.norm(target, axis=1).sum() > 0:
            raise InputError("target: every point is at the origin, so Pi is undefined")
        self.design = design
        self.space: DesignSpace = design.space
        self.target = np.ascontiguousarray(target, dtype=float)
        self.evaluations = 0

    def evaluate(self, designs: np.ndarray) -> np.ndarray:
        """Costs (n,) of designs (n, d)."""
        designs = np.atleast_2d(np.asarray(designs, dtype=float))
        self.evaluations += designs.shape[0]
        return self._costs(designs)

    def _costs(self, designs: np.ndarray) -> np.ndarray:
        return np.array([cost(self.landing(x), self.target) for x in designs])

    def landing(self, design: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def residuals(self, design: np.ndarray) -> np.ndarray:
        """landing - target, flattened (3N,), m."""
        self.evaluations += 1
        return (self.landing(design) - self.target).ravel()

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
        from robotprint.freefall import freefall_costs

        base, lengths, angles, rates, extrusion = self.kinematic_arrays(designs)
        out = np.empty(designs.shape[0])
        freefall_costs(base, lengths, angles, rates, extrusion, self.gravity, self.first_time,
                       self.time_step, self.target, out)
        return out

    def landing(self, design: np.ndarray) -> np.ndarray:
        """Landing points (N, 3) m by the closed form (NumPy)."""
        from robotprint.freefall import landing_from_release
        from robotprint.kinematics import dispenser_state

        base, lengths, angles, rates, extrusion = (
            a[0] for a in self.kinematic_arrays(np.atleast_2d(design)))
        arm = SimpleNamespace(base=base, link_lengths=lengths, initial_angles=angles,
                              rates=rates)
        position, velocity = dispenser_state(arm, self.design.scenario.release_times())
        landing, _ = landing_from_release(position, velocity + extrusion, self.gravity)
        return landing


class FullModelProblem(Problem):
    """The time-stepped model of the design's scenario and scheme.

    Parameters of the arm, the extrusion and a single ``bed.pixel_charge`` are applied
    directly to the initial states and the pixel array; any other parameter goes through
    a validated scenario per design. A droplet that does not land counts with its last
    position, so such designs score badly rather than vanish.
    """

    def __init__(self, design: Design, target: np.ndarray, threads: int | None = None) -> None:
        super().__init__(design, target)
        from robotprint.physics.model import pack

        self.threads = threads
        sc = design.scenario
        self.fast = all(_split(n) is not None or n == "bed.pixel_charge"
                        for n in self.space.names)
        self.fast = self.fast and not isinstance(sc.bed.pixel_charge, list)
        self.params, self.pixels = pack(sc)
        self.times = sc.release_times()
        self.time_limit = sc.end_time() - self.times

    def landing(self, design: np.ndarray) -> np.ndarray:
        """Landing points (N, 3) m by time stepping."""
        return self.outcome(design)["final"][:, :3]

    def outcome(self, design: np.ndarray) -> dict[str, Any]:
        """The integrator's raw output for one design (see :func:`robotprint.forward.integrate`)."""
        from robotprint.forward import initial_states, run_kernel

        design = np.asarray(design, dtype=float)
        sc = self.design.scenario
        if not self.fast:
            from robotprint.forward import integrate

            case = self.space.apply(sc, design)
            times, initial = initial_states(case)
            return integrate(case, initial, case.end_time() - times, threads=self.threads)
        base, lengths, angles, rates, extrusion = (
            a[0] for a in self.kinematic_arrays(design[None]))
        arm = SimpleNamespace(base=base, link_lengths=lengths, initial_angles=angles,
                              rates=rates)
        from robotprint.kinematics import dispenser_state

        position, velocity = dispenser_state(arm, self.times)
        initial = np.empty((self.times.size, 7))
        initial[:, :3], initial[:, 3:6] = position, velocity + extrusion
        initial[:, 6] = sc.droplet.initial_temperature
        pixels = self.pixels
        if "bed.pixel_charge" in self.space.names:
            charge = design[self.space.names.index("bed.pixel_charge")]
            pixels = self._pixels_for(charge)
        return run_kernel(sc, initial, self.time_limit, self.params, pixels,
                          threads=self.threads)

    def _pixels_for(self, charge: float) -> np.ndarray:
        from robotprint.physics.coulomb import EPSILON_0

        sc = self.design.scenario
        positions = sc.pixel_positions()
        if sc.bed.pixel_mask is not None:
            positions = positions[np.asarray(sc.bed.pixel_mask, dtype=bool).ravel(order="F")]
        pixels = np.empty((4, positions.shape[0]))
        pixels[:3] = positions.T
        pixels[3] = charge / (4 * np.pi * EPSILON_0)
        return pixels


def make_problem(design: Design, target: np.ndarray, threads: int | None = None) -> Problem:
    """The problem for a design's objective (``freefall`` or ``full``)."""
    if design.spec.objective.model == "freefall":
        return FreefallProblem(design, target)
    return FullModelProblem(design, target, threads=threads)
