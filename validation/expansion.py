"""The 9 % expansion (issue 25, item 5; femice/expansion.py): where it goes in the freezer
samples, and whether that holds with the particle count.

Each sample of meshes/freezers/ (physical heat and gas models, -18 C, open tops) runs with
``model.expansion = true`` at each count; reported: the share of the water that froze
enclosed (no water path to the open top), when the first particle froze enclosed, the
top's rise (Eq. 2), the dome's volume, height and base diameter (Eq. 3), the volume the
raised surface holds beyond the container's against ``beta`` times the water's, and the
pressure the enclosed water would reach if the ice held (Eq. 4).  The polypropylene cell
also runs under a lid (``container.wall.top = "lid"``): all of its water freezes
enclosed, and nothing is drawn.

``python validation/expansion.py`` writes validation/results/expansion.json.
"""

from __future__ import annotations

import json
import sys
import time
import warnings
from pathlib import Path

import femice
from femice.expansion import BETA
from femice.output.sources import ice_surface

ROOT = Path(__file__).resolve().parent.parent
RESULTS = Path(__file__).resolve().parent / "results"
SAMPLES = ("polypropylene_tray_cell", "silicone_tray_cell", "forced_air_tray_cell", "steel_tin")


def measure(name: str, count: int, **replace) -> dict:
    """Run ``meshes/freezers/NAME.toml`` with ``model.expansion`` on and report it."""
    scene = femice.load_scene(ROOT / "meshes" / "freezers" / f"{name}.toml").replaced(
        particles={"count": count}, output={"snapshots": 0}, model={"expansion": True},
        **replace)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        r = femice.run(scene)
    ex = r.summary["expansion"]
    d = ex["dome"] or {}
    drawn = ice_surface(r).volume - r.container.volume
    return {"sample": name, "count": count, "n_particles": r.summary["n_particles"],
            "wall_s": round(time.perf_counter() - t0, 1),
            "freeze_time_h": r.summary["freeze_time_s"] / 3600,
            "open_top": ex["open_top"], "enclosed_share": ex["enclosed_m3"] / ex["frozen_m3"],
            "enclosed_from_h": (ex["enclosed_from_s"] or float("nan")) / 3600,
            "rise_mm": 1e3 * ex["rise_m"],
            "dome_ml": 1e6 * d.get("volume_m3", 0.0), "dome_height_mm": 1e3 * d.get("height_m", 0.0),
            "dome_diameter_mm": 2e3 * d.get("radius_m", 0.0),
            "drawn_over_beta_v": drawn / (BETA * ex["frozen_m3"]),
            "pressure_if_held_mpa": ex["pressure_if_held_pa"] / 1e6}


def main(counts=(10_000, 30_000)) -> dict:
    rows = [measure(n, c) for c in counts for n in SAMPLES]
    rows += [dict(measure("polypropylene_tray_cell", c, container={"wall": {"top": "lid"}}),
                  sample="polypropylene_tray_cell, lid") for c in counts]
    out = {"counts": list(counts), "beta": BETA, "rows": rows}
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "expansion.json").write_text(json.dumps(out, indent=1) + "\n")
    keys = ("n_particles", "freeze_time_h", "enclosed_share", "enclosed_from_h", "rise_mm",
            "dome_ml", "dome_height_mm", "dome_diameter_mm", "drawn_over_beta_v",
            "pressure_if_held_mpa", "wall_s")
    print("| sample | " + " | ".join(keys) + " |")
    for r in rows:
        print(f"| {r['sample']} | " + " | ".join(f"{r[k]:.4g}" for k in keys) + " |")
    return out


if __name__ == "__main__":
    main(tuple(int(a) for a in sys.argv[1:]) or (10_000, 30_000))
