"""Convergence in particle count (issue 9, validation 6): the answer must not be a resolution artefact.

The 5 cm cube of tap water in still freezer air (h = 10 W/(m^2 K), -18 C), physical
heat and gas models, at several particle counts.  Reported: opaque and milky volume
fractions, bubbles per cm^3, the air split; the relative change between the two largest
counts is what the issue asks to stay within 10 %.

    python validation/convergence.py [COUNTS...]    # default 100000 300000
    python validation/convergence.py --mesh-size 0.00278 [COUNTS...]

``--mesh-size`` fixes the FE mesh (``container.mesh_size`` [m]; by default it follows the
particle spacing, 2.6 s), which separates the particles' resolution from the heat
solver's.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import femice  # noqa: E402
from validation.gas_scenes import measure, physical  # noqa: E402

KEYS = ("opaque_fraction", "milky_fraction", "n_tubes", "n_eggs", "bubbles_per_cm3",
        "air_bubbles", "air_cloud", "air_clear", "freeze_time_h")


def run(counts=(100_000, 300_000), *, temperature: float = -18.0, h: float = 10.0,
        mesh_size: float = 0.0) -> list[dict]:
    walls = {t: {"type": "robin", "h": h} for t in ("bottom", "top", "side")}
    rows = []
    for n in counts:
        sc = physical(femice.default_scene(), temperature=temperature, **walls).replaced(
            particles={"count": n}, output={"snapshots": 0}, container={"mesh_size": mesh_size})
        rows.append({"count": n, **measure(sc)})
    return rows


def changes(rows) -> dict:
    """Relative change of each key between the last two rows."""
    a, b = rows[-2], rows[-1]
    return {k: abs(b[k] - a[k]) / max(abs(a[k]), 1e-300) for k in KEYS}


if __name__ == "__main__":  # pragma: no cover
    args = sys.argv[1:]
    mesh = 0.0
    if args[:1] == ["--mesh-size"]:
        mesh, args = float(args[1]), args[2:]
    counts = tuple(int(c) for c in args) or (100_000, 300_000)
    rows = run(counts, mesh_size=mesh)
    out = ROOT / "validation" / "results"
    out.mkdir(parents=True, exist_ok=True)
    name = "convergence.json" if mesh == 0 else "convergence_fixed_mesh.json"
    (out / name).write_text(json.dumps({"rows": rows, "change": changes(rows)},
                                                     indent=1, default=float) + "\n")
    for r in rows:
        print(r["count"], {k: round(r[k], 4) for k in KEYS})
    print("relative change", {k: round(v, 3) for k, v in changes(rows).items()})
