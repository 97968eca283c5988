"""A thin leg: the case where seeding used to cost the bounding box, not the volume.

A 4 cm long round leg (radius 1.8 mm) along the diagonal of its bounding box, so the
water fills about 2.3 % of the box (issue 11: 41.6 s of 43 s went to seeding, because
every lattice point of the box went through the point-location test).

    python meshes/thin_leg.py            # write thin_leg.stl next to this script and time
                                         # meshing and seeding of the default 30k particles

The timing is a measurement, printed, not a test (see tests/geometry/test_particles.py for the
checks that the faster seeding keeps exactly the same particles); the comparison per
particle with a cube is ``python validation/bench.py --seeding`` (validation/bench_seeding.py).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

LENGTH = 0.04   # leg length [m]
RADIUS = 0.0018  # leg radius [m]


def thin_leg_surface():
    """The leg as a closed trimesh surface (metres), bottom at z = 0, centred on the axis."""
    import trimesh

    axis = np.array([1.0, 1.0, 1.0]) / np.sqrt(3.0)
    leg = trimesh.creation.cylinder(radius=RADIUS, height=LENGTH, sections=32)
    leg.apply_transform(trimesh.geometry.align_vectors([0, 0, 1], axis))
    lo, hi = leg.bounds
    leg.apply_translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    return leg


def main():
    import femice
    from femice.geometry.container import mesh_container
    from femice.geometry.particles import seed_particles
    from femice.geometry.particles import MESH_PER_SPACING
    from femice.geometry.particles import spacing_for_count

    path = Path(__file__).with_name("thin_leg.stl")
    leg = thin_leg_surface()
    leg.export(path)
    box = np.prod(leg.extents)
    print(f"{path.name}: volume {leg.volume * 1e6:.3f} mL, fills {100 * leg.volume / box:.2f} % "
          "of its bounding box")
    scene = femice.default_scene().replaced(container={"shape": "file", "file": str(path)})
    h = MESH_PER_SPACING * spacing_for_count(leg.volume, scene.particles.count)
    t0 = time.perf_counter()
    c = mesh_container(scene, mesh_size=h)
    t1 = time.perf_counter()
    x, s, _, _ = seed_particles(c, scene.particles, volume=c.volume)
    t2 = time.perf_counter()
    print(f"meshing {t1 - t0:.2f} s ({c.n_elements} tets), seeding {t2 - t1:.2f} s "
          f"({len(x)} particles, spacing {s * 1e3:.3f} mm)")


if __name__ == "__main__":
    main()
