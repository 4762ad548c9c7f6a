"""The bed's field at a cost per point that does not grow with the number of pixels.

``numerics.field_solver = "fast"`` replaces the sum over every pixel by a precomputed
*far field* and a short sum over the pixels *near* the point:

- Space above the bed is cut into an octree of cubes. A pixel is **near** a cube of side
  w when its distance to the cube (the largest of its distances along x, y and z) is
  below ``SEPARATION`` w = 3 w. A cube with near pixels is split into eight until its
  side is at most the pixel spacing; the cubes that are not split are the leaves.
- Each leaf holds the field of all its **far** pixels as a polynomial of total degree
  ``numerics.field_degree`` in Chebyshev polynomials of the leaf's local coordinates
  (3 components, (d + 1)(d + 2)(d + 3)/6 coefficients each), and the list of its near
  pixels, summed directly (:func:`robotprint.physics.electrostatics.point_charge`) at each
  point. Away from the bed a leaf has no near pixels; at the bottom a leaf of the pixel
  spacing has at most 7 x 7 of them.
- Far pixels are at least 3 w from the leaf, so their field is analytic well beyond it
  and the polynomial converges geometrically with the degree: the field's largest error
  falls by about 5 times per degree, to about 1e-7 of the bed's field at degree 8, the
  default; from degree 9 the single-precision storage of the tables sets a floor near
  4e-8 (measured in ``docs/benchmarks.md``). Landing points move by about 1e-9 m against
  the direct sum.
- Points outside the octree's cube (far from the bed, or below it) are summed directly.

The tables are per unit charge scale, like the pixel array: a design that scales a
uniform pixel charge scales the field through the field factor and shares the tables.
They are built once per bed and machine (kept in the process and, like the compiled
kernels, in the cache folder's ``fields``; a model sent to another process carries the
recipe, not the tables) by a downward pass: a child's far field is
its parent's polynomial re-expanded on the child (exact) plus the pixels that are near
the parent but far from the child, summed at the child's Chebyshev nodes and fitted.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from robotprint import atomic
from robotprint.physics.electrostatics import point_charge

#: A pixel is near a cube of side w closer than SEPARATION w (largest axis distance).
SEPARATION = 3.0
#: Polynomial degree of the far field when the scenario does not say.
DEFAULT_DEGREE = 8
#: Largest degree accepted.
MAX_DEGREE = 14


class FieldTree(NamedTuple):
    """The fast solver's tables (empty arrays when the direct sum is used).

    Attributes
    ----------
    root : (4,) float64
        Lowest corner x, y, z (m) and side (m) of the octree's cube; (0,) when empty.
    child : (nodes,) int64
        Index of a node's first child (its eight children are consecutive, octant
        ``(x >= centre) + 2 (y >= centre) + 4 (z >= centre)``), or ``-1 - leaf`` for a
        leaf. Node 0 is the root.
    coefficients : (leaves, 3, terms) float32
        Far field of each leaf, V/m per unit charge scale, by Chebyshev term
        ``T_i(u) T_j(v) T_k(w)`` with i + j + k <= degree (i outer, k inner).
    near_start : (leaves + 1,) int64
    near : (total,) int64
        Leaf l's near pixels are columns ``near[near_start[l]:near_start[l + 1]]`` of the
        pixel array, in pixel order.
    degree : int
        Total degree of the polynomials (-1 when empty).
    """

    root: np.ndarray
    child: np.ndarray
    coefficients: np.ndarray
    near_start: np.ndarray
    near: np.ndarray
    degree: int

    def __reduce__(self):
        # The tables can be tens of MB: a model sent to another process carries the
        # recipe and is rebuilt there (once per process, see _CACHE).
        return (_rebuild, (self.recipe(),))

    def recipe(self) -> tuple:
        """What :func:`build` needs to make these tables again."""
        return _RECIPES.get(id(self.child), ("empty",))

    @property
    def nbytes(self) -> int:
        """Memory the tables take, bytes."""
        return int(sum(a.nbytes for a in (self.root, self.child, self.coefficients,
                                          self.near_start, self.near)))

    @property
    def leaves(self) -> int:
        """Number of leaves of the octree."""
        return int(self.coefficients.shape[0])


def empty_tree() -> FieldTree:
    """The tables of the direct sum: none."""
    return FieldTree(np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 3, 1), np.float32),
                     np.zeros(1, np.int64), np.zeros(0, np.int64), -1)


# ---- evaluation ---------------------------------------------------------------------------------
#: Scratch floats :func:`tree_field` needs: Chebyshev values of three coordinates and the
#: weight of every term (at most MAX_DEGREE).
SCRATCH = 3 * (MAX_DEGREE + 1) + (MAX_DEGREE + 1) * (MAX_DEGREE + 2) * (MAX_DEGREE + 3) // 6 + 8


@njit(error_model="numpy", inline="always")
def _polynomial(coefficients, leaf, degree, u, v, w, scratch):
    """The leaf's polynomial at local coordinates (u, v, w) in [-1, 1]^3.

    The term weights T_i(u) T_j(v) T_k(w) are written out first; each component is then
    summed in four interleaved partial sums in a fixed order (the same bits whatever the
    vector width), so the sums do not wait on one another.
    """
    size = degree + 1
    for axis in range(3):
        t = u if axis == 0 else (v if axis == 1 else w)
        base = axis * size
        scratch[base] = 1.0
        if degree >= 1:
            scratch[base + 1] = t
        for n in range(2, size):
            scratch[base + n] = 2.0 * t * scratch[base + n - 1] - scratch[base + n - 2]
    weights = 3 * size
    count = 0
    for i in range(size):
        for j in range(size - i):
            tij = scratch[i] * scratch[size + j]
            for k in range(size - i - j):
                scratch[weights + count] = tij * scratch[2 * size + k]
                count += 1
    x0 = x1 = x2 = x3 = 0.0
    y0 = y1 = y2 = y3 = 0.0
    z0 = z1 = z2 = z3 = 0.0
    t = 0
    while t + 4 <= count:
        w0 = scratch[weights + t]
        w1 = scratch[weights + t + 1]
        w2 = scratch[weights + t + 2]
        w3 = scratch[weights + t + 3]
        x0 += np.float64(coefficients[leaf, 0, t]) * w0
        x1 += np.float64(coefficients[leaf, 0, t + 1]) * w1
        x2 += np.float64(coefficients[leaf, 0, t + 2]) * w2
        x3 += np.float64(coefficients[leaf, 0, t + 3]) * w3
        y0 += np.float64(coefficients[leaf, 1, t]) * w0
        y1 += np.float64(coefficients[leaf, 1, t + 1]) * w1
        y2 += np.float64(coefficients[leaf, 1, t + 2]) * w2
        y3 += np.float64(coefficients[leaf, 1, t + 3]) * w3
        z0 += np.float64(coefficients[leaf, 2, t]) * w0
        z1 += np.float64(coefficients[leaf, 2, t + 1]) * w1
        z2 += np.float64(coefficients[leaf, 2, t + 2]) * w2
        z3 += np.float64(coefficients[leaf, 2, t + 3]) * w3
        t += 4
    while t < count:
        wt = scratch[weights + t]
        x0 += np.float64(coefficients[leaf, 0, t]) * wt
        y0 += np.float64(coefficients[leaf, 1, t]) * wt
        z0 += np.float64(coefficients[leaf, 2, t]) * wt
        t += 1
    return (x0 + x1) + (x2 + x3), (y0 + y1) + (y2 + y3), (z0 + z1) + (z2 + z3)


@njit(error_model="numpy")
def tree_field(x, y, z, tree, pixels, softening2, scratch):
    """The bed's field at one point by the tables (V/m per unit charge scale), or by the
    direct sum over every pixel outside the octree's cube. ``scratch``: SCRATCH floats."""
    root = tree.root
    side = root[3]
    px, py, pz, pq = pixels[0], pixels[1], pixels[2], pixels[3]
    if not (root[0] <= x <= root[0] + side and root[1] <= y <= root[1] + side
            and root[2] <= z <= root[2] + side):
        ex = 0.0
        ey = 0.0
        ez = 0.0
        for p in range(px.shape[0]):
            fx, fy, fz = point_charge(x - px[p], y - py[p], z - pz[p], pq[p], softening2)
            ex += fx
            ey += fy
            ez += fz
        return ex, ey, ez
    half = 0.5 * side
    cx = root[0] + half
    cy = root[1] + half
    cz = root[2] + half
    child = tree.child
    first = child[0]
    while first >= 0:
        half *= 0.5
        octant = 0
        if x >= cx:
            octant += 1
            cx += half
        else:
            cx -= half
        if y >= cy:
            octant += 2
            cy += half
        else:
            cy -= half
        if z >= cz:
            octant += 4
            cz += half
        else:
            cz -= half
        first = child[first + octant]
    leaf = -1 - first
    ex, ey, ez = _polynomial(tree.coefficients, leaf, tree.degree, (x - cx) / half,
                             (y - cy) / half, (z - cz) / half, scratch)
    near = tree.near
    for m in range(tree.near_start[leaf], tree.near_start[leaf + 1]):
        p = near[m]
        fx, fy, fz = point_charge(x - px[p], y - py[p], z - pz[p], pq[p], softening2)
        ex += fx
        ey += fy
        ez += fz
    return ex, ey, ez


# ---- construction -------------------------------------------------------------------------------
def terms(degree: int) -> np.ndarray:
    """The (i, j, k) of each Chebyshev term, i + j + k <= degree, in the tables' order."""
    return np.array([(i, j, k) for i in range(degree + 1) for j in range(degree + 1 - i)
                     for k in range(degree + 1 - i - j)], dtype=np.int64)


def _basis(points: np.ndarray, powers: np.ndarray) -> np.ndarray:
    """Chebyshev products at local points (m, 3): (m, terms)."""
    degree = int(powers.max(initial=0))
    cheb = np.empty((3, degree + 1, points.shape[0]))
    for axis in range(3):
        t = points[:, axis]
        cheb[axis, 0] = 1.0
        if degree >= 1:
            cheb[axis, 1] = t
        for n in range(2, degree + 1):
            cheb[axis, n] = 2.0 * t * cheb[axis, n - 1] - cheb[axis, n - 2]
    return (cheb[0, powers[:, 0]] * cheb[1, powers[:, 1]] * cheb[2, powers[:, 2]]).T


def _fitting(degree: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 1D Chebyshev-Gauss nodes (degree + 1,), the 1D transform (size, size) from
    values at the nodes to Chebyshev coefficients, and the re-expansion
    (8, terms, terms) of a parent's polynomial on each child octant (``[octant, s, t]``:
    parent term s to child term t).

    Chebyshev polynomials up to the degree are orthogonal on the Gauss nodes, so the
    tensor fit is three 1D transforms, and truncating it to total degree <= d is its
    least-squares fit in that space (no linear algebra to ill-condition).
    """
    cached = _FITTING.get(degree)
    if cached is not None:
        return cached
    powers = terms(degree)
    size = degree + 1
    angles = np.pi * (np.arange(size) + 0.5) / size
    line = np.cos(angles)
    # T_i(t_a) = cos(i arccos t_a), from the angles themselves: NumPy's arccos differs in
    # its last bits between CPUs (its AVX-512 loop), its cos does not
    cheb = np.cos(np.outer(np.arange(size), angles))
    transform = cheb * np.where(np.arange(size) == 0, 1.0, 2.0)[:, None] / size
    grid = np.stack(np.meshgrid(line, line, line, indexing="ij"), axis=-1).reshape(-1, 3)
    fit = np.einsum("ia,jb,kc->ijkabc", transform, transform, transform).reshape(
        size ** 3, size ** 3)[powers[:, 0] * size * size + powers[:, 1] * size + powers[:, 2]]
    shift = np.empty((8, powers.shape[0], powers.shape[0]))
    for octant in range(8):
        offset = np.array([octant & 1, (octant >> 1) & 1, (octant >> 2) & 1]) - 0.5
        # einsum's own loops, not BLAS: a threaded BLAS can stall on a busy machine
        shift[octant] = np.einsum("ta,as->st", fit, _basis(0.5 * grid + offset, powers),
                                  optimize=False)
    _FITTING[degree] = (line, np.ascontiguousarray(transform), np.ascontiguousarray(shift))
    return _FITTING[degree]


_FITTING: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}


@njit(error_model="numpy", cache=True)
def _is_near(px, pz, cx, cy, cz, half):
    dx = abs(px - cx) - half
    dy = abs(cy) - half  # pixels lie on y = 0
    dz = abs(pz - cz) - half
    return max(dx, dy, dz) < SEPARATION * 2.0 * half


@njit(error_model="numpy", parallel=True, cache=True)
def _split(centres, half, near_start, near, pixels):
    """Each box's eight children: their centres and near lists (a subset of the box's).

    Returns (centres (8 m, 3), counts (8 m,), lists (8 m, longest) int64).
    """
    boxes = centres.shape[0]
    longest = 0
    for b in range(boxes):
        longest = max(longest, near_start[b + 1] - near_start[b])
    out_centres = np.empty((8 * boxes, 3))
    counts = np.zeros(8 * boxes, np.int64)
    lists = np.empty((8 * boxes, max(longest, 1)), np.int64)
    quarter = 0.5 * half
    for b in prange(boxes):
        for octant in range(8):
            c = 8 * b + octant
            cx = centres[b, 0] + (quarter if octant & 1 else -quarter)
            cy = centres[b, 1] + (quarter if octant & 2 else -quarter)
            cz = centres[b, 2] + (quarter if octant & 4 else -quarter)
            out_centres[c, 0] = cx
            out_centres[c, 1] = cy
            out_centres[c, 2] = cz
            n = 0
            for m in range(near_start[b], near_start[b + 1]):
                p = near[m]
                if _is_near(pixels[0, p], pixels[2, p], cx, cy, cz, quarter):
                    lists[c, n] = p
                    n += 1
            counts[c] = n
    return out_centres, counts, lists


@njit(error_model="numpy", cache=True)
def _add_far(gx, gy, gz, qx, qy, qz, q, softening2, vx, vy, vz):
    """Add one far pixel's field at the nodes into (vx, vy, vz).

    Offsets are taken and the sums kept in double precision; the inverse cube of the
    distance in single (3.5 times faster, vectorised): a relative error of 1e-7 of a far
    pixel's term, below the polynomial's own (this builds a table, it is not the law).
    """
    for a in range(gx.shape[0]):
        dx = gx[a] - qx
        dy = gy[a] - qy
        dz = gz[a] - qz
        r2 = np.float32(dx * dx + dy * dy + dz * dz + softening2)
        s = q * np.float64(np.float32(1.0) / (r2 * np.sqrt(r2)))
        vx[a] += s * dx
        vy[a] += s * dy
        vz[a] += s * dz


@njit(error_model="numpy", parallel=True, cache=True)
def _children_far(centres, half, parent_start, parent_near, counts, lists, pixels,
                  softening2, line, transform, shift, parent_coefficients):
    """Far-field coefficients (children, 3, terms) of children (8 per parent, in octant
    order): the parent's polynomial re-expanded on the child (exact) plus the fit of the
    pixels near the parent and not near the child, summed at the child's nodes (the
    tensor grid of ``line``). The inner loops run over nodes or terms: they vectorise."""
    size = line.shape[0]
    nodes = size * size * size
    nterms = shift.shape[1]
    children = centres.shape[0]
    out = np.zeros((children, 3, nterms))
    for c in prange(children):
        b = c // 8
        octant = c % 8
        gx = np.empty(nodes)
        gy = np.empty(nodes)
        gz = np.empty(nodes)
        for a in range(nodes):
            gx[a] = centres[c, 0] + half * line[a // (size * size)]
            gy[a] = centres[c, 1] + half * line[(a // size) % size]
            gz[a] = centres[c, 2] + half * line[a % size]
        vx = np.zeros(nodes)
        vy = np.zeros(nodes)
        vz = np.zeros(nodes)
        n = 0
        for m in range(parent_start[b], parent_start[b + 1]):  # both lists in pixel order
            p = parent_near[m]
            if n < counts[c] and lists[c, n] == p:
                n += 1
                continue
            _add_far(gx, gy, gz, pixels[0, p], pixels[1, p], pixels[2, p], pixels[3, p],
                     softening2, vx, vy, vz)
        one = np.empty((size, size, size))
        two = np.empty((size, size, size))
        full = np.empty((size, size, size))
        for axis in range(3):
            values = vx if axis == 0 else (vy if axis == 1 else vz)
            # three 1D transforms, [x, y, z] -> [x, y, k] -> [x, j, k] -> [i, j, k], each
            # accumulated along its output index (no reductions: they vectorise)
            one[:] = 0.0
            two[:] = 0.0
            full[:] = 0.0
            for x in range(size):
                for y in range(size):
                    for z in range(size):
                        v = values[(x * size + y) * size + z]
                        for k in range(size):
                            one[x, y, k] += transform[k, z] * v
            for x in range(size):
                for y in range(size):
                    for j in range(size):
                        w = transform[j, y]
                        for k in range(size):
                            two[x, j, k] += w * one[x, y, k]
            for x in range(size):
                for i in range(size):
                    w = transform[i, x]
                    for j in range(size):
                        for k in range(size):
                            full[i, j, k] += w * two[x, j, k]
            t = 0
            for i in range(size):
                for j in range(size - i):
                    for k in range(size - i - j):
                        out[c, axis, t] = full[i, j, k]
                        t += 1
            row = out[c, axis]
            for s in range(nterms):
                weight = parent_coefficients[b, axis, s]
                for t in range(nterms):
                    row[t] += shift[octant, s, t] * weight
    return out


#: Tables built in this process, by recipe digest.
_CACHE: dict[str, FieldTree] = {}
#: The recipe of each cached tree, by the id of its child array.
_RECIPES: dict[int, tuple] = {}


def build(pixels: np.ndarray, softening2: float, spacing: float, root: np.ndarray,
          degree: int = DEFAULT_DEGREE) -> FieldTree:
    """The fast solver's tables for a bed.

    Parameters
    ----------
    pixels : (4, P) float64
        Pixels that are on: x, y (= 0), z (m) and charge over 4 pi eps relative to the
        charge scale (:func:`robotprint.physics.coulomb.pixel_array`).
    softening2 : float
        Squared softening length, m^2.
    spacing : float
        Pixel spacing, m: the octree is refined down to boxes no larger than it.
    root : (4,) float64
        Lowest corner (m) and side (m) of the octree's cube.
    degree : int
        Total degree of the far-field polynomials.

    Returns
    -------
    FieldTree
    """
    pixels = np.ascontiguousarray(pixels, dtype=float)
    root = np.ascontiguousarray(root, dtype=float)
    recipe = ("tree", pixels.copy(), float(softening2), float(spacing), root.copy(),
              int(degree))
    key = _digest(recipe)
    tree = _CACHE.get(key) or _load(key)
    if tree is not None:
        _CACHE[key] = tree
        _RECIPES[id(tree.child)] = recipe
        return tree
    line, transform, shift = _fitting(degree)
    nterms = shift.shape[1]
    half = 0.5 * root[3]
    count = pixels.shape[1]
    # The root is the lowest octant of a virtual parent that holds every pixel as near
    # and no far field; every level is then made the same way.
    every = np.arange(count, dtype=np.int64)
    start = np.array([0, count], np.int64)
    _, counts, lists = _split(np.array([root[:3] + root[3]]), root[3], start, every, pixels)
    centres = (root[:3] + half)[None, :]
    counts, lists = counts[:1], lists[:1]
    coefficients = _children_far(centres, half, start, every, counts, lists, pixels,
                                 softening2, line, transform, shift[:1],
                                 np.zeros((1, 3, nterms)))
    children: list[np.ndarray] = []
    leaf_coefficients: list[np.ndarray] = []
    leaf_near: list[np.ndarray] = []
    level_start = 0
    leaf_count = 0
    while True:
        near_start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        near = np.concatenate([lists[b, :counts[b]] for b in range(counts.size)]
                              + [np.zeros(0, np.int64)]).astype(np.int64)
        split = (counts > 0) & (2.0 * half > spacing * (1.0 + 1e-12))
        leaf = np.flatnonzero(~split)
        parents = np.flatnonzero(split)
        child = np.empty(counts.size, np.int64)
        child[leaf] = -1 - (leaf_count + np.arange(leaf.size))
        child[parents] = level_start + counts.size + 8 * np.arange(parents.size)
        children.append(child)
        leaf_count += leaf.size
        for b in leaf:
            leaf_coefficients.append(coefficients[b])
            leaf_near.append(near[near_start[b]:near_start[b + 1]])
        if parents.size == 0:
            break
        sub_start = np.concatenate([[0], np.cumsum(counts[parents])]).astype(np.int64)
        sub_near = np.concatenate([near[near_start[b]:near_start[b + 1]] for b in parents])
        new_centres, new_counts, new_lists = _split(centres[parents], half, sub_start,
                                                    sub_near, pixels)
        new_coefficients = _children_far(new_centres, 0.5 * half, sub_start, sub_near,
                                         new_counts, new_lists, pixels, softening2, line,
                                         transform, shift, coefficients[parents])
        level_start += counts.size
        centres, counts, lists = new_centres, new_counts, new_lists
        coefficients = new_coefficients
        half *= 0.5
    starts = np.concatenate([[0], np.cumsum([n.size for n in leaf_near])]).astype(np.int64)
    tree = FieldTree(root=root, child=np.concatenate(children),
                     coefficients=np.ascontiguousarray(np.stack(leaf_coefficients),
                                                       dtype=np.float32),
                     near_start=starts,
                     near=np.concatenate(leaf_near + [np.zeros(0, np.int64)]).astype(np.int64),
                     degree=int(degree))
    _CACHE[key] = tree
    _RECIPES[id(tree.child)] = recipe
    _store(key, tree)
    return tree


def _cache_file(key: str) -> Path | None:
    from robotprint.integrate.compose import cache_folder

    try:
        folder = cache_folder().parent / "fields"
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return folder / f"{key[:32]}.npz"


def _load(key: str) -> FieldTree | None:
    """Tables built before on this machine (the cache folder's ``fields``), if any."""
    path = _cache_file(key)
    if path is None or not path.is_file():
        return None
    try:
        with np.load(path) as data:
            if str(data["key"]) != key:
                return None
            with contextlib.suppress(OSError):
                os.utime(path)
            return FieldTree(data["root"], data["child"], data["coefficients"],
                             data["near_start"], data["near"], int(data["degree"]))
    except (OSError, ValueError, KeyError):
        return None  # damaged or from another version: built again


def _store(key: str, tree: FieldTree) -> None:
    path = _cache_file(key)
    if path is None:
        return
    with contextlib.suppress(OSError):
        atomic.write_with(path, lambda handle: np.savez(
            handle, key=np.array(key), root=tree.root, child=tree.child,
            coefficients=tree.coefficients, near_start=tree.near_start, near=tree.near,
            degree=np.array(tree.degree)))


def _digest(recipe: tuple) -> str:
    digest = hashlib.sha256()
    for part in recipe:
        digest.update(part.tobytes() if isinstance(part, np.ndarray) else repr(part).encode())
    return digest.hexdigest()


def _rebuild(recipe: tuple) -> FieldTree:
    if recipe[0] == "empty":
        return empty_tree()
    _, pixels, softening2, spacing, root, degree = recipe
    return build(pixels, softening2, spacing, root, degree)


def domain(bed_size: float, pixels: int, reach: float) -> tuple[float, np.ndarray]:
    """Pixel spacing (m) and the octree's cube (lowest corner, side; m) for a bed.

    The cube spans twice the bed across (centred on it) and from the bed up to above
    ``reach`` (the highest point the dispenser can reach, m); points outside it (below
    the bed too: a stage of a step that ends below it) are summed directly.
    """
    spacing = bed_size / max(pixels - 1, 1)
    side = max(2.0 * bed_size, reach + spacing, 4.0 * spacing)
    return spacing, np.array([-0.5 * side, 0.0, -0.5 * side, side])


#: The finest boxes are coarsened (doubled) until about this many leaves suffice.
MAX_LEAVES = 24_000


def finest_box(bed_size: float, spacing: float) -> float:
    """Largest side of the octree's finest boxes, m: the pixel spacing, doubled while a
    bed would need more than about :data:`MAX_LEAVES` leaves (some 10 per finest box
    across the bed and its margin of 3 boxes a side). Up to about 48 x 48 pixels the
    finest boxes are the spacing (at most 7 x 7 near pixels); a larger bed keeps its
    tables within some 50 MB at the cost of more near pixels (at most 7 x 7 x 4^k)."""
    box = spacing
    while 10.0 * (bed_size / box + 6.0) ** 2 > MAX_LEAVES:
        box *= 2.0
    return box


def auto_fast(pixel_count: int, single: bool = False) -> bool:
    """Whether ``field_solver = "auto"`` picks the tables for a bed of this many pixels
    that are on: from :data:`AUTO_PIXELS` on (:data:`AUTO_PIXELS_SINGLE` when the direct
    sum would be taken in single precision), where they cost less than the direct sum."""
    return pixel_count >= (AUTO_PIXELS_SINGLE if single else AUTO_PIXELS)


#: ``auto`` uses the tables from this many pixels on (measured: docs/benchmarks.md, where
#: the direct double sum costs as much as the tables between 24 x 24 and 32 x 32 pixels).
AUTO_PIXELS = 1024
#: The same against the direct sum in single precision (``numerics.field_precision``),
#: about 2.5 times cheaper: it costs as much as the tables between 32 x 32 and 48 x 48.
AUTO_PIXELS_SINGLE = 2048
