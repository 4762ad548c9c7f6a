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

from robotprint.errors import DrawingError, InputError, RobotprintError
from robotprint.scenario import Scenario, load_scenario, preset_names

__version__ = "0.1.0"

_LAZY = {
    "simulate": "robotprint.forward",
    "integrate_droplets": "robotprint.forward",
    "initial_states": "robotprint.forward",
    "electric_field": "robotprint.forward",
    "droplet_properties": "robotprint.forward",
    "write_simulation": "robotprint.runs",
    "Result": "robotprint.results",
    "register_force": "robotprint.physics.registry",
    "register_heat": "robotprint.physics.registry",
    "register_scheme": "robotprint.integrate.schemes",
    "Scheme": "robotprint.integrate.schemes",
    "freefall_landing": "robotprint.freefall",
    "optimize": "robotprint.design.optimize",
    "load_design": "robotprint.design.space",
    "load_target": "robotprint.io",
    "cost": "robotprint.design.cost",
    "shaped_target": "robotprint.design.shapes",
}

__all__ = [
    "DrawingError",
    "InputError",
    "Result",
    "RobotprintError",
    "Scenario",
    "Scheme",
    "cost",
    "droplet_properties",
    "electric_field",
    "freefall_landing",
    "initial_states",
    "integrate_droplets",
    "load_design",
    "load_scenario",
    "load_target",
    "optimize",
    "preset_names",
    "register_force",
    "register_heat",
    "register_scheme",
    "shaped_target",
    "simulate",
    "write_simulation",
]

if TYPE_CHECKING:  # pragma: no cover
    from robotprint.design.cost import cost
    from robotprint.design.optimize import optimize
    from robotprint.design.shapes import shaped_target
    from robotprint.design.space import load_design
    from robotprint.forward import (
        droplet_properties,
        electric_field,
        initial_states,
        integrate_droplets,
        simulate,
    )
    from robotprint.freefall import freefall_landing
    from robotprint.integrate.schemes import Scheme, register_scheme
    from robotprint.io import load_target
    from robotprint.physics.registry import register_force, register_heat
    from robotprint.results import Result
    from robotprint.runs import write_simulation


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'robotprint' has no attribute {name!r}")
