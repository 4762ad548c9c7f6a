"""Time stepping: the registered schemes, and the calls that run the compiled driver.

- :mod:`~robotprint.integrate.schemes`: the steppers (``seed``, ``rk4``, ``dopri5``) and
  what a new one must declare.
- :mod:`~robotprint.integrate.driver`: the loop every scheme shares.
- :mod:`~robotprint.integrate.compose`: compiles a model's laws together with the driver.
- :func:`integrate`, :func:`bed_temperatures`, :func:`derivatives`: run them on a packed
  model (:func:`robotprint.physics.model.pack`).
"""

from __future__ import annotations

import math
import os

import numpy as np

from robotprint.integrate.compose import kernels
from robotprint.integrate.containers import Droplets, Outcome, Settings
from robotprint.integrate.driver import BED_STEP
from robotprint.integrate.schemes import SCHEMES, Scheme, Tableau, get_scheme, register_scheme
from robotprint.parallel import run_in_threads
from robotprint.physics.coulomb import LANES, field_kind
from robotprint.physics.model import Model

__all__ = ["BLOCK", "LANES", "SCHEMES", "Droplets", "Outcome", "Scheme", "Settings", "Tableau",
           "bed_coolable", "bed_temperatures", "block_size", "derivatives", "get_scheme",
           "integrate", "register_scheme", "settings_for"]

#: Droplets stepped together (their stages share one vectorised pixel sum), at most.
BLOCK = 128


def block_size(count: int, threads: int | None = None) -> int:
    """Droplets stepped together in a call of ``count`` droplets on ``threads`` threads.

    At most :data:`BLOCK`, in a number of blocks that is a multiple of the threads, as
    equal as can be: a call of a few hundred droplets (a pruning stage) cut into blocks of
    128 left a thread idle for part of it. Each is a multiple of the pixel sum's vector
    width, :data:`robotprint.physics.coulomb.LANES` (blocks of 126 droplets cost 15 % more
    than blocks of 128). Results do not depend on it: droplets are stepped independently.
    """
    workers = max(1, threads or os.cpu_count() or 1)
    blocks = workers * math.ceil(count / (workers * BLOCK))
    return min(BLOCK, -(-math.ceil(count / blocks) // LANES) * LANES)


def settings_for(numerics, record_interval: float = 0.0) -> Settings:
    """Settings from a scenario's ``numerics`` table (and a recording interval, s)."""
    return Settings(float(numerics.dt), float(numerics.tolerance), int(numerics.max_steps),
                    float(record_interval), float(numerics.domain_radius) ** 2,
                    numerics.field_precision == "single", np.zeros(1, dtype=np.int8))


def integrate(model: Model, scheme: Scheme, droplets: Droplets, settings: Settings,
              threads: int | None = None) -> Outcome:
    """Integrate droplets from release to landing (see :mod:`robotprint.integrate.driver`).

    Parameters
    ----------
    model : Model
        The packed physics; ``droplets.group`` picks each droplet's parameter row.
    scheme : Scheme
    droplets : Droplets
    settings : Settings
    threads : int, optional
        Threads to use (default: every core). Results do not depend on it.

    Returns
    -------
    Outcome
        A droplet that landed too hot for its cooling on the bed to be followed has
        status ``FAILED`` (:func:`bed_coolable`).
    """
    count = droplets.initial.shape[0]
    capacity = 0
    if settings.record_interval > 0 and count:
        longest = float(np.max(droplets.time_limit, initial=0.0))
        capacity = int(np.ceil(longest / settings.record_interval)) + 2
    out = Outcome.empty(count, capacity)
    if count == 0:
        return out
    # contiguous and writable, so that every call has the types of the compiled kernel
    droplets = Droplets(*(np.require(a, dtype, ["C", "W"]) for a, dtype in
                          zip(droplets, (float, float, np.int64), strict=True)))
    if droplets.group.min() < 0 or droplets.group.max() >= model.groups:
        raise ValueError("droplets.group: a droplet names a parameter group the model lacks")
    compiled = kernels(model.composition,
                       field=field_kind(model.arrays, settings.field_single))
    tableau = scheme.tableau

    block = block_size(count, threads)

    def task(first: int, last: int) -> None:
        compiled.run_blocks(first, last, block, droplets, model.arrays, tableau, settings, out)

    settings.cancel[0] = 0
    run_in_threads(task, math.ceil(count / block), threads, settings.cancel)
    return out


def bed_temperatures(model: Model, theta: np.ndarray, elapsed: np.ndarray,
                     position: np.ndarray, group: np.ndarray | None = None) -> np.ndarray:
    """Temperature (n,) K of landed droplets after ``elapsed`` (n,) s on the bed.

    Classical RK4 on the on-bed heat balance, every droplet in the same number of steps,
    the longest at most :data:`BED_STEP`; a droplet whose step leaves its temperature
    unchanged to the bit takes no more (each would repeat it).

    Parameters
    ----------
    model : Model
    theta : (n,) K at landing
    elapsed : (n,) s, >= 0
    position : (n, 3) m, where each rests
    group : (n,) int, optional
        Parameter group of each droplet (default 0).
    """
    theta = _array(theta, float)
    out = np.empty_like(theta)
    if theta.size == 0:
        return out
    elapsed = _array(np.broadcast_to(elapsed, theta.shape), float)
    steps = max(1, int(np.ceil(float(np.max(elapsed)) / BED_STEP)))
    kernels(model.composition).bed_temperatures(
        theta, elapsed, steps, _array(position, float), _groups(group, theta.size),
        model.arrays, get_scheme("rk4").tableau, out)
    return out


def bed_coolable(model: Model, theta: np.ndarray, position: np.ndarray,
                 group: np.ndarray | None = None) -> np.ndarray:
    """Whether :func:`bed_temperatures` can follow each landed droplet's cooling, (n,) bool.

    RK4 at steps of :data:`BED_STEP` is stable while the step times the rate's slope
    d(dtheta/dt)/dtheta stays below 2.5 (its limit is about 2.79); the slope is largest at
    the landing temperature, where it is estimated by a difference. A droplet landing so
    hot that radiation makes the slope larger (thousands of K) cannot be followed: the
    driver fails it rather than let its temperature become NaN (this function is the
    same rule, for droplets landed otherwise).
    """
    theta = _array(theta, float)
    out = np.empty(theta.size, dtype=bool)
    if theta.size:
        kernels(model.composition).bed_coolable(theta, _array(position, float),
                                                _groups(group, theta.size), model.arrays, out)
    return out


def derivatives(model: Model, states: np.ndarray, group: np.ndarray | None = None) -> np.ndarray:
    """d(state)/dt (n, 7) of droplets in flight at ``states`` (n, 7): x, y, z (m),
    vx, vy, vz (m/s), theta (K), through the compiled right-hand side."""
    states = _array(np.atleast_2d(states), float)
    group = _groups(group, states.shape[0])
    out = np.empty_like(states)
    compiled = kernels(model.composition, field=field_kind(model.arrays))
    compiled.rates_many(states, group, model.arrays, out)
    return out


def _array(values, dtype) -> np.ndarray:
    # a fresh C-ordered, writable copy: a read-only or strided input would compile the
    # kernels again for its own array type
    return np.array(values, dtype=dtype, order="C")


def _groups(group: np.ndarray | None, count: int) -> np.ndarray:
    return np.zeros(count, np.int64) if group is None else _array(group, np.int64)
