"""A scenario's physics, packed for the compiled kernels.

:func:`pack` asks each slot's chosen submodel for its parameters (its ``pack``
function) and lays them out in :class:`ModelArrays`: option codes, and one row of
parameters per *group*. Droplets of different designs can share one kernel call: each
droplet names the group whose parameters it uses (:func:`pack_groups`), so a batch of
designs that differ in any scenario value integrates together.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from robotprint.errors import InputError
from robotprint.physics.fastfield import FieldTree, empty_tree
from robotprint.physics.materials import droplet_properties
from robotprint.physics.registry import Composition, Submodel, composition


class ModelArrays(NamedTuple):
    """The packed model (G parameter groups).

    Attributes
    ----------
    codes : (slots,) int64
        The chosen option of each slot of the composition; 0 is off.
    flight : (G, K) float64
        Each slot's parameters in flight, slot i in columns
        ``flight_offsets[i]:flight_offsets[i + 1]``.
    flight_offsets : (slots + 1,) int64
    bed : (G, K') float64
        The heat slots' parameters on the bed, likewise.
    bed_offsets : (slots + 1,) int64
    field_factor : (G,) float64
        Acceleration per unit pixel sum, C/kg x C: the droplet's charge over mass times
        the bed's charge scale (0 with the field off).
    pixels : (4, P) float64
        Pixels that are on: x, y, z (m) and charge over 4 pi eps relative to the scale.
    pixels_single : (4, P) float32
        The same in single precision.
    softening2 : float
        Squared softening length of the pixel field, m^2.
    field_tree : FieldTree
        The fast field solver's tables (:mod:`robotprint.physics.fastfield`); empty
        arrays (degree -1) when the field is summed directly.
    """

    codes: np.ndarray
    flight: np.ndarray
    flight_offsets: np.ndarray
    bed: np.ndarray
    bed_offsets: np.ndarray
    field_factor: np.ndarray
    pixels: np.ndarray
    pixels_single: np.ndarray
    softening2: float
    field_tree: FieldTree


@dataclass(frozen=True)
class Model:
    """A composition of laws and the arrays packed for it."""

    composition: Composition
    arrays: ModelArrays

    def __post_init__(self) -> None:
        self.composition.check(self.arrays.codes.tolist())

    @property
    def groups(self) -> int:
        """Number of parameter groups G."""
        return int(self.arrays.flight.shape[0])


def _choices(scenario: Any) -> dict[str, str]:
    return dict(scenario.physics.model_dump())


def _rows(scenario: Any, laws: Composition, field_on: bool,
          thermal: bool) -> tuple[list[int], list[list[float]], list[list[float]], Any, float,
                                  FieldTree]:
    props = droplet_properties(scenario.droplet, scenario.material)
    chosen = _choices(scenario)
    codes, flight, bed = [], [], []
    pixels, factor, tree = np.zeros((4, 0)), 0.0, empty_tree()
    for slot in laws.slots:
        option = chosen.get(slot.name, "off")
        if (slot.kind == "heat" and not thermal) or (slot.kind == "field" and not field_on):
            option = "off"
        try:
            code = slot.code(option)
        except ValueError:
            raise InputError(f"physics.{slot.name}: '{option}' is not registered") from None
        if code and code not in slot.compiled:
            raise InputError(f"physics.{slot.name}: '{option}' is not compiled into the "
                             "laws given (they were made for scenarios that do not choose "
                             "it; every design of a batch must choose the same submodels)")
        codes.append(code)
        sub = slot.options[code - 1] if code else None
        f: list[float] = []
        b: list[float] = []
        if sub is None or slot.kind == "system":
            pass  # no parameters here: the many-body driver reads the scenario itself
        elif slot.kind == "field":
            packed = sub.pack(scenario, props)
            pixels, factor = packed[0], packed[1]
            tree = packed[2] if len(packed) > 2 else empty_tree()
        elif slot.kind == "force":
            f = _floats(sub.pack(scenario, props), sub)
        else:
            if "flight" in sub.phases:
                f = _floats(sub.pack(scenario, props, "flight"), sub)
            if "bed" in sub.phases:
                b = _floats(sub.pack(scenario, props, "bed"), sub)
        flight.append(f)
        bed.append(b)
    return codes, flight, bed, pixels, float(factor), tree


def _floats(values: Sequence[float], sub: Submodel) -> list[float]:
    what = f"physics.{sub.slot} = '{sub.name}'"
    try:
        out = np.asarray(values, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(f"{what}: pack must return numbers (got {values!r})") from None
    if out.size != sub.size:
        raise InputError(f"{what}: pack returned {out.size} parameters, its size is {sub.size}")
    if not np.isfinite(out).all():
        raise InputError(f"{what}: its parameters are not all finite ({out.tolist()}); check "
                         "the scenario's values")
    return out.tolist()


def _offsets(rows: list[list[float]]) -> np.ndarray:
    return np.cumsum([0] + [len(r) for r in rows]).astype(np.int64)


def pack(scenario: Any, field_on: bool = True, thermal: bool = True,
         laws: Composition | None = None) -> Model:
    """Pack one scenario (one group).

    Parameters
    ----------
    scenario : robotprint.Scenario
    field_on : bool
        False switches the pixel field off whatever the scenario says (``--no-field``).
    thermal : bool
        False switches every heat term off (temperatures then stay at release; the
        trajectories do not depend on them).
    laws : Composition, optional
        Default: the composition of the scenario's choices
        (:func:`robotprint.physics.registry.composition`).
    """
    return pack_groups([scenario], field_on, thermal, laws)


def pack_groups(scenarios: Sequence[Any], field_on: bool = True, thermal: bool = True,
                laws: Composition | None = None) -> Model:
    """Pack several scenarios as the groups 0, 1, ... of one model.

    They must choose the same submodels and have the same pixels (positions, relative
    charges and softening length); any parameter value may differ, and the bed's charge
    scale too. The fast field solver's tables (per unit charge scale) are the first
    scenario's.
    """
    laws = laws or composition(_choices(sc) for sc in scenarios)
    rows = [_rows(sc, laws, field_on, thermal) for sc in scenarios]
    codes, flight, bed, pixels, _, tree = rows[0]
    for other in rows[1:]:
        if other[0] != codes or [len(r) for r in other[1]] != [len(r) for r in flight] or [
                len(r) for r in other[2]] != [len(r) for r in bed]:
            raise InputError("designs: every design of a batch must choose the same submodels")
        if other[3].shape != pixels.shape or not np.array_equal(other[3], pixels):
            raise InputError("designs: every design of a batch must have the same pixels")
    if any(sc.bed.softening_length != scenarios[0].bed.softening_length for sc in scenarios):
        raise InputError("designs: every design of a batch must have the same "
                         "bed.softening_length")
    arrays = ModelArrays(
        codes=np.asarray(codes, dtype=np.int64),
        flight=np.array([sum(r[1], []) for r in rows], dtype=float).reshape(len(rows), -1),
        flight_offsets=_offsets(flight),
        bed=np.array([sum(r[2], []) for r in rows], dtype=float).reshape(len(rows), -1),
        bed_offsets=_offsets(bed),
        field_factor=np.array([r[4] for r in rows], dtype=float),
        pixels=np.ascontiguousarray(pixels, dtype=float),
        pixels_single=np.ascontiguousarray(pixels, dtype=np.float32),
        softening2=float(scenarios[0].bed.softening_length ** 2),
        field_tree=tree,
    )
    return Model(laws, arrays)


def with_field_factors(model: Model, factors: np.ndarray) -> Model:
    """The model repeated as len(factors) groups that differ only in their field factor."""
    count = len(factors)
    a = model.arrays
    arrays = a._replace(flight=np.repeat(a.flight[:1], count, axis=0),
                        bed=np.repeat(a.bed[:1], count, axis=0),
                        field_factor=np.asarray(factors, dtype=float))
    return Model(model.composition, arrays)
