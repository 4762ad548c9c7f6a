"""The electric field of the pixel grid, by superposition of point charges (ERRATA 6-7).

    E(r) = sum_p q_p (r - r_p) / (4 pi eps (|r - r_p|^2 + a^2)^(3/2))

The force on a droplet of charge q is q E; with q_p < 0 < q it pulls the droplet to the
pixels. The softening length ``a`` (``bed.softening_length``, default 1 um) keeps the
field finite on a pixel; it changes the field at distance d by a factor
(1 + a^2/d^2)^(-3/2), below 2e-6 for d > 1 mm.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Electric permittivity used by the seed, F/m.
EPSILON_0 = 8.854e-12


def field_numpy(
    positions: np.ndarray,
    pixel_positions: np.ndarray,
    pixel_charges: np.ndarray,
    softening: float = 0.0,
) -> np.ndarray:
    """Field of the pixels at many points, by direct summation.

    Parameters
    ----------
    positions : (n, 3) m
    pixel_positions : (P, 3) m
    pixel_charges : (P,) C
    softening : float
        Softening length a, m.

    Returns
    -------
    (n, 3) V/m
    """
    d = positions[:, None, :] - pixel_positions[None, :, :]
    r2 = np.einsum("npk,npk->np", d, d) + softening**2
    weight = pixel_charges / (4.0 * np.pi * EPSILON_0) / (r2 * np.sqrt(r2))
    return np.einsum("np,npk->nk", weight, d)


@njit(cache=True, error_model="numpy")
def field(
    x: float, y: float, z: float, pixels: np.ndarray, softening2: float, work: np.ndarray
) -> tuple[float, float, float]:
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
        Scratch space. The contributions are first written out (a loop the compiler
        vectorises) and then summed in pixel order, so the result does not depend on
        the machine's vector width.
    """
    px, py, pz, pq = pixels[0], pixels[1], pixels[2], pixels[3]
    cx, cy, cz = work[0], work[1], work[2]
    n = px.shape[0]
    for p in range(n):
        dx = x - px[p]
        dy = y - py[p]
        dz = z - pz[p]
        r2 = dx * dx + dy * dy + dz * dz + softening2
        s = pq[p] / (r2 * np.sqrt(r2))
        cx[p] = s * dx
        cy[p] = s * dy
        cz[p] = s * dz
    ex = 0.0
    ey = 0.0
    ez = 0.0
    for p in range(n):
        ex += cx[p]
        ey += cy[p]
        ez += cz[p]
    return ex, ey, ez


@njit(cache=True, error_model="numpy")
def field_many(
    x: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    count: int,
    pixels: np.ndarray,
    softening2: float,
    ex: np.ndarray,
    ey: np.ndarray,
    ez: np.ndarray,
) -> None:
    """Field at the first ``count`` of many points, written into ``ex, ey, ez`` (V/m).

    Pixel-outer, point-inner: the inner loop runs across points and vectorises. Each
    point's sum is taken in pixel order, the same order as :func:`field`, so the two
    agree to the last bit.
    """
    px, py, pz, pq = pixels[0], pixels[1], pixels[2], pixels[3]
    for i in range(count):
        ex[i] = 0.0
        ey[i] = 0.0
        ez[i] = 0.0
    for p in range(px.shape[0]):
        qx = px[p]
        qy = py[p]
        qz = pz[p]
        q = pq[p]
        for i in range(count):
            dx = x[i] - qx
            dy = y[i] - qy
            dz = z[i] - qz
            r2 = dx * dx + dy * dy + dz * dz + softening2
            s = q / (r2 * np.sqrt(r2))
            ex[i] += s * dx
            ey[i] += s * dy
            ez[i] += s * dz


@njit(cache=True, error_model="numpy")
def field_many_single(
    x: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
    count: int,
    pixels: np.ndarray,
    softening2: float,
    ex: np.ndarray,
    ey: np.ndarray,
    ez: np.ndarray,
) -> None:
    """:func:`field_many` in single precision (``numerics.field_precision = "single"``).

    Positions, pixels and the sum are float32 (IEEE, so still the same bits on every
    machine); the field comes back as float64. Its relative error is about 1e-7
    (``benchmarks/bench_scale.py`` measures what it does to landing points), and it is
    about 2.5 times faster.
    """
    xs = np.empty(count, dtype=np.float32)
    ys = np.empty(count, dtype=np.float32)
    zs = np.empty(count, dtype=np.float32)
    for i in range(count):
        xs[i] = np.float32(x[i])
        ys[i] = np.float32(y[i])
        zs[i] = np.float32(z[i])
    sx = np.empty(count, dtype=np.float32)
    sy = np.empty(count, dtype=np.float32)
    sz = np.empty(count, dtype=np.float32)
    # the same loop as field_many, compiled for float32 operands
    field_many(xs, ys, zs, count, pixels.astype(np.float32), np.float32(softening2), sx, sy, sz)
    for i in range(count):
        ex[i] = np.float64(sx[i])
        ey[i] = np.float64(sy[i])
        ez[i] = np.float64(sz[i])
