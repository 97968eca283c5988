"""Static particles: seeding and per-particle state (paper Sec. 3, Sec. 5.1).

"Particles were placed so as not to overlap each other in the beginning.  Particles
outside of the target geometry were then removed.  [...] we made sure that
particles maintain certain radius between each other." (Sec. 5.1)

femice seeds a jittered cubic lattice: lattice points ``x0 + (i + 1/2) s`` are each
moved by a uniform random offset in ``[-j s, j s]^3`` (``j = particles.jitter``),
which keeps every pair at least ``(1 - 2 sqrt(3) j) s`` apart, then points outside
the container or closer than ``margin * s`` to the wall are removed.  The spacing
starts from the volume less the wall margin and is corrected until the kept
count is within 2% of the requested one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SceneError
from ..scene import ParticleSpec

__all__ = ["MESH_PER_SPACING", "Particles", "seed_particles", "neighbour_graph", "WATER", "ICE", "spacing_for_count"]

#: default element edge / particle spacing: about two particles per tet
MESH_PER_SPACING = 2.6

WATER = np.int8(0)
ICE = np.int8(1)


@dataclass
class Particles:
    """State of the static particles; every array has length ``n`` (or ``(n, 3)``).

    Attributes
    ----------
    x : (n, 3) float
        Positions [m] (never change).
    spacing : float
        Lattice spacing s [m].
    volume : float
        Water volume each particle stands for [m^3] (container volume / n).
    phase : (n,) int8
        0 = water, 1 = ice (Sec. 4.1); ice stays ice.
    air : (n,) float
        Dissolved air DP, as gas volume at STP [m^3] (Sec. 4.2).
    temperature : (n,) float
        Interpolated temperature [C] (Sec. 4.1, step 2).
    freeze_time : (n,) float
        Simulated time the particle crossed the freezing point [s]; NaN while water.
    direction : (n, 3) float
        Unit growth direction at freeze (the temperature gradient, cold to warm).
    front_speed : (n,) float
        Speed of the freezing isotherm at the particle when it froze [m/s].
    """

    x: np.ndarray
    spacing: float
    volume: float
    phase: np.ndarray
    air: np.ndarray
    temperature: np.ndarray
    freeze_time: np.ndarray
    direction: np.ndarray
    front_speed: np.ndarray

    @property
    def n(self) -> int:
        return self.x.shape[0]

    @classmethod
    def create(cls, x: np.ndarray, *, spacing: float, volume: float, temperature: float,
               air_content: float) -> Particles:
        n = x.shape[0]
        return cls(
            x=x, spacing=spacing, volume=volume,
            phase=np.zeros(n, dtype=np.int8),
            air=np.full(n, air_content * volume),
            temperature=np.full(n, float(temperature)),
            freeze_time=np.full(n, np.nan),
            direction=np.zeros((n, 3)),
            front_speed=np.zeros(n),
        )


def neighbour_graph(x: np.ndarray, radius: float, *, chunk: int = 1 << 14,
                    workers: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Neighbour lists within ``radius`` (CSR with sorted rows, no self pairs), built once.

    The pairs come from scipy's k-d tree (``sparse_distance_matrix``) a block of
    ``chunk`` rows at a time (16k), so that only one block's pair list exists as COO
    (24 bytes a pair) beside the result (12 bytes a pair, grown in place): 1M particles
    within 1.9 spacings have 26M pairs, whose COO list for all rows at once and its CSR
    copy made the run's peak memory (+1.4 GB; +0.5 GB in blocks).  The pairs, distances
    and their order are those of one query over all rows (a CSR matrix with sorted rows).

    Parameters
    ----------
    x : (n, 3) float
        Positions [m].
    radius : float
        Neighbour radius [m] (pairs with ``d <= radius``; pairs at distance 0 are dropped).
    chunk : int
        Rows per block.
    workers : int, optional
        Blocks queried at the same time, each in a thread (default
        :func:`femice._threads.threads`); the result does not depend on it.

    Returns
    -------
    indptr : (n + 1,) int64
    indices : (nnz,) int32
    distance : (nnz,) float [m]
    """
    import scipy.sparse as sp
    from scipy.spatial import cKDTree

    from .._threads import in_order, threads

    workers = threads() if workers is None else max(1, int(workers))

    x = np.asarray(x, dtype=float)
    n = len(x)
    tree = cKDTree(x)
    indptr = np.zeros(n + 1, dtype=np.int64)
    indices, distance = np.zeros(0, dtype=np.int32), np.zeros(0)

    def block(a):
        b = min(a + chunk, n)
        pairs = cKDTree(x[a:b]).sparse_distance_matrix(tree, radius, output_type="ndarray")
        D = sp.csr_matrix((pairs["v"], (pairs["i"], pairs["j"])), shape=(b - a, n))
        del pairs
        D.eliminate_zeros()   # the self pairs (and coincident points) have distance 0
        D.sort_indices()
        return b, D

    for b, D in in_order(block, range(0, n, chunk), workers):
        a = b - D.shape[0]
        k0 = indptr[a]
        indptr[a + 1:b + 1] = k0 + D.indptr[1:]
        k1 = int(indptr[b])
        if k1 > len(indices):
            # grown in place (realloc of a large block remaps its pages, no copy of the
            # pairs so far): room for the rest at this chunk's pairs per row, plus 10 %
            cap = int(1.1 * k1 * n / b) + 1
            indices.resize(cap, refcheck=False)
            distance.resize(cap, refcheck=False)
        indices[k0:k1] = D.indices
        distance[k0:k1] = D.data
    nnz = int(indptr[-1])
    indices.resize(nnz, refcheck=False)
    distance.resize(nnz, refcheck=False)
    return indptr, indices, distance


def spacing_for_count(volume: float, count: int) -> float:
    """Lattice spacing that puts about ``count`` particles in ``volume`` [m]."""
    return (volume / count) ** (1.0 / 3.0)


def seed_particles(container, spec: ParticleSpec, *, volume: float) -> tuple[np.ndarray, float]:
    """Seed particles inside the container.

    Parameters
    ----------
    container : Container
        Gives the bounding box, :meth:`~femice.geometry.container.Container.sdf` and point location.
    spec : ParticleSpec
        ``count`` or ``spacing``, ``jitter``, ``margin``, ``seed``.
    volume : float
        Water volume [m^3].

    Returns
    -------
    x : (n, 3) float
        Positions [m], deterministic for a given seed.
    spacing : float
        The lattice spacing used [m].
    elem : (n,) int
        Element of the tetrahedral mesh holding each particle.
    bary : (n, 4) float
        Barycentric coordinates of each particle in ``elem``.

    Raises
    ------
    SceneError
        When no particle fits (spacing too large for the container).
    """
    if spec.spacing > 0:
        s = spec.spacing
        x, elem, bary = _lattice(container, s, spec)
    else:
        # the lattice fills the volume less a layer of ``margin * s`` along the wall
        area = float(container.facet_geometry()[0].sum())
        s = spacing_for_count(volume, spec.count)
        for _ in range(4):
            s = spacing_for_count(max(volume - area * spec.margin * s, 0.1 * volume), spec.count)
        for _ in range(3):
            x, elem, bary = _lattice(container, s, spec)
            if len(x) == 0:
                break
            ratio = len(x) / spec.count
            if abs(ratio - 1) < 0.02:
                break
            s *= ratio ** (1.0 / 3.0)
    if len(x) < 8:
        raise SceneError(f"particles.spacing = {s:.4g} m leaves {len(x)} particles inside the "
                         "container (need at least 8); use a smaller spacing or a larger count")
    return x, s, elem, bary


def _lattice(container, s, spec):
    lo, hi = container.bounds
    n = np.maximum(np.floor((hi - lo) / s).astype(int), 1)
    start = lo + 0.5 * ((hi - lo) - (n - 1) * s)  # centre the lattice in the box
    # only lattice points within some element's bounding box can be inside: the
    # location test then costs in proportion to the volume, not the box
    node = _lattice_candidates(container.p, container.t, start, s, n, spec.jitter * s)
    ijk = np.stack(np.unravel_index(node, tuple(n)), axis=1)
    g = (start + s * ijk) + _jitter(spec.seed, node, spec.jitter * s)
    # a point nearer the wall than the margin goes whatever the mesh says, so the depth
    # test comes first and only the deep points pay for the (costlier) location: on a
    # thin shape a fifth of the candidates are near the wall, most of them outside
    depth = (container.wall_distance(g, upper=1.01 * spec.margin * s)
             if container.shape == "file" else -container.sdf(g))
    g = g[depth >= spec.margin * s]
    # the tetrahedral mesh is a faceted approximation of a curved wall: keep only
    # points it contains, so every particle has an element
    elem, bary, inside = container.locator.locate(g)
    return g[inside], elem[inside], bary[inside]


#: lattice nodes between two candidates below which the jitter stream is drawn through
#: instead of skipped (a skip costs about as much as drawing this many rows)
_DRAW_THROUGH = 256
#: most rows of the jitter stream drawn at once
_DRAW_ROWS = 1 << 20


def _jitter(seed, node: np.ndarray, pad: float) -> np.ndarray:
    """Jitter of the lattice nodes ``node`` (sorted flat indices, C order), shape (m, 3) [m].

    Node ``k`` takes row ``k`` of one stream, ``default_rng(seed).uniform(-pad, pad,
    (total, 3))``: the same numbers whichever nodes are asked for.  Only the rows near
    the candidates are drawn; the stream skips the rest (``PCG64.advance``: a double is
    one step), so the cost follows the candidates, not the bounding box.
    """
    bitgen = np.random.PCG64(seed)
    rng = np.random.Generator(bitgen)
    out = np.empty((len(node), 3))
    if not len(node):
        return out
    cut = np.flatnonzero(np.diff(node) > _DRAW_THROUGH) + 1
    at = 0   # the stream's row
    for a, b in zip(np.r_[0, cut], np.r_[cut, len(node)]):
        while a < b:
            k0 = int(node[a])
            e = min(b, int(np.searchsorted(node, k0 + _DRAW_ROWS, side="left")))
            k1 = int(node[e - 1]) + 1
            bitgen.advance(3 * (k0 - at))
            d = rng.uniform(-pad, pad, size=(k1 - k0, 3))
            out[a:e] = d[node[a:e] - k0]
            at, a = k1, e
    return out


def _lattice_candidates(p: np.ndarray, t: np.ndarray, start: np.ndarray, s: float, n,
                        pad: float) -> np.ndarray:
    """Lattice nodes whose jittered point can lie in some element's bounding box.

    Node ``i`` (per axis) sits at ``start + i s``, moved by at most ``pad``; it is a
    candidate when that range meets an element's bounding box.  Conservative: a point
    inside an element is inside its bounding box.  Two exact ways, the cheaper one for
    the shape (the same nodes either way, ``tests/geometry/test_particles.py``):

    * a container that fills much of its bounding box: a difference array over the box
      (each element box marks its block through 8 signed corners, then cumulative sums),
      O(box nodes);
    * a thin one (the box's nodes more than :data:`_DENSE_PER_COLUMN` times the element
      columns): each element box is one z-interval of nodes per (x, y) column it covers,
      and the intervals of a column are sorted and merged, O(element columns), without a
      box-sized array.

    Parameters
    ----------
    p : (n_nodes, 3) float
        Mesh nodes [m].
    t : (n_elements, 4) int
        Tetrahedra.
    start : (3,) float
        First lattice node [m].
    s : float
        Lattice spacing [m].
    n : (3,) int
        Lattice nodes per axis.
    pad : float
        Largest displacement of a point from its node per axis [m] (the jitter).

    Returns
    -------
    (m,) int64
        Flat indices (C order, as ``np.ravel_multi_index`` with shape ``n``) of the
        candidate nodes, sorted and unique.
    """
    n = np.asarray(n, dtype=np.int64)
    corners = p[t]
    tol = 1e-9 * s + pad
    i0 = np.ceil((corners.min(axis=1) - tol - start) / s).astype(np.int64)
    i1 = np.floor((corners.max(axis=1) + tol - start) / s).astype(np.int64)
    i0, i1 = np.maximum(i0, 0), np.minimum(i1, n - 1)
    ok = np.all(i0 <= i1, axis=1)
    i0, i1 = i0[ok], i1[ok]
    columns = int(((i1[:, 0] - i0[:, 0] + 1) * (i1[:, 1] - i0[:, 1] + 1)).sum())
    if int(np.prod(n)) <= _DENSE_PER_COLUMN * columns:
        return _candidates_dense(i0, i1, n)
    return _candidates_merged(i0, i1, n)


#: box nodes per element column above which the candidates are merged intervals, not a
#: difference array over the box (about the two ways' costs per node and per column)
_DENSE_PER_COLUMN = 4


def _candidates_dense(i0: np.ndarray, i1: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The union of the node boxes ``[i0, i1]`` (inclusive) by a difference array over the box."""
    i1 = i1 + 1
    shape = tuple(n + 1)
    idx, sign = [], []
    for cx, cy, cz in np.ndindex(2, 2, 2):
        c = np.stack([(i0, i1)[cx][:, 0], (i0, i1)[cy][:, 1], (i0, i1)[cz][:, 2]])
        idx.append(np.ravel_multi_index(c, shape))
        sign.append(np.full(len(i0), (-1.0) ** (cx + cy + cz)))
    d = np.bincount(np.concatenate(idx), weights=np.concatenate(sign),
                    minlength=int(np.prod(shape))).reshape(shape).astype(np.int32)
    for axis in range(3):
        np.cumsum(d, axis=axis, out=d)
    return np.flatnonzero(d[:-1, :-1, :-1] > 0)


def _candidates_merged(i0: np.ndarray, i1: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The union of the node boxes ``[i0, i1]`` (inclusive) by merged z-intervals per column."""
    # one z-interval [z0, z1] per element and (x, y) column of its box
    dy = i1[:, 1] - i0[:, 1] + 1
    cols = (i1[:, 0] - i0[:, 0] + 1) * dy
    e = np.repeat(np.arange(len(cols)), cols)
    q = np.arange(len(e)) - np.repeat(np.cumsum(cols) - cols, cols)
    col = (i0[e, 0] + q // dy[e]) * n[1] + (i0[e, 1] + q % dy[e])
    # keys col * B + z grow with the column first (B > n_z + 1: columns never merge);
    # sorted as one integer, the start's key times L plus the length (np.sort, no argsort)
    B, L = n[2] + 2, n[2] + 1
    dz = (i1[:, 2] - i0[:, 2])[e]
    key = np.sort((col * B + i0[e, 2]) * L + dz)
    k0 = key // L
    k1 = np.maximum.accumulate(k0 + key % L)   # the reach of the intervals so far
    first = np.ones(len(k0), dtype=bool)
    first[1:] = k0[1:] > k1[:-1] + 1                       # a gap: a new merged interval
    lo_k = k0[first]
    hi_k = k1[np.r_[np.flatnonzero(first)[1:] - 1, len(k0) - 1]] if len(k0) else k0
    length = hi_k - lo_k + 1
    node_key = np.repeat(lo_k - np.cumsum(length) + length, length) + np.arange(int(length.sum()))
    c, z = np.divmod(node_key, B)
    return c * n[2] + z
