"""Container: closed surface -> Gmsh tetrahedral mesh with tagged walls (bottom/top/side).

Primitives (box, cylinder, sphere, ellipsoid) are built with Gmsh's OpenCASCADE
kernel; a user surface (STL, OBJ, PLY) is loaded with trimesh, checked for
watertightness (:mod:`femice.geometry.files`, which also reads volume meshes, and
rebuilds a surface that needs it, :mod:`femice.geometry.repair`), split into its closed bodies, and
tetrahedralised by Gmsh (one volume per body; :mod:`femice.geometry.gmsh_mesh`) after
``classifySurfaces`` / ``createGeometry`` (Gmsh tutorial t13).  The 3D algorithm is HXT
(``Mesh.Algorithm3D = 10``), about 10x faster than the default Delaunay here.  The mesh
is passed to scikit-fem in memory, never through a ``.msh`` file.  Gmsh runs isolated
from the user's configuration (:func:`femice.geometry.gmsh_mesh.gmsh_session`).

Every container has its bottom at z = 0 and is centred on x = y = 0 (primitives);
user files keep their own coordinates after ``scale``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from .._threads import threads
from ..errors import ContainerError
from .files import (TAG_CODES, VOLUME_MESH_SUFFIXES, is_volume_mesh, load_bodies,
                    load_volume_mesh, rebuilt_bodies, repair_report)
from .gmsh_mesh import GmshRefused, tetrahedralise, tetrahedralise_watched
from . import mesh_cache
from .locate import TetLocator, element_gradients
from ..scene import MIN_ELEMENTS_ACROSS, ContainerSpec, Scene

if TYPE_CHECKING:  # pragma: no cover - types only
    import skfem
    import trimesh

__all__ = ["Container", "mesh_container", "container_volume", "container_extent", "is_volume_mesh",
           "TAG_CODES", "VOLUME_MESH_SUFFIXES"]

@dataclass
class Container:
    """A tetrahedralised container with tagged boundary facets.

    Attributes
    ----------
    p : (n_nodes, 3) float
        Node coordinates [m].
    t : (n_elements, 4) int
        Tetrahedra (node indices).
    facets : (n_facets, 3) int
        Boundary triangles, oriented with outward normals.
    facet_tag : (n_facets,) int
        0 = bottom, 1 = top, 2 = side (see :data:`TAG_CODES`).
    volume : float
        Sum of element volumes [m^3].
    shape : str
        The scene's ``container.shape``.
    spec : ContainerSpec
        The scene's container section.
    body : (n_elements,) int or None
        Body of each element when the file holds several disjoint bodies (one Gmsh
        volume each), else None.
    """

    p: np.ndarray
    t: np.ndarray
    facets: np.ndarray
    facet_tag: np.ndarray
    volume: float
    shape: str
    spec: ContainerSpec
    body: np.ndarray | None = None
    #: the repair's report (:func:`femice.geometry.repair.rebuild`) where the surface was rebuilt
    repair: dict | None = None
    #: the mesh cache (:mod:`femice.geometry.mesh_cache`): "hit", "stored", "off", or None
    #: for a mesh that was not made by :func:`mesh_container` (read back, a volume mesh)
    cache: str | None = None
    _locator: TetLocator | None = field(default=None, repr=False)
    _surface_tree: tuple | None = field(default=None, repr=False)

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) array: lower and upper corner of the bounding box [m]."""
        return np.stack([self.p.min(axis=0), self.p.max(axis=0)])

    @property
    def n_nodes(self) -> int:
        return self.p.shape[0]

    @property
    def n_elements(self) -> int:
        return self.t.shape[0]

    @property
    def locator(self) -> TetLocator:
        if self._locator is None:
            self._locator = TetLocator(self.p, self.t)
        return self._locator

    def skfem_mesh(self) -> skfem.MeshTet:
        """The mesh as a :class:`skfem.MeshTet` with named boundaries ``bottom``, ``top``, ``side``."""
        import skfem

        m = skfem.MeshTet(self.p.T.copy(), self.t.T.copy())
        bf = m.boundary_facets()
        # match skfem's boundary facets to ours by sorted node triples
        ours = {tuple(sorted(f)): tag for f, tag in zip(self.facets.tolist(), self.facet_tag.tolist())}
        tags = np.array([ours[tuple(sorted(f))] for f in m.facets[:, bf].T.tolist()])
        return m.with_boundaries({name: bf[tags == code] for name, code in TAG_CODES.items()})

    def facet_geometry(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Areas (n_facets,) [m^2], unit outward normals (n_facets, 3) and centroids (n_facets, 3)."""
        a, b, c = (self.p[self.facets[:, i]] for i in range(3))
        n = np.cross(b - a, c - a)
        area = 0.5 * np.linalg.norm(n, axis=1)
        return area, n / (2 * area[:, None]), (a + b + c) / 3

    def wall_distance(self, x: np.ndarray, upper: float = np.inf) -> np.ndarray:
        """Approximate distance from points to the wall [m], shape (n,); ``inf`` beyond ``upper``.

        Nearest of dense samples on the boundary triangles; the sampling error is below
        a twelfth of the mean facet edge.
        """
        if self._surface_tree is None:
            area, _, _ = self.facet_geometry()
            edge = math.sqrt(4 * area.mean() / math.sqrt(3))
            m = 6  # barycentric samples per edge
            i, j = np.meshgrid(np.arange(m + 1), np.arange(m + 1), indexing="ij")
            keep = i + j <= m
            u, v = i[keep] / m, j[keep] / m
            a, b, c = (self.p[self.facets[:, k]] for k in range(3))
            pts = (a[:, None] * (1 - u - v)[None, :, None] + b[:, None] * u[None, :, None]
                   + c[:, None] * v[None, :, None]).reshape(-1, 3)
            self._surface_tree = (cKDTree(pts), edge / m)
        # the points split over threads: the same distances
        d, _ = self._surface_tree[0].query(x, distance_upper_bound=upper, workers=threads())
        return d

    def sdf(self, x: np.ndarray) -> np.ndarray:
        """Signed distance to the wall [m], negative inside, shape (n,).

        Exact for box, sphere and cylinder; for an ellipsoid the first-order estimate
        ``(|x/a| - 1) * min(a)`` scaled to be exact on the axes; for a file surface the
        sign comes from point location in the tetrahedral mesh and the magnitude from
        :meth:`wall_distance`.  (Paper Sec. 4.5 uses an SDF, Frisken et al. 2000.)
        """
        x = np.asarray(x, dtype=float)
        s = self.spec
        if self.shape == "box":
            half = np.asarray(s.size) / 2
            q = np.abs(x - np.array([0.0, 0.0, half[2]])) - half
            return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
        if self.shape == "sphere":
            return np.linalg.norm(x - np.array([0, 0, s.radius]), axis=1) - s.radius
        if self.shape == "cylinder":
            dr = np.hypot(x[:, 0], x[:, 1]) - s.radius
            dz = np.abs(x[:, 2] - s.height / 2) - s.height / 2
            q = np.stack([dr, dz], axis=1)
            return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)
        if self.shape == "ellipsoid":
            ax = np.asarray(s.semi_axes)
            k = np.linalg.norm((x - np.array([0, 0, ax[2]])) / ax, axis=1)
            return (k - 1) * ax.min()
        _, _, inside = self.locator.locate(x)
        d = self.wall_distance(x)
        return np.where(inside, -d, d)

    def project_to_surface(self, points: np.ndarray,
                           surface: trimesh.Trimesh | None = None) -> np.ndarray:
        """Points moved onto the container's wall [m], shape (n, 3) (for curved P2 meshes).

        Primitives: the exact surface (box, sphere, cylinder: the closest point; ellipsoid:
        the radial projection ``c + (x - c) / |(x - c) / a|``).  Files: the closest point on
        the input triangles ``surface`` (a ``trimesh.Trimesh``; default the mesh's own
        boundary facets), among the 16 triangles with the nearest centroids.

        Parameters
        ----------
        points : (n, 3) float
            Points on or near the wall [m].
        surface : trimesh.Trimesh, optional
            The input surface of a ``shape = "file"`` container.
        """
        x = np.asarray(points, dtype=float).reshape(-1, 3)
        s = self.spec
        if self.shape == "sphere":
            c = np.array([0.0, 0.0, s.radius])
            d = x - c
            return c + s.radius * d / np.linalg.norm(d, axis=1, keepdims=True)
        if self.shape == "ellipsoid":
            ax = np.asarray(s.semi_axes, dtype=float)
            c = np.array([0.0, 0.0, ax[2]])
            k = np.linalg.norm((x - c) / ax, axis=1, keepdims=True)
            return c + (x - c) / k
        if self.shape == "box":
            half = np.asarray(s.size, dtype=float) / 2
            c = np.array([0.0, 0.0, half[2]])
            q = np.clip(x - c, -half, half)
            a = np.argmax(np.abs(x - c) - half, axis=1)
            rows = np.arange(len(x))
            q[rows, a] = np.where(x[rows, a] - c[a] >= 0, 1.0, -1.0) * half[a]
            return c + q
        if self.shape == "cylinder":
            r = np.hypot(x[:, 0], x[:, 1])
            scale = np.where(r > 0, s.radius / np.where(r > 0, r, 1.0), 1.0)
            side = (r - s.radius) >= np.abs(x[:, 2] - s.height / 2) - s.height / 2
            out = x.copy()
            out[side, :2] *= scale[side, None]
            out[side, 2] = np.clip(x[side, 2], 0.0, s.height)
            cap = ~side
            out[cap, 2] = np.where(x[cap, 2] >= s.height / 2, s.height, 0.0)
            shrink = np.minimum(scale[cap], 1.0)
            out[cap, :2] *= shrink[:, None]
            return out
        import trimesh

        tri = (np.asarray(surface.triangles) if surface is not None
               else self.p[self.facets])                                  # (m, 3, 3)
        k = min(16, len(tri))
        _, cand = cKDTree(tri.mean(axis=1)).query(x, k=k)
        cand = cand.reshape(len(x), k)
        cp = trimesh.triangles.closest_point(tri[cand.ravel()], np.repeat(x, k, axis=0))
        cp = cp.reshape(len(x), k, 3)
        best = np.argmin(np.linalg.norm(cp - x[:, None], axis=2), axis=1)
        return cp[np.arange(len(x)), best]


def container_volume(scene: Scene) -> float:
    """Volume of the water [m^3] before meshing (exact for primitives, trimesh for files)."""
    c = scene.container
    if c.shape == "box":
        return float(np.prod(c.size))
    if c.shape == "sphere":
        return 4 / 3 * math.pi * c.radius ** 3
    if c.shape == "cylinder":
        return math.pi * c.radius ** 2 * c.height
    if c.shape == "ellipsoid":
        return 4 / 3 * math.pi * float(np.prod(c.semi_axes))
    if is_volume_mesh(scene.container_file()):
        p, t, _ = load_volume_mesh(scene)
        return float(element_gradients(p, t)[1].sum())
    return float(sum(b.volume for b in load_bodies(scene)))


def container_extent(scene: Scene) -> np.ndarray:
    """Bounding-box side lengths (3,) [m] of the water before meshing."""
    c = scene.container
    if c.shape == "box":
        return np.asarray(c.size, dtype=float)
    if c.shape in ("sphere", "cylinder"):
        return np.array([2 * c.radius, 2 * c.radius, 2 * c.radius if c.shape == "sphere"
                         else c.height])
    if c.shape == "ellipsoid":
        return 2 * np.asarray(c.semi_axes, dtype=float)
    if is_volume_mesh(scene.container_file()):
        p, _, _ = load_volume_mesh(scene)
        return p.max(axis=0) - p.min(axis=0)
    bodies = load_bodies(scene)
    return np.max([b.bounds[1] for b in bodies], axis=0) - np.min([b.bounds[0] for b in bodies],
                                                                   axis=0)


def mesh_container(scene: Scene, *, mesh_size: float) -> Container:
    """Tetrahedralise the scene's container with Gmsh (or read a volume-mesh file).

    Parameters
    ----------
    scene : Scene
    mesh_size : float
        Target element edge length [m] (not used for a volume-mesh file).

    Returns
    -------
    Container
        For several disjoint bodies in one surface file, ``body`` gives each
        element's body (one Gmsh volume per body).

    Raises
    ------
    ContainerError
        The surface is not closed (with ``container.repair = "never"``), or Gmsh could
        not mesh it (with ``"auto"``: not even once rebuilt from its winding number,
        :mod:`femice.geometry.repair`); the message names the file (or the shape) and the cause.
    """
    c = scene.container
    if c.shape == "file" and is_volume_mesh(scene.container_file()):
        p, t, named = load_volume_mesh(scene)
        return _finished(scene, p, t, None, named=named)
    key = mesh_cache.cache_key(scene, mesh_size)
    hit = mesh_cache.load(key) if key is not None else None
    if hit is not None:
        for note in hit.notes:    # what the meshing said when the entry was stored
            warnings.warn(note, stacklevel=2)
        out = _finished(scene, hit.p, hit.t, hit.body)
        out.repair, out.cache = hit.repair, "hit"
        return out
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        p, t, body, rep = _tetrahedra(scene, mesh_size)
    notes = [str(w.message) for w in said]
    for w in said:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    out = _finished(scene, p, t, body)
    out.repair = None if rep is None else dict(rep)   # not the cached bodies' own record
    out.cache = "off"
    if key is not None and mesh_cache.store(key, mesh_cache.CachedMesh(
            p=p, t=t, body=body, repair=out.repair, notes=notes)):
        out.cache = "stored"
    return out


def _tetrahedra(scene: Scene, mesh_size: float):
    """Gmsh's nodes, tetrahedra and body per element (None for one body) of a primitive or
    a surface file, with the repair path where Gmsh refuses, and the repair record."""
    c = scene.container
    bodies = load_bodies(scene) if c.shape == "file" else None
    where = str(scene.container_file()) if bodies is not None else f"container.shape = {c.shape!r}"
    if bodies is not None:
        _check_mesh_size(mesh_size, bodies, c, where)
    try:
        if bodies is None:
            p, t, body = tetrahedralise(scene, bodies, where, mesh_size)
        else:
            p, t, body = tetrahedralise_watched(scene, bodies, where, mesh_size)
    except GmshRefused as e:
        if bodies is None or c.repair != "auto" or repair_report(bodies) is not None:
            hint = ("; container.repair = 'auto' rebuilds it from its winding number"
                    if bodies is not None and c.repair == "never" else "")
            raise ContainerError(f"{e}{hint}") from None
        # a closed surface Gmsh cannot classify, parametrise or fill: the repair path
        bodies = rebuilt_bodies(scene, why=f"Gmsh refused it ({e.reason})")
        try:
            p, t, body = tetrahedralise(scene, bodies, where, mesh_size)
        except GmshRefused as e2:
            raise ContainerError(f"{e2} (after rebuilding it from its winding number)") from None
    return p, t, body if len(bodies or ()) > 1 else None, repair_report(bodies)


def _finished(scene: Scene, p, t, body, *, named=None) -> Container:
    """A :class:`Container` from nodes and tets: boundary facets, tags from groups or normals."""
    c = scene.container
    _, vol, _ = element_gradients(p, t)
    facets = _boundary_facets(p, t)
    normal = np.cross(p[facets[:, 1]] - p[facets[:, 0]], p[facets[:, 2]] - p[facets[:, 0]])
    nz = normal[:, 2] / np.linalg.norm(normal, axis=1)
    cos_top = math.cos(math.radians(c.top_angle))
    tag = np.full(len(facets), TAG_CODES["side"])
    tag[nz >= cos_top] = TAG_CODES["top"]
    tag[nz <= -cos_top] = TAG_CODES["bottom"]
    if named:
        for i, f in enumerate(np.sort(facets, axis=1).tolist()):
            code = named.get(tuple(f))
            if code is not None:
                tag[i] = code
    return Container(p=p, t=t, facets=facets, facet_tag=tag, volume=float(vol.sum()),
                     shape=c.shape, spec=c, body=body)


def _check_mesh_size(mesh_size, bodies, c: ContainerSpec, where: str) -> None:
    """An explicit ``mesh_size`` must give at least two elements across the thinnest body."""
    if c.mesh_size <= 0:
        return
    thinnest = min(float(np.min(b.extents)) for b in bodies)
    if c.mesh_size > thinnest / MIN_ELEMENTS_ACROSS:
        raise ContainerError(f"{where}: container.mesh_size = {c.mesh_size} m gives fewer than "
                             f"{MIN_ELEMENTS_ACROSS} elements across the smallest side "
                             f"({thinnest:.4g} m); expected at most {thinnest / MIN_ELEMENTS_ACROSS:.4g} m")


def _boundary_facets(p: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Triangles that belong to exactly one tetrahedron, oriented outward. Shape (n, 3)."""
    local = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
    opposite = np.array([0, 1, 2, 3])
    f = t[:, local].reshape(-1, 3)
    opp = t[:, opposite].reshape(-1)
    key = np.sort(f, axis=1).astype(np.int64)
    n_nodes = int(p.shape[0])
    if n_nodes ** 3 < 2 ** 63:        # one integer per sorted triple: a 1-D unique, 7x faster
        key = (key[:, 0] * n_nodes + key[:, 1]) * n_nodes + key[:, 2]
        _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    else:
        _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    once = cnt[inv.ravel()] == 1
    f, opp = f[once], opp[once]
    n = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    inward = np.einsum("ij,ij->i", n, p[opp] - p[f[:, 0]]) > 0
    f[inward] = f[inward][:, [0, 2, 1]]
    return f
