"""The scene's keys: one frozen dataclass per section, each field with its default, unit,
meaning and range check.

A scene is everything a run needs: the container, the water, the freezer and its
boundaries, the model constants, the particle seeding, the air model, the
bubble shape, the dissolved-air field, the solver and the output.  Units are SI
(metres, seconds, kilograms, watts) and temperatures are degrees Celsius.

Every key is documented in ``docs/scene.md``; the tables there
are generated from the ``doc`` metadata of the fields below (see
:func:`femice.scene.starter.schema_markdown`), so code and docs cannot drift apart.
A field's ``check`` is read twice: :mod:`femice.scene.check` calls it on every value, and
states the accepted range in its message from the check's own source (a lambda's body,
``v`` named as the key), so a check here is a ``lambda v: ...`` or one of the named checks
below.  The whole scene, :class:`~femice.scene.scene.Scene`, is in
:mod:`femice.scene.scene`; material data are in :mod:`femice.properties`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from dataclasses import field as dc_field

from ..properties import (AIR_DIFFUSIVITY, ALPHA_ICE, ALPHA_WATER, C_ICE, C_WATER, K_ICE,
                          K_WATER, LATENT_HEAT, RHO_C_WATER, RHO_ICE, RHO_WATER, WATER_TYPES,
                          air_solubility)

__all__ = [
    "ContainerSpec",
    "WallSpec",
    "WaterSpec",
    "FreezerSpec",
    "BoundarySpec",
    "ModelSpec",
    "ParticleSpec",
    "AirSpec",
    "BubbleSpec",
    "FieldSpec",
    "SolverSpec",
    "OutputSpec",
    "BOUNDARY_TAGS",
    "SHAPES",
    "PLAUSIBLE_SIZE",
    "MIN_ELEMENTS_ACROSS",
]

BOUNDARY_TAGS = ("bottom", "top", "side")
SHAPES = ("box", "cylinder", "sphere", "ellipsoid", "file")
#: plausible largest side of a container [m]: a hand-held mould or tray is 5 mm - 2 m;
#: outside this range the size is almost always a unit mistake (see ``container.any_size``)
PLAUSIBLE_SIZE = (5e-3, 2.0)
#: an explicit ``container.mesh_size`` must give at least this many elements across the
#: container's smallest side (one element across freezes the whole cube in one step)
MIN_ELEMENTS_ACROSS = 2


def _f(default, doc, *, check=None, unit=""):
    """A dataclass field with documentation and a range check ``check(value) -> bool``."""
    return dc_field(default=default, metadata={"doc": doc, "check": check, "unit": unit})


def _positive(v):
    return v > 0


def _nonneg(v):
    return v >= 0


@dataclass(frozen=True)
class WallSpec:
    """The container's own wall around the water (femice/heat/walls.py): a conduction resistance
    in series with the freezer's condition."""

    material: str = _f("none", "none (the freezer's condition acts on the water itself), silicone, "
                               "polypropylene, glass, steel or aluminium (conductivities with "
                               "their sources in femice/heat/walls.py)",
                       check=lambda v: v in ("none", "silicone", "polypropylene", "glass", "steel",
                                             "aluminium"))
    thickness: float = _f(0.0, "wall thickness; 0 = no wall", unit="m",
                          check=lambda v: 0 <= v <= 0.05)
    top: str = _f("lid", "lid (the wall covers the top too) or open (a tray: the top is the "
                         "water's own surface in the freezer air)",
                  check=lambda v: v in ("lid", "open"))


@dataclass(frozen=True)
class ContainerSpec:
    """Shape of the water volume (the inside of the container)."""

    shape: str = _f("box", "one of box, cylinder, sphere, ellipsoid, file",
                    check=lambda v: v in SHAPES)
    size: tuple[float, ...] = _f((0.05, 0.05, 0.05), "box edge lengths [x, y, z]", unit="m",
                                 check=lambda v: len(v) == 3 and all(0 < x < math.inf for x in v))
    radius: float = _f(0.025, "sphere or cylinder radius", unit="m", check=_positive)
    height: float = _f(0.05, "cylinder height (along z)", unit="m", check=_positive)
    semi_axes: tuple[float, ...] = _f(
        (0.025, 0.025, 0.035), "ellipsoid semi-axes [a, b, c]", unit="m",
        check=lambda v: len(v) == 3 and all(0 < x < math.inf for x in v))
    file: str = _f("", "for shape = 'file': a closed surface (STL, OBJ, PLY; several disjoint "
                       "bodies run as one scene, overlapping ones are joined) or a tetrahedral "
                       "volume mesh (.msh, .vtu, .xdmf, read with meshio; walls named by physical "
                       "groups bottom/top/side, else by their normals); relative to the scene file")
    scale: float = _f(1.0, "factor that turns the file's coordinates into metres (0.001 for mm)",
                      check=_positive)
    mesh_size: float = _f(0.0, "target tetrahedron edge length; 0 = automatic (about 2.6 particle "
                               "spacings, so that elements hold about two particles)", unit="m",
                          check=_nonneg)
    wall_refinement: float = _f(1.0, "element size on the wall as a fraction of mesh_size, "
                                     "graded to mesh_size 1.5 mesh_size from it; 1 = uniform. "
                                     "A P1 element cannot resolve the thermal boundary layer "
                                     "of a Dirichlet wall thinner than itself: 0.3-0.5 lets "
                                     "fewer wall particles freeze in the first step",
                                check=lambda v: 0.1 <= v <= 1)
    top_angle: float = _f(45.0, "a wall facet whose outward normal is within this angle of +z is "
                                "'top', of -z is 'bottom'; the rest is 'side'", unit="deg",
                          check=lambda v: 0 < v < 90)
    any_size: bool = _f(False, "allow a container whose largest side is below 5 mm or above 2 m "
                               "(refused by default: almost always a unit mistake, see scale)")
    repair: str = _f("auto", "shape = 'file': a surface that is open, inconsistently oriented, "
                             "self-intersecting or refused by Gmsh is rebuilt from its generalised "
                             "winding number (signed distance, marching cubes; femice/geometry/repair.py) "
                             "with a one-line note: auto; never = refuse it; always = rebuild any",
                     check=lambda v: v in ("auto", "never", "always"))
    repair_pitch: float = _f(0.0, "grid pitch of the rebuilt surface; 0 = half the particle "
                                  "spacing (between 1/256 and 1/32 of the longest side)",
                             unit="m", check=_nonneg)
    wall: WallSpec = dc_field(default_factory=WallSpec, metadata={"doc": "the container's wall"})


@dataclass(frozen=True)
class WaterSpec:
    """The water put in the freezer."""

    initial_temperature: float = _f(10.0, "initial water temperature (the paper's Sec. 5.1 uses 10)",
                                    unit="C", check=lambda v: 0 < v <= 100)
    type: str = _f("tap", "tap (air-saturated), boiled (35% of saturation), degassed (5%): sets "
                          "the dissolved air from the solubility of air at initial_temperature "
                          "unless air_content is given",
                   check=lambda v: v in ("tap", "boiled", "degassed"))
    air_content: float = _f(0.0, "dissolved air, volume of gas (STP) per volume of water "
                                 "(0.023 = 23 mL/L); 0 = from type and initial_temperature "
                                 "(tap water at 10 C: 0.0228)",
                            check=lambda v: 0 <= v < 1)

    def dissolved_air(self) -> float:
        """Initial dissolved air as a gas volume fraction (see
        :func:`femice.properties.air_solubility`)."""
        if self.air_content > 0:
            return self.air_content
        return air_solubility(self.initial_temperature) * WATER_TYPES[self.type]


@dataclass(frozen=True)
class BoundarySpec:
    """Thermal condition on one tagged part of the wall (bottom, top or side)."""

    type: str = _f("dirichlet", "dirichlet (wall at the freezer temperature), robin "
                                "(air at the freezer temperature with heat transfer coefficient h), "
                                "still_air (h from natural convection and radiation in the "
                                "freezer's still air: femice/heat/walls.py), shelf (bottom only: "
                                "standing on a solid shelf that spreads the heat to the still air "
                                "on both its faces, a fin) or insulated",
                   check=lambda v: v in ("dirichlet", "robin", "still_air", "shelf", "insulated"))
    h: float = _f(10.0, "heat transfer coefficient for type = robin", unit="W/(m^2 K)",
                  check=_nonneg)
    temperature: float = _f(math.nan, "temperature of this wall or its air; default: the freezer "
                                      "temperature", unit="C",
                            check=lambda v: math.isnan(v) or v < 0)
    shelf: str = _f("glass", "for type = shelf: the shelf's material, glass, steel or aluminium "
                             "(conductivity and emissivity from femice/heat/walls.py)",
                    check=lambda v: v in ("glass", "steel", "aluminium"))
    shelf_thickness: float = _f(0.004, "for type = shelf: the shelf's thickness (household glass "
                                       "shelves: 4-5 mm)", unit="m",
                                check=lambda v: 1e-4 <= v <= 0.05)


@dataclass(frozen=True)
class FreezerSpec:
    """The freezer: its temperature and the condition on each part of the wall."""

    temperature: float = _f(-18.0, "freezer temperature", unit="C", check=lambda v: -100 <= v < 0)
    bottom: BoundarySpec = dc_field(default_factory=BoundarySpec, metadata={"doc": "bottom wall"})
    top: BoundarySpec = dc_field(default_factory=BoundarySpec, metadata={"doc": "top (free surface)"})
    side: BoundarySpec = dc_field(default_factory=BoundarySpec, metadata={"doc": "side walls"})

    def boundary(self, tag: str) -> BoundarySpec:
        return getattr(self, tag)

    def wall_temperature(self, tag: str) -> float:
        t = self.boundary(tag).temperature
        return self.temperature if math.isnan(t) else t


@dataclass(frozen=True)
class ModelSpec:
    """Heat model constants (paper Eq. 1-3), and the physical model with latent heat."""

    alpha_water: float = _f(ALPHA_WATER,
                            "thermal diffusivity of water (k/(rho c) = 0.56/(1000*4186))",
                            unit="m^2/s", check=_positive)
    alpha_ice: float = _f(ALPHA_ICE, "thermal diffusivity of ice (2.22/(917*2050))",
                          unit="m^2/s", check=_positive)
    heat_capacity: float = _f(RHO_C_WATER, "volumetric heat capacity rho c used to turn a "
                                           "Robin coefficient h into a diffusive flux (water)",
                              unit="J/(m^3 K)", check=_positive)
    freezing_point: float = _f(0.0, "a particle whose temperature falls below this becomes ice "
                                    "(Sec. 4.1)", unit="C", check=lambda v: -10 <= v <= 0)
    front_speed: str = _f("auto", "how a freezing particle's front speed and growth "
                                  "direction are read (step 2, femice/front.py): gradient "
                                  "(v = |du/dt| / |grad u| and the temperature gradient), "
                                  "history (a least-squares fit of the freeze times of the "
                                  "neighbours that froze before it: v = 1/|grad t_f|), "
                                  "centred (the same fit over all its neighbours, once they "
                                  "have frozen: the gas step waits for them) or auto: "
                                  "history with air.model = paper (whose front capacity "
                                  "depends on v), centred with the physical gas model",
                          check=lambda v: v in ("auto", "gradient", "history", "centred"))
    kind: str = _f("paper", "paper (du/dt = div(alpha grad u), no latent heat: the paper's Eq. 1-3) "
                            "or physical (rho c du/dt = div(k grad u) with the latent heat released "
                            "by an enthalpy method; uses the keys below)",
                   check=lambda v: v in ("paper", "physical"))
    k_water: float = _f(K_WATER, "physical: thermal conductivity of water", unit="W/(m K)",
                        check=_positive)
    k_ice: float = _f(K_ICE, "physical: thermal conductivity of ice", unit="W/(m K)",
                      check=_positive)
    rho_water: float = _f(RHO_WATER, "physical: density of water (also sets the latent heat "
                                     "per volume, rho_water * latent_heat)", unit="kg/m^3",
                          check=_positive)
    rho_ice: float = _f(RHO_ICE, "physical: density of ice", unit="kg/m^3", check=_positive)
    c_water: float = _f(C_WATER, "physical: specific heat of water", unit="J/(kg K)",
                        check=_positive)
    c_ice: float = _f(C_ICE, "physical: specific heat of ice", unit="J/(kg K)", check=_positive)
    latent_heat: float = _f(LATENT_HEAT, "physical: latent heat of fusion", unit="J/kg",
                            check=_nonneg)
    mushy_range: float = _f(0.5, "physical: the latent heat is released uniformly over "
                                 "[freezing_point - mushy_range/2, freezing_point + mushy_range/2]; "
                                 "a particle's temperature passes freezing_point (it becomes ice) "
                                 "when half of its latent heat is out", unit="K",
                            check=lambda v: 1e-3 <= v <= 5)
    supercooling: float = _f(0.0, "physical: the water supercools this far below "
                                  "freezing_point before ice nucleates; then the supercooled "
                                  "water turns at once into a slush of ice fraction "
                                  "c_water dT / latent_heat (recalescence) and freezes from "
                                  "there; 0 = ice forms at the freezing point (femice/heat/"
                                  "nucleation.py)", unit="K", check=lambda v: 0 <= v <= 40)
    expansion: bool = _f(False, "the 9 % expansion of the freezing water, after the run: the "
                                "pressure the enclosed water would reach and, with an open top "
                                "(container.wall.top = 'open'), the top's rise and the dome of "
                                "the water that froze enclosed, drawn on the ice's surface "
                                "(femice/expansion.py)")
    conductivity_from: str = _f("enthalpy", "physical: ice fraction W that blends k per "
                                            "element/cell: enthalpy (a node/cell holding any ice "
                                            "counts as ice: the front's heat flows through ice), "
                                            "enthalpy_linear (its ice fraction) or particles "
                                            "(Eq. 3, as the paper model blends alpha)",
                                check=lambda v: v in ("enthalpy", "enthalpy_linear",
                                                      "particles"))


@dataclass(frozen=True)
class ParticleSpec:
    """Seeding of the static particles (Sec. 5.1)."""

    count: int = _f(30000, "target number of particles (used when spacing = 0)",
                    check=lambda v: v >= 8)
    spacing: float = _f(0.0, "lattice spacing; 0 = derived from count and the container volume",
                        unit="m", check=_nonneg)
    jitter: float = _f(0.15, "random displacement of each lattice point, as a fraction of the "
                             "spacing per axis (minimum distance >= (1 - 2*sqrt(3)*jitter) spacing)",
                       check=lambda v: 0 <= v <= 0.25)
    margin: float = _f(0.5, "minimum distance from the wall, in spacings", check=lambda v: 0 <= v <= 3)
    seed: int = _f(0, "random seed; the seeding is deterministic for a given seed",
                   check=lambda v: v >= 0)
    neighbour_radius: float = _f(1.9, "radius of the air-transfer neighbourhood (Alg. 1), in "
                                      "spacings", check=lambda v: 1 <= v <= 4)


@dataclass(frozen=True)
class AirSpec:
    """Dissolved air: the physical model (:mod:`femice.gas`) or the paper's (Sec. 4.2, Alg. 1,
    Eq. 4, Table 1; :mod:`femice.gas.paper`)."""

    model: str = _f("auto", "physical (rejection at the front, diffusion, nucleation at a "
                            "critical supersaturation, bubbles sized by the front speed: "
                            "femice.gas), paper (Alg. 1 with the front's capacity and Table 1) or "
                            "auto: the one that matches model.kind (physical with physical, "
                            "paper with paper)",
                    check=lambda v: v in ("auto", "physical", "paper"))
    diffusivity: float = _f(AIR_DIFFUSIVITY, "physical: diffusion coefficient of the dissolved "
                                             "air in water (O2 at 0 C: 0.97e-9, Han and "
                                             "Bartels 1996)",
                            unit="m^2/s", check=lambda v: 1e-11 <= v <= 1e-7)
    partition: float = _f(0.0, "physical: ice/water partition coefficient k of the dissolved air "
                               "(gases are practically insoluble in ice; no measured value found)",
                          check=lambda v: 0 <= v < 1)
    nucleation_supersaturation: float = _f(30.0, "both models: bubbles nucleate at the front "
                                                 "where the dissolved air reaches this multiple "
                                                 "of its saturation at the freezing point (Carte "
                                                 "1961; paper: the limit of the front capacity)",
                                           check=lambda v: 1 < v <= 1000)
    transfer_diffusivity: float = _f(8e-8, "paper: effective diffusivity D_a of the air the "
                                             "front pushes ahead: a front at speed v carries "
                                             "at most (S c_sat - c_0) D_a / v of rejected gas "
                                             "per unit area (S = nucleation_supersaturation), "
                                             "the rest stays in the ice (femice's reading of "
                                             "Eq. 4; fitted with bubble_threshold to the "
                                             "paper's Fig. 10)",
                                     unit="m^2/s", check=lambda v: 1e-12 <= v <= 1e-3)
    bubble_threshold: float = _f(0.03, "paper: Th_air as a volume fraction of gas in a "
                                        "particle: ice particles at or above it are bubbles, "
                                        "below it cloudy (Table 1; fitted with "
                                        "transfer_diffusivity to the paper's Fig. 10)",
                                 check=lambda v: 0 < v < 10)
    clear_threshold: float = _f(0.0, "paper: ice holding less gas than this volume fraction is "
                                     "clear (Table 1: 0, only ice that gave all its air)",
                                check=_nonneg)
    cloud_freezing_rate: float = _f(1.0, "paper: ice that froze with a freezing rate F at or above "
                                         "this holds its air as micro-bubbles: cloudy whatever "
                                         "its air (Carte 1961; Bari and Hallett 1974); 1 = Table "
                                         "1 alone (the default)",
                                    check=lambda v: 0 < v <= 1)


@dataclass(frozen=True)
class BubbleSpec:
    """Directional ellipsoid bubbles (Sec. 4.3, Eq. 5-6)."""

    # at most 10: the bubbles of tap water would then fill a third of the ice
    volume_scale: float = _f(1.0, "bubble volume = volume_scale * gas volume of the particle (Eq. 5)",
                             check=lambda v: 0 < v <= 10)
    front_speed_half: float = _f(2.5e-4, "paper: front speed at which the freezing rate "
                                         "F = 1/2; default: the median isotherm speed of the "
                                         "paper's setting (5 cm cube, walls at -18 C, "
                                         "model.kind = paper, 30k particles), an absolute "
                                         "scale, so F follows the freezer", unit="m/s",
                                 check=lambda v: 1e-9 <= v <= 1.0)
    shape_model: str = _f("paper", "paper (elongation q = 1 + F, Eq. 5) or observed (from the "
                                   "front speed, after Bari and Hallett 1974: slow fronts grow "
                                   "long cylinders, faster ones eggs, very fast ones cloud)",
                          check=lambda v: v in ("paper", "observed"))
    cylinder_speed: float = _f(5e-6, "physical and observed: fronts slower than this grow "
                                     "cylindrical bubbles (tubes), faster ones eggs (Bari and "
                                     "Hallett 1974)", unit="m/s", check=_positive)
    cloud_speed: float = _f(5e-5, "observed: air trapped by fronts faster than this is cloudy "
                                  "(many small bubbles); replaces air.cloud_freezing_rate",
                            unit="m/s", check=_positive)
    cylinder_elongation: float = _f(4.0, "observed: q of the slowest fronts (long axis / sphere "
                                         "radius)", check=lambda v: v >= 1)
    egg_elongation: float = _f(1.4, "physical and observed: long over short axis of egg-shaped "
                                    "bubbles (physical: far above cylinder_speed, longer towards "
                                    "it, q = q_egg sqrt(v / (v - cylinder_speed)); observed: "
                                    "reached at 10 x cylinder_speed and kept up to cloud_speed)",
                               check=lambda v: 1 <= v <= 5)
    cloud_radius: float = _f(7.3e-5, "physical: bubbles smaller than this radius are seen as "
                                     "milk (cloud), not one by one (a 0.15 mm diameter subtends "
                                     "one arcminute, the resolution of the eye, at 50 cm)",
                             unit="m", check=lambda v: 1e-7 <= v <= 1e-2)


@dataclass(frozen=True)
class FieldSpec:
    """Dissolved-air field on a regular grid (Sec. 4.4)."""

    resolution: int = _f(50, "cells along the longest side of the bounding box (the paper: 50)",
                         check=lambda v: 4 <= v <= 1024)
    radius: float = _f(0.0, "gather radius h; 0 = max(2 spacings, one cell diagonal)", unit="m",
                       check=_nonneg)


@dataclass(frozen=True)
class SolverSpec:
    """Time stepping of the heat equation."""

    kind: str = _f("fe", "fe (finite elements on the Gmsh mesh) or fd (the paper's grid)",
                   check=lambda v: v in ("fe", "fd"))
    order: int = _f(1, "fe only: polynomial order of the elements, 1 (P1 on the Gmsh tetrahedra) "
                       "or 2 (P2 on the curved mesh, boundary mid-edge nodes on the container's "
                       "surface; consistent mass; model.kind = paper only)",
                    check=lambda v: v in (1, 2))
    theta: float = _f(1.0, "theta scheme: 1 = backward Euler, 0.5 = Crank-Nicolson",
                      check=lambda v: 0.5 <= v <= 1)
    max_temperature_change: float = _f(1.0, "adaptive step: largest nodal temperature change "
                                            "allowed per step", unit="K", check=_positive)
    dt_initial: float = _f(0.0, "first time step; 0 = automatic", unit="s", check=_nonneg)
    dt_max: float = _f(0.0, "largest time step; 0 = automatic", unit="s", check=_nonneg)
    max_steps: int = _f(200000, "stop with an error after this many steps", check=lambda v: v >= 1)
    lumped_mass: bool = _f(True, "fe, order 1: lumped (row-sum) mass matrix: monotone, no "
                                 "undershoot at the freezing front", check=None)
    cg_rtol: float = _f(1e-8, "relative tolerance of the conjugate-gradient solve, 1e-14 to 1e-2 "
                              "(below 1e-14 a double-precision residual cannot get there)",
                        check=lambda v: 1e-14 <= v < 1e-2)
    grid: int = _f(50, "fd only: cells along the longest side of the bounding box (the paper: 50)",
                   check=lambda v: 4 <= v <= 512)
    fd_wall: str = _f("staircase", "fd only: staircase (the paper: walls on cell faces) or sdf "
                                   "(walls placed where the signed distance changes sign, "
                                   "second order on curved containers)",
                      check=lambda v: v in ("staircase", "sdf"))
    newton_tol: float = _f(1e-7, "model.kind = physical: Newton iterations of a step stop when "
                                 "the temperature recovered from the enthalpy and the linearised "
                                 "one differ by less than this", unit="K",
                           check=lambda v: 0 < v < 1)
    newton_max_iter: int = _f(40, "model.kind = physical: Newton iterations per step before the "
                                  "step is rejected (halved)", check=lambda v: v >= 1)


@dataclass(frozen=True)
class OutputSpec:
    """What a saved result contains."""

    snapshots: int = _f(11, "time-series frames, taken when the frozen fraction passes 0, "
                            "1/(n-1), ..., 1; 0 = only the final state", check=lambda v: 0 <= v <= 1000)
