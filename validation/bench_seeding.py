"""Seeding a thin shape against seeding a cube, per particle kept (issue 27, item 4).

``python validation/bench.py --seeding`` runs this part of the benchmark alone and writes
``validation/results/bench_seeding.json``; the full ``python validation/bench.py`` runs it
too (``seeding_thin`` in ``bench.json``).

Three containers, meshed once each with the default mesh rule for the count (element
edge ``MESH_PER_SPACING`` times the spacing), then seeded ``repeats`` times, the three
interleaved (one seeding of each, then the next round) in one fresh process:

* ``leg``        ``meshes/thin_leg.py``: a 4 cm round leg of radius 1.8 mm along the
                 diagonal of its bounding box; the water fills 2.3 % of the box;
* ``cube_file``  a 5 cm cube given as an STL file, the same route as the leg (Gmsh on
                 the file's surface; the wall margin from :meth:`Container.wall_distance`);
* ``box``        the built-in 5 cm cube (``container.shape = "box"``; the wall margin from
                 its exact signed distance).

What is timed is :func:`femice.geometry.particles.seed_particles` (the lattice, the
count correction's passes, the wall margin and the point location), not the meshing.
The figure of merit is the median time per particle kept, and the ratios
``leg / cube_file`` and ``leg / box``.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["seeding_comparison", "format_seeding"]

SHAPES = ("leg", "cube_file", "box")


def _containers(count: int, folder: Path) -> dict:
    import trimesh

    import femice
    from femice.geometry.container import mesh_container
    from femice.geometry.particles import MESH_PER_SPACING, spacing_for_count
    from meshes.thin_leg import thin_leg_surface

    leg = thin_leg_surface()
    leg.export(folder / "thin_leg.stl")
    cube = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    cube.apply_translation([0.0, 0.0, 0.025])
    cube.export(folder / "cube.stl")
    base = femice.default_scene().replaced(particles={"count": count})
    scenes = {
        "leg": (base.replaced(container={"shape": "file", "file": str(folder / "thin_leg.stl")}),
                leg.volume, float(np.prod(leg.extents))),
        "cube_file": (base.replaced(container={"shape": "file", "file": str(folder / "cube.stl")}),
                      cube.volume, cube.volume),
        "box": (base, 0.05 ** 3, 0.05 ** 3),
    }
    out = {}
    for name, (scene, volume, box) in scenes.items():
        h = MESH_PER_SPACING * spacing_for_count(volume, count)
        c = mesh_container(scene, mesh_size=h)
        out[name] = (scene, c, volume / box)
    return out


def seeding_comparison(counts=(30_000, 300_000), repeats: int = 7) -> dict:
    """Median seeding time per particle of the thin leg, a cube STL and the built-in cube.

    Parameters
    ----------
    counts : sequence of int
        Particle counts asked for (each shape is meshed for each count).
    repeats : int
        Seedings of each shape per count, interleaved.

    Returns
    -------
    dict
        ``{"<count>": {"<shape>": {"n_particles", "n_elements", "fill", "seeding_s"
        (median), "us_per_particle" (median), "runs_s"}, "leg_over_cube_file",
        "leg_over_box"}}``
    """
    from femice.geometry.particles import seed_particles

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for count in counts:
            cs = _containers(count, Path(tmp))
            runs = {name: [] for name in cs}
            kept = {}
            for _ in range(repeats):
                for name, (scene, c, _) in cs.items():
                    t0 = time.perf_counter()
                    x = seed_particles(c, scene.particles, volume=c.volume)[0]
                    runs[name].append(time.perf_counter() - t0)
                    kept[name] = len(x)
            row = {}
            for name, (scene, c, fill) in cs.items():
                t = float(np.median(runs[name]))
                row[name] = {"n_particles": kept[name], "n_elements": int(c.n_elements),
                             "fill": fill, "seeding_s": t,
                             "us_per_particle": 1e6 * t / kept[name], "runs_s": runs[name]}
            per = {k: row[k]["us_per_particle"] for k in row}
            row["leg_over_cube_file"] = per["leg"] / per["cube_file"]
            row["leg_over_box"] = per["leg"] / per["box"]
            out[str(count)] = row
    return out


def format_seeding(res: dict) -> str:
    """The comparison as plain-text lines."""
    lines = ["seeding per particle kept (median) [us]: leg (2.3 % of its box) / cube STL / "
             "built-in cube"]
    for count, row in res.items():
        per = " / ".join(f"{row[k]['us_per_particle']:.2f}" for k in SHAPES)
        lines.append(f"  {int(count):>9,d} asked: {per}  -> leg/cube STL "
                     f"{row['leg_over_cube_file']:.2f}x, leg/built-in cube {row['leg_over_box']:.2f}x")
    return "\n".join(lines)
