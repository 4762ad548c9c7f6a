"""What a time-stepping scheme is, and what a new one must provide.

A scheme is registered in :data:`robotprint.integrate.SCHEMES` as a :class:`Scheme`:

1. ``name``: the value of ``numerics.scheme`` that selects it.
2. ``order``: its order of accuracy in the landing point; the convergence test fits the
   slope of log(error) against log(dt) and checks it against this number.
3. ``kernel``: a compiled function with the signature of
   :func:`robotprint.integrate.seed.run`, which for every droplet i, independently:

   - starts from ``initial[i]`` (x, y, z, vx, vy, vz, theta) at flight time 0;
   - calls only :func:`robotprint.engine.rates` (physics never imports a scheme);
   - stops at the first of: landing (y reaches 0; the landing state has y = 0 exactly),
     flight time ``time_limit[i]``, leaving the domain, ``max_steps`` steps, or a state
     it cannot integrate; and writes the state there to ``final[i]``, the flight time to
     ``flight_time[i]``, the outcome (:mod:`robotprint.integrate.status`) to
     ``status[i]``, and its step and right-hand-side counts;
   - never writes a non-finite number: a droplet it cannot integrate keeps its last
     finite state and the status FAILED;
   - if ``record_interval > 0``, writes states at flight times 0, interval, 2 interval, ...
     up to landing into ``samples[i]`` and their number into ``sample_count[i]``.
4. ``adaptive``: whether ``numerics.tolerance`` (rather than ``numerics.dt``) sets its
   accuracy.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Scheme:
    """A registered time-stepping scheme (see the module docstring)."""

    name: str
    order: int
    kernel: Callable[..., None]
    adaptive: bool
    description: str
