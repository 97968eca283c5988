r"""Step 2 at a wall held at its temperature: the thermal boundary layer the mesh cannot resolve.

A wall held at ``T_w`` below the freezing point (Dirichlet, or Robin with a Biot number
over a particle spacing above :data:`STIFF_BIOT`: :func:`held_walls`), next to water at
``T_0``, starts a boundary layer far thinner than an element.  A particle whose interpolation reads the
wall's value (its P1 element has a Dirichlet node; an FD stencil corner in a Dirichlet
ghost cell) is below ``T_f`` as soon as the wall value is imposed: on the default 5 cm
cube at 30,000 particles the particles within 0.64 of an element of the wall froze in
the first step, their front speed 15 times the exact one (``validation/wall_layer.py``).
For those particles femice takes freeze time, front speed and growth direction from the
exact solution of the layer instead.

The paper's heat model (``model.kind = "paper"``, Eq. 1-3: ``du/dt = div(alpha grad u)``
with ``alpha_ice`` behind the front and ``alpha_water`` ahead, no latent heat) next to a
plane wall is the two-region similarity solution (Carslaw & Jaeger 1959, *Conduction of
Heat in Solids*, 2nd ed., Sec. 11.2, with the latent heat set to zero): the freezing
isotherm sits at

.. math::

    X(t) = 2 \lambda \sqrt{\alpha_i t},

where ``lambda`` solves the continuity of the flux ``alpha du/dx`` at ``X``,

.. math::

    \frac{(T_f - T_w)\sqrt{\alpha_i}\, e^{-\lambda^2}}{\operatorname{erf}\lambda}
    = \frac{(T_0 - T_f)\sqrt{\alpha_w}\, e^{-\lambda^2 \alpha_i / \alpha_w}}
           {\operatorname{erfc}(\lambda \sqrt{\alpha_i / \alpha_w})} .

A particle at distance ``d`` from the nearest Dirichlet wall freezes at
``t_f = (d / 2 lambda)^2 / alpha_i`` with front speed ``v = dX/dt = 2 lambda^2 alpha_i / d``,
growing along the wall's inward normal.  The solution is one-dimensional: it holds
where the layer is thin against the container (``d`` well below its half width) and
away from edges and corners, where two walls cool the water and the true front is
faster.  The layer particles are the ones whose first moments the mesh cannot resolve;
once the front is past them the heat solver's temperature decides as everywhere else.

With the physical heat model (latent heat) the same artefact exists at Dirichlet walls;
its validations use Robin walls, which it leaves as they are, so the treatment is
applied to the paper model only (:func:`femice.simulate.run`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq
from scipy.spatial import cKDTree
from scipy.special import erf, erfc, erfcinv, erfinv

from ..front import FreezeEvents

__all__ = ["similarity_lambda", "closest_on_triangles", "closest_points", "WallLayer",
           "held_walls", "wall_layer", "STIFF_BIOT"]

#: a Robin wall whose Biot number over one particle spacing, ``h s / k``, exceeds this
#: holds its surface at the air temperature: it is a Dirichlet wall to within 1 %
STIFF_BIOT = 100.0


def similarity_lambda(*, wall: float, initial: float, freezing_point: float,
                      alpha_ice: float, alpha_water: float) -> float:
    """The root ``lambda`` of the flux balance in the module notes (dimensionless).

    Parameters
    ----------
    wall, initial, freezing_point : float
        T_w < T_f < T_0 [C].
    alpha_ice, alpha_water : float
        Diffusivities behind and ahead of the front [m^2/s].
    """
    if not wall < freezing_point < initial:
        raise ValueError(f"wall {wall} C, freezing point {freezing_point} C and water "
                         f"{initial} C must be in increasing order")
    r = alpha_ice / alpha_water

    def balance(lam):
        ice = (freezing_point - wall) * np.sqrt(alpha_ice) * np.exp(-lam * lam) / erf(lam)
        water = ((initial - freezing_point) * np.sqrt(alpha_water) * np.exp(-lam * lam * r)
                 / erfc(lam * np.sqrt(r)))
        return ice - water

    # ice side falls from +inf, water side rises: one root; bracket it
    hi = 1.0
    while balance(hi) > 0:
        hi *= 2.0
    return float(brentq(balance, 1e-12, hi, xtol=1e-14, rtol=1e-13))


@dataclass
class WallLayer:
    """The particles of the unresolved layer and when, how fast and which way they freeze.

    Attributes
    ----------
    index : (k,) int
        Particles (sorted by freeze time).
    time : (k,) float
        Freeze time [s].
    speed : (k,) float
        Front speed [m/s].
    direction : (k, 3) float
        Unit growth direction (the wall's inward normal).
    """

    index: np.ndarray
    time: np.ndarray
    speed: np.ndarray
    direction: np.ndarray

    @property
    def n(self) -> int:
        return len(self.index)

    def mask(self, n: int) -> np.ndarray:
        """(n,) bool: the layer's particles among ``n``."""
        m = np.zeros(n, dtype=bool)
        m[self.index] = True
        return m

    def events(self, t0: float, t1: float) -> FreezeEvents:
        """The layer particles that freeze in ``(t0, t1]``."""
        a, b = np.searchsorted(self.time, [t0, t1], side="right")
        sl = slice(int(a), int(b))
        return FreezeEvents(self.index[sl], self.time[sl], self.direction[sl], self.speed[sl])


def closest_on_triangles(x: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Closest points (m, 3) of the triangles ``(a, b, c)`` (each (m, 3)) to the points ``x``
    (m, 3), by the Voronoi regions of vertices, edges and face (Ericson 2005, *Real-Time
    Collision Detection*, Sec. 5.1.5), vectorised."""
    dot = lambda u, v: np.einsum("ij,ij->i", u, v)  # noqa: E731
    ab, ac, ap = b - a, c - a, x - a
    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp = x - b
    d3, d4 = dot(ab, bp), dot(ac, bp)
    cp = x - c
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = 1.0 / (va + vb + vc)
        out = a + ab * (vb * denom)[:, None] + ac * (vc * denom)[:, None]   # inside the face
        t = d1 / (d1 - d3)                                                   # edge ab
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        out[m] = a[m] + t[m, None] * ab[m]
        t = d2 / (d2 - d6)                                                   # edge ac
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        out[m] = a[m] + t[m, None] * ac[m]
        t = (d4 - d3) / ((d4 - d3) + (d5 - d6))                              # edge bc
        m = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        out[m] = b[m] + t[m, None] * (c - b)[m]
    for m, v in (((d1 <= 0) & (d2 <= 0), a), ((d3 >= 0) & (d4 <= d3), b),
                 ((d6 >= 0) & (d5 <= d6), c)):                               # vertices
        out[m] = v[m]
    return out


def closest_points(x: np.ndarray, tri: np.ndarray, k: int = 8, *, index: bool = False):
    """Closest points (m, 3) on the triangles ``tri`` (f, 3, 3) to the points ``x`` (m, 3):
    exact among the ``k`` triangles with the nearest centroids; with ``index=True`` also
    which triangle, (m,) int."""
    k = min(k, len(tri))
    _, cand = cKDTree(tri.mean(axis=1)).query(x, k=k)
    cand = cand.reshape(len(x), k)
    t = tri[cand.ravel()]
    cp = closest_on_triangles(np.repeat(x, k, axis=0), t[:, 0], t[:, 1], t[:, 2])
    cp = cp.reshape(len(x), k, 3)
    best = np.argmin(np.linalg.norm(cp - x[:, None], axis=2), axis=1)
    rows = np.arange(len(x))
    return (cp[rows, best], cand[rows, best]) if index else cp[rows, best]


def held_walls(scene, spacing: float) -> tuple[tuple[str, float], ...]:
    """The wall parts held at their temperature: ``(tag, Biot number)`` for every Dirichlet
    part (Biot ``inf``) and every Robin part with ``h s / k > STIFF_BIOT`` (``s`` the particle
    spacing [m]; ``k`` water's conductivity, for the paper model ``alpha_water rho c``), with
    the walls' effective conditions (:func:`femice.heat.walls.wall_condition`; still-air parts,
    a few W/(m^2 K), are never held)."""
    from ..scene import BOUNDARY_TAGS
    from .walls import wall_condition

    m = scene.model
    k = m.k_water if m.kind == "physical" else m.alpha_water * m.heat_capacity
    out = []
    for tag in BOUNDARY_TAGS:
        if scene.freezer.boundary(tag).type in ("still_air", "shelf"):
            continue
        c = wall_condition(scene, tag)
        if c.type == "dirichlet":
            out.append((tag, math.inf))
        elif c.type == "robin" and c.h * spacing / k > STIFF_BIOT:
            out.append((tag, c.h * spacing / k))
    return tuple(out)


class _Profile:
    """The two-region similarity profile of one wall temperature (module notes): the
    normalised temperature ``theta = (T - T_w) / (T_0 - T_w)`` at distance ``d`` [m] and time
    ``t`` [s], and the derivatives of ``log theta`` in ``d`` and ``t``."""

    def __init__(self, *, wall, initial, freezing_point, alpha_ice, alpha_water):
        self.lam = similarity_lambda(wall=wall, initial=initial, freezing_point=freezing_point,
                                     alpha_ice=alpha_ice, alpha_water=alpha_water)
        self.ai, self.aw = alpha_ice, alpha_water
        span = initial - wall
        self.ice = (freezing_point - wall) / span / erf(self.lam)
        self.water = (initial - freezing_point) / span / erfc(self.lam * np.sqrt(alpha_ice / alpha_water))
        self.theta_f = (freezing_point - wall) / span

    def time_at(self, d, theta):
        """The time [s] at which the point at distance ``d`` [m] has cooled to ``theta``
        (``theta_f <= theta < 1``), shape of ``d``."""
        r = self.ai / self.aw
        eta_w = erfcinv(np.clip((1 - theta) / self.water, 0.0, 2.0))
        in_water = eta_w >= self.lam * np.sqrt(r)
        eta_i = erfinv(np.clip(theta / self.ice, -1.0, 1.0))
        return np.where(in_water, (d / (2 * np.maximum(eta_w, 1e-300))) ** 2 / self.aw,
                        (d / (2 * np.maximum(eta_i, 1e-300))) ** 2 / self.ai)

    def log_theta(self, d, t):
        """``log theta``, ``d/dd log theta`` [1/m] and ``d/dt log theta`` [1/s]."""
        ice = d < 2 * self.lam * np.sqrt(self.ai * t)
        a = np.where(ice, self.ai, self.aw)
        eta = d / (2 * np.sqrt(a * t))
        g = 2 / np.sqrt(np.pi) * np.exp(-eta * eta)
        theta = np.where(ice, self.ice * erf(eta), 1 - self.water * erfc(eta))
        amp = np.where(ice, self.ice, self.water)
        theta = np.maximum(theta, 1e-300)
        return (np.log(theta), amp * g / (2 * np.sqrt(a * t)) / theta,
                -amp * g * eta / (2 * t) / theta)


def _walls_around(x, tri, *, k: int = 12, apart: float = np.cos(np.pi / 4)):
    """Up to three walls around each point: the nearest, the nearest whose direction is more
    than 45 degrees from it, and a third more than 45 degrees from both (a box's faces at
    an edge or corner).  Distances (m, 3) [m] (inf where there is none), unit directions
    from the wall to the point (m, 3, 3), and the triangles (m, 3).

    Candidates are the ``k`` triangles with the nearest centroids; where their normals are
    all within 45 degrees of each other (one face, or a gently curved wall) only the four
    nearest are measured exactly."""
    k = min(k, len(tri))
    _, cand = cKDTree(tri.mean(axis=1)).query(x, k=k)
    cand = cand.reshape(len(x), k)
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
    bent = (np.abs(np.einsum("mkj,mj->mk", normal[cand], normal[cand[:, 0]])) < apart).any(axis=1)
    dist = np.full((len(x), 3), np.inf)
    dirs = np.zeros((len(x), 3, 3))
    which = np.zeros((len(x), 3), dtype=np.int64)
    for sel, kk in ((np.flatnonzero(~bent), min(4, k)), (np.flatnonzero(bent), k)):
        if len(sel) == 0:
            continue
        c = cand[sel, :kk]
        t = tri[c.ravel()]
        cp = closest_on_triangles(np.repeat(x[sel], kk, axis=0), t[:, 0], t[:, 1], t[:, 2])
        gap = x[sel, None] - cp.reshape(len(sel), kk, 3)
        d = np.maximum(np.linalg.norm(gap, axis=2), 1e-15)
        u = gap / d[..., None]
        r = np.arange(len(sel))
        free = np.ones((len(sel), kk), dtype=bool)
        for w in range(3 if kk == k else 1):
            dd = np.where(free, d, np.inf)
            best = np.argmin(dd, axis=1)
            got = np.isfinite(dd[r, best])
            dist[sel[got], w] = dd[r, best][got]
            dirs[sel[got], w] = u[r, best][got]
            which[sel, w] = c[r, best]
            free &= np.einsum("mkj,mj->mk", u, dirs[sel, w]) < apart
    return dist, dirs, which


def wall_layer(container, scene, x: np.ndarray, layer: np.ndarray, tags) -> WallLayer:
    """Freeze times, speeds and directions of the layer particles (module notes).

    Where a particle has more than one wall around it (a box's edges and corners), the
    normalised temperatures of the walls multiply, ``theta = prod_k theta(d_k, t)``, exact
    for one diffusivity (Carslaw & Jaeger 1959, Sec. 2.6) and femice's approximation with
    the two of the paper model; the freeze time solves ``theta = theta_f`` (``theta_f =
    (T_f - T_w) / (T_0 - T_w)``), and ``grad t_f = sum_k (dt/dd_k) n_k`` gives the speed
    ``1 / |grad t_f|`` and the growth direction.  With one wall it is the plane solution.

    Parameters
    ----------
    container : Container
        Its wall facets and their tags.
    scene : Scene
        Freezer walls, water and heat-model constants.
    x : (n, 3) float
        Particle positions [m].
    layer : (n,) bool
        The particles whose interpolation reads a value on the walls ``tags``
        (:meth:`femice.heat.base.HeatSolver.wall_held_particles`).  Those farther from the
        wall than a quarter of the container's half width (a mesh coarse against the
        container) are left to the heat solver: there the layer is no longer thin.
    tags : sequence of str
        The wall parts held at their temperature (:func:`held_walls`).

    Returns
    -------
    WallLayer
    """
    from ..scene import BOUNDARY_TAGS

    m = scene.model
    fz = scene.freezer
    on = np.isin(container.facet_tag, [BOUNDARY_TAGS.index(t) for t in tags])
    idx = np.flatnonzero(layer)
    if not on.any() or len(idx) == 0:
        z = np.zeros(0)
        return WallLayer(np.zeros(0, dtype=np.int64), z, z, np.zeros((0, 3)))
    facets = np.flatnonzero(on)
    tri = container.p[container.facets[facets]]
    dist, dirs, which = _walls_around(x[idx], tri)
    thin = dist[:, 0] <= 0.125 * float(np.min(container.bounds[1] - container.bounds[0]))
    idx, dist, dirs, which = idx[thin], dist[thin], dirs[thin], which[thin]
    tag_T = np.array([fz.wall_temperature(t) for t in BOUNDARY_TAGS])   # held: no wall between
    Tw = tag_T[container.facet_tag[facets]][which]       # (k, 3)
    # the product holds for walls of one temperature: others than the nearest's are dropped
    dist[:, 1:][Tw[:, 1:] != Tw[:, :1]] = np.inf
    time = np.empty(len(idx))
    grad = np.empty((len(idx), 3))
    for T in np.unique(Tw[:, 0]):
        sel = np.flatnonzero(Tw[:, 0] == T)
        prof = _Profile(wall=T, initial=scene.water.initial_temperature,
                        freezing_point=m.freezing_point, alpha_ice=m.alpha_ice,
                        alpha_water=m.alpha_water)
        time[sel], grad[sel] = _freeze(prof, dist[sel], dirs[sel])
    speed = 1.0 / np.linalg.norm(grad, axis=1)
    direction = grad * speed[:, None]
    order = np.argsort(time, kind="stable")
    return WallLayer(idx[order], time[order], speed[order], direction[order])


def _freeze(prof: _Profile, dist: np.ndarray, dirs: np.ndarray):
    """Freeze times (k,) [s] and their gradients (k, 3) [s/m] of points at distances ``dist``
    (k, 3) from up to three walls of directions ``dirs`` (k, 3, 3) (``wall_layer``)."""
    order = np.argsort(dist, axis=1)                     # the nearest wall first
    dist = np.take_along_axis(dist, order, axis=1)
    dirs = np.take_along_axis(dirs, order[..., None], axis=1)
    d1 = dist[:, 0]
    hi = (d1 / (2 * prof.lam)) ** 2 / prof.ai            # the nearest wall alone: the latest
    # a wall farther than the front plus seven water diffusion lengths by then changes
    # theta by less than erfc(3.5) = 7e-7: left out
    reach = 2 * prof.lam * np.sqrt(prof.ai * hi) + 7 * np.sqrt(prof.aw * hi)
    dist = np.where(dist <= reach[:, None], dist, np.inf)
    dist[:, 0] = d1
    # a wall that has not cooled the point by then (log theta = 0 in double) is no wall
    far = np.where(np.isfinite(dist[:, 1:]), dist[:, 1:], 1e30)
    cool = prof.log_theta(far, hi[:, None])[0] < 0
    dist[:, 1:][~cool] = np.inf
    several = np.isfinite(dist[:, 1])
    t = hi.copy()
    if several.any():
        dd = np.where(np.isfinite(dist[several]), dist[several], 1e30)
        # bracket: m walls all at the nearest distance would freeze the point earliest,
        # theta(d_1, t)^m = theta_f; the nearest wall alone, the latest
        m = np.isfinite(dist[several]).sum(axis=1)
        lo = np.log(prof.time_at(d1[several], prof.theta_f ** (1.0 / m))) - 1e-9
        up = np.log(hi[several])
        # theta falls with time: bisection of sum_k log theta_k = log theta_f in log t
        # (its time derivative jumps by alpha_ice / alpha_water where a wall's front
        # passes, which stalls Newton)
        target = np.log(prof.theta_f)
        for _ in range(40):
            tau = 0.5 * (lo + up)
            colder = prof.log_theta(dd, np.exp(tau)[:, None])[0].sum(axis=1) < target
            up = np.where(colder, tau, up)
            lo = np.where(colder, lo, tau)
            if np.max(up - lo) < 1e-8:                    # t to 1e-8 relative
                break
        tau = 0.5 * (lo + up)
        t[several] = np.exp(tau)
    # grad t_f = sum_k (dt/dd_k) n_k, dt/dd_k = -(d/dd_k log theta_k) / sum_j d/dt log theta_j
    dd = np.where(np.isfinite(dist), dist, 1e30)
    _, dx, dt = prof.log_theta(dd, t[:, None])
    dtdd = -dx / dt.sum(axis=1, keepdims=True)
    return t, np.einsum("kw,kwj->kj", dtdd, dirs)


