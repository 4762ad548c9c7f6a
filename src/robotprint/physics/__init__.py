"""The physics: the arm, the droplet's material, and one module per submodel.

- :mod:`~robotprint.physics.kinematics`: where the dispenser is and how fast it moves;
- :mod:`~robotprint.physics.materials`: the droplet's mass, charge, thermal mass and
  conductivity from its two phases;
- one module per slot of the model, each holding its laws (compiled functions on one
  droplet) and registering them under their option names:
  :mod:`~robotprint.physics.gravity`, :mod:`~robotprint.physics.coulomb` (the bed's
  pixels), :mod:`~robotprint.physics.drag`, :mod:`~robotprint.physics.lorentz`,
  :mod:`~robotprint.physics.magnetic`, :mod:`~robotprint.physics.external_field`,
  :mod:`~robotprint.physics.thermal`;
- :mod:`~robotprint.physics.electrostatics`: the field of one point charge, which the
  bed's direct sum, the fast solver's tables (:mod:`~robotprint.physics.fastfield`) and
  the tangent integration share;
- :mod:`~robotprint.physics.registry`: the slots and their options;
- :mod:`~robotprint.physics.model`: a scenario's choices and parameters packed for the
  compiled kernels.

Importing the package registers the built-in submodels, in the order their terms are
summed.
"""

import importlib

from robotprint._kernel_cache import ensure_fresh

ensure_fresh()  # before any cached kernel of the package is loaded

#: The built-in submodels' modules, in the order their terms are summed.
BUILTIN = ("gravity", "coulomb", "drag", "lorentz", "magnetic", "external_field", "thermal",
           "interactions")
for _name in BUILTIN:
    importlib.import_module(f"robotprint.physics.{_name}")
