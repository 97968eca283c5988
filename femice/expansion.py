"""Step 7: the 9 % expansion of freezing water, pushed out through the open top.

``model.expansion = true``.  Water at 0 C has a density of 999.84 kg/m^3 (Kell 1975),
ice Ih 916.72 kg/m^3 (Feistel & Wagner 2006; IAPWS R10-06): a parcel of water grows by

    beta = rho_water / rho_ice - 1 = 0.0907                                      (1)

of its volume as it freezes.  The container's walls are rigid and the particles never
move (the paper's Sec. 6 lists the volume increase as a limit of its method), so femice
puts the extra volume where it goes, after the run, from the freeze times:

* **Open or enclosed.**  A particle that freezes while its water is joined, through
  water particles (the neighbour graph), to water at the open top
  (``container.wall.top = "open"``: the particles within 1.5 spacings of the top's
  facets) pushes ``beta V_p`` of water up through that surface.  Otherwise its water is
  enclosed by ice and the walls (always so under a lid).
* **The rise.**  What froze open, ``V_open``, lifts the free surface; femice spreads it
  evenly over the top (the thin ice on the surface rides up with the water):

      dz = beta V_open / A_top                                                   (2)

  with ``A_top`` the top's area projected on the horizontal.
* **The dome.**  The water that froze enclosed, ``V_enc``, pushes its ``beta V_enc``
  out through the shell it breaks (below), and it ends on the top.  femice draws it as a
  paraboloid over the enclosed water, centred at the enclosed particles' mean horizontal
  position ``c``, its base a circle of the area of their horizontal projection (cells
  of one spacing: radius ``a``):

      dz(x) = H (1 - |x - c|^2 / a^2)  for |x - c| < a,                         (3)

  ``H`` such that the dome, as the top's triangles draw it, holds ``beta V_enc`` (where
  the circle overhangs the top, the rest is higher).  The shape of the dome is
  femice's choice; its volume and place follow from the freeze times.  A spike (water
  pushed through a small hole freezing into a tube, the Bally-Dorsey mechanism) is not
  modelled.
* **The pressure.**  If the shell held, the enclosed water would stay liquid once its
  pressure reached the melting pressure of ice Ih at the freezer temperature
  (IAPWS R14-08(2011), Eq. 1; Wagner, Riethmann, Feistel & Harvey 2011):

      p_m / p_t = 1 + sum_i a_i (1 - theta^b_i),  theta = T / T_t,               (4)

  ``T_t = 273.16 K``, ``p_t = 611.657 Pa``, ``a = (1.19539337e6, 8.08183159e4,
  3.33826860e3)``, ``b = (3, 25.75, 103.75)``; valid down to the ice Ih - ice III - liquid
  triple point, 251.165 K (-21.985 C) and 208.566 MPa (colder freezers are reported at
  that point: ice III would form).  At -18 C that is 180 MPa, against a tensile
  strength of ice of 0.7-3.1 MPa between -10 and -20 C (Petrovic 2003, J. Mater. Sci. 38,
  1-6): the shell cracks, or a closed mould yields, long before.

Checks (``tests/test_expansion.py``): the open/enclosed rule against a brute-force
search of water paths; the raised surface holds ``beta`` times the frozen volume more
than the container; a lid makes it all enclosed and draws nothing; the melting curve's
slope at 0 C against Clausius-Clapeyron with these densities, and its end at the ice III
triple point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry.files import TAG_CODES

__all__ = ["RHO_WATER_0C", "RHO_ICE_0C", "BETA", "ICE_TENSILE_STRENGTH", "Expansion",
           "melting_pressure_ih", "expansion", "top_displacement"]

#: density of water at 0 C and 0.1 MPa [kg/m^3] (Kell 1975, J. Chem. Eng. Data 20, 97)
RHO_WATER_0C = 999.84
#: density of ice Ih at 0 C and 0.1 MPa [kg/m^3] (Feistel & Wagner 2006, J. Phys. Chem.
#: Ref. Data 35, 1021; IAPWS R10-06)
RHO_ICE_0C = 916.72
#: volume a unit volume of water gains as it freezes, Eq. (1)
BETA = RHO_WATER_0C / RHO_ICE_0C - 1.0
#: tensile strength of ice, -10 to -20 C [Pa] (Petrovic 2003): (low, high)
ICE_TENSILE_STRENGTH = (0.7e6, 3.1e6)

_T_T, _P_T = 273.16, 611.657                      # triple point [K], [Pa]
_A = (0.119539337e7, 0.808183159e5, 0.333826860e4)
_B = (0.300000e1, 0.257500e2, 0.103750e3)
_T_III, _P_III = 251.165, 208.566e6                # ice Ih - III - liquid triple point
#: particles within this many spacings of a top facet are the open surface's
TOP_LAYER = 1.5


def melting_pressure_ih(temperature: float) -> float:
    """Melting pressure of ice Ih [Pa] at ``temperature`` [C], Eq. (4).

    Below the Ih - III - liquid triple point (-21.985 C) the triple point's pressure,
    208.566 MPa; at and above the triple point of water (0.01 C), its 611.657 Pa.
    """
    T = max(temperature + 273.15, _T_III)
    if T >= _T_T:
        return _P_T
    theta = T / _T_T
    return _P_T * (1.0 + sum(a * (1.0 - theta ** b) for a, b in zip(_A, _B)))


def _dome(points: np.ndarray, centre, radius: float) -> np.ndarray:
    """The dome's shape (3) with ``H = 1`` at ``points`` (n, 3) [m], shape (n,)."""
    r2 = ((np.asarray(points, float)[:, :2] - np.asarray(centre, float)) ** 2).sum(axis=1)
    return np.maximum(1.0 - r2 / radius ** 2, 0.0)


def top_displacement(points: np.ndarray, record: dict) -> np.ndarray:
    """Vertical displacement [m] of points of the top, shape (n,), from ``summary["expansion"]``.

    The rise (2) everywhere, plus the dome (3).
    """
    points = np.asarray(points, dtype=float)
    dz = np.full(len(points), float(record["rise_m"]))
    d = record.get("dome")
    if d:
        dz += d["height_m"] * _dome(points, d["centre_m"], d["radius_m"])
    return dz


@dataclass(frozen=True)
class Expansion:
    """Where the expansion of the freezing water went (module docstring).

    Attributes
    ----------
    open_top : bool
        The top is the water's own surface (``container.wall.top = "open"``).
    frozen_m3, open_m3, enclosed_m3 : float
        Water frozen; of it, frozen with a water path to the open top; frozen enclosed [m^3].
    rise_m : float
        Rise of the top, Eq. (2) [m] (0 without an open top).
    top_area_m2 : float
        The top's horizontal area [m^2].
    dome : dict or None
        ``centre_m`` (x, y), ``radius_m``, ``height_m``, ``volume_m3`` of the dome (3);
        None when nothing froze enclosed or the top is closed.
    enclosed_from_s : float
        Freeze time of the first particle that froze enclosed [s] (NaN if none; None in
        :meth:`summary`).
    pressure_pa : float
        Pressure the enclosed water would reach if the shell held, Eq. (4) [Pa].
    """

    open_top: bool
    frozen_m3: float
    open_m3: float
    enclosed_m3: float
    rise_m: float
    top_area_m2: float
    dome: dict | None
    enclosed_from_s: float
    pressure_pa: float

    def summary(self) -> dict:
        """The record ``summary.json`` keeps as ``expansion`` (SI units)."""
        return {"beta": BETA, "open_top": self.open_top, "frozen_m3": self.frozen_m3,
                "open_m3": self.open_m3, "enclosed_m3": self.enclosed_m3,
                "expansion_m3": BETA * self.frozen_m3, "rise_m": self.rise_m,
                "top_area_m2": self.top_area_m2, "dome": self.dome,
                "enclosed_from_s": (None if math.isnan(self.enclosed_from_s)
                                    else self.enclosed_from_s),
                "pressure_if_held_pa": self.pressure_pa,
                "ice_tensile_strength_pa": list(ICE_TENSILE_STRENGTH)}


def _top_facets(container) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Corners ``a, b, c`` (m, 3) of the top's facets [m] and their horizontal areas (m,) [m^2]."""
    top = container.facets[container.facet_tag == TAG_CODES["top"]]
    a, b, c = (container.p[top[:, k]] for k in range(3))
    return a, b, c, 0.5 * np.abs(np.cross(b - a, c - a)[:, 2])


def _top_particles(top, x: np.ndarray, spacing: float) -> np.ndarray:
    """Particles within ``TOP_LAYER`` spacings of the top's facets ``top`` (:func:`_top_facets`)."""
    from scipy.spatial import cKDTree

    a, b, c, _ = top
    if not len(a):
        return np.zeros(len(x), dtype=bool)
    # points on the facets no farther apart than a third of a spacing
    edge = max(np.linalg.norm(b - a, axis=1).max(), np.linalg.norm(c - a, axis=1).max())
    m = max(1, int(math.ceil(3 * edge / spacing)))
    i, j = np.meshgrid(np.arange(m + 1), np.arange(m + 1), indexing="ij")
    keep = i + j <= m
    u, v = i[keep] / m, j[keep] / m
    pts = (a[:, None] * (1 - u - v)[None, :, None] + b[:, None] * u[None, :, None]
           + c[:, None] * v[None, :, None]).reshape(-1, 3)
    d, _ = cKDTree(pts).query(x, distance_upper_bound=TOP_LAYER * spacing)
    return np.isfinite(d)


def expansion(scene, container, particles, graph: tuple[np.ndarray, np.ndarray]) -> Expansion:
    """Where the expansion of the water went, from the particles' freeze times.

    Parameters
    ----------
    scene : Scene
    container : Container
        Its facets tagged ``top`` are the open surface when ``container.wall.top = "open"``.
    particles : Particles
        ``x`` (n, 3) [m], ``freeze_time`` (n,) [s] (NaN: still water), ``volume``,
        ``spacing`` [m].
    graph : (indptr, indices)
        The particles' neighbour graph (CSR), as the gas models use it.

    Returns
    -------
    Expansion
    """
    from ._expansion_kernel import open_at_freeze

    x, tf = particles.x, particles.freeze_time
    frozen = np.isfinite(tf)
    open_top = scene.container.wall.top == "open"
    top = _top_facets(container)
    area = float(top[3].sum()) if open_top else 0.0
    is_top = (_top_particles(top, x, particles.spacing) if open_top
              else np.zeros(len(x), dtype=bool))
    key = np.where(frozen, tf, np.inf)
    order = np.argsort(-key, kind="stable")
    ks = key[order]
    group_start = np.r_[0, np.flatnonzero(ks[1:] != ks[:-1]) + 1, len(ks)].astype(np.int64)
    indptr, indices = graph
    reached = open_at_freeze(order.astype(np.int64), group_start, indptr, indices, is_top)
    enclosed = frozen & ~reached
    V = particles.volume
    open_m3 = V * float((frozen & reached).sum())
    enclosed_m3 = V * float(enclosed.sum())
    rise = BETA * open_m3 / area if area > 0 else 0.0
    dome = None
    if open_top and area > 0 and enclosed.any():
        xy = x[enclosed, :2]
        s = particles.spacing
        cells = np.unique(np.floor(xy / s).astype(np.int64), axis=0)
        centre, radius = xy.mean(axis=0), math.sqrt(len(cells) * s * s / math.pi)
        # the volume the top's triangles draw of the dome of height 1 (linear on each)
        a, b, c, area_xy = top
        unit = float((area_xy * sum(_dome(v, centre, radius) for v in (a, b, c)) / 3).sum())
        vol = BETA * enclosed_m3
        if unit > 0:
            dome = {"centre_m": [float(v) for v in centre], "radius_m": radius,
                    "height_m": vol / unit, "volume_m3": vol}
    return Expansion(open_top=open_top, frozen_m3=V * float(frozen.sum()), open_m3=open_m3,
                     enclosed_m3=enclosed_m3, rise_m=rise if open_top else 0.0,
                     top_area_m2=area, dome=dome,
                     enclosed_from_s=float(tf[enclosed].min()) if enclosed.any() else math.nan,
                     pressure_pa=melting_pressure_ih(scene.freezer.temperature))
