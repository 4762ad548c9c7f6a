"""Coulomb forces between droplets: the pair law, and its sum over many charges.

A droplet is a sphere of radius R carrying a charge q spread uniformly through it (the
module's charge capacity per unit volume). Its field at an offset d from its centre is

    E(d) = q d / (4 pi eps max(|d|, R)^3)

which is the point charge's field outside the sphere (|d| >= R, exactly) and the
uniform sphere's field inside (growing linearly from 0 at the centre): one formula,
:func:`sphere_charge`, finite everywhere and zero at the droplet's own centre, so a sum
over every droplet needs no exception for itself. Two droplets that touch (|d| = 2R)
repel exactly as two point charges.

The pair law is lifted to many droplets here, and only here (:func:`pair_field`):

- ``direct``: the sum over every source for every target, compiled
  (:func:`direct_field`): sources outer and targets inner, so the inner loop runs
  across targets and vectorises, in chunks of targets shared among threads; each
  target's sum runs in source order, so the bits do not depend on threads or vector
  width;
- ``fmm``: the Flatiron Institute's fast multipole method (``fmm3dpy``, an optional
  dependency) for the point-charge sum, with the pairs closer than R (where the sphere
  differs from the point) corrected directly (:func:`_near_correction`); its precision
  is set to 1e-9 so that the relative error of each target's field against ``direct``
  stays below 1e-6 (tested for 10^3 to 10^5 charges);
- ``auto``: the cheaper of the two by a cost model measured on this machine
  (:data:`DIRECT_PAIR_SECONDS`, :func:`fmm_seconds`); ``direct`` when ``fmm3dpy`` is
  missing.

Charges travel as ``q / (4 pi eps)`` (V m), like the pixels'.

Two ``system`` slots of the registry select the many-body physics (applied by
:mod:`robotprint.integrate.many`): ``physics.interactions = "off" | "coulomb"`` and
``physics.deposition = "point" | "stack"``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from robotprint.physics.electrostatics import EPSILON_0
from robotprint.physics.registry import register_slot, register_system

#: Targets per chunk of the direct sum (their accumulators stay in the first-level cache).
CHUNK = 64

#: Precision asked of fmm3dpy; its field then meets 1e-6 relative to the direct sum.
FMM_PRECISION = 1e-9


@njit(error_model="numpy", inline="always")
def sphere_charge(dx, dy, dz, q, radius2):
    """Field at offset (dx, dy, dz) m of a uniformly charged sphere, V/m.

    ``q`` is its charge over 4 pi eps (V m), ``radius2`` its squared radius R^2 (m^2):
    q d / max(|d|, R)^3, the point charge's field outside the sphere and the uniform
    sphere's inside (0 at the centre).
    """
    r2 = max(dx * dx + dy * dy + dz * dz, radius2)
    s = q / (r2 * np.sqrt(r2))
    return s * dx, s * dy, s * dz


@njit(cache=True, nogil=True, error_model="numpy")
def direct_field(tx, ty, tz, sx, sy, sz, sq, radius2, ex, ey, ez):
    """Add the field of sources (sx, sy, sz, sq) at targets (tx, ty, tz) into ex, ey, ez.

    Parameters
    ----------
    tx, ty, tz : (n,) m, the targets
    sx, sy, sz : (m,) m, the sources
    sq : (m,) V m, their charges over 4 pi eps
    radius2 : float, m^2, the droplets' squared radius
    ex, ey, ez : (n,) V/m, added to
    """
    n = tx.shape[0]
    chunks = (n + CHUNK - 1) // CHUNK
    for c in range(chunks):
        lo = c * CHUNK
        hi = min(n, lo + CHUNK)
        ax = np.zeros(hi - lo)
        ay = np.zeros(hi - lo)
        az = np.zeros(hi - lo)
        for j in range(sx.shape[0]):
            px = sx[j]
            py = sy[j]
            pz = sz[j]
            q = sq[j]
            for i in range(hi - lo):
                fx, fy, fz = sphere_charge(tx[lo + i] - px, ty[lo + i] - py, tz[lo + i] - pz,
                                           q, radius2)
                ax[i] += fx
                ay[i] += fy
                az[i] += fz
        for i in range(hi - lo):
            ex[lo + i] += ax[i]
            ey[lo + i] += ay[i]
            ez[lo + i] += az[i]


@njit(cache=True, error_model="numpy")
def _near_correction(targets, sources, charges, radius, out):
    """Add (sphere - point charge) for the pairs closer than R into ``out`` (n, 3).

    The sources are sorted into cubic cells of side R; each target looks at its own
    cell and the 26 around it. A target at a source's own position (itself) is left to
    the point-charge sum, which leaves it out too.
    """
    m = sources.shape[1]
    if m == 0:
        return
    inv = 1.0 / radius
    lo = np.empty(3)
    for d in range(3):
        lo[d] = sources[d].min()
    span = np.empty(3, dtype=np.int64)
    for d in range(3):
        span[d] = int((sources[d].max() - lo[d]) * inv) + 3
    cell = np.empty(m, dtype=np.int64)
    for j in range(m):
        ix = int((sources[0, j] - lo[0]) * inv) + 1
        iy = int((sources[1, j] - lo[1]) * inv) + 1
        iz = int((sources[2, j] - lo[2]) * inv) + 1
        cell[j] = (ix * span[1] + iy) * span[2] + iz
    order = np.argsort(cell, kind="mergesort")
    keys = cell[order]
    radius2 = radius * radius
    for i in range(targets.shape[1]):
        x, y, z = targets[0, i], targets[1, i], targets[2, i]
        fx = (x - lo[0]) * inv
        fy = (y - lo[1]) * inv
        fz = (z - lo[2]) * inv
        if fx < -1.0 or fy < -1.0 or fz < -1.0:
            continue
        ix, iy, iz = int(fx) + 1, int(fy) + 1, int(fz) + 1
        if ix > span[0] or iy > span[1] or iz > span[2]:
            continue
        for a in range(ix - 1, ix + 2):
            for b in range(iy - 1, iy + 2):
                for c in range(iz - 1, iz + 2):
                    if a < 0 or b < 0 or c < 0 or a >= span[0] or b >= span[1] or c >= span[2]:
                        continue
                    key = (a * span[1] + b) * span[2] + c
                    k = np.searchsorted(keys, key)
                    while k < m and keys[k] == key:
                        j = order[k]
                        k += 1
                        dx = x - sources[0, j]
                        dy = y - sources[1, j]
                        dz = z - sources[2, j]
                        r2 = dx * dx + dy * dy + dz * dz
                        if r2 >= radius2 or r2 == 0.0:
                            continue
                        sx, sy, sz = sphere_charge(dx, dy, dz, charges[j], radius2)
                        s = charges[j] / (r2 * np.sqrt(r2))
                        out[i, 0] += sx - s * dx
                        out[i, 1] += sy - s * dy
                        out[i, 2] += sz - s * dz


def fmm_available() -> bool:
    """Whether the fast multipole library (``fmm3dpy``) is installed."""
    try:
        import fmm3dpy  # noqa: F401
    except ImportError:
        return False
    return True


def fmm_field(targets: np.ndarray, sources: np.ndarray, charges: np.ndarray,
              radius: float) -> np.ndarray:
    """The field (n, 3) V/m at targets (n, 3) of sources (m, 3) with charges over 4 pi eps
    (m,) V m, by the fast multipole method (fmm3dpy) plus the near-pair correction."""
    import fmm3dpy

    targets = np.ascontiguousarray(targets.T, dtype=float)
    sources = np.ascontiguousarray(sources.T, dtype=float)
    charges = np.ascontiguousarray(charges, dtype=float)
    # fmm3dpy's kernel is 1/(4 pi r): charges times 4 pi give our sum of q / r
    out = fmm3dpy.lfmm3d(eps=FMM_PRECISION, sources=sources, charges=4.0 * math.pi * charges,
                         targets=targets, pgt=2)
    field = -np.ascontiguousarray(out.gradtarg.T)
    _near_correction(targets, sources, charges, float(radius), field)
    return field


#: Measured cost of one pair in :func:`direct_field`, one thread, s
#: (``benchmarks/bench_manybody.py``: 1.4 to 4.5 ns on this project's shared machine).
DIRECT_PAIR_SECONDS = 1.5e-9


def fmm_seconds(targets: int, sources: int) -> float:
    """fmm3dpy's cost for a sum, s: a linear fit of its times measured on this machine
    (``benchmarks/bench_manybody.py``: 0.03 s for 1300 points, 3-4 s for 10^4, 45-51 s
    for 10^5 to 2 10^5 in a ring-shaped layer)."""
    return 0.02 + 2.5e-4 * (targets + sources)


def choose_method(targets: int, sources: int) -> str:
    """``direct`` or ``fmm``, whichever the cost model says is cheaper for this sum."""
    if targets * sources * DIRECT_PAIR_SECONDS <= fmm_seconds(targets, sources):
        return "direct"
    return "fmm" if fmm_available() else "direct"


def pair_field(targets: np.ndarray, sources: np.ndarray, charges: np.ndarray, radius: float,
               method: str = "auto") -> np.ndarray:
    """The field of charged droplets at targets, V/m.

    Parameters
    ----------
    targets : (n, 3) m
    sources : (m, 3) m, the droplets' centres
    charges : (m,) C
    radius : float
        The droplets' radius R, m (:func:`sphere_charge`).
    method : {"auto", "direct", "fmm"}

    Returns
    -------
    (n, 3) V/m. A target at a source's centre gets nothing from that source.
    """
    targets = np.ascontiguousarray(np.atleast_2d(targets), dtype=float).reshape(-1, 3)
    sources = np.ascontiguousarray(np.atleast_2d(sources), dtype=float).reshape(-1, 3)
    scaled = np.ascontiguousarray(charges, dtype=float) / (4.0 * math.pi * EPSILON_0)
    if method == "auto":
        method = choose_method(len(targets), len(sources))
    if method == "fmm":
        return fmm_field(targets, sources, scaled, radius)
    if method != "direct":
        raise ValueError(f"method: '{method}' is not one of auto | direct | fmm")
    out = np.zeros((3, len(targets)))
    t, s = targets.T.copy(), sources.T.copy()
    direct_field(t[0], t[1], t[2], s[0], s[1], s[2], scaled, float(radius) ** 2, out[0],
                 out[1], out[2])
    return out.T.copy()


register_slot("interactions", "system", "Coulomb forces between droplets in flight and from "
              "the charged deposits", default="off")
register_system("interactions", "coulomb", "each droplet's charge acts on every other, in "
                "flight and deposited (bed.deposit_charge_decay)")
register_slot("deposition", "system", "how a droplet comes to rest", default="point",
              offable=False)
register_system("deposition", "point", "the module's rule: it sticks where its centre "
                "reaches y = 0")
register_system("deposition", "stack", "it comes to rest on the bed or on earlier deposits "
                "by contact ([contact]), so height grows")
