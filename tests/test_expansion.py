"""The 9 % expansion of freezing water (femice.expansion): the open/enclosed rule, the
raised top's volume, a lid, the melting curve, the scene key and the CLI line."""

from collections import deque

import numpy as np
import pytest

import femice
from femice._expansion_kernel import open_at_freeze
from femice.expansion import BETA, RHO_ICE_0C, RHO_WATER_0C, melting_pressure_ih
from femice.geometry.particles import neighbour_graph
from femice.output.sources import ice_surface
from femice.properties import LATENT_HEAT

TRAY = "meshes/freezers/polypropylene_tray_cell.toml"


def _kernel(tf, indptr, indices, is_top):
    key = np.where(np.isfinite(tf), tf, np.inf)
    order = np.argsort(-key, kind="stable")
    ks = key[order]
    start = np.r_[0, np.flatnonzero(ks[1:] != ks[:-1]) + 1, len(ks)].astype(np.int64)
    return open_at_freeze(order.astype(np.int64), start, indptr, indices, is_top)


def _brute(tf, indptr, indices, is_top):
    # from each particle, every water path at its freeze time (tf >= its own); open when
    # a top particle that froze strictly later is reached
    key = np.where(np.isfinite(tf), tf, np.inf)
    out = np.zeros(len(tf), dtype=bool)
    for i in range(len(tf)):
        seen, todo = {i}, deque([i])
        while todo and not out[i]:
            j = todo.popleft()
            if is_top[j] and key[j] > key[i]:
                out[i] = True
            for k in indices[indptr[j]:indptr[j + 1]]:
                if k not in seen and key[k] >= key[i]:
                    seen.add(k)
                    todo.append(k)
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_open_at_freeze_is_the_brute_force_water_path(seed):
    rng = np.random.default_rng(seed)
    x = rng.random((400, 3))
    indptr, indices, _ = neighbour_graph(x, 0.12)
    tf = np.round(rng.random(400) * 30)          # ties: particles freezing in one step
    tf[rng.random(400) < 0.05] = np.nan          # some still water at the end
    is_top = x[:, 2] > 0.85
    got = _kernel(tf, indptr, indices, is_top)
    assert np.array_equal(got, _brute(tf, indptr, indices, is_top))
    assert 0 < got.sum() < 400


def test_a_column_frozen_from_the_top_is_enclosed_and_from_the_bottom_open():
    z = np.linspace(0, 1, 20)
    x = np.c_[np.zeros(20), np.zeros(20), z]
    indptr, indices, _ = neighbour_graph(x, 0.06)
    is_top = z > 0.99
    assert not _kernel(1.0 - z, indptr, indices, is_top)[:-1].any()  # the top froze first
    assert _kernel(z, indptr, indices, is_top)[:-1].all()            # the top froze last
    # the top particle itself: no later top water, so its own expansion is enclosed
    assert not _kernel(z, indptr, indices, is_top)[-1]


def test_melting_curve_against_clausius_clapeyron_and_the_ice_iii_point():
    # slope at 0 C: L / (T (1/rho_ice - 1/rho_water)), with this module's densities
    slope = LATENT_HEAT / (273.16 * (1 / RHO_ICE_0C - 1 / RHO_WATER_0C))
    got = (melting_pressure_ih(-0.05) - melting_pressure_ih(0.01)) / 0.06
    assert got == pytest.approx(slope, rel=0.01)
    assert melting_pressure_ih(-21.985) == pytest.approx(208.566e6, rel=1e-4)
    assert melting_pressure_ih(-40.0) == melting_pressure_ih(-21.985)  # ice III beyond
    assert 170e6 < melting_pressure_ih(-18.0) < 190e6
    assert BETA == pytest.approx(0.0907, abs=2e-4)


@pytest.fixture(scope="module")
def tray(tmp_path_factory):
    scene = femice.load_scene(TRAY).replaced(particles={"count": 2000},
                                             model={"expansion": True})
    out = tmp_path_factory.mktemp("tray") / "out"
    result = femice.run(scene)
    result.save(out)
    return scene, result, out


def test_the_raised_top_holds_the_expansion_of_all_the_water(tray):
    scene, result, out = tray
    ex = result.summary["expansion"]
    assert ex["open_top"] and result.summary["n_ice"] == result.summary["n_particles"]
    assert ex["open_m3"] + ex["enclosed_m3"] == pytest.approx(ex["frozen_m3"], rel=1e-12)
    assert ex["enclosed_m3"] > 0.5 * ex["frozen_m3"]   # the open top freezes over first
    d = ex["dome"]
    assert d["volume_m3"] == pytest.approx(BETA * ex["enclosed_m3"]) and d["height_m"] > 0
    # the ice's surface, as written and read back, encloses (1 + beta) times the water
    c = result.container
    raised = ice_surface(out)
    assert raised.volume - c.volume == pytest.approx(BETA * ex["frozen_m3"], rel=0.02)
    assert raised.bounds[5] > c.p[:, 2].max() + d["height_m"] * 0.5
    assert ice_surface(result).volume == pytest.approx(raised.volume, rel=1e-9)


@pytest.mark.slow   # a second run of the tray cell (5 s); .ci/run runs it
def test_under_a_lid_everything_freezes_enclosed_and_nothing_is_drawn(tray):
    scene, _, _ = tray
    lid = femice.run(scene.replaced(container={"wall": {"top": "lid"}},
                                    particles={"count": 1000}))
    ex = lid.summary["expansion"]
    assert not ex["open_top"] and ex["dome"] is None and ex["rise_m"] == 0
    assert ex["enclosed_m3"] == pytest.approx(ex["frozen_m3"])
    assert ice_surface(lid).volume == pytest.approx(lid.container.volume, rel=1e-9)


@pytest.mark.slow
def test_without_the_key_nothing_changes(tray):
    scene, _, _ = tray
    plain = femice.run(scene.replaced(model={"expansion": False}))
    assert "expansion" not in plain.summary
    assert ice_surface(plain).volume == pytest.approx(plain.container.volume, rel=1e-9)


@pytest.mark.slow
def test_cli_prints_where_the_expansion_went(tmp_path, capsys):
    from femice.cli import main

    rc = main(["run", TRAY, "--set", "particles.count=1500", "--set", "model.expansion=true",
               "-o", str(tmp_path / "o")])
    line = [x for x in capsys.readouterr().out.splitlines() if x.startswith("expansion:")]
    assert rc == 0 and len(line) == 1
    assert "the top rose" in line[0] and "a dome of" in line[0] and "MPa" in line[0]


def test_a_bad_value_is_one_line_naming_the_key():
    with pytest.raises(femice.SceneError, match="model.expansion"):
        femice.default_scene().replaced(model={"expansion": "maybe"})


@pytest.mark.slow
def test_the_validation_script_at_a_small_size():
    from validation.expansion import measure

    r = measure("steel_tin", 1500)
    assert r["open_top"] and 0 < r["enclosed_share"] < 1 and r["dome_ml"] > 0
    assert r["drawn_over_beta_v"] == pytest.approx(1.0, abs=0.03)
    lid = measure("polypropylene_tray_cell", 1000, container={"wall": {"top": "lid"}})
    assert lid["enclosed_share"] == 1 and lid["dome_ml"] == 0
