"""robotprint: simulate and inverse-design electrified free-form robotic 3D printing.

The public API is flat::

    import robotprint
    scenario = robotprint.load_scenario("assignment", ["arm.rates[2]=12"])
    result = robotprint.simulate(scenario, scheme="seed")
    result.landing_position      # (N, 3) m

Heavy modules (Numba kernels, SciPy, Matplotlib) load on first use, so ``import
robotprint`` stays light.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from robotprint.errors import InputError, RobotprintError
from robotprint.scenario import Scenario, load_scenario, preset_names

__version__ = "0.1.0"

_LAZY = {
    "simulate": "robotprint.forward",
    "Result": "robotprint.forward",
    "register_force": "robotprint.physics.registry",
    "freefall_landing": "robotprint.freefall",
    "optimize": "robotprint.design.optimize",
    "load_design": "robotprint.design.space",
    "load_target": "robotprint.io",
    "cost": "robotprint.design.cost",
}

__all__ = [
    "InputError",
    "Result",
    "RobotprintError",
    "Scenario",
    "cost",
    "freefall_landing",
    "load_design",
    "load_scenario",
    "load_target",
    "optimize",
    "preset_names",
    "register_force",
    "simulate",
]

if TYPE_CHECKING:  # pragma: no cover
    from robotprint.design.cost import cost
    from robotprint.design.optimize import optimize
    from robotprint.design.space import load_design
    from robotprint.forward import Result, simulate
    from robotprint.freefall import freefall_landing
    from robotprint.io import load_target
    from robotprint.physics.registry import register_force


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'robotprint' has no attribute {name!r}")
