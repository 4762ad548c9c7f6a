"""The electric field of the bed's pixels, by superposition of point charges.

    E(r) = sum_p q_p (r - r_p) / (4 pi eps (|r - r_p|^2 + a^2)^(3/2))

The force on a droplet of charge q is q E; with q_p < 0 < q it pulls the droplet to the
pixels. The softening length ``a`` (``bed.softening_length``, default 1 um) keeps the
field finite on a pixel; it changes the field at distance d by a factor
(1 + a^2/d^2)^(-3/2), below 2e-6 for d > 1 mm.

The law of one pixel is :func:`robotprint.physics.electrostatics.point_charge`;
:func:`field_at` sums it over the pixels at one point and :func:`field_at_many` at many
points at once (the loop over points is the inner one, so it vectorises). Both sum each
point's contributions in pixel order, so they give the same bits. The field is linear in
the charges: the pixel array holds each charge relative to the bed's charge scale
(:func:`charge_scale`), and the driver multiplies the sum by the droplet's charge over
mass times that scale.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from robotprint.jit import compiled_inline, compiled_only
from robotprint.physics.electrostatics import EPSILON_0, point_charge
from robotprint.physics.fastfield import (
    SCRATCH,
    FieldTree,
    auto_fast,
    build,
    domain,
    empty_tree,
    finest_box,
    tree_field,
)
from robotprint.physics.registry import register_field, register_slot

#: :func:`field_at_many` pads its points to a multiple of this (eight float32 lanes of
#: AVX2): the vector loop leaves the rest to scalar square roots and divisions, which on a
#: block whose droplets have begun to land cost more than the padding.
LANES = 8


@njit(cache=True, error_model="numpy")
def field_at(x, y, z, pixels, softening2, work):
    """Field of the pixels at one point, V/m.

    Parameters
    ----------
    x, y, z : float
        Position, m.
    pixels : (4, P)
        x, y, z (m) and q_p / (4 pi eps) (V m) of each pixel.
    softening2 : float
        a^2, m^2.
    work : (3, P)
        Scratch: the contributions are written out first (a loop that vectorises) and
        then summed in pixel order, so the result does not depend on the vector width.
    """
    px, py, pz, pq = pixels[0], pixels[1], pixels[2], pixels[3]
    cx, cy, cz = work[0], work[1], work[2]
    n = px.shape[0]
    for p in range(n):
        cx[p], cy[p], cz[p] = point_charge(x - px[p], y - py[p], z - pz[p], pq[p], softening2)
    ex = 0.0
    ey = 0.0
    ez = 0.0
    for p in range(n):
        ex += cx[p]
        ey += cy[p]
        ez += cz[p]
    return ex, ey, ez


@njit(cache=True, error_model="numpy")
def field_at_many(x, y, z, count, pixels, softening2, ex, ey, ez):
    """Field at the first ``count`` of many points, written into ``ex, ey, ez`` (V/m).

    Pixel-outer, point-inner: the inner loop runs across points and vectorises. Works
    for float64 and float32 operands alike (the single-precision sum). Where the arrays
    have room, the points are padded to a multiple of :data:`LANES` with copies of the
    last one (entries ``count`` on of ``x, y, z, ex, ey, ez`` are overwritten), so that no
    point is left to the vector loop's scalar remainder.
    """
    px, py, pz, pq = pixels[0], pixels[1], pixels[2], pixels[3]
    width = min(-(-count // LANES) * LANES, x.shape[0], y.shape[0], z.shape[0],
                ex.shape[0], ey.shape[0], ez.shape[0])
    for i in range(count, width):
        x[i] = x[count - 1]
        y[i] = y[count - 1]
        z[i] = z[count - 1]
    for i in range(width):
        ex[i] = 0.0
        ey[i] = 0.0
        ez[i] = 0.0
    n = px.shape[0]
    first = 0
    # Four pixels a pass over the points (a quarter of the passes' loads and stores); each
    # point's sum still takes them one by one in pixel order, so the bits do not change.
    while first + 4 <= n:
        ax, ay, az, aq = px[first], py[first], pz[first], pq[first]
        bx, by, bz, bq = px[first + 1], py[first + 1], pz[first + 1], pq[first + 1]
        cx, cy, cz, cq = px[first + 2], py[first + 2], pz[first + 2], pq[first + 2]
        dx, dy, dz, dq = px[first + 3], py[first + 3], pz[first + 3], pq[first + 3]
        for i in range(width):
            xi, yi, zi = x[i], y[i], z[i]
            fx, fy, fz = point_charge(xi - ax, yi - ay, zi - az, aq, softening2)
            gx, gy, gz = point_charge(xi - bx, yi - by, zi - bz, bq, softening2)
            hx, hy, hz = point_charge(xi - cx, yi - cy, zi - cz, cq, softening2)
            kx, ky, kz = point_charge(xi - dx, yi - dy, zi - dz, dq, softening2)
            ex[i] = (((ex[i] + fx) + gx) + hx) + kx
            ey[i] = (((ey[i] + fy) + gy) + hy) + ky
            ez[i] = (((ez[i] + fz) + gz) + hz) + kz
        first += 4
    for p in range(first, n):
        qx, qy, qz, q = px[p], py[p], pz[p], pq[p]
        for i in range(width):
            fx, fy, fz = point_charge(x[i] - qx, y[i] - qy, z[i] - qz, q, softening2)
            ex[i] += fx
            ey[i] += fy
            ez[i] += fz


@compiled_only
def field_scratch(size, pixels):
    """Work arrays for :func:`bed_field` on up to ``size`` points (with room for the
    padding of :func:`field_at_many`)."""
    room = -(-size // LANES) * LANES
    return (np.empty(room), np.empty(room), np.empty(room), np.zeros(room), np.zeros(room),
            np.zeros(room), np.empty(room, dtype=np.float32), np.empty(room, dtype=np.float32),
            np.empty(room, dtype=np.float32), np.empty((3, room), dtype=np.float32),
            np.empty((3, pixels.shape[1])), np.empty(SCRATCH))


@compiled_inline
def bed_field(count, todo, state, pixels, pixels32, softening2, single, tree, work):
    """The bed's field (V/m, per unit charge scale) at the points ``state[r, :3]`` of the
    rows r in ``todo[:count]``, summed directly in float64: three arrays whose first
    ``count`` entries hold it.

    One point alone is summed across the pixels (:func:`field_at`), many across the points
    at once. ``single`` is ``numerics.field_precision == "single"``, which must be False
    here (:func:`bed_field_single` is the float32 sum: each precision is a function of
    its own, so that the kernels compile only the one they use, :func:`field_kind`);
    None (a compiled caller's own argument) is one point, ``todo[0]``. ``tree`` is not
    used (see :func:`bed_field_tables`, the same call with the fast solver's tables);
    ``work`` comes from :func:`field_scratch`.
    """
    x, y, z, ex, ey, ez, x32, y32, z32, e32, one, scratch = work
    if pixels.shape[1] == 0 or count == 0:
        return ex, ey, ez
    if single:
        raise ValueError("numerics.field_precision: kernels compiled for 'double'")
    if single is None or count == 1:
        r = todo[0]
        ex[0], ey[0], ez[0] = field_at(state[r, 0], state[r, 1], state[r, 2], pixels,
                                       softening2, one)
        return ex, ey, ez
    for c in range(count):
        r = todo[c]
        x[c] = state[r, 0]
        y[c] = state[r, 1]
        z[c] = state[r, 2]
    field_at_many(x, y, z, count, pixels, softening2, ex, ey, ez)
    return ex, ey, ez


@compiled_inline
def bed_field_single(count, todo, state, pixels, pixels32, softening2, single, tree, work):
    """:func:`bed_field` summed in float32 (``numerics.field_precision = "single"``,
    ``single`` True), one point or many alike; ``single`` None is one point, ``todo[0]``,
    in float64, as in :func:`bed_field`.
    """
    x, y, z, ex, ey, ez, x32, y32, z32, e32, one, scratch = work
    if pixels.shape[1] == 0 or count == 0:
        return ex, ey, ez
    if single is None:
        r = todo[0]
        ex[0], ey[0], ez[0] = field_at(state[r, 0], state[r, 1], state[r, 2], pixels,
                                       softening2, one)
        return ex, ey, ez
    if not single:
        raise ValueError("numerics.field_precision: kernels compiled for 'single'")
    for c in range(count):
        r = todo[c]
        x32[c] = np.float32(state[r, 0])
        y32[c] = np.float32(state[r, 1])
        z32[c] = np.float32(state[r, 2])
    field_at_many(x32, y32, z32, count, pixels32, np.float32(softening2), e32[0], e32[1],
                  e32[2])
    for c in range(count):
        ex[c] = np.float64(e32[0, c])
        ey[c] = np.float64(e32[1, c])
        ez[c] = np.float64(e32[2, c])
    return ex, ey, ez


@compiled_inline
def bed_field_tables(count, todo, state, pixels, pixels32, softening2, single, tree, work):
    """:func:`bed_field` with the fast solver's tables (``tree``): each point is looked up
    (:func:`robotprint.physics.fastfield.tree_field`, in float64, whatever ``single``).

    A separate function, so that a model without tables compiles none of the lookup (the
    composition's kernels are compiled for one of the three: :func:`field_kind`).
    """
    ex, ey, ez, scratch = work[3], work[4], work[5], work[11]
    if pixels.shape[1] == 0 or count == 0:
        return ex, ey, ez
    for c in range(count):
        r = todo[c]
        ex[c], ey[c], ez[c] = tree_field(state[r, 0], state[r, 1], state[r, 2], tree,
                                         pixels, softening2, scratch)
    return ex, ey, ez


def field_kind(arrays, single: bool = False) -> str:
    """Which bed-field function a model's kernels need: ``"tables"`` when its arrays hold
    the fast solver's tables, else the direct sum, ``"single"`` in float32 (``single``:
    ``numerics.field_precision == "single"``) or ``"direct"`` in float64."""
    if arrays.field_tree.degree >= 0:
        return "tables"
    return "single" if single else "direct"

def charge_scale(scenario) -> float:
    """The bed's charge scale, C: ``bed.pixel_charge`` when it is one number, else 1.

    The pixel array holds charges relative to this scale, so a design can change a
    uniform pixel charge through the field factor alone.
    """
    charge = scenario.bed.pixel_charge
    return 1.0 if isinstance(charge, list) else float(charge)


def pixel_array(scenario) -> np.ndarray:
    """Pixels that are on, as (4, P): x, y, z (m) and q_p / (4 pi eps) relative to
    :func:`charge_scale` (V m/C; 1/(4 pi eps) for a uniform charge)."""
    positions = scenario.pixel_positions()
    n = scenario.bed.pixels
    mask = (np.ones(n * n, dtype=bool) if scenario.bed.pixel_mask is None
            else np.asarray(scenario.bed.pixel_mask, dtype=bool).ravel(order="F"))
    if isinstance(scenario.bed.pixel_charge, list):
        weights = scenario.pixel_charges()
        mask &= weights != 0.0
    else:
        weights = np.ones(n * n)
    out = np.empty((4, int(mask.sum())))
    out[:3] = positions[mask].T
    out[3] = weights[mask] / (4.0 * math.pi * EPSILON_0)
    return np.ascontiguousarray(out)


def field_tables(scenario, pixels: np.ndarray) -> FieldTree:
    """The fast solver's tables for a scenario's pixels (``numerics.field_solver``), or
    none (the direct sum): ``auto`` uses them from
    :data:`robotprint.physics.fastfield.AUTO_PIXELS` pixels that are on
    (:data:`~robotprint.physics.fastfield.AUTO_PIXELS_SINGLE` with a single-precision sum)."""
    solver = scenario.numerics.field_solver
    single = scenario.numerics.field_precision == "single"
    if pixels.shape[1] == 0 or solver == "direct" or (
            solver == "auto" and not auto_fast(pixels.shape[1], single)):
        return empty_tree()
    arm = scenario.arm
    reach = arm.base[1] + sum(abs(length) for length in arm.link_lengths)
    spacing, root = domain(scenario.bed.size, scenario.bed.pixels, 1.1 * reach)
    return build(pixels, scenario.bed.softening_length ** 2,
                 finest_box(scenario.bed.size, spacing), root, scenario.numerics.field_degree)


def pack_pixels(scenario, droplet):
    """The pixel array, the field factor q/m times the charge scale (C/kg x C) and the
    fast solver's tables (:func:`field_tables`)."""
    pixels = pixel_array(scenario)
    return (pixels, droplet.charge / droplet.mass * charge_scale(scenario),
            field_tables(scenario, pixels))


register_slot("electric", "field", "the field of the charged pixels", default="coulomb")
register_field("electric", "coulomb", pack_pixels,
               "q E with E the superposed field of the charged point pixels")
