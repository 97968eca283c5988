"""The benchmark script runs and writes a consistent JSON (structure only, no timing asserts)."""
import json

import pytest

from validation.bench import run_bench

# end-to-end: run by `pytest -m slow` (.ci/run), left out of the quick `pytest`
pytestmark = pytest.mark.slow

PHASES = ("meshing", "seeding", "setup", "loop", "finish")
LOOP = ("loop_matrix", "loop_solve", "loop_particles", "loop_snapshots")


def test_quick_bench(tmp_path):
    out = run_bench(quick=True, out_dir=tmp_path, verbose=False)
    saved = json.loads((tmp_path / "bench.json").read_text())
    assert (tmp_path / "bench_scaling.png").stat().st_size > 0
    assert set(saved) == {"meta", "cases", "scaling", "ratios", "blas_threads", "profile",
                          "femice_threads", "seeding_thin"}
    one, two = (saved["cases"][c]["median"] for c in ("cube_295k_1thread", "cube_295k"))
    assert one["n_particles"] == two["n_particles"] and one["n_steps"] == two["n_steps"]
    ft = saved["femice_threads"]
    for k in ("seeding", "setup", "loop", "total"):
        assert ft[k]["speed-up"] == pytest.approx(ft[k]["1 thread"] / ft[k]["default"])
    assert set(saved["cases"]) == set(out["cases"])
    for name in ("default", "cube_295k", "sphere_100k", "egg_100k"):
        m = saved["cases"][name]["median"]
        t = m["timings"]
        assert all(t[k] >= 0 for k in t) and t["total"] > 0 and t["output"] > 0, name
        assert sum(t[k] for k in PHASES) <= t["total"] * 1.001 + 1e-6, name
        assert sum(t[k] for k in LOOP) <= t["loop"] * 1.001 + 1e-6, name
        assert m["n_steps"] > 0 and m["cg_iterations_mean"] > 0
        assert m["n_particles"] > 0 and m["n_elements"] > 0
        assert m["peak_rss_mb"] >= m["rss_import_mb"] > 0
    sc = saved["scaling"]
    assert len(sc["n_particles"]) == len(sc["total_s"]) == len(sc["peak_rss_mb"]) >= 2
    assert all(v > 0 for v in sc["total_s"] + sc["peak_rss_mb"])
    nv = saved["ratios"]["fe_vs_naive"]
    assert nv["fe_step_median_s"] > 0 and nv["naive_step_median_s"] > 0
    assert abs(nv["ratio_naive_over_fe"] - nv["naive_step_median_s"] / nv["fe_step_median_s"]) < 1e-9
    assert nv["max_abs_diff_K"] < 1e-3  # same model, same alpha: the solutions agree
    fd = saved["ratios"]["fe_vs_fd"]
    assert "skipped" in fd or fd["vs_cube_295k"]["ratio_fd_over_fe_total"] > 0
    st = saved["seeding_thin"]["3000"]
    for shape in ("leg", "cube_file", "box"):
        r = st[shape]
        assert r["n_particles"] > 0 and r["seeding_s"] > 0 and len(r["runs_s"]) == 3
        assert r["us_per_particle"] == pytest.approx(1e6 * r["seeding_s"] / r["n_particles"])
    assert st["leg"]["fill"] < 0.03 and st["box"]["fill"] == pytest.approx(1.0)
    assert st["leg_over_box"] == pytest.approx(st["leg"]["us_per_particle"]
                                               / st["box"]["us_per_particle"])
    p = saved["profile"]
    assert p["slowest_phase"] in PHASES
    assert 2 <= len(p["top15_cumulative"]) <= 16 and all(isinstance(s, str) for s in p["top15_cumulative"])
