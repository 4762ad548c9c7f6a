"""Design files and the space of free parameters.

A design file (TOML) names a scenario, the objective, the free parameters with their
bounds (the same names as ``--set``) and the settings of the genetic algorithm and of the
refinement::

    name = "part2"
    scenario = "assignment"          # a preset, or a path relative to this file
    set = []                         # overrides applied to the scenario first
    [objective]
    model = "freefall"               # or "full" (any scheme: objective.scheme)
    [parameters]
    "arm.rates[0]" = [15.0, 16.0]
    [ga]
    population = 100
    [refine]
    starts = 4

A parameter can also be a whole table of the bed (:class:`ArrayParameter`): every pixel's
charge (``"bed.pixel_charge" = {bounds = [-1e-4, 0.0]}``) or a relaxed on/off mask
(``"bed.pixel_mask" = {bounds = [0.0, 1.0]}``), which becomes n x n free values named
``bed.pixel_charge[z][x]`` (``bed.pixel_mask[z][x]``), the layout of the scenario's tables.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StrictBool, ValidationError, model_validator

from robotprint.errors import InputError
from robotprint.scenario import (
    Finite,
    Integer,
    Scenario,
    describe_validation_error,
    load_scenario,
    read_toml,
)

#: Upper limits of the GA's sizes: beyond them a run would not fit in memory or time.
MAX_POPULATION = 100_000
MAX_GENERATIONS = 1_000_000
#: Phi is drawn from ``ga.mating_range``, which must lie within these limits.
MATING_LIMITS = (-1.0, 2.0)

#: Tables of the bed that can be free parameters: every pixel's charge, or a relaxed mask.
ARRAY_PARAMETERS = ("bed.pixel_charge", "bed.pixel_mask")
#: The most free values one table may have (n x n, so n <= 32).
MAX_ARRAY_VALUES = 1024

#: Parameters the closed-form free-fall objective depends on.
KINEMATIC_PREFIXES = ("arm.base[", "arm.link_lengths[", "arm.initial_angles[", "arm.rates[",
                      "extrusion.velocity[")


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Objective(_Table):
    """What a design is scored by."""

    model: Literal["freefall", "full"] = Field(
        "freefall", description="freefall (closed form, gravity only) | full (time-stepped)")
    scheme: str | None = Field(
        None, description="full model: the time-stepping scheme, a registered name such as "
        "dopri5, rk4 or seed (default: the scenario's)")

    @model_validator(mode="after")
    def _scheme_is_registered(self) -> Objective:
        from robotprint.integrate.schemes import SCHEMES  # loads the compiled laws

        if self.scheme is not None and self.scheme not in SCHEMES:
            raise ValueError(f"objective.scheme: '{self.scheme}' is not one of "
                             f"{' | '.join(SCHEMES)}")
        return self


class GASettings(_Table):
    """Settings of the course module's genetic algorithm."""

    population: Integer = Field(100, ge=2, le=MAX_POPULATION,
                                description=f"strings per generation S, in [2, {MAX_POPULATION}]")
    parents: Integer = Field(10, ge=2, description="top strings kept, not re-evaluated, P")
    children: Integer | None = Field(None, ge=0,
                                     description="children per generation (default P)")
    generations: Integer = Field(100, ge=1, le=MAX_GENERATIONS,
                                 description=f"at most G generations, in [1, {MAX_GENERATIONS}]")
    tolerance: Finite = Field(0.02, ge=0.0, description="stop once the best cost is below TOL")
    restart_every: Integer = Field(0, ge=0, description="rescale the box around the best every "
                                   "N generations (0: never)")
    restart_shrink: Finite = Field(0.5, gt=0.0, le=1.0,
                                   description="box half-width factor at each restart")
    mating_range: tuple[Finite, Finite] = Field(
        (0.0, 1.0), description="Phi is uniform in this range, within [-1, 2]; beyond [0, 1] "
        "it mutates")
    prune: StrictBool = Field(
        False, description="full model: stop evaluating a string once its partial cost "
        "shows it cannot become a parent (the GA's choices are unchanged; mean_population "
        "then counts such strings at their partial cost, a lower bound)")

    @model_validator(mode="after")
    def _sizes_fit(self) -> GASettings:
        children = self.parents if self.children is None else self.children
        if children % 2 or children > self.parents:
            raise ValueError("ga.children: must be even and at most ga.parents "
                             "(adjacent pairs of parents make two children each)")
        if self.parents + children > self.population:
            raise ValueError("ga.population: must be at least ga.parents + ga.children")
        low, high = self.mating_range
        if not MATING_LIMITS[0] <= low <= high <= MATING_LIMITS[1]:
            raise ValueError(f"ga.mating_range: must be [low, high] with {MATING_LIMITS[0]:g} "
                             f"<= low <= high <= {MATING_LIMITS[1]:g} (got [{low:g}, {high:g}])")
        return self

    @property
    def child_count(self) -> int:
        """Children per generation."""
        return self.parents if self.children is None else self.children


class RefineSettings(_Table):
    """Gradient-based (or local) refinement of the GA's best designs."""

    enabled: StrictBool = Field(True, description="refine the best designs after the GA")
    method: Literal["least_squares", "cma"] = Field(
        "least_squares", description="least_squares: bounded Levenberg-Marquardt least "
        "squares on the residuals (smooth objectives); cma: a local CMA-ES polish from the "
        "best design, derivative-free (the `seed` scheme's landing clamp makes the cost rough)")
    sigma: Finite = Field(0.02, ge=1e-10, le=0.5,
                          description="cma: initial step, as a fraction of the search box "
                          "(a smaller one ends at once: CMA-ES stops at steps of 1e-11)")
    rounds: Integer = Field(1, ge=1, le=100, description="cma: polish rounds, each restarted "
                            "from the best so far with half the step")
    starts: Integer = Field(4, ge=1, le=1000,
                            description="refine from this many best distinct designs")
    max_evaluations: Integer = Field(
        400, ge=1, le=10**7, description="residual evaluations per start, the start's "
        "included (those for the finite-difference Jacobian come on top)")
    diff_step: Finite | None = Field(
        None, gt=0.0, lt=0.5, description="finite-difference step as a fraction of the search "
        "box (default 1.5e-8, the square root of the machine epsilon); the `seed` scheme's "
        "landing clamp wants a larger one, such as 1e-6")


class ArrayParameter(_Table):
    """A table of the bed as n x n free values (``bed.pixel_charge`` or ``bed.pixel_mask``)."""

    bounds: tuple[Finite, Finite] = Field(
        description="limits of each value: C per pixel for bed.pixel_charge (the per-pixel "
        "limit), within [0, 1] for bed.pixel_mask (0 off, 1 on)")
    start: Finite | None = Field(
        None, description="the value every pixel starts from (default: the middle of the "
        "bounds)")
    total: Finite | None = Field(
        None, gt=0.0, description="bed.pixel_charge: a limit on the total charge, sum of "
        "|q_p| <= total (C); the bounds must then not change sign")


class GradientSettings(_Table):
    """The gradient optimizer (``--optimizer gradient``, and the hybrid's second stage)."""

    starts: Integer = Field(
        3, ge=1, le=1000, description="bounded quasi-Newton runs: from the design's start "
        "(each scalar at the scenario's value, each table at its start), then from random "
        "designs in the box (the hybrid: from its first stage's best distinct designs)")
    max_iterations: Integer = Field(200, ge=1, le=10**6,
                                    description="iterations per start")
    method: Literal["lbfgsb", "least_squares"] = Field(
        "lbfgsb", description="lbfgsb: SciPy's bounded quasi-Newton L-BFGS-B on the "
        "objective (SLSQP with a total-charge limit); least_squares: the refinement's "
        "bounded Levenberg-Marquardt on the residuals r_gen - r_des with their exact "
        "Jacobian (Gauss-Newton: fast where the target can be printed; it minimises "
        "squares whatever objective says)")
    memory: Integer = Field(30, ge=1, le=1000, description="lbfgsb: the number of updates it "
                            "remembers (maxcor; more suits an ill-conditioned design)")
    objective: Literal["squares", "pi"] = Field(
        "squares", description="what is minimised: squares, N sum |r_gen - r_des|^2 / "
        "(sum |r_des|)^2 (smooth, and Pi^2 where every droplet misses by the same), or pi "
        "itself (not differentiable where a droplet hits its target exactly)")
    tolerance: Finite = Field(0.0, ge=0.0, description="stop a start once Pi is below this")


class HybridSettings(_Table):
    """The hybrid optimizer: a global search on the scalar parameters, then the gradient."""

    first: Literal["ga", "cma"] = Field(
        "cma", description="the first stage, on the scalar parameters with every table at "
        "its start: the GA ([ga] settings) or CMA-ES (at most population x generations "
        "evaluations)")


class DesignFile(_Table):
    """A whole design file (see the module docstring)."""

    name: str = "design"
    description: str = ""
    scenario: str = "assignment"
    set: list[str] = Field(default_factory=list, description="scenario overrides")
    objective: Objective = Objective()
    parameters: dict[str, tuple[Finite, Finite] | ArrayParameter]
    ga: GASettings = GASettings()
    refine: RefineSettings = RefineSettings()
    gradient: GradientSettings = GradientSettings()
    hybrid: HybridSettings = HybridSettings()

    @model_validator(mode="after")
    def _parameters_given(self) -> DesignFile:
        if not self.parameters:
            raise ValueError("parameters: name at least one free parameter with [low, high]")
        for name, value in self.parameters.items():
            if isinstance(value, ArrayParameter):
                _check_array(name, value)
                continue
            _check_bounds(f"parameters.{name}: bounds", *value)
        if all(n in self.parameters for n in ARRAY_PARAMETERS) and all(
                isinstance(self.parameters[n], ArrayParameter) for n in ARRAY_PARAMETERS):
            raise ValueError("parameters: design bed.pixel_charge as a table or "
                             "bed.pixel_mask, not both")
        if isinstance(self.parameters.get("bed.pixel_mask"), tuple):
            raise ValueError("parameters.bed.pixel_mask: the mask is a table: give "
                             "{bounds = [0.0, 1.0]}")
        return self


def _check_bounds(where: str, low: float, high: float) -> None:
    """Refuse bounds that are not finite with low < high and a finite width."""
    if not (low < high and math.isfinite(high - low)):
        raise ValueError(f"{where} must be finite with low < high and a finite width "
                         f"high - low (got [{low}, {high}])")


def _check_array(name: str, value: ArrayParameter) -> None:
    low, high = value.bounds
    if name not in ARRAY_PARAMETERS:
        raise ValueError(f"parameters.{name}: only {' and '.join(ARRAY_PARAMETERS)} can be "
                         "tables (a free parameter is otherwise [low, high])")
    _check_bounds(f"parameters.{name}.bounds:", low, high)
    if name == "bed.pixel_mask":
        if not 0.0 <= low < high <= 1.0:
            raise ValueError(f"parameters.{name}.bounds: a relaxed mask lies within [0, 1] "
                             f"(got [{low}, {high}])")
        if value.total is not None:
            raise ValueError(f"parameters.{name}.total: a total-charge limit belongs to "
                             "bed.pixel_charge as a table")
    if value.start is not None and not low <= value.start <= high:
        raise ValueError(f"parameters.{name}.start: {value.start} lies outside the bounds "
                         f"[{low}, {high}]")
    if value.total is not None and low < 0.0 < high:
        raise ValueError(f"parameters.{name}.total: with a total-charge limit the bounds "
                         f"must not change sign (got [{low}, {high}]), so that sum |q_p| is "
                         "linear")


@dataclass(frozen=True)
class ArraySpec:
    """Where a table's n x n values sit in a design vector.

    Attributes
    ----------
    name : ``bed.pixel_charge`` or ``bed.pixel_mask``
    n : pixels per side
    first : column of value [0][0]; value [z][x] is column ``first + n z + x``
    start : the value every pixel starts from
    total : limit on sum |q_p| (C), or None
    """

    name: str
    n: int
    first: int
    start: float
    total: float | None = None

    @property
    def columns(self) -> slice:
        """The table's columns of a design vector."""
        return slice(self.first, self.first + self.n * self.n)

    @property
    def is_mask(self) -> bool:
        """Whether this is the relaxed on/off mask."""
        return self.name == "bed.pixel_mask"


def element_names(name: str, n: int) -> list[str]:
    """``name[z][x]`` for every pixel, z (rows) outer: the layout of a scenario table."""
    return [f"{name}[{z}][{x}]" for z in range(n) for x in range(n)]


@dataclass(frozen=True)
class DesignSpace:
    """Named parameters with box bounds.

    Attributes
    ----------
    names : tuple of str
        Scenario fields, as for ``--set`` (``"arm.rates[0]"``).
    lower, upper : (d,) float
    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    arrays: tuple[ArraySpec, ...] = ()

    @property
    def scalar_columns(self) -> np.ndarray:
        """Columns of the parameters that are not values of a table, (k,) int."""
        inside = np.zeros(self.size, dtype=bool)
        for spec in self.arrays:
            inside[spec.columns] = True
        return np.flatnonzero(~inside)

    def array(self, name: str) -> ArraySpec | None:
        """The table parameter called ``name``, if the space has it."""
        return next((a for a in self.arrays if a.name == name), None)

    def table_of(self, name: str) -> ArraySpec | None:
        """The table parameter whose entry ``name`` is (``"bed.pixel_charge[2][3]"``), or
        None for a scalar parameter."""
        return next((a for a in self.arrays if name.startswith(f"{a.name}[")), None)

    def rounded(self, x: np.ndarray) -> np.ndarray:
        """The design with a relaxed mask rounded to off (0) and on (1) at 1/2."""
        x = np.array(x, dtype=float)
        for spec in self.arrays:
            if spec.is_mask:
                x[spec.columns] = (x[spec.columns] >= 0.5).astype(float)
        return x

    def table(self, x: np.ndarray, name: str) -> np.ndarray:
        """A table parameter's values as (n, n), ``[z][x]``."""
        spec = self.array(name)
        if spec is None:
            raise KeyError(name)
        return np.asarray(x, dtype=float)[spec.columns].reshape(spec.n, spec.n)

    @property
    def size(self) -> int:
        """Number of free parameters d."""
        return len(self.names)

    @property
    def width(self) -> np.ndarray:
        """upper - lower, (d,)."""
        return self.upper - self.lower

    def as_dict(self, x: np.ndarray) -> dict[str, float]:
        """A design (d,) by parameter name."""
        return {name: float(v) for name, v in zip(self.names, x, strict=True)}

    def apply(self, scenario: Scenario, x: np.ndarray) -> Scenario:
        """The scenario with the design's values set (validated).

        A charge table becomes ``bed.pixel_charge`` (n x n); a relaxed mask m multiplies
        the pixel charge (the design's ``bed.pixel_charge`` if free, else the scenario's):
        pixel (z, x) carries ``m[z][x]`` times it.
        """
        if not self.arrays:
            return scenario.with_overrides(self.as_dict(x))
        x = np.asarray(x, dtype=float)
        overrides: dict[str, Any] = {self.names[i]: float(x[i]) for i in self.scalar_columns}
        for spec in self.arrays:
            values = x[spec.columns].reshape(spec.n, spec.n)
            if spec.is_mask:
                base = overrides.get("bed.pixel_charge", scenario.bed.pixel_charge)
                values = np.broadcast_to(np.asarray(base, dtype=float), values.shape) * values
            overrides["bed.pixel_charge"] = values.tolist()
        return scenario.with_overrides(overrides)


@dataclass(frozen=True)
class Design:
    """A loaded design: the file's settings, its scenario and its space."""

    spec: DesignFile
    scenario: Scenario
    space: DesignSpace

    def digest(self, stopping: bool = True) -> str:
        """SHA-256 of the resolved design (settings and scenario), for checkpoints.

        With ``stopping=False`` the GA's stopping rule (``ga.generations``,
        ``ga.tolerance``) and the refinement's settings are left out: they decide when
        the GA stops and what follows it, not the generations it makes, so a GA run can
        be resumed with more generations."""
        spec = self.spec.model_dump(mode="json")
        if not stopping:
            spec["ga"] = {k: v for k, v in spec["ga"].items() if k not in ("generations",
                                                                          "tolerance")}
            spec.pop("refine", None)
        text = json.dumps({"spec": spec, "scenario": self.scenario.to_dict()}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()

    def with_settings(self, ga: dict[str, Any] | None = None,
                      refine: dict[str, Any] | None = None,
                      gradient: dict[str, Any] | None = None,
                      hybrid: dict[str, Any] | None = None) -> Design:
        """A copy with some GA, refinement, gradient or hybrid settings replaced
        (validated)."""
        data = self.spec.model_dump(mode="python")
        for key, values in (("ga", ga), ("refine", refine), ("gradient", gradient),
                            ("hybrid", hybrid)):
            data[key].update({k: v for k, v in (values or {}).items() if v is not None})
        spec = _validate(data)
        return Design(spec=spec, scenario=self.scenario, space=self.space).checked()

    def checked(self) -> Design:
        """This design, once its batch of designs fits in ``numerics.max_memory``.

        The full model integrates a whole population at once: about 25 float64 per
        droplet and design (states, outcomes, distances).

        Raises
        ------
        InputError
            The batch would need more memory than the scenario allows.
        """
        if self.spec.objective.model != "full":
            return self
        from robotprint.scenario import GIB

        sc = self.scenario
        need = 25 * 8 * self.spec.ga.population * sc.droplet_count() / GIB
        if need > sc.numerics.max_memory:
            raise InputError(
                f"ga.population: {self.spec.ga.population} strings of {sc.droplet_count()} "
                f"droplets need about {need:.3g} GiB, more than numerics.max_memory = "
                f"{sc.numerics.max_memory:g} GiB; use fewer strings or raise "
                "numerics.max_memory (--set numerics.max_memory=...)")
        return self


def _validate(data: dict[str, Any]) -> DesignFile:
    parameters = data.get("parameters")
    for name, value in (parameters.items() if isinstance(parameters, dict) else ()):
        if (isinstance(value, dict) and value and "." not in name
                and not set(value) & set(ArrayParameter.model_fields)):
            # TOML reads an unquoted numerics.dt = [...] as a table numerics = {dt = [...]}
            inner = next(iter(value))
            raise InputError(f"design: parameters.{name}: a table of {', '.join(value)}; "
                             f"write a parameter's name in quotes, \"{name}.{inner}\" = ... "
                             "(TOML reads an unquoted dotted name as a table)")
    try:
        return DesignFile.model_validate(data)
    except ValidationError as exc:
        raise InputError(f"design: {describe_validation_error(exc, DesignFile)}") from None


def load_design(name_or_path: str | Path, overrides: list[str] | None = None) -> Design:
    """Load a design preset (``"part2"``, ``"section2.2"``) or a design TOML file.

    Parameters
    ----------
    name_or_path : str or Path
    overrides : list of str, optional
        Scenario overrides applied after the file's own ``set`` list.

    Raises
    ------
    InputError
        Broken file, unknown parameter, inverted or empty bounds, bad settings.
    """
    data, _ = read_toml(name_or_path, kind="design")
    if "parameters" not in data and "scenario" not in data and set(data) & set(
            Scenario.model_fields) - {"name", "description"}:
        raise InputError(f"design: '{name_or_path}' is a scenario file, not a design: a design "
                         "names its [parameters] and the scenario they vary (scenario = "
                         "'my_printer.toml'); robotprint show part2 shows one")
    spec = _validate(data)
    base = Path(name_or_path).parent if Path(name_or_path).suffix == ".toml" else Path(".")
    scenario_ref = spec.scenario
    if scenario_ref.endswith(".toml") and not Path(scenario_ref).is_absolute():
        scenario_ref = str(base / scenario_ref)
    scenario = load_scenario(scenario_ref, [*spec.set, *(overrides or [])])
    if spec.objective.scheme is not None:
        scenario = scenario.with_overrides({"numerics.scheme": spec.objective.scheme})
    names: list[str] = []
    lower: list[float] = []
    upper: list[float] = []
    arrays: list[ArraySpec] = []
    for name, value in spec.parameters.items():
        if isinstance(value, ArrayParameter):
            arrays.append(_array_spec(name, value, spec, scenario, len(names)))
            count = arrays[-1].n ** 2
            names += element_names(name, arrays[-1].n)
            lower += [value.bounds[0]] * count
            upper += [value.bounds[1]] * count
        else:
            names.append(name)
            lower.append(value[0])
            upper.append(value[1])
    space = DesignSpace(tuple(names), np.array(lower, dtype=float),
                        np.array(upper, dtype=float), tuple(arrays))
    resolved = scenario.to_dict()
    for name in (n for n, v in spec.parameters.items() if not isinstance(v, ArrayParameter)):
        # first whether it names a real field at all, then the objective
        _check_real_field(name, resolved)
        for value in (spec.parameters[name][0], spec.parameters[name][1]):
            try:
                scenario.with_overrides({name: value})
            except InputError as exc:
                said = str(exc).removeprefix("scenario: ")  # most often it names the field
                raise InputError(f"design: parameters.{said}" if said.startswith(name)
                                 else f"design: parameters.{name}: {said}") from None
        if spec.objective.model == "freefall" and not name.startswith(KINEMATIC_PREFIXES):
            raise InputError(f"design: parameters.{name}: the freefall objective depends only on "
                             "arm.* and extrusion.velocity[i]")
    return Design(spec=spec, scenario=scenario, space=space).checked()


def _array_spec(name: str, value: ArrayParameter, spec: DesignFile, scenario: Scenario,
                first: int) -> ArraySpec:
    """A table parameter checked against its scenario."""
    n = scenario.bed.pixels
    if spec.objective.model != "full":
        raise InputError(f"parameters.{name}: a table of the bed acts through the field, "
                         "which the freefall objective leaves out; use objective.model = "
                         "'full'")
    if n * n > MAX_ARRAY_VALUES:
        raise InputError(f"parameters.{name}: bed.pixels = {n} makes {n * n} free values, "
                         f"more than {MAX_ARRAY_VALUES} (n <= 32)")
    if scenario.bed.pixel_mask is not None:
        raise InputError(f"parameters.{name}: the design sets every pixel, so the scenario "
                         "must not switch pixels off; remove its bed.pixel_mask or "
                         "bed.pattern")
    low, high = value.bounds
    start = 0.5 * (low + high) if value.start is None else value.start
    return ArraySpec(name, n, first, float(start), value.total)


def free_parameters_overridden(space: DesignSpace,
                               overrides: list[str]) -> list[tuple[str, list[str]]]:
    """The overrides that set free parameters of the design, and which.

    An override names a parameter when its key is the parameter's name or a part of it
    (``arm.rates`` names ``arm.rates[0]``; ``bed.pixel_charge`` every pixel's entry).

    Parameters
    ----------
    space : DesignSpace
    overrides : list of str
        ``"section.key[i]=value"`` strings, as for ``--set``.

    Returns
    -------
    list of (key, names)
        Each such override's key and the parameters it sets, in the space's order.
    """
    from robotprint.scenario import _split_key, parse_override

    found = []
    for text in overrides:
        key = parse_override(text)[0]
        tokens = _split_key(key)
        names = [name for name in space.names
                 if _split_key(name)[:len(tokens)] == tokens]
        if names:
            found.append((key, names))
    return found


def _check_real_field(name: str, resolved: dict[str, Any]) -> None:
    """Refuse a free parameter that is not a real number (an integer, a flag, a table)."""
    from robotprint.scenario import _split_key

    value: Any = resolved
    try:
        for token in _split_key(name):
            value = value[token]
    except (KeyError, IndexError, TypeError):
        return  # an optional field left out, or no such field: the override check says
    if isinstance(value, bool | int):
        kind = "a true/false field" if isinstance(value, bool) else "an integer field"
        raise InputError(f"design: parameters.{name}: {kind} cannot be a free parameter (the "
                         "optimizers vary real numbers); fix its value in the scenario or "
                         "in the design's set = [...] list")
    if isinstance(value, list):
        raise InputError(f"design: parameters.{name}: a free parameter is one number; name one "
                         f"element, such as {name}[0]")
    if not isinstance(value, float):
        raise InputError(f"design: parameters.{name}: only a real-valued field can be a free "
                         f"parameter (this one holds {type(value).__name__} values)")
