"""Numba's options for the compiled code, in one place.

:data:`compiled_only` compiles a helper that only other compiled functions call (the
driver's steps, the composed right-hand side, the bed's field, the recorder). Numba builds
no Python entry point for such a helper: one per helper, unboxing every argument, made up
about a fifth of the first compilation and would never be used. Calling one of these
from Python is not possible (it crashes the interpreter), so none of them is public API;
the public functions (:func:`robotprint.integrate.integrate`, the laws) keep their entry
points.

:data:`compiled_inline` is the same for the few helpers called at every step that unpack
containers of arrays (the bed's field and the right-hand side around it): Numba inlines
them into their callers before compiling. Each array taken out of a container costs a
pair of atomic reference counts on every call of a compiled function; inlined, Numba's
reference-count pruning drops most of them (perf: 1.1 % of a `seed` run's samples in
``NRT_incref``/``NRT_decref``, 4.5 % in 0.1.0; the run about 2 % faster).
"""

from __future__ import annotations

from numba import njit

#: decorator for compiled helpers called only from compiled code
compiled_only = njit(error_model="numpy", no_cpython_wrapper=True, no_cfunc_wrapper=True)

#: the same, inlined into its callers by Numba (see above)
compiled_inline = njit(error_model="numpy", no_cpython_wrapper=True, no_cfunc_wrapper=True,
                       inline="always")
