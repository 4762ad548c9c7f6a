"""One module per submodel: gravity, coulomb, drag, lorentz, magnetic, thermal.

Each module holds the submodel twice, in the same words: a plain NumPy function over many
droplets (the readable reference) and a Numba kernel on one droplet (the fast path). The
registry (:mod:`robotprint.physics.registry`) maps scenario names to them; the model
vector (:mod:`robotprint.physics.model`) packs a scenario's parameters for the kernels.
"""

from robotprint._kernel_cache import ensure_fresh

ensure_fresh()  # before any cached kernel of the package is loaded
