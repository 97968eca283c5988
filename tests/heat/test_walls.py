"""The freezer's walls (femice/heat/walls.py): still-air coefficients, the container's wall in
series, and what they do to the freezing, against independent estimates."""

import numpy as np
import pytest

import femice
from femice.geometry.container import mesh_container
from femice.heat.walls import MATERIALS, still_air_h, wall_conditions

ROOT = __import__("pathlib").Path(__file__).resolve().parents[2]
STILL = {t: {"type": "still_air"} for t in ("bottom", "top", "side")}


def _plank_cube(a, h, *, T_air=-18.0):
    """Plank's freezing time of a cube of side ``a`` [m] (P = 1/6, R = 1/24; e.g. Singh &
    Heldman, Introduction to Food Engineering, Sec. 7.4): latent heat only, ice conducting."""
    rho_L, k_ice = 1000.0 * 3.34e5, 2.22
    return rho_L / (0.0 - T_air) * (a / (6 * h) + a * a / (24 * k_ice))


def test_still_air_coefficients_are_a_freezers():
    """Natural convection plus radiation for the tray cell at -18 C: a few W/(m^2 K) each,
    together the 5-15 W/(m^2 K) of still freezer air; the warm water surface facing up
    loses more than the same surface facing down; radiation near 4 eps sigma T^3."""
    scene = femice.load_scene(ROOT / "meshes/tray_cell.toml").replaced(freezer=STILL)
    c = wall_conditions(scene, mesh_container(scene, mesh_size=0.004))
    for tag, cond in c.items():
        assert 5 < cond.h < 16, (tag, cond.h)
        rad = cond.detail["h_radiation"]
        T = 273.15 - 9.0
        assert rad == pytest.approx(4 * 0.96 * 5.670374419e-8 * T ** 3, rel=0.02)
    up, _ = still_air_h("top", 0.01, surface=0.0, air=-18.0, emissivity=0.96)
    down, _ = still_air_h("bottom", 0.01, surface=0.0, air=-18.0, emissivity=0.96)
    assert up > 1.5 * down


@pytest.mark.slow
def test_a_container_wall_slows_the_freezing_as_its_resistance_says():
    """A cube in still air: no wall, 2 mm and 4 mm of polypropylene, 0.5 mm of steel.  More
    wall resistance, later; a thin steel wall (high k, but low emissivity) changes h by its
    radiation, not its conduction."""
    base = femice.default_scene().replaced(
        model={"kind": "physical"}, freezer=STILL, particles={"count": 1500},
        output={"snapshots": 0}, container={"size": [0.03] * 3})
    times = {}
    for name, wall in (("none", {}), ("pp2", {"material": "polypropylene", "thickness": 0.002}),
                       ("pp4", {"material": "polypropylene", "thickness": 0.004}),
                       ("steel", {"material": "steel", "thickness": 0.0005})):
        r = femice.run(base.replaced(container={"wall": wall} if wall else {}))
        times[name] = r.summary["freeze_time_s"]
    assert times["none"] < times["pp2"] < times["pp4"]
    # the resistance t/k = 9 mK m^2/W added to 1/h ~ 0.1: about 10 % more for 2 mm
    assert times["pp2"] / times["none"] == pytest.approx(1.1, abs=0.06)
    k, eps, _ = MATERIALS["steel"]
    assert times["steel"] > times["none"]        # its emissivity (0.3) radiates less than water


@pytest.mark.slow
def test_freeze_time_agrees_with_planks_estimate():
    """A 3 cm cube, h = 10 W/(m^2 K) on every wall, from 0.5 C: Plank's formula (latent heat
    only) is the classical estimate; femice, with the sensible heat of water and ice too,
    lies above it by the sensible heat's share (a few to 20 %)."""
    scene = femice.default_scene().replaced(
        model={"kind": "physical"}, particles={"count": 2000}, output={"snapshots": 0},
        container={"size": [0.03] * 3}, water={"initial_temperature": 0.5},
        freezer={t: {"type": "robin", "h": 10.0} for t in ("bottom", "top", "side")})
    t = femice.run(scene).summary["freeze_time_s"]
    assert 1.0 < t / _plank_cube(0.03, 10.0) < 1.35


@pytest.mark.slow
def test_an_open_tray_freezes_from_the_top_and_its_core_ends_low():
    """The silicone tray cell (meshes/freezers/): the open water surface loses heat faster
    than the bottom through the silicone, the sides face neighbouring cells, so the last
    water freezes below mid-height."""
    scene = femice.load_scene(ROOT / "meshes/freezers/silicone_tray_cell.toml").replaced(
        particles={"count": 3000}, output={"snapshots": 0})
    r = femice.run(scene)
    p = r.particles
    z = p.x[:, 2]
    last = z[np.argsort(p.freeze_time)[-30:]].mean()
    assert last < 0.45 * (z.max() - z.min()) + z.min()
    c = wall_conditions(scene, r.container)
    assert c["top"].h > c["bottom"].h and c["side"].type == "insulated"


def _fin_flux_fd(a, m, n=20000):
    """Heat into an annular fin of unit k t per unit base temperature: theta'' + theta'/r
    = m^2 theta on [a, a + 25/m], theta(a) = 1, theta(end) = 0, by second-order finite
    differences (scipy's banded solver), -2 pi a theta'(a)."""
    from scipy.linalg import solve_banded

    r = np.linspace(a, a + 25.0 / m, n)
    h = r[1] - r[0]
    ri = r[1:-1]
    lower, diag, upper = 1 / h**2 - 1 / (2 * h * ri), -2 / h**2 - m * m, 1 / h**2 + 1 / (2 * h * ri)
    ab = np.zeros((3, n - 2))
    ab[0, 1:], ab[1], ab[2, :-1] = upper[:-1], diag, lower[1:]
    rhs = np.zeros(n - 2)
    rhs[0] = -lower[0]                  # theta(a) = 1
    th = np.r_[1.0, solve_banded((1, 1), ab, rhs), 0.0]
    dth = (-3 * th[0] + 4 * th[1] - th[2]) / (2 * h)
    return -2 * np.pi * a * dth


@pytest.mark.parametrize("material, t", [("glass", 0.004), ("steel", 0.001)])
def test_the_shelf_is_a_fin_as_a_finite_difference_solution_says(material, t):
    from femice.heat.walls import shelf_h

    area = 9e-4
    sh = shelf_h(area, 0.0075, material=material, thickness=t, surface=0.0, air=-18.0)
    k = MATERIALS[material][0]
    m = 1.0 / sh["fin_length"]
    want = k * t * _fin_flux_fd(np.sqrt(area / np.pi), m) / area
    assert sh["h_fin"] == pytest.approx(want, rel=2e-3)
    assert sh["h_shelf"] == pytest.approx(sh["h_under"] + sh["h_fin"])
    # the plate's underside alone is the still air's plate facing down
    assert sh["h_under"] == pytest.approx(sum(still_air_h(
        "bottom", 0.0075, surface=0.0, air=-18.0, emissivity=MATERIALS[material][1])))


def test_a_shelf_takes_more_heat_than_still_air_and_tends_to_it_as_it_thins():
    from femice.heat.walls import shelf_h

    kw = dict(material="glass", surface=0.0, air=-18.0)
    h = [shelf_h(9e-4, 0.0075, thickness=t, **kw)["h_shelf"] for t in (1e-4, 1e-3, 4e-3, 1e-2)]
    assert np.all(np.diff(h) > 0)                          # a thicker plate spreads more
    under = shelf_h(9e-4, 0.0075, thickness=4e-3, **kw)["h_under"]
    assert h[0] < 2 * under < h[2]                         # a foil adds little; 4 mm a lot
    # per footprint area the rim's share falls as the footprint grows (~ 1/a)
    fins = [shelf_h(A, 0.0075, thickness=4e-3, **kw)["h_fin"] for A in (1e-4, 1e-3, 1e-2)]
    assert np.all(np.diff(fins) < 0)
    scene = femice.load_scene(ROOT / "meshes/freezers/polypropylene_tray_cell.toml")
    c = mesh_container(scene, mesh_size=0.004)
    wire = wall_conditions(scene, c)["bottom"]
    glass = wall_conditions(scene.replaced(freezer={"bottom": {"type": "shelf"}}), c)["bottom"]
    assert 3 * wire.h < glass.h < 1 / glass.detail["wall_resistance"]


def test_a_shelf_on_top_is_one_line_naming_the_key():
    with pytest.raises(femice.SceneError, match=r"freezer\.top\.type = 'shelf'"):
        femice.default_scene().replaced(freezer={"top": {"type": "shelf"}})
