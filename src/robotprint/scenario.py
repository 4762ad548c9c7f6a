"""The typed, validated description of one printer: arm, droplet, material, bed, air, fields.

A scenario is read from TOML (a file, or a preset name such as ``assignment``), validated
field by field, and written back to TOML. Every field carries its unit in its description;
``docs/scenario.md`` lists them all. Coordinates: y is vertical, the bed is the plane
y = 0, x-z is the bed.

Overrides such as ``arm.rates[0]=15.5`` (the command line's ``--set``) are applied to the
fully resolved scenario and the result is validated again, so an override can never
produce a scenario that a file could not.
"""

from __future__ import annotations

import datetime
import difflib
import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from types import UnionType
from typing import Annotated, Any, Literal, NamedTuple, Union, get_args, get_origin

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    Strict,
    StrictBool,
    ValidationError,
    model_validator,
)

from robotprint.errors import InputError

#: Every float of a scenario (and of a design file) is finite and strict: a string such
#: as "0.002" or a bool is not a number, inf and nan are refused (an integer is accepted).
Finite = Annotated[float, Strict(), Field(allow_inf_nan=False)]
#: Integers are strict too: true is not 1 and 1e9 (a float) is not an integer.
Integer = Annotated[int, Strict()]
Vec3 = tuple[Finite, Finite, Finite]
Pair = tuple[Finite, Finite]
NonNegative = Annotated[Finite, Field(ge=0.0)]
Positive = Annotated[Finite, Field(gt=0.0)]
PositivePair = tuple[Positive, Positive]
#: Absolute temperatures, K: above 0 and at most 10^4 K (hotter than any melt; the
#: radiative loss grows as theta^4 and would overflow the thermal model).
Temperature = Annotated[Finite, Field(gt=0.0, le=1e4)]

#: Shorthand on/off layouts of the pixel grid (see :func:`pattern_mask`).
PATTERNS = ("all", "checkerboard", "cross", "ring", "border", "diagonal")

#: Bytes per GiB, for ``numerics.max_memory``.
GIB = 2.0**30


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


class Arm(_Section):
    """The three-link arm (links 1 and 2 turn in the x-y plane, link 3 in the x-z plane)."""

    base: Vec3 = Field((0.0, 0.5, 0.0), description="fixed arm end position r_0, m")
    link_lengths: tuple[NonNegative, NonNegative, NonNegative] = Field(
        (0.3, 0.2, 0.08), description="link lengths L1, L2, L3, m"
    )
    initial_angles: Vec3 = Field(
        (math.pi / 2, 0.0, 0.0), description="link angles theta_j at t = 0, rad"
    )
    rates: Vec3 = Field((0.2, -0.2, 10.0), description="constant angular rates, rad/s")


class Extrusion(_Section):
    """The droplet's velocity relative to the moving dispenser."""

    velocity: Vec3 = Field((0.0, -1.2, 0.0), description="relative extrusion velocity, m/s")


class Droplet(_Section):
    """Size and initial state of every droplet."""

    radius: Annotated[Finite, Field(ge=1e-9, le=1.0)] = Field(
        0.001, description="droplet radius R, m, in [1e-9, 1]"
    )
    initial_temperature: Temperature = Field(
        400.0, description="temperature at release (the robot's), K, in (0, 1e4]"
    )
    magnetic_coefficient: Finite = Field(
        0.0, description="gamma in F = grad(gamma B.B), J/T^2 per droplet"
    )


class Material(_Section):
    """The two-phase mixture; phase 2 is the particles, phase 1 the binder."""

    density: PositivePair = Field((2000.0, 7000.0), description="rho_1, rho_2, kg/m^3")
    heat_capacity: PositivePair = Field((1000.0, 1000.0), description="C_1, C_2, J/(kg K)")
    conductivity: PositivePair = Field((10.0, 20.0), description="k_1, k_2, W/(m K)")
    charge_density: Pair = Field((0.0, 1e-3), description="q_1, q_2 charge capacity, C/m^3")
    volume_fraction: Annotated[Finite, Field(ge=0.0, le=1.0)] = Field(
        0.25, description="volume fraction nu_2 of phase 2, in [0, 1]"
    )
    conductivity_bound: Literal["lower", "upper"] = Field(
        "lower", description="which Hashin-Shtrikman bound gives the conductivity"
    )
    emissivity: Annotated[Finite, Field(ge=0.0, le=1.0)] = Field(
        0.75, description="radiative efficiency, in [0, 1]"
    )
    thermal_mass_rule: Literal["module", "exact"] = Field(
        "module", description="m C: 'module' = (mixed density)(mixed C) V as the course "
        "module writes it, 'exact' = sum of nu_k rho_k C_k V (see docs/errata.md)")


def pattern_mask(pattern: str, n: int) -> list[list[bool]]:
    """The n x n on/off table ``[z][x]`` of a shorthand bed pattern.

    Parameters
    ----------
    pattern : {"all", "checkerboard", "cross", "ring", "border", "diagonal"}
        ``all``: every pixel on. ``checkerboard``: pixel (i, j) on when i + j is even
        (the corner pixels are on). ``cross``: the middle row and column (the middle two
        of each when n is even). ``ring``: the pixels whose centre lies within 0.75
        pixel spacings of the circle of radius 0.7 (n - 1) / 2 spacings about the
        grid's centre. ``border``: the outermost rows and columns. ``diagonal``: both
        diagonals (an X).
    n : int
        Pixels per side (``bed.pixels``).

    Returns
    -------
    list of list of bool
        ``table[z][x]``, the layout of ``bed.pixel_mask``.
    """
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    centre = (n - 1) / 2
    middle = {int(math.floor(centre)), int(math.ceil(centre))}
    if pattern == "all":
        on = np.ones((n, n), dtype=bool)
    elif pattern == "checkerboard":
        on = (i + j) % 2 == 0
    elif pattern == "cross":
        on = np.isin(i, list(middle)) | np.isin(j, list(middle))
    elif pattern == "ring":
        r = np.hypot(i - centre, j - centre)
        on = np.abs(r - 0.7 * centre) < 0.75
    elif pattern == "border":
        on = (i == 0) | (j == 0) | (i == n - 1) | (j == n - 1)
    elif pattern == "diagonal":
        on = (i == j) | (i + j == n - 1)
    else:
        raise ValueError(f"bed.pattern: '{pattern}' is not one of {' | '.join(PATTERNS)}")
    return on.tolist()


class Bed(_Section):
    """The substrate: a square grid of n x n charged point pixels in the plane y = 0."""

    size: Positive = Field(0.8, description="side of the pixel grid (centred at the origin), m")
    pixels: Annotated[Integer, Field(ge=1, le=1000)] = Field(
        10, description="pixels per side n (n x n grid), in [1, 1000]"
    )
    pixel_charge: Finite | list[list[Finite]] = Field(
        -8e-5, description="charge of each pixel, C: one number, or an n x n table [z][x]"
    )
    pattern: Literal["all", "checkerboard", "cross", "ring", "border", "diagonal"] | None = (
        Field(None, description="shorthand for pixel_mask: all | checkerboard (i + j even) | "
              "cross (middle rows and columns) | ring | border | diagonal (both diagonals); "
              "give pattern or pixel_mask, not both")
    )
    pixel_mask: list[list[StrictBool]] | None = Field(
        None, description="n x n table [z][x] of on (true) / off (false) pixels; all on if "
        "absent (or from bed.pattern)"
    )
    temperature: Temperature = Field(
        300.0, description="substrate temperature theta_sub, K, in (0, 1e4]"
    )
    softening_length: NonNegative = Field(
        1e-6,
        description="core radius a in |r - r_p|^2 + a^2 (keeps the field finite at a pixel), m",
    )
    deposit_charge_decay: Positive | None = Field(
        None, description="physics.interactions = 'coulomb': time constant tau of a deposited "
        "droplet's charge, q(t) = q exp(-(t - t_landed) / tau), s; absent: it keeps its charge")

    @model_validator(mode="before")
    @classmethod
    def _mask_from_pattern(cls, data: Any) -> Any:
        if not isinstance(data, Mapping) or data.get("pattern") is None:
            return data
        if data.get("pixel_mask") is not None:
            raise ValueError("bed.pattern: give bed.pattern or bed.pixel_mask, not both")
        n = data.get("pixels", cls.model_fields["pixels"].default)
        if (isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= 1000
                and data["pattern"] in PATTERNS):
            return {**data, "pixel_mask": pattern_mask(data["pattern"], n)}
        return data  # the field validators say what is wrong

    @model_validator(mode="after")
    def _tables_are_n_by_n(self) -> Bed:
        n = self.pixels
        for name in ("pixel_charge", "pixel_mask"):
            table = getattr(self, name)
            if isinstance(table, list) and (len(table) != n or any(len(r) != n for r in table)):
                hint = (" or a bed.pattern, which makes one of that size" if name == "pixel_mask"
                        else " or one number for every pixel")
                raise ValueError(f"bed.{name}: a table must be {n} x {n} (bed.pixels = {n}); "
                                 f"with a new bed.pixels give a new table{hint}")
        return self


class Air(_Section):
    """The surrounding medium."""

    velocity: Vec3 = Field((0.5, 0.0, 0.5), description="air velocity v^f, m/s")
    density: Positive = Field(1.225, description="rho_a, kg/m^3")
    viscosity: Positive = Field(1.8e-5, description="mu_f, Pa s")
    temperature: Temperature = Field(
        325.0, description="ambient temperature theta_amb, K, in (0, 1e4]"
    )
    conductivity: Positive = Field(0.026, description="air conductivity k_f, W/(m K)")
    heat_capacity: Positive = Field(1005.0, description="air heat capacity c_p, J/(kg K)")


class Fields(_Section):
    """External fields over the bed."""

    gravity: Vec3 = Field((0.0, -9.81, 0.0), description="gravitational acceleration, m/s^2")
    magnetic_field: Vec3 = Field((0.0, 0.0, 0.0), description="B at the origin, T")
    magnetic_gradient: tuple[Vec3, Vec3, Vec3] = Field(
        ((0.0, 0.0, 0.0),) * 3, description="dB_i/dx_j (row i, column j), T/m; B(r) = B0 + G r"
    )
    electric_field: Vec3 = Field(
        (0.0, 0.0, 0.0), description="uniform external field E^ext (physics.external_field = "
        "'uniform'), V/m")


class Physics(BaseModel):
    """Which submodel fills each slot; 'off' switches a slot off (see docs/physics.md).

    The slots and their options are those registered (:mod:`robotprint.physics.registry`):
    a slot the table does not name takes its default.
    """

    model_config = ConfigDict(extra="allow", frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _resolve(cls, data: Any) -> dict[str, str]:
        # imported here: the registry loads the compiled laws, which `import robotprint`
        # does not need
        from robotprint.physics.registry import resolve

        if not isinstance(data, dict):
            raise ValueError("physics: must be a table of slot = option")
        return resolve(data)

    def choices(self) -> dict[str, str]:
        """Every slot's option."""
        return dict(self.model_dump())


class Thermal(_Section):
    """Parameters of the lumped thermal model."""

    convection_coefficient: NonNegative = Field(
        100.0, description="h when physics.convection = 'fixed', W/(m^2 K)"
    )
    drag_heating_efficiency: Annotated[Finite, Field(ge=0.0, le=1.0)] = Field(
        1.0, description="gamma in H_drag = gamma 1/2 rho_a C_D |u|^3 A_D, in [0, 1] (the "
        "theory gives only the range; 1: all the drag's work heats the drop, which on the "
        "`assignment` preset lands at most 1.3e-3 K warmer than with 0)"
    )
    contact_depth: Positive | None = Field(
        None,
        description="distance d from the landed drop's centre to the bed, m; "
        "default L/2 = 2R/3 (the drop becomes a cylinder of height L = 4R/3)",
    )


class Contact(_Section):
    """Contact of a droplet with the bed and with earlier deposits
    (``physics.deposition = "stack"``; see docs/physics.md)."""

    capture: Literal["contact", "rest"] = Field(
        "contact", description="contact: a droplet sticks where it first touches the bed or a "
        "deposit (the module's rule, lifted to 3D); rest: it moves under the contact forces "
        "below until it comes to rest (step a tenth of sqrt(m/k))")
    law: Literal["linear", "hertz"] = Field(
        "linear", description="normal spring: linear (contact.stiffness) or Hertz "
        "(contact.youngs_modulus)")
    stiffness: Positive = Field(100.0, description="linear normal spring k, N/m")
    youngs_modulus: Positive = Field(
        1e6, description="Hertz: effective modulus E* in F = 4/3 E* sqrt(R_eff) delta^1.5, Pa")
    restitution: Annotated[Finite, Field(gt=0.0, le=1.0)] = Field(
        0.1, description="coefficient of restitution e of a contact without adhesion (the "
        "normal dashpot is chosen to give it), in (0, 1]")
    friction: NonNegative = Field(
        0.5, description="Coulomb friction coefficient mu capping the tangential force")
    adhesion: NonNegative = Field(
        0.0, description="adhesion force F_a pulling touching droplets together, N")
    rest_speed: Positive = Field(
        1e-3, description="capture = rest: a touching droplet slower than this, with "
        "acceleration below 1e-3 g, for 80 steps in a row (more than a contact's period) "
        "comes to rest, m/s")


class Numerics(_Section):
    """Time stepping, and the limits a run must stay within."""

    dt: Positive = Field(1e-3, description="time step; droplets are released on this clock, s")
    duration: Positive = Field(3.0, description="extrusion time T, s")
    settling_time: NonNegative | None = Field(
        None, description="extra time after the last release, s; default 0.2 T (the printed "
        "solution's); "
        "at least one step dt"
    )
    release_interval: Annotated[Integer, Field(ge=1)] = Field(
        1, description="release a droplet every k steps"
    )
    scheme: str = Field(
        "dopri5", description="time-stepping scheme: dopri5 | rk4 | seed, or a registered one "
        "(see docs/schemes.md)"
    )
    tolerance: Positive = Field(
        1e-7, description="dopri5: local error tolerance per step, m in position, m/s in velocity"
    )
    domain_radius: Positive = Field(
        100.0, description="a droplet farther than this from the origin has left the domain, m"
    )
    max_steps: Annotated[Integer, Field(ge=10, le=10**9)] = Field(
        200_000, description="steps one droplet may take, in [10, 1e9]"
    )
    field_precision: Literal["double", "single"] = Field(
        "double", description="seed scheme: sum the pixel field in double or single "
        "precision (single: ~1e-7 relative field error, ~2.5x faster field)")
    field_solver: Literal["direct", "fast", "auto"] = Field(
        "auto", description="the bed's field: direct (sum over every pixel); fast "
        "(precomputed far field and the pixels near each point: a cost per step that does "
        "not grow with the pixels; landing points within about 3e-9 m of direct, tested to "
        "1e-7 m); auto (fast from 1024 pixels that are on, 2048 with field_precision = "
        "single, else direct); see docs/scale.md")
    field_degree: Annotated[Integer, Field(ge=2, le=14)] = Field(
        8, description="fast field solver: total degree of the far-field polynomials, in "
        "[2, 14]; each degree more divides the field's error by about 5 (8: about 1e-7 of "
        "the bed's field; from 9 the single-precision tables floor it near 4e-8)")
    max_droplets: Annotated[Integer, Field(ge=1)] = Field(
        10_000_000, description="refuse a run that releases more droplets than this "
        "(duration / (dt release_interval)); raise it for a bigger run")
    max_memory: Annotated[Finite, Field(gt=0.0)] = Field(
        8.0, description="refuse a run whose arrays would need more memory than this, GiB "
        "(checked before the run starts); raise it on a bigger machine")

    @model_validator(mode="after")
    def _scheme_is_registered(self) -> Numerics:
        from robotprint.integrate.schemes import SCHEMES  # see Physics._resolve

        if self.scheme not in SCHEMES:
            raise ValueError(f"numerics.scheme: '{self.scheme}' is not one of "
                             f"{' | '.join(SCHEMES)}")
        return self

    @model_validator(mode="after")
    def _droplet_count_fits(self) -> Numerics:
        ratio = self.duration / self.dt
        count = ratio / min(self.release_interval, 2**62)  # an int beyond 1e308 is no float
        if not math.isfinite(ratio) or count > self.max_droplets:
            shown = f"{count:.3g}" if math.isfinite(count) else "too many"
            memory = (f" (about {_BYTES_PER_DROPLET * count / GIB:.3g} GiB of memory)"
                      if math.isfinite(count) else "")
            raise ValueError(
                f"numerics.dt: dt = {self.dt:g} s over numerics.duration = {self.duration:g} s "
                f"releases {shown} droplets, more than numerics.max_droplets = "
                f"{self.max_droplets}; raise numerics.max_droplets{memory} or release fewer"
            )
        if self.release_steps < self.release_interval:
            if self.release_steps == 0:
                raise ValueError(f"numerics.duration: {self.duration:g} s is shorter than one "
                                 f"step of numerics.dt = {self.dt:g} s, so no droplet is "
                                 "released")
            digits = str(self.release_interval)
            shown = digits if len(digits) <= 20 else f"about 1e{len(digits) - 1}"
            raise ValueError(
                f"numerics.release_interval: {shown} steps of numerics.dt = {self.dt:g} s "
                f"outlast numerics.duration = {self.duration:g} s, so no droplet is released; "
                f"give at most {self.release_steps}, or a longer duration"
            )
        settling = self.settling
        steps = (self.duration + settling) / self.dt
        if not steps <= MAX_TOTAL_STEPS:  # beyond, the step count overflows or loses steps
            shown = f"{steps:.3g}" if math.isfinite(steps) else "too many"
            blamed = ("numerics.settling_time" if self.settling_time is not None
                      and self.settling_time > self.duration else "numerics.dt")
            raise ValueError(
                f"{blamed}: numerics.duration = {self.duration:g} s and a settling time of "
                f"{settling:g} s make {shown} steps of dt = {self.dt:g} s, more than "
                f"2^53 = {MAX_TOTAL_STEPS:.3g}"
            )
        if self.total_steps <= self.release_steps:
            raise ValueError(
                f"numerics.settling_time: must leave at least one step dt = {self.dt:g} s "
                "after the last release (the last droplet needs time to fly)"
            )
        return self

    @property
    def release_steps(self) -> int:
        """Number of steps of the extrusion clock, round(T / dt)."""
        return int(round(self.duration / self.dt))

    @property
    def settling(self) -> float:
        """The settling time in effect, s: ``settling_time``, or 0.2 T when it is not set."""
        return 0.2 * self.duration if self.settling_time is None else self.settling_time

    @property
    def total_steps(self) -> int:
        """Steps of the whole run, extrusion plus settling: round((T + settling) / dt)."""
        return int(round((self.duration + self.settling) / self.dt))


#: Most perturbed prints per setting of the tolerance study (``robotprint tolerance``).
MAX_SAMPLES = 100_000

#: Most steps a run may count, T + settling over dt: 2^53, beyond which a float64 step
#: count skips whole steps.
MAX_TOTAL_STEPS = float(2**53)

#: Memory a droplet needs in a run without recorded trajectories, bytes: its initial and
#: final states, outcome arrays and the result's copies (about 45 float64).
_BYTES_PER_DROPLET = 45 * 8


class Scenario(_Section):
    """One printer, complete and validated. See :func:`load_scenario`.

    Change one in code with :meth:`replace` (whole fields, by section) or
    :meth:`with_overrides` (``"section.key[i]"`` keys); both validate the result.
    """

    name: str = Field("custom", description="a short name for reports")
    description: str = Field("", description="free text")
    arm: Arm = Arm()
    extrusion: Extrusion = Extrusion()
    droplet: Droplet = Droplet()
    material: Material = Material()
    bed: Bed = Bed()
    air: Air = Air()
    fields: Fields = Fields()
    physics: Physics = Field(default_factory=lambda: Physics())
    thermal: Thermal = Thermal()
    contact: Contact = Contact()
    numerics: Numerics = Field(default_factory=lambda: Numerics())
    custom: dict[str, float] = Field(
        default_factory=dict, description="values read by registered submodels (their "
        "parameters, with the units they document); a selected submodel's defaults fill in")

    @model_validator(mode="before")
    @classmethod
    def _custom_parameters(cls, data: Any) -> Any:
        """Fill the defaults of the selected submodels' parameters; refuse unknown ones."""
        from robotprint.physics.registry import declared_parameters  # see Physics._resolve

        if not isinstance(data, dict):
            return data
        physics = data.get("physics", {})
        if isinstance(physics, Physics):
            physics = physics.choices()
        if not isinstance(physics, dict):
            return data
        try:
            declared = declared_parameters(physics)
        except ValueError:
            return data  # the physics table's own validation reports it
        custom = data.get("custom", {})
        if not isinstance(custom, dict):
            return data
        for key in custom:
            if key not in declared:
                raise ValueError(f"custom.{key}: no selected submodel reads it"
                                 + (f" (they read {', '.join(declared)})" if declared else ""))
        return {**data, "custom": {**declared, **custom}}

    @model_validator(mode="after")
    def _dispenser_starts_above_bed(self) -> Scenario:
        from robotprint.physics.kinematics import dispenser_state

        position, _ = dispenser_state(self.arm, np.zeros(1))
        if not position[0, 1] > 0.0:
            raise ValueError(
                f"arm: the dispenser starts at y = {position[0, 1]:.6g} m, below the bed; "
                "arm.base, arm.link_lengths and arm.initial_angles must put it at y > 0"
            )
        return self

    @model_validator(mode="after")
    def _derived_quantities_are_finite(self) -> Scenario:
        _check_derived(self)
        need = memory_needed(self) / GIB
        if need > self.numerics.max_memory:
            raise ValueError(
                f"numerics.max_memory: {self.droplet_count()} droplets need about "
                f"{need:.3g} GiB, more than numerics.max_memory = "
                f"{self.numerics.max_memory:g} GiB; release fewer or raise the limit")
        return self

    # ---- derived quantities -------------------------------------------------------------
    def pixel_positions(self) -> np.ndarray:
        """Pixel centres, (n*n, 3) m, on the plane y = 0, as MATLAB's meshgrid(x, z)(:)."""
        n, half = self.bed.pixels, self.bed.size / 2
        line = np.linspace(-half, half, n) if n > 1 else np.zeros(1)
        grid_x, grid_z = np.meshgrid(line, line)
        return np.column_stack(
            [grid_x.ravel(order="F"), np.zeros(n * n), grid_z.ravel(order="F")]
        )

    def pixel_charges(self) -> np.ndarray:
        """Charge of each pixel, (n*n,) C, in the order of :meth:`pixel_positions`."""
        n = self.bed.pixels
        charge = np.broadcast_to(np.asarray(self.bed.pixel_charge, dtype=float), (n, n))
        if self.bed.pixel_mask is not None:
            charge = charge * np.asarray(self.bed.pixel_mask, dtype=float)
        return np.array(charge, dtype=float).ravel(order="F")

    def release_times(self) -> np.ndarray:
        """Release time of each droplet, (N,) s: t_k = k * release_interval * dt, k = 1..N."""
        num = self.numerics
        count = num.release_steps // num.release_interval
        return np.arange(1, count + 1) * num.release_interval * num.dt

    def droplet_count(self) -> int:
        """Number of droplets N the run releases (without allocating their times)."""
        return self.numerics.release_steps // self.numerics.release_interval

    def end_time(self) -> float:
        """Time at which the run stops, s (extrusion plus settling)."""
        return self.numerics.total_steps * self.numerics.dt

    # ---- TOML ---------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A plain, TOML-ready dictionary (absent optional fields are left out; a bed
        given by ``bed.pattern`` keeps the pattern, not the table it stands for)."""
        data = _lists(self.model_dump(mode="python", exclude_none=True))
        if self.bed.pattern is not None:
            data["bed"].pop("pixel_mask", None)
        return data

    def to_toml(self) -> str:
        """The scenario as TOML text, which :func:`load_scenario` reads back unchanged.

        Written as the presets are: a vector on one line, a table of pixels (a list of
        rows) a row a line. A table's optional fields that are not set, which TOML cannot
        write, are named in a comment at its end (``# not set: pattern, pixel_mask``).
        """
        unset = {name: [field for field, value in section if value is None]
                 for name, section in self if isinstance(section, BaseModel)}
        return _toml_text(self.to_dict(), {name: "not set: " + ", ".join(fields)
                                           for name, fields in unset.items() if fields})

    def with_overrides(self, overrides: str | Sequence[str | tuple[str, Any]]
                       | Mapping[str, Any]) -> Scenario:
        """A new scenario with overrides applied and validated.

        Parameters
        ----------
        overrides : str, list of str or of (key, value) pairs, or mapping of str to value
            ``["arm.rates[0]=15.5", "numerics.scheme=seed"]`` (values in TOML syntax, as
            ``--set`` takes them), ``[("numerics.dt", 1e-3)]`` or ``{"arm.rates[0]": 15.5,
            "bed.pattern": "ring"}``.
            A key must name a field (``arm.rates``) or an element (``arm.rates[0]``), not
            a whole section. Setting ``bed.pattern`` replaces ``bed.pixel_mask`` and the
            other way round.

        Raises
        ------
        InputError
            An unknown key, an override of a whole section, or an invalid result.
        """
        if isinstance(overrides, str) or (  # one string would be read a character at a time
                isinstance(overrides, tuple) and len(overrides) == 2
                and isinstance(overrides[0], str) and not isinstance(overrides[1], str)):
            overrides = [overrides]  # one override, or one (key, value) pair
        data = self.to_dict()
        items = (overrides.items() if isinstance(overrides, Mapping)
                 else map(_override, overrides))
        named = set()
        for key, value in items:
            set_path(data, key, _lists(value))
            named.add(key.split("[")[0])
            _one_bed_layout(data, key.split("[")[0], named)
        return scenario_from_dict(data)

    def replace(self, **sections: Mapping[str, Any] | str) -> Scenario:
        """A new scenario with some fields replaced, section by section, and validated.

        For notebooks and scripts: no override strings, values as Python objects::

            sc.replace(arm={"rates": (1.0, 2.0, 3.0)}, numerics={"dt": 1e-4})
            sc.replace(bed={"pattern": "checkerboard", "pixel_charge": -1e-5}, name="grid")

        Parameters
        ----------
        **sections : mapping of field name to value, or str
            For each section (``arm``, ``bed``, ...) the fields to set; the fields not
            named keep their values. ``name`` and ``description`` take a string.
            Tuples, lists and NumPy arrays are all accepted for vectors and tables.

        Raises
        ------
        InputError
            An unknown section or field, or an invalid result (one line naming the field).
        """
        data = self.to_dict()
        for section, value in sections.items():
            info = type(self).model_fields.get(section)
            if info is None:
                raise InputError(unknown_key(section, section,
                                             list(type(self).model_fields), "section"))
            model = info.annotation
            if not (isinstance(model, type) and issubclass(model, _Section)):
                data[section] = _lists(value)
                continue
            if not isinstance(value, Mapping):
                raise InputError(f"{section}: give a mapping of field names to values, such "
                                 f"as {section}={{'{next(iter(model.model_fields))}': ...}}")
            named = set()
            for key, item in value.items():
                if key not in model.model_fields:
                    raise InputError(unknown_key(f"{section}.{key}", key,
                                                 list(model.model_fields)))
                data[section][key] = _lists(item)
                named.add(f"{section}.{key}")
                _one_bed_layout(data, f"{section}.{key}", named)
        return scenario_from_dict(data)


def memory_needed(scenario: Scenario, record_interval: float = 0.0, runs: int = 1) -> float:
    """Memory a run's arrays need, bytes (an estimate, checked before a run starts).

    Parameters
    ----------
    scenario : Scenario
    record_interval : float
        The run records every droplet's state at this flight-time interval, s (0: not).
    runs : int
        Results held at once (with and without the field: 2).
    """
    count = scenario.droplet_count()
    per_droplet = _BYTES_PER_DROPLET
    if record_interval > 0:
        samples = math.ceil(scenario.end_time() / record_interval) + 2
        per_droplet += 7 * 8 * samples
    pixels = scenario.bed.pixels ** 2 * 8 * 8
    return runs * count * per_droplet + pixels


def check_memory(scenario: Scenario, record_interval: float = 0.0, runs: int = 1) -> None:
    """Refuse a run that would need more than ``numerics.max_memory``.

    Raises
    ------
    InputError
        One line: what the run needs, the limit, and how to raise it or need less.
    """
    need = memory_needed(scenario, record_interval, runs) / GIB
    limit = scenario.numerics.max_memory
    if need > limit:
        why = " (recorded trajectories for the animation or the VTK series)" if (
            record_interval > 0) else ""
        raise InputError(
            f"numerics.max_memory: this run needs about {need:.3g} GiB for "
            f"{scenario.droplet_count()} droplets{why}, more than numerics.max_memory = "
            f"{limit:g} GiB; release fewer droplets or raise the limit with --set "
            f"numerics.max_memory={math.ceil(need)}")


def _one_bed_layout(data: dict[str, Any], key: str, named: set[str]) -> None:
    """After setting ``bed.pattern`` drop an inherited ``bed.pixel_mask``, and back; both
    among the keys ``named`` in one call is refused, as in one file."""
    bed = data.get("bed")
    if not isinstance(bed, dict):
        return
    if {"bed.pattern", "bed.pixel_mask"} <= named and (
            bed.get("pattern") is not None and bed.get("pixel_mask") is not None):
        raise InputError("bed.pattern: give bed.pattern or bed.pixel_mask, not both")
    # the other layout goes unless this call named it too (then it is None: kept as given)
    if key == "bed.pattern" and "bed.pixel_mask" not in named:
        bed.pop("pixel_mask", None)
    elif key == "bed.pixel_mask" and "bed.pattern" not in named:
        bed.pop("pattern", None)


def _check_derived(sc: Scenario) -> None:
    """Refuse a scenario whose derived droplet quantities overflow or vanish."""
    from robotprint.physics.materials import droplet_properties

    try:
        props = droplet_properties(sc.droplet, sc.material)
        radius = sc.droplet.radius
        values = [
            ("droplet.radius", "volume", props.volume),
            ("material.density / droplet.radius", "mass", props.mass),
            ("material.density / material.heat_capacity", "thermal mass m C",
             props.thermal_mass),
            ("material.charge_density / material.density", "charge over mass",
             props.charge / props.mass),
            ("droplet.magnetic_coefficient / material.density", "magnetic force over mass",
             sc.droplet.magnetic_coefficient / props.mass),
            ("air.conductivity / air.heat_capacity / air.viscosity", "Prandtl number",
             sc.air.heat_capacity * sc.air.viscosity / sc.air.conductivity),
            ("bed.softening_length", "squared softening length",
             sc.bed.softening_length * sc.bed.softening_length),  # x * x: inf, not an error
            ("numerics.domain_radius", "squared domain radius",
             sc.numerics.domain_radius * sc.numerics.domain_radius),
            ("material.conductivity", "conductance k R", props.conductivity * radius),
        ]
    except (OverflowError, ZeroDivisionError):
        raise ValueError("droplet.radius: the droplet's volume, mass or charge cannot be "
                         "computed in double precision (check droplet.radius and "
                         "material.*)") from None
    for fields, quantity, value in values:
        if not math.isfinite(value):
            raise ValueError(f"{fields}: the droplet's {quantity} overflows ({value}); use "
                             "physical values")
    if not (props.mass > 0.0 and props.thermal_mass > 0.0 and props.volume > 0.0):
        raise ValueError("material.density: the droplet's mass underflows to zero; use "
                         "physical values for droplet.radius and material.*")


def _lists(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _lists(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return _lists(value.tolist())
    if isinstance(value, list | tuple):
        return [_lists(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


# ---- loading and overrides ----------------------------------------------------------------
def preset_names() -> list[str]:
    """Names of the scenario presets shipped with the package."""
    folder = resources.files("robotprint") / "presets"
    return sorted(
        p.name[: -len(".toml")]
        for p in folder.iterdir()
        if p.name.endswith(".toml") and not p.name.startswith("design-")
    )


#: Largest TOML file read, bytes (a 1000 x 1000 pixel table is about 10 MB of text).
MAX_TOML_BYTES = 64 * 2**20


def _toml_text(data: Mapping[str, Any], notes: Mapping[str, str] | None = None) -> str:
    """TOML text of a plain dictionary (tables, lists, numbers, strings, booleans), with
    each list on one line except a list of lists, which takes a line per inner list;
    ``notes`` maps a top-level table's name to a comment closing that table."""
    import tomlkit

    def item(value: Any) -> Any:
        if isinstance(value, Mapping):
            table = tomlkit.table()
            for key, inner in value.items():
                table.add(key, item(inner))
            return table
        if isinstance(value, list) and value and all(isinstance(v, list) for v in value):
            rows = tomlkit.array()
            rows.extend(value)
            rows.multiline(True)
            return rows
        return value

    document = tomlkit.document()
    for key, value in data.items():
        document.add(key, item(value))
        if notes and key in notes and isinstance(value, Mapping):
            document[key].add(tomlkit.comment(notes[key]))
    return tomlkit.dumps(document)


class UnknownPresetError(InputError):
    """A name that is neither a file nor a preset of ``kind``; the message lists the
    presets of ``kinds`` (default: ``kind`` alone)."""

    def __init__(self, name: str, kind: str, kinds: tuple[str, ...] | None = None) -> None:
        self.name, self.kind, self.kinds = name, kind, kinds or (kind,)
        names = {"scenario": preset_names, "design": design_names}
        listed = "; ".join(f"{k + ' ' if len(self.kinds) > 1 else ''}presets: "
                           f"{', '.join(names[k]())}" for k in self.kinds)
        super().__init__(f"{kind}: '{name}' is neither a file nor a preset ({listed})")

    def __reduce__(self) -> tuple:
        # Pickled with its own arguments (the default would call __init__ with the message
        # alone, so a worker's error could not reach the process that started it) and its
        # attributes (notes added on the way among them).
        return type(self), (self.name, self.kind, self.kinds), self.__dict__


def read_toml(name_or_path: str | Path, kind: str = "scenario") -> tuple[dict[str, Any], str]:
    """Read a preset (by name) or a TOML file; return its table and its text.

    The file must be UTF-8 text; a UTF-8 byte-order mark (as some Windows editors write)
    is accepted and ignored.

    Raises
    ------
    InputError
        Missing file, a folder, unknown preset, not UTF-8 text, or broken TOML (with
        the line TOML reports).
    """
    path = Path(name_or_path)
    prefix = "design-" if kind == "design" else ""
    if path.suffix != ".toml" and not path.exists():
        preset = resources.files("robotprint") / "presets" / f"{prefix}{name_or_path}.toml"
        if not preset.is_file():
            raise UnknownPresetError(str(name_or_path), kind)
        text = preset.read_text(encoding="utf-8")
        where = f"preset '{name_or_path}'"
    else:
        text = _read_text_file(path, kind)
        where = f"'{path}'"
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{kind}: {where} is not valid TOML: {exc}") from None
    except RecursionError:  # Python's TOML parser recurses once per bracket
        raise InputError(f"{kind}: {where} nests its arrays or tables too deeply for the "
                         "TOML parser") from None


def _read_text_file(path: Path, kind: str) -> str:
    """The text of a UTF-8 file (BOM allowed), or an InputError saying why not."""
    if path.is_dir():
        raise InputError(f"{kind}: '{path}' is a folder, not a TOML file")
    if path.exists() and not path.is_file():
        raise InputError(f"{kind}: '{path}' is not a regular file")
    try:
        with open(path, "rb") as handle:
            raw = handle.read(MAX_TOML_BYTES + 1)
    except OSError as exc:
        raise InputError(f"{kind}: cannot read '{path}': {exc.strerror or exc}") from None
    if len(raw) > MAX_TOML_BYTES:
        raise InputError(f"{kind}: '{path}' is larger than {MAX_TOML_BYTES // 2**20} MiB; "
                         "a TOML file is text")
    for mark, encoding in ((b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"),
                           (b"\xff\xfe", "UTF-16"), (b"\xfe\xff", "UTF-16")):
        if raw.startswith(mark):  # a byte-order mark: text, in another encoding
            raise InputError(f"{kind}: '{path}' is {encoding} text; TOML is UTF-8 (save it "
                             "as UTF-8)")
    if b"\x00" in raw:
        raise InputError(f"{kind}: '{path}' is a binary file, not TOML text")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(
            f"{kind}: '{path}' is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
            f"{exc.start}); save it as UTF-8") from None


def design_names() -> list[str]:
    """Names of the design presets shipped with the package."""
    folder = resources.files("robotprint") / "presets"
    return sorted(
        p.name[len("design-") : -len(".toml")]
        for p in folder.iterdir()
        if p.name.startswith("design-")
    )


def scenario_from_dict(data: dict[str, Any]) -> Scenario:
    """Validate a scenario table.

    Raises
    ------
    InputError
        One line naming the first bad field and what is allowed.
    """
    try:
        return Scenario.model_validate(data)
    except ValidationError as exc:
        raise InputError(f"scenario: {describe_validation_error(exc, Scenario)}") from None


_PHRASES = {
    "greater_than": "must be greater than {gt}",
    "greater_than_equal": "must be at least {ge}",
    "less_than": "must be less than {lt}",
    "less_than_equal": "must be at most {le}",
    "finite_number": "must be a finite number (not inf or nan)",
    "int_type": "must be an integer",
    "int_from_float": "must be an integer",
    "float_type": "must be a number",
    "bool_type": "must be true or false",
    "string_type": "must be a string",
    "tuple_type": "must be a list",
    "list_type": "must be a list",
    "model_type": "must be a table of keys (a [section] in TOML)",
    "dict_type": "must be a table of keys",
    "too_short": "has too few entries",
    "too_long": "has too many entries",
    "missing": "is required",
}


def describe_validation_error(exc: ValidationError, model: type[BaseModel] | None = None) -> str:
    """One line for the first error pydantic found: ``field.path: what is wrong``.

    With ``model`` (the validated class) the line ends with the field's description,
    which states its unit and range.
    """
    errors = exc.errors()
    err = errors[0]
    # of the members of a union (a number or a table), report the one that got deepest
    # (a key it does not know before one it misses: "bound" says more than "bounds")
    same = [e for e in errors if e["loc"][:2] == err["loc"][:2]]
    err = max(same, key=lambda e: (len(e["loc"]), e["type"] == "extra_forbidden"))
    loc, info = _locate(err["loc"], model)
    kind, msg = err["type"], err["msg"]
    if kind == "extra_forbidden":
        return unknown_key(loc, str(err["loc"][-1]), _keys_beside(err["loc"], model))
    if kind == "value_error":
        msg = msg.removeprefix("Value error, ")
        return msg if ":" in msg.split(" ")[0] else (f"{loc}: {msg}" if loc else msg)
    if kind == "missing" and err["loc"] and isinstance(err["loc"][-1], int):
        parent, info = _locate(err["loc"][:-1], model)
        return f"{parent}: has too few entries" + (f"; field: {info}" if info else "")
    given = err.get("input")
    phrase = _PHRASES.get(kind)
    if phrase is not None:
        msg = phrase.format(**{k: _number(v) for k, v in (err.get("ctx") or {}).items()})
        if kind in ("float_type", "int_type") and isinstance(given, bool):
            msg += ", not true/false"
        elif isinstance(given, str) and given.lstrip()[:1] in ("[", "{") \
                and _toml_value(given) is _NOT_TOML:
            # --set reads a value that is not TOML as a string: a list or table mistyped
            msg += (", not a string; as TOML it does not parse (check its brackets, commas "
                    "and quotes)")
        elif kind in ("float_type", "int_type") and isinstance(given, str):
            msg += ", not a string" + (" (write it without quotes)" if _reads_as_number(
                given, integer=kind == "int_type") else "")
        elif kind == "int_type" and isinstance(given, float):
            msg += ", not a fraction (write it without a decimal point)"
    if kind == "literal_error":
        msg = "must be " + msg.removeprefix("Input should be ")
    shown = f" (got {_shown(given)})" if not isinstance(given, dict) and kind != "missing" else ""
    about = f"; field: {info}" if info and kind != "literal_error" else ""
    return f"{loc}: {msg}{shown}{about}" if loc else f"{msg}{shown}"


def _reads_as_number(text: str, integer: bool = False) -> bool:
    """Whether a string would be a number (an integer if ``integer``) without its quotes,
    by TOML's rules ("0.001", "nan", "0x10"; not "abc", nor "1." or ".5", which TOML and
    --set read as strings)."""
    if "\n" in text or "\r" in text:  # more than one TOML line: not one value
        return False
    value = _toml_value(text)
    return isinstance(value, int if integer else int | float) and not isinstance(value, bool)


def _toml_value(text: str) -> Any:
    """The TOML value ``text`` writes (as in ``v = <text>``), or ``_NOT_TOML``."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except (tomllib.TOMLDecodeError, RecursionError):  # deep brackets overflow the parser
        return _NOT_TOML


_NOT_TOML = object()


def _number(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _shown(value: Any) -> str:
    if isinstance(value, datetime.date | datetime.time):  # TOML's dates and times
        kind = ("date and time" if isinstance(value, datetime.datetime)
                else "date" if isinstance(value, datetime.date) else "time")
        text = f"the {kind} {value.isoformat()}"
    else:
        text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _locate(loc: tuple[Any, ...], model: type[BaseModel] | None) -> tuple[str, str | None]:
    """The dotted, indexed field path of an error location, and the field's description.

    Parts that are not field names or indices (pydantic's tags for union members and
    constrained types) are left out.
    """
    parts: list[str] = []
    current: Any = model
    description = None
    for p in loc:
        if isinstance(p, int):
            parts[-1:] = [f"{parts[-1]}[{p}]"] if parts else [f"[{p}]"]
            continue
        if isinstance(current, _Entries):  # a key of a table such as a design's [parameters]
            parts.append(str(p))
            current = current.value
            continue
        member = _union_member(current, p)
        if member is not None:  # pydantic's tag of the union member that was tried
            current = member
            continue
        fields = getattr(current, "model_fields", None)
        if fields is not None and p in fields:
            parts.append(str(p))
            description = fields[p].description
            current = _inner(fields[p].annotation)
        elif (model is None or fields is not None) and _is_name(p):
            parts.append(str(p))  # an unknown key, or no model to tell tags from names
            current = None
    return ".".join(parts), description


def unknown_key(path: str, key: str, keys: list[str], what: str = "key",
                named: bool = False) -> str:
    """One line for an unknown ``key`` at ``path``: the table's ``keys`` and the nearest
    (``what``: "key", or "section" for the top level; ``named``: quote ``key`` after the
    words, where ``path`` goes on past it)."""
    unknown = f"{path}: unknown {what}" + (f" '{key}'" if named else "")
    if not keys:
        return unknown
    close = difflib.get_close_matches(key, keys, n=1)
    hint = f"; did you mean {close[0]}?" if close else ""
    return f"{unknown}{hint} ({what}s: {', '.join(keys)})"


def _keys_beside(loc: tuple[Any, ...], model: type[BaseModel] | None) -> list[str]:
    """The field names of the table that holds the last part of ``loc`` ([] if unknown)."""
    current: Any = model
    for p in loc[:-1]:
        if isinstance(current, _Entries):
            current = current.value
            continue
        member = _union_member(current, p)
        if member is not None:
            current = member
            continue
        fields = getattr(current, "model_fields", None)
        if fields is not None and p in fields:
            current = _inner(fields[p].annotation)
        elif isinstance(p, int) or not _is_name(p) or fields is None:
            continue  # an index, or pydantic's tag of a union member
        else:
            return []
    fields = getattr(current, "model_fields", None)
    return list(fields) if fields else []


class _Entries(NamedTuple):
    """A table of free keys (``dict[str, value]``), such as a design's [parameters]."""

    value: Any  # the annotation of its entries


def _inner(annotation: Any) -> Any:
    """What an error location's next part lies in: a model, a union, a table of entries."""
    if get_origin(annotation) is dict:
        return _Entries(get_args(annotation)[1])
    if isinstance(annotation, type) or get_origin(annotation) in (Union, UnionType):
        return annotation
    return None


def _union_member(current: Any, tag: Any) -> type[BaseModel] | None:
    """The model of a union that pydantic's location part ``tag`` names, if any."""
    if get_origin(current) not in (Union, UnionType):
        return None
    return next((m for m in get_args(current) if getattr(m, "__name__", None) == tag
                 and hasattr(m, "model_fields")), None)


def _is_name(part: Any) -> bool:
    text = str(part)
    return text.isidentifier() and text not in ("float", "int", "bool", "str")


def load_scenario(name_or_path: str | Path,
                  overrides: str | Sequence[str] | Mapping[str, Any] | None = None) -> Scenario:
    """Load a preset by name (``"assignment"``, ``"example"``) or a TOML file.

    Parameters
    ----------
    name_or_path : str or Path
        A preset name or the path of a TOML file.
    overrides : list of str, optional
        ``"section.key=value"`` or ``"section.key[i]=value"`` strings (values in TOML
        syntax), applied in order; anything :meth:`Scenario.with_overrides` takes.

    Returns
    -------
    Scenario
        The validated scenario.

    Raises
    ------
    InputError
        A missing or broken file, or an invalid field (one line naming it).
    """
    if not isinstance(name_or_path, str | os.PathLike):
        raise InputError(f"scenario: give a preset name or a TOML path, got {name_or_path!r}")
    data, _ = read_toml(name_or_path)
    if isinstance(data.get("parameters"), dict):
        raise InputError(f"scenario: '{name_or_path}' is a design file (it has [parameters]), "
                         "not a scenario: give it to robotprint optimize (in Python, "
                         "load_design)")
    scenario = scenario_from_dict(data)
    return scenario.with_overrides(overrides) if overrides else scenario


def _override(item: Any) -> tuple[str, Any]:
    """One item of a list of overrides: a ``"key=value"`` string, or a (key, value) pair."""
    if isinstance(item, str):
        return parse_override(item)
    if isinstance(item, tuple | list) and len(item) == 2 and isinstance(item[0], str):
        return item[0], item[1]
    raise InputError(f"overrides: {item!r} is neither 'section.key=value' nor a (key, value) "
                     "pair")


def parse_override(text: str) -> tuple[str, Any]:
    """Split ``"section.key[i]=value"`` into the key and the TOML-parsed value.

    A value that is not valid TOML (for example ``scheme=seed``) is taken as a string.
    """
    key, sep, raw = text.partition("=")
    key, raw = key.strip(), raw.strip()
    if not sep or not key or not raw:
        raise InputError(f"--set: '{text}' must look like section.key=value")
    value = _toml_value(raw)
    return key, raw if value is _NOT_TOML else value


def field_value(scenario: Scenario, key: str) -> Any:
    """The value of a scenario's field named as for ``--set`` (``"arm.rates[0]"``)."""
    value: Any = scenario.to_dict()
    for token in _split_key(key):
        value = value[token]
    return value


def set_path(data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``data[section][key][i]...`` from a dotted, indexed key, in place.

    Raises
    ------
    InputError
        The key does not name an existing field, names a whole section (an override
        must name a field), or an index is out of range.
    """
    tokens = _split_key(key)
    target: Any = data
    for pos, token in enumerate(tokens):
        last = pos == len(tokens) - 1
        if isinstance(token, int):
            if not isinstance(target, list):
                what = "a table" if isinstance(target, dict) else "a single value"
                raise InputError(f"{key}: {_joined(tokens[:pos])} is {what}, not a list to "
                                 "index")
            if not -len(target) <= token < len(target):
                raise InputError(f"{key}: index {token} is out of range "
                                 f"({_joined(tokens[:pos])} has {len(target)} entries)")
            if last:
                target[token] = value
            else:
                target = target[token]
        else:
            if not isinstance(target, dict):
                raise InputError(f"{key}: '{token}' is not a table")
            if last:
                if token not in target and pos == 0:
                    raise InputError(unknown_key(key, token, list(target), "section"))
                if isinstance(target.get(token), dict):
                    example = next(iter(target[token]), "key")
                    raise InputError(
                        f"{key}: names a whole section; an override must name a field, "
                        f"such as {key}.{example}=... (one --set per field)")
                target[token] = value
            else:
                if token not in target:
                    # the model's keys: the data leaves out fields that are unset (None)
                    keys = (_keys_beside(tuple(tokens[:pos + 1]), Scenario) if pos
                            else list(Scenario.model_fields))
                    if token in keys:
                        raise InputError(f"{key}: {_joined(tokens[:pos + 1])} is not set, so "
                                         "it has no entries to set; give it whole, such as "
                                         f"{_joined(tokens[:pos + 1])}=...")
                    raise InputError(unknown_key(key, token, keys or list(target),
                                                 "section" if pos == 0 else "key", True))
                target = target[token]


def _joined(tokens: list[str | int]) -> str:
    """``["bed", "pixel_mask", 0]`` as ``bed.pixel_mask[0]``."""
    text = ""
    for token in tokens:
        text += f"[{token}]" if isinstance(token, int) else (f".{token}" if text else token)
    return text


def _split_key(key: str) -> list[str | int]:
    tokens: list[str | int] = []
    for part in key.split("."):
        name, _, rest = part.partition("[")
        if not name:
            raise InputError(f"{key}: empty name in key")
        tokens.append(name)
        while rest:
            index, close, rest = rest.partition("]")
            if not close or not index.isdigit():
                raise InputError(f"{key}: an index must be a whole number >= 0, like [0]")
            tokens.append(int(index))
            rest = rest.removeprefix("[")
    return tokens


def field_reference() -> str:
    """Markdown table of every scenario field with its default and description (units)."""
    from robotprint.physics.registry import SLOTS  # see Physics._resolve

    lines = ["| field | default | meaning (unit) |", "|---|---|---|"]
    defaults = Scenario().to_dict()
    for section, model in Scenario.model_fields.items():
        sub = model.annotation
        if section == "physics":  # the package's own slots and options
            for name, slot in SLOTS.items():
                own = [n for n, s in slot.options.items() if s.builtin]
                if not own:
                    continue
                options = " \\| ".join((["off"] if slot.offable else []) + own)
                lines.append(f"| `physics.{name}` | `{slot.default!r}` | {slot.description}: "
                             f"{options} |")
            continue
        if not (isinstance(sub, type) and issubclass(sub, _Section)):
            lines.append(f"| `{section}` | `{defaults.get(section)!r}` | {model.description} |")
            continue
        for key, info in sub.model_fields.items():
            default = defaults.get(section, {}).get(key)
            lines.append(f"| `{section}.{key}` | `{default!r}` | {info.description} |")
    return "\n".join(lines) + "\n"
