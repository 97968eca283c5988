r"""The freezer's walls: the heat transfer condition on each tagged part of the water's surface.

The heat solvers (:mod:`femice.heat`) take, for each of ``bottom``, ``top`` and ``side``, a
Dirichlet temperature, a Robin coefficient ``h`` with the air temperature, or no flux.
:func:`wall_conditions` turns the scene's ``freezer.<tag>`` and ``container.wall`` into
those, with two physical models beside the given ``h``:

**Still freezer air** (``freezer.<tag>.type = "still_air"``).  Natural convection of the
freezer air at ``T_inf`` (the freezer temperature) around a surface at ``T_s`` (the
freezing point: the water's surface, or the container's, sits there for most of the
freezing), plus radiation to the freezer's walls at ``T_inf``:

.. math::

    h = \frac{k_{air}}{L}\, Nu(Ra_L) + \varepsilon \sigma (T_s + T_\infty)(T_s^2 + T_\infty^2),
    \qquad Ra_L = \frac{g \beta (T_s - T_\infty) L^3}{\nu \alpha},

with the air's ``k``, ``nu``, ``alpha``, ``Pr`` at the film temperature ``(T_s + T_inf)/2``
(Incropera, DeWitt, Bergman & Lavine 2007, *Fundamentals of Heat and Mass Transfer*, 6th
ed., Table A.4, interpolated linearly between 200, 250 and 300 K), ``beta = 1 / T_film``
(ideal gas), and the correlations of their Sec. 9.6 (the water is warmer than the air):

* ``side`` (vertical walls, ``L`` = the container's height): Churchill & Chu, Eq. 9.26,
  ``Nu = {0.825 + 0.387 Ra^(1/6) / [1 + (0.492/Pr)^(9/16)]^(8/27)}^2``;
* ``top`` (a surface facing up, warmer than the air above: the upper surface of a hot
  plate, ``L`` = area / perimeter of the top): Eqs. 9.30-9.31, ``Nu = 0.54 Ra^(1/4)``
  below ``Ra = 1e7``, ``0.15 Ra^(1/3)`` above;
* ``bottom`` (facing down: the lower surface of a hot plate): Eq. 9.32,
  ``Nu = 0.27 Ra^(1/4)``.

The correlations are applied outside their stated ranges too (small containers reach
``Ra`` of 1e3-1e4; the nearest formula is used).  Radiation uses the emissivity of the
outer surface: the container's material, or water where the top is open (0.96; Incropera
Table A.11, water 0.96, ice 0.97).  ``h`` is evaluated once, at ``T_s = T_f``.

**A solid shelf** (``freezer.bottom.type = "shelf"``, ``shelf`` glass, steel or aluminium,
``shelf_thickness`` ``t``).  The container stands on a plate that takes the bottom's heat
over the footprint (area ``A``, as a disc of radius ``a = sqrt(A / pi)``) and gives it to
the still air on both its faces, under the footprint and around it.  Around it the plate is
an infinite annular fin of conductivity ``k``, both faces losing heat with
``h_f = h_up + h_down`` (the still-air coefficients above of a plate facing up and down,
with the shelf's emissivity, ``L`` the bottom's), whose base takes
``2 pi a k t m theta_a K1(m a) / K0(m a)``, ``m = sqrt(h_f / (k t))`` (Incropera et al.
2007, Sec. 3.6.3, the annular fin of Eq. 3.93 with its tip at infinity); under the
footprint the plate, at the bottom's temperature across its thickness, loses
``h_down A theta_a``.  So the shelf acts on the bottom as

.. math::

    h_{shelf} = h_{down} + \frac{2 \pi a k t m}{A} \frac{K_1(m a)}{K_0(m a)},

in series with the container's wall (below).  The contact between the container and the
shelf is taken as perfect (a rough contact's air gap of 10-50 um adds 4e-4 to 2e-3
m^2 K/W, against about 0.02 for ``1/h_shelf``).  A wire shelf is ``still_air``.

**The container's wall** (``container.wall``).  A wall of thickness ``t`` and conductivity
``k_wall`` adds its conduction resistance in series: ``1/h_eff = 1/h + t/k_wall`` on a Robin
(or still-air) part, and a Dirichlet part (the wall's outside held at the freezer
temperature) becomes Robin with ``h_eff = k_wall / t``.  The wall covers the bottom and
the sides, and the top too unless ``container.wall.top = "open"`` (a tray: the top is the
water's own surface).  The wall's heat capacity is neglected: the 2 mm silicone walls of
a 3 cm tray cell (bottom and four sides, rho c about 1.6 MJ/(m^3 K)) give up about 4 % of
the heat the water does between 10 C and frozen at -18 C (latent heat included).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["MATERIALS", "WallCondition", "wall_conditions", "wall_condition", "still_air_h",
           "shelf_h", "air_properties", "tag_lengths"]

SIGMA = 5.670374419e-8   #: Stefan-Boltzmann constant [W/(m^2 K^4)] (CODATA 2018)
G = 9.80665              #: standard gravity [m/s^2]
KELVIN = 273.15
WATER_EMISSIVITY = 0.96  #: Incropera et al. 2007, Table A.11 (water; ice 0.97)

#: wall materials: conductivity k [W/(m K)], emissivity of the outer surface [-], source
MATERIALS = {
    "silicone": (0.23, 0.90, "k: silicone rubber sheet 0.8-1.5 mm, 0.224-0.249 W/(m K) "
                             "(Thermtest, guarded heat flow meter, ASTM E1530); emissivity: "
                             "non-metallic surfaces 0.85-0.95 (Incropera Table A.11)"),
    "polypropylene": (0.22, 0.90, "k: 0.21-0.22 W/(m K) from -50 to 50 C (Martienssen & "
                                  "Warlimont 2005, Springer Handbook of Condensed Matter and "
                                  "Materials Data, Table 3.3-6); emissivity as silicone"),
    "glass": (1.4, 0.92, "k: plate glass (soda lime) 1.4 W/(m K) at 300 K (Incropera Table "
                         "A.3); emissivity 0.90-0.95 (Table A.11)"),
    "steel": (14.9, 0.30, "k: AISI 304 stainless steel 14.9 W/(m K) at 300 K (Incropera "
                          "Table A.1); emissivity of stainless steel 0.2-0.4 "
                          "(Table A.11, lightly oxidised)"),
    "aluminium": (237.0, 0.10, "k: pure aluminium 237 W/(m K) at 300 K (Incropera Table A.1); "
                               "emissivity of aluminium sheet about 0.1 (Table A.11)"),
}

# Air at 1 atm (Incropera et al. 2007, Table A.4): T [K], k [W/(m K)], nu [m^2/s],
# alpha [m^2/s], Pr
_AIR = np.array([
    (200.0, 18.1e-3, 7.590e-6, 10.3e-6, 0.737),
    (250.0, 22.3e-3, 11.44e-6, 15.9e-6, 0.720),
    (300.0, 26.3e-3, 15.89e-6, 22.5e-6, 0.707),
])


def air_properties(T: float) -> dict:
    """Air at ``T`` [K] (200-300 K, linear in the table above): ``k, nu, alpha, Pr, beta``."""
    T = float(np.clip(T, _AIR[0, 0], _AIR[-1, 0]))
    k, nu, alpha, pr = (float(np.interp(T, _AIR[:, 0], _AIR[:, c])) for c in range(1, 5))
    return {"k": k, "nu": nu, "alpha": alpha, "Pr": pr, "beta": 1.0 / T}


def still_air_h(tag: str, length: float, *, surface: float, air: float,
                emissivity: float) -> tuple[float, float]:
    """Natural convection and radiation coefficients [W/(m^2 K)] of a surface at ``surface``
    [C] in still air at ``air`` [C] (module notes): ``(h_convection, h_radiation)``.

    Parameters
    ----------
    tag : {"bottom", "top", "side"}
        Which way the surface faces (down, up, vertical).
    length : float
        Characteristic length L [m]: the height of a vertical wall, area / perimeter of a
        horizontal one.
    surface, air : float
        T_s and T_inf [C], ``T_s > T_inf``.
    emissivity : float
        Of the surface [-].
    """
    Ts, Ta = surface + KELVIN, air + KELVIN
    p = air_properties(0.5 * (Ts + Ta))
    ra = G * p["beta"] * (Ts - Ta) * length ** 3 / (p["nu"] * p["alpha"])
    if tag == "side":
        nu = (0.825 + 0.387 * ra ** (1 / 6) / (1 + (0.492 / p["Pr"]) ** (9 / 16)) ** (8 / 27)) ** 2
    elif tag == "top":
        nu = 0.54 * ra ** 0.25 if ra < 1e7 else 0.15 * ra ** (1 / 3)
    elif tag == "bottom":
        nu = 0.27 * ra ** 0.25
    else:
        raise ValueError(f"tag = {tag!r}: expected bottom, top or side")
    h_conv = p["k"] / length * nu
    h_rad = emissivity * SIGMA * (Ts + Ta) * (Ts * Ts + Ta * Ta)
    return h_conv, h_rad


def shelf_h(area: float, length: float, *, material: str, thickness: float, surface: float,
            air: float) -> dict:
    """The shelf's coefficient on the bottom it carries [W/(m^2 K)] (module notes), and its parts.

    Parameters
    ----------
    area : float
        The container's footprint ``A`` [m^2].
    length : float
        Characteristic length of the shelf's faces for :func:`still_air_h` [m].
    material : str
        A key of :data:`MATERIALS`.
    thickness : float
        ``t`` [m].
    surface, air : float
        The shelf's temperature (the bottom's) and the air's [C].

    Returns
    -------
    dict
        ``h_shelf`` (the sum), ``h_under`` (the face under the footprint), ``h_fin`` (the
        plate around it, per footprint area), ``fin_length`` ``1/m`` [m].
    """
    from scipy.special import k0, k1

    k, eps = MATERIALS[material][:2]
    h_up = sum(still_air_h("top", length, surface=surface, air=air, emissivity=eps))
    h_down = sum(still_air_h("bottom", length, surface=surface, air=air, emissivity=eps))
    a = math.sqrt(area / math.pi)
    m = math.sqrt((h_up + h_down) / (k * thickness))
    fin = 2 * math.pi * a * k * thickness * m * float(k1(m * a) / k0(m * a)) / area
    return {"h_shelf": h_down + fin, "h_under": h_down, "h_fin": fin, "fin_length": 1.0 / m}


def tag_lengths(container) -> dict:
    """Characteristic lengths [m] of the container's tagged walls (:func:`still_air_h`): the
    height of the container for ``side``, area / perimeter of the ``top`` and ``bottom``
    facets (the perimeter: edges that belong to one facet of the tag only); and
    ``bottom_area``, the bottom's horizontal area [m^2] (:func:`shelf_h`)."""
    from ..scene import BOUNDARY_TAGS

    area, normal, _ = container.facet_geometry()
    out = {"side": float(container.bounds[1, 2] - container.bounds[0, 2]),
           # the footprint a shelf carries: the bottom's area seen from below
           "bottom_area": float((area * np.abs(normal[:, 2]))[
               container.facet_tag == BOUNDARY_TAGS.index("bottom")].sum())}
    for code, tag in enumerate(BOUNDARY_TAGS):
        if tag == "side":
            continue
        sel = container.facet_tag == code
        if not sel.any():
            continue
        f = container.facets[sel]
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, count = np.unique(edges, axis=0, return_counts=True)
        rim = uniq[count == 1]
        perimeter = float(np.linalg.norm(container.p[rim[:, 0]] - container.p[rim[:, 1]],
                                         axis=1).sum())
        out[tag] = float(area[sel].sum()) / perimeter if perimeter > 0 else out["side"]
    return out


@dataclass(frozen=True)
class WallCondition:
    """The condition the heat solvers apply on one tagged part of the wall.

    Attributes
    ----------
    type : {"dirichlet", "robin", "insulated"}
    h : float
        Heat transfer coefficient for ``robin`` [W/(m^2 K)] (0 otherwise).
    temperature : float
        Wall (Dirichlet) or air (Robin) temperature [C].
    detail : dict
        How ``h`` came about: ``h_convection``, ``h_radiation``, ``h_air`` (their sum or the
        given h), ``wall_resistance`` [m^2 K / W], for the summary and the docs.
    """

    type: str
    h: float
    temperature: float
    detail: dict


def wall_conditions(scene, container=None) -> dict:
    """``{tag: WallCondition}`` for ``bottom``, ``top`` and ``side`` (module notes).

    Parameters
    ----------
    scene : Scene
    container : Container, optional
        Needed only where a part is ``still_air`` (its characteristic lengths).

    Raises
    ------
    ValueError
        A ``still_air`` part without a container.
    """
    from ..scene import BOUNDARY_TAGS

    lengths = tag_lengths(container) if container is not None and any(
        scene.freezer.boundary(t).type in ("still_air", "shelf") for t in BOUNDARY_TAGS) else None
    return {tag: wall_condition(scene, tag, lengths) for tag in BOUNDARY_TAGS}


def wall_condition(scene, tag: str, lengths: dict | None = None) -> WallCondition:
    """The :class:`WallCondition` of one part ``tag``; ``lengths``: :func:`tag_lengths` of the
    container, needed where the part is ``still_air`` or ``shelf``."""
    wall = scene.container.wall
    k_wall, eps_wall = (MATERIALS[wall.material][:2] if wall.material != "none"
                        else (math.inf, WATER_EMISSIVITY))
    b = scene.freezer.boundary(tag)
    T = scene.freezer.wall_temperature(tag)
    walled = wall.material != "none" and wall.thickness > 0 and not (
        tag == "top" and wall.top == "open")
    r_wall = wall.thickness / k_wall if walled else 0.0
    detail = {"wall_resistance": r_wall}
    if b.type == "insulated" or (b.type == "robin" and b.h == 0):
        return WallCondition("insulated", 0.0, T, detail)
    if b.type == "dirichlet":
        return (WallCondition("robin", 1.0 / r_wall, T, detail) if walled
                else WallCondition("dirichlet", 0.0, T, detail))
    if b.type in ("still_air", "shelf") and lengths is None:
        raise ValueError(f"freezer.{tag}.type = {b.type!r} needs the container's geometry")
    if b.type == "shelf":
        sh = shelf_h(lengths["bottom_area"], lengths.get(tag, lengths["side"]),
                     material=b.shelf, thickness=b.shelf_thickness,
                     surface=scene.model.freezing_point, air=T)
        h_air = sh["h_shelf"]
        detail.update(sh)
    elif b.type == "still_air":
        h_conv, h_rad = still_air_h(tag, lengths.get(tag, lengths["side"]),
                                    surface=scene.model.freezing_point, air=T,
                                    emissivity=eps_wall if walled else WATER_EMISSIVITY)
        h_air = h_conv + h_rad
        detail.update(h_convection=h_conv, h_radiation=h_rad)
    else:
        h_air = b.h
    detail["h_air"] = h_air
    return WallCondition("robin", 1.0 / (1.0 / h_air + r_wall), T, detail)
