"""Seeding: the element-box prefilter keeps exactly the particles the full location test
keeps, never drops a point inside the mesh, the jitter is one stream whatever nodes are
drawn, and the particles are those of a brute-force lattice test."""

import numpy as np
import pytest

import femice
import femice.geometry.particles as P
from femice.geometry.container import mesh_container
from femice.geometry.particles import _lattice_candidates, seed_particles
from meshes.thin_leg import thin_leg_surface


@pytest.fixture(scope="module")
def leg(tmp_path_factory):
    f = tmp_path_factory.mktemp("leg") / "thin_leg.stl"
    surface = thin_leg_surface()
    surface.export(f)
    scene = femice.default_scene().replaced(container={"shape": "file", "file": str(f)},
                                            particles={"count": 400})
    return surface, scene, mesh_container(scene, mesh_size=0.0012)


def test_thin_leg_fills_a_few_percent_of_its_box(leg):
    surface, _, c = leg
    assert 0.02 < surface.volume / np.prod(surface.extents) < 0.026
    # 1.2 mm tetrahedra facet a 3.6 mm-wide leg: a few per cent of volume lost at the wall
    assert c.volume == pytest.approx(surface.volume, rel=0.06)


def test_prefilter_keeps_exactly_the_same_particles(leg, monkeypatch):
    _, scene, c = leg
    fast = seed_particles(c, scene.particles, volume=c.volume)
    monkeypatch.setattr(P, "_lattice_candidates",
                        lambda p, t, start, s, n, pad: np.arange(int(np.prod(n))))
    full = seed_particles(c, scene.particles, volume=c.volume)
    for a, b in zip(fast, full):
        assert np.array_equal(a, b)
    # 400 particles, about 3 spacings across the leg: the count comes in lattice steps
    assert abs(len(fast[0]) / scene.particles.count - 1) < 0.2


def _jittered_lattice(c, s, pad, seed):
    lo, hi = c.bounds
    n = np.floor((hi - lo) / s).astype(int)
    start = lo + 0.5 * ((hi - lo) - (n - 1) * s)
    ijk = np.stack(np.unravel_index(np.arange(np.prod(n)), tuple(n)), axis=1)
    x = start + s * ijk + np.random.default_rng(seed).uniform(-pad, pad, size=ijk.shape)
    return x, start, n


@pytest.mark.parametrize("spacing, jitter", [(4e-4, 0.25), (6e-4, 0.0), (3e-4, 0.15)])
def test_prefilter_never_drops_a_point_inside_and_drops_most_outside(leg, spacing, jitter):
    _, _, c = leg
    pad = jitter * spacing
    x, start, n = _jittered_lattice(c, spacing, pad, 1)
    mask = np.zeros(int(np.prod(n)), dtype=bool)
    mask[_lattice_candidates(c.p, c.t, start, spacing, n, pad)] = True
    dropped = np.flatnonzero(~mask)
    sample = np.random.default_rng(3).choice(dropped, size=min(len(dropped), 60_000), replace=False)
    assert not c.locator.locate(x[sample])[2].any()  # nothing the filter drops is inside
    assert c.locator.locate(x[mask])[2].sum() > 100
    assert mask.mean() < 0.12  # the leg fills ~2.3 % of the box, element boxes a few times that


def test_prefilter_on_a_box_keeps_every_node_inside():
    c = mesh_container(femice.default_scene(), mesh_size=0.01)
    x, start, n = _jittered_lattice(c, 0.0021, 0.0003, 2)
    assert np.all((x > c.bounds[0]) & (x < c.bounds[1]))  # every point is in the cube
    assert np.array_equal(_lattice_candidates(c.p, c.t, start, 0.0021, n, 0.0003),
                          np.arange(int(np.prod(n))))


@pytest.mark.parametrize("spacing, pad", [(4e-4, 6e-5), (2.5e-4, 0.0), (9e-4, 2e-4)])
def test_prefilter_is_the_union_of_the_element_boxes(leg, spacing, pad):
    # the merged z-intervals against every element's box of nodes marked one by one
    _, _, c = leg
    lo, hi = c.bounds
    n = np.floor((hi - lo) / spacing).astype(int)
    start = lo + 0.5 * ((hi - lo) - (n - 1) * spacing)
    want = np.zeros(tuple(n), dtype=bool)
    corners = c.p[c.t]
    tol = 1e-9 * spacing + pad
    i0 = np.maximum(np.ceil((corners.min(axis=1) - tol - start) / spacing).astype(int), 0)
    i1 = np.minimum(np.floor((corners.max(axis=1) + tol - start) / spacing).astype(int), n - 1)
    for a, b in zip(i0, i1):
        want[a[0]:b[0] + 1, a[1]:b[1] + 1, a[2]:b[2] + 1] = True
    got = _lattice_candidates(c.p, c.t, start, spacing, n, pad)
    assert np.array_equal(got, np.flatnonzero(want))
    # both ways give these nodes (the thin leg takes the merged intervals)
    shape = np.asarray(n, dtype=np.int64)
    ok = np.all(i0 <= i1, axis=1)
    for way in (P._candidates_dense, P._candidates_merged):
        assert np.array_equal(way(i0[ok].astype(np.int64), i1[ok].astype(np.int64), shape),
                              np.flatnonzero(want))


@pytest.mark.parametrize("rows", [1 << 20, 5])
def test_jitter_of_the_candidates_is_their_rows_of_one_stream(monkeypatch, rows):
    # nodes with short and long gaps (drawn through or skipped), runs longer than a draw
    monkeypatch.setattr(P, "_DRAW_ROWS", rows)
    rng = np.random.default_rng(0)
    total = 200_000
    node = np.unique(np.concatenate([rng.choice(total, 3000, replace=False),
                                     np.arange(1000, 1400), np.arange(150_000, 150_040)]))
    want = np.random.default_rng(42).uniform(-0.3, 0.3, size=(total, 3))[node]
    assert np.array_equal(P._jitter(42, node, 0.3), want)
    assert P._jitter(42, node[:0], 0.3).shape == (0, 3)


@pytest.mark.parametrize("spacing", [7e-4, 5e-4])
def test_seeding_keeps_the_brute_force_lattice_points(leg, spacing):
    # every node of the box jittered from one stream, located and held off the wall
    # by brute force: seed_particles keeps exactly these points, elements and weights
    _, scene, c = leg
    spec = scene.replaced(particles={"spacing": spacing}).particles
    x, start, n = _jittered_lattice(c, spacing, spec.jitter * spacing, spec.seed)
    elem, bary, inside = c.locator.locate(x)
    deep = c.wall_distance(x, upper=1.01 * spec.margin * spacing) >= spec.margin * spacing
    keep = inside & deep
    got, s, e, b = seed_particles(c, spec, volume=c.volume)
    assert s == spacing and keep.sum() > 50
    assert np.array_equal(got, x[keep]) and np.array_equal(e, elem[keep])
    assert np.array_equal(b, bary[keep])


@pytest.mark.parametrize("chunk, workers", [(7, 1), (64, 1), (1 << 16, 1), (7, 3), (64, 2)])
def test_neighbour_graph_is_every_pair_within_the_radius_whatever_the_blocks(chunk, workers):
    # brute force over all pairs: the blocked k-d tree query must find exactly the pairs
    # with 0 < d <= r, rows sorted, and the growth of its arrays must not lose any
    rng = np.random.default_rng(3)
    x = rng.random((300, 3))
    x[10] = x[11]                        # a coincident pair (distance 0) is dropped
    r = 0.2
    indptr, indices, dist = P.neighbour_graph(x, r, chunk=chunk, workers=workers)
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2)
    want = (d <= r) & (d > 0)
    assert indptr[0] == 0 and indptr[-1] == len(indices) == want.sum()
    for i in range(len(x)):
        row = indices[indptr[i]:indptr[i + 1]]
        np.testing.assert_array_equal(row, np.flatnonzero(want[i]))
        np.testing.assert_allclose(dist[indptr[i]:indptr[i + 1]], d[i, row], rtol=1e-12)
    assert indices.dtype == np.int32 and indptr.dtype == np.int64


def test_threads_do_not_change_the_graph(monkeypatch):
    """FEMICE_THREADS splits the graph's blocks over threads; the arrays are bit for bit
    those of one thread, and a bad value is refused in one line naming the variable."""
    from femice._threads import threads
    from femice.errors import FemiceError

    rng = np.random.default_rng(5)
    x = rng.random((5000, 3))
    one = P.neighbour_graph(x, 0.08, chunk=500, workers=1)
    two = P.neighbour_graph(x, 0.08, chunk=500, workers=2)
    for a, b in zip(one, two):
        assert a.dtype == b.dtype and np.array_equal(a, b)
    for bad in ("0", "-2", "two"):
        monkeypatch.setenv("FEMICE_THREADS", bad)
        with pytest.raises(FemiceError, match="FEMICE_THREADS"):
            threads()
