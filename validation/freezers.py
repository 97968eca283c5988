"""Real freezers (issue 25, items 1, 2 and 6): the samples in meshes/freezers/ against household
freezing times and Plank's estimate, and where their milky core ends.

Each sample (physical heat and gas models, -18 C) runs at ``count`` particles; reported:
the freeze time (the last particle frozen), the effective heat transfer coefficient of
each wall part (:func:`femice.heat.walls.wall_conditions`), Plank's estimate for a cube of the
cell's mean side with the area-weighted mean coefficient (latent heat only, so it sits
below a run that also removes the sensible heat), and the height of the last water and of
the cloud's centroid as fractions of the water's height.

Household measurements (tap water, -18 C freezers; the trays' cells are 2-5 cm):
``allappliancesforhome.com`` ("How long it takes to freeze ice cubes", six batches): plastic
trays 3 h, stainless-steel tray 3 h, silicone tray 4.5 h, silicone tray with a lid 6 h;
``master-cooks.com`` ("How long does a tray of ice cubes take to freeze, really?"): 3-4 h in a
standard tray.

``python validation/freezers.py`` writes validation/results/freezers.json.
"""

from __future__ import annotations

import json
import time
import warnings
from pathlib import Path

import numpy as np

import femice
from femice.heat.walls import wall_conditions

ROOT = Path(__file__).resolve().parent.parent
RESULTS = Path(__file__).resolve().parent / "results"
SAMPLES = ("polypropylene_tray_cell", "silicone_tray_cell", "forced_air_tray_cell", "steel_tin",
           "glass_shelf_tray_cell")
HOUSEHOLD_H = {"plastic tray": 3.0, "steel tray": 3.0, "silicone tray": 4.5,
               "silicone tray, lid": 6.0, "standard tray (range)": [3.0, 4.0]}


def plank_cube(a: float, h: float, *, T_air: float = -18.0) -> float:
    """Plank's freezing time [s] of a cube of side ``a`` [m] in air at ``T_air`` [C] with ``h``
    [W/(m^2 K)]: ``rho L / (T_f - T_air) (P a / h + R a^2 / k_ice)``, P = 1/6, R = 1/24 (Plank
    1913; Singh & Heldman, Introduction to Food Engineering, Sec. 7.4)."""
    rho_L, k_ice = 1000.0 * 3.34e5, 2.22
    return rho_L / (0.0 - T_air) * (a / (6 * h) + a * a / (24 * k_ice))


def measure(name: str, count: int = 10000) -> dict:
    """Run ``meshes/freezers/NAME.toml`` and report it (module notes)."""
    scene = femice.load_scene(ROOT / "meshes" / "freezers" / f"{name}.toml").replaced(
        particles={"count": count}, output={"snapshots": 0})
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        r = femice.run(scene)
    wall = time.perf_counter() - t0
    c = r.container
    conds = wall_conditions(scene, c)
    area, _, _ = c.facet_geometry()
    from femice.scene import BOUNDARY_TAGS

    h_mean = sum(conds[t].h * area[c.facet_tag == k].sum() for k, t in enumerate(BOUNDARY_TAGS)
                 if conds[t].type == "robin") / area.sum()
    side = float(np.cbrt(c.volume))
    p = r.particles
    z0, z1 = c.bounds[0, 2], c.bounds[1, 2]
    last = p.x[np.argsort(p.freeze_time)[-max(10, p.n // 300):], 2].mean()
    f = r.field
    w = f.density.ravel()
    cloud_z = float((f.points()[:, 2] * w).sum() / w.sum()) if w.sum() > 0 else float("nan")
    return {"sample": name, "n_particles": p.n, "freeze_time_h": r.summary["freeze_time_s"] / 3600,
            "h_eff": {t: (v.type, round(v.h, 3)) for t, v in conds.items()},
            "h_detail": {t: {k: round(x, 5) for k, x in v.detail.items()} for t, v in conds.items()},
            "plank_h_area_mean": plank_cube(side, h_mean) / 3600 if h_mean > 0 else None,
            "h_area_mean": h_mean,
            "last_water_height": float((last - z0) / (z1 - z0)),
            "cloud_centroid_height": float((cloud_z - z0) / (z1 - z0)),
            "n_bubbles": r.summary["n_bubbles"], "wall_s": wall}


def main():
    RESULTS.mkdir(exist_ok=True)
    t0 = time.perf_counter()
    runs = []
    for name in SAMPLES:
        m = measure(name)
        runs.append(m)
        print(json.dumps(m), flush=True)
    out = {"household_h": HOUSEHOLD_H, "runs": runs, "wall_s": time.perf_counter() - t0}
    (RESULTS / "freezers.json").write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
