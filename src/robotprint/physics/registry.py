"""The submodel registry: which names can fill each slot of the model.

Each slot of the model (gravity, electric, drag, ...) is filled by a submodel chosen by
name in the scenario's ``[physics]`` table. The built-in submodels have compiled kernels
(a code number in the model vector, see :mod:`robotprint.physics.model`). A user can
register another force submodel under a new name with :func:`register_force`; a scenario
that selects it runs on the plain NumPy path (:mod:`robotprint.integrate.reference`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from robotprint.errors import InputError

#: Built-in submodels: slot -> name -> code used by the compiled kernels (0 is "off").
BUILTIN: dict[str, dict[str, int]] = {
    "gravity": {"off": 0, "uniform": 1},
    "electric": {"off": 0, "coulomb": 1},
    "drag": {"off": 0, "chow": 1, "chow-seed-typo": 2, "stokes": 3},
    "lorentz": {"off": 0, "on": 1},
    "magnetic": {"off": 0, "gradient": 1},
    "convection": {"off": 0, "fixed": 1, "whitaker": 2},
    "radiation": {"off": 0, "on": 1},
    "drag_heating": {"off": 0, "on": 1},
    "conduction": {"off": 0, "on": 1},
}

#: Slots that add an acceleration to a droplet, in the order they are summed.
FORCE_SLOTS = ("gravity", "electric", "drag", "lorentz", "magnetic")

#: A user force submodel: accelerations (n, 3) m/s^2 from positions (n, 3) m,
#: velocities (n, 3) m/s and the scenario.
ForceFunction = Callable[[np.ndarray, np.ndarray, Any], np.ndarray]

CUSTOM_FORCES: dict[str, dict[str, ForceFunction]] = {slot: {} for slot in FORCE_SLOTS}


def register_force(slot: str, name: str, acceleration: ForceFunction) -> None:
    """Register a force submodel under ``name`` for ``slot``.

    Parameters
    ----------
    slot : str
        One of :data:`FORCE_SLOTS`.
    name : str
        The name a scenario's ``[physics]`` table selects it by; must not be built in.
    acceleration : callable
        ``acceleration(positions (n, 3) m, velocities (n, 3) m/s, scenario) -> (n, 3) m/s^2``.
    """
    if slot not in FORCE_SLOTS:
        raise InputError(f"register_force: slot '{slot}' is not one of {', '.join(FORCE_SLOTS)}")
    if name in BUILTIN[slot]:
        raise InputError(f"register_force: '{name}' is a built-in {slot} submodel")
    CUSTOM_FORCES[slot][name] = acceleration


def choices(slot: str) -> list[str]:
    """Every name that can fill ``slot``: built-in first, then registered ones."""
    return [*BUILTIN[slot], *CUSTOM_FORCES.get(slot, {})]


def check_choice(slot: str, name: str) -> None:
    """Raise ``ValueError`` (reported as a field error) if ``name`` cannot fill ``slot``."""
    if name not in choices(slot):
        raise ValueError(f"physics.{slot}: '{name}' is not one of {' | '.join(choices(slot))}")


def is_compiled(physics: Any) -> bool:
    """Whether every chosen submodel has a compiled kernel."""
    return all(getattr(physics, slot) in BUILTIN[slot] for slot in BUILTIN)
