"""femice's datasets (one function per kind of file) and ParaView collections.

Each file's data is built once, as :class:`~femice.output.vtkxml.PolyData`,
:class:`~femice.output.vtkxml.ImageData` (written without VTK) or a ``meshio.Mesh``
(:class:`~femice.output.vtu.VtuWriter`); the same objects give the pyvista datasets of a
Result in memory.  Used by :mod:`femice.output.write` and
:mod:`femice.output.folder`; :func:`femice.output._atomic.atomic_write` puts the bytes on
disk.
"""

from __future__ import annotations

import os
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from ._atomic import atomic_write
from ..bubbles import Bubbles
from ..errors import OutputError
from .vtkxml import ImageData, PolyData

__all__ = ["write_pvd", "read_pvd", "particles_polydata", "bubbles_polydata",
           "particles_data", "bubbles_data", "field_image", "container_mesh",
           "bubble_centres", "bubble_paths",
           "field_imagedata", "container_grid", "mesh_frame", "frame_bubbles"]

_TAG_TET = -1  # container.vtu cell tag of a tetrahedron (walls: 0 bottom, 1 top, 2 side)


def _silence_vtk():
    """Send VTK's messages to a string instead of the terminal; return that window.

    VTK 9 also logs every error to stderr through its logger (loguru, coloured, two
    lines per error) whatever the output window: that is switched off too, so that a
    damaged file ends as femice's one line naming it.
    """
    import vtk

    win = vtk.vtkStringOutputWindow()
    vtk.vtkOutputWindow.SetInstance(win)
    logger = getattr(vtk, "vtkLogger", None)
    if logger is not None:
        logger.SetStderrVerbosity(logger.VERBOSITY_OFF)
    return win


def write_pvd(path, entries: list[tuple[float, str]]) -> bytes:
    """ParaView collection text listing (time [s], relative file) pairs; written if ``path``.

    Times are written with 17 significant digits (they round-trip exactly).
    """
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for t, f in entries:
        lines.append(f'    <DataSet timestep="{float(t)!r}" group="" part="0" file={quoteattr(f)}/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    data = "\n".join(lines).encode()
    if path is not None:
        atomic_write(path, data)
    return data


def read_pvd(path: str | os.PathLike[str]) -> list[tuple[float, Path]]:
    """The (time [s], file) entries of a ParaView collection (``.pvd``), in file order.

    Relative file names are resolved against the folder of ``path``.

    Raises
    ------
    OutputError
        The file is missing, not a collection, or has a non-numeric timestep.
    """
    import xml.etree.ElementTree as ET

    path = Path(path)
    if not path.is_file():
        raise OutputError(f"{path.parent}: not a femice result folder ({path.name} is missing)")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise OutputError(f"{path}: damaged, not a ParaView collection ({e})") from None
    out = []
    for ds in root.iter("DataSet"):
        f = ds.get("file")
        if not f:
            continue
        try:
            t = float(ds.get("timestep", "0") or 0.0)
        except ValueError:
            raise OutputError(f"{path}: damaged, timestep {ds.get('timestep')!r} is not a "
                              "number") from None
        out.append((t, path.parent / f))
    return out


# --------------------------------------------------------------------------- #
# datasets (one function per kind of file)
# --------------------------------------------------------------------------- #
def _polydata(points, arrays: dict):
    """PolyData of points (n, 3) with point arrays; n may be 0 (arrays keep their widths)."""
    return PolyData(points, dict(arrays)).to_pyvista()


def particles_polydata(x, **arrays):
    """:func:`particles_data` as a ``pyvista.PolyData``."""
    return particles_data(x, **arrays).to_pyvista()


def particles_data(x, *, phase, state, air, temperature, freeze_time, direction,
                   particle_volume, front_speed=None) -> PolyData:
    """Particles (n, 3) as points with their attributes (arrays of length n): ``particles.vtp``."""
    arrays = {"phase": np.asarray(phase, dtype=np.int8),
              "state": np.asarray(state, dtype=np.int8),
              "air": np.asarray(air, dtype=np.float64),
              "air_fraction": np.asarray(air, dtype=np.float64) / particle_volume,
              "temperature": np.asarray(temperature, dtype=np.float64),
              "freeze_time": np.asarray(freeze_time, dtype=np.float64),
              "direction": np.asarray(direction, dtype=np.float64)}
    if front_speed is not None:
        arrays["front_speed"] = np.asarray(front_speed, dtype=np.float64)
    return PolyData(x, arrays)


def bubbles_polydata(b: Bubbles):
    """:func:`bubbles_data` as a ``pyvista.PolyData``."""
    return bubbles_data(b).to_pyvista()


def bubbles_data(b: Bubbles) -> PolyData:
    """Bubbles as points and polylines, the same arrays whether there are bubbles or not.

    The first ``n`` points are the bubbles' centres, with ``tensor`` (9 components,
    R diag(axes) R^T: ParaView's Tensor Glyph with a Sphere glyph and Scale Factor 2 draws
    the true ellipsoid), ``axes`` (semi-axes along local x, y, z; y = long) [m],
    ``rotation`` (9, row-major R, columns = local axes), ``quaternion`` (w, x, y, z),
    ``direction``, ``volume`` [m^3], ``freezing_rate``, ``particle``, ``kind`` (0 paper
    ellipsoid, 1 tube, 2 egg), ``ident`` (the same bubble in every frame), ``final`` (1 =
    enclosed by ice).  Where the bubbles have paths of their own (``Bubbles.path_*``, the
    physical model), after them come the points of one polyline (a line cell) per bubble
    (:func:`femice.bubble_geometry.polylines`: a tube's capsule, an ellipsoid's profile
    along its long axis) with the point array ``radius`` [m] (ParaView's Tube
    filter, "Vary Radius: By Absolute Scalar", draws them); the centres' arrays are 0 on
    these points and their ``bubble`` array names the bubble they belong to (-1 on the
    centres).  Field data ``n_bubbles`` = n.
    """
    from ..bubble_geometry import polylines

    n = b.n
    q = b.quaternion() if n else np.zeros((0, 4))
    # the polylines, where the bubbles have paths of their own (the physical model's);
    # a file of ellipsoids alone (the paper's model) keeps one point per bubble
    if n and b.path_offsets is not None:
        off, pts, rad = polylines(b)
    else:
        off, pts, rad = np.zeros(n + 1, np.int64), np.zeros((0, 3)), np.zeros(0)
    k = len(pts)

    def pad(a, width=None):
        a = np.asarray(a)
        z = np.zeros((k,) + a.shape[1:], dtype=a.dtype)
        return np.concatenate([a, z]) if len(a) or k else a

    owner = np.repeat(np.arange(n), np.diff(off)) if n else np.zeros(0, np.int64)
    pd = PolyData(np.concatenate([np.asarray(b.center, float).reshape(n, 3), pts]), {
        "tensor": pad(b.tensor().reshape(n, 9) if n else np.zeros((0, 9))),
        "axes": pad(np.asarray(b.axes, np.float64).reshape(n, 3)),
        "rotation": pad(np.asarray(b.rotation, np.float64).reshape(n, 9)),
        "quaternion": pad(np.asarray(q, np.float64).reshape(n, 4)),
        "direction": pad(np.asarray(b.direction, np.float64).reshape(n, 3)),
        "volume": pad(np.asarray(b.volume, np.float64)),
        "freezing_rate": pad(np.asarray(b.freezing_rate, np.float64)),
        "particle": pad(np.asarray(b.index, np.int64)),
        "kind": pad(np.asarray(b.kind, np.int8)),
        "ident": pad(np.asarray(b.ident, np.int64)),
        "final": pad(np.asarray(b.final, np.uint8)),
        **({} if not k else {
            "radius": np.concatenate([np.zeros(n), rad]),
            "bubble": np.concatenate([np.full(n, -1, np.int64), owner.astype(np.int64)])})})
    if not k:       # ellipsoids alone: one point per bubble, as before polylines
        return pd
    pd.lines = (off.astype(np.int64), np.arange(k, dtype=np.int64) + n)
    pd.field_data = {"n_bubbles": np.array([n], np.int32)}
    return pd


def bubble_centres(pd):
    """The centres part of a ``bubbles.vtp`` dataset (:func:`bubbles_polydata`): a PolyData
    of the ``n_bubbles`` first points with their arrays (files without polylines: all)."""
    import pyvista as pv

    n = int(np.asarray(pd.field_data["n_bubbles"]).ravel()[0]) if "n_bubbles" in pd.field_data \
        else pd.n_points
    if n == pd.n_points and pd.n_lines == 0:
        return pd
    out = pv.PolyData(np.asarray(pd.points, float)[:n].reshape(-1, 3)) if n else pv.PolyData()
    if not n:
        return _polydata(np.zeros((0, 3)), {k: np.asarray(pd.point_data[k])[:0]
                                            for k in pd.point_data.keys()})
    for key in pd.point_data.keys():
        out.point_data[key] = np.asarray(pd.point_data[key])[:n]
    out.field_data["n_bubbles"] = [n]
    return out


def bubble_paths(pd):
    """The polylines of a ``bubbles.vtp`` dataset: (offsets (n + 1,), points (k, 3),
    radius (k,)), or None for a file without them."""
    if "n_bubbles" not in pd.field_data or pd.n_lines == 0:
        return None
    n = int(np.asarray(pd.field_data["n_bubbles"]).ravel()[0])
    lines = np.asarray(pd.lines)
    counts, starts, j = [], [], 0
    while j < len(lines):
        counts.append(int(lines[j]))
        starts.append(int(lines[j + 1]))
        j += 1 + lines[j]
    counts = np.asarray(counts, np.int64)
    if len(counts) != n:
        return None
    off = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    pts = np.asarray(pd.points, float)[n:].reshape(-1, 3)
    return off, pts, np.asarray(pd.point_data["radius"], float)[n:]


def field_imagedata(field):
    """:func:`field_image` as a ``pyvista.ImageData``."""
    return field_image(field).to_pyvista()


def field_image(field) -> ImageData:
    """The dissolved-air field as ImageData (``airfield.vti``); its points are the voxel centres."""
    return ImageData(tuple(int(v) for v in field.shape), tuple(float(v) for v in field.origin),
                     float(field.spacing),
                     {"density": np.asarray(field.density).ravel(order="F"),
                      "micro_radius": np.asarray(field.micro_radius).ravel(order="F")})


def container_mesh(c, point_data: dict | None = None):
    """The container as a ``meshio.Mesh``: tetrahedra and tagged wall triangles (cell data
    ``tag``: -1 tetrahedra, 0 bottom, 1 top, 2 side): ``container.vtu``."""
    import meshio

    tag = np.concatenate([np.full(c.n_elements, _TAG_TET, np.int8),
                          np.asarray(c.facet_tag, np.int8)])
    return meshio.Mesh(np.asarray(c.p, np.float64),
                       [("tetra", np.asarray(c.t)), ("triangle", np.asarray(c.facets))],
                       point_data=point_data or {},
                       cell_data={"tag": [tag[:c.n_elements], tag[c.n_elements:]]})


def container_grid(c):
    """:func:`container_mesh` as one ``pyvista.UnstructuredGrid``: tetrahedra and tagged
    wall triangles."""
    import pyvista as pv

    return pv.from_meshio(container_mesh(c))


def mesh_frame(result, snapshot, *, writer=None) -> bytes:
    """The one writer of heat-mesh frames: the solver's own mesh (FE P1 ``tetra``, P2
    ``tetra10``, FD ``hexahedron``; :meth:`~femice.heat.base.HeatSolver.frame_mesh`) with
    one snapshot's ``temperature``, ``W`` and ``alpha``, as the bytes of a VTU file in
    meshio's zlib layout (:class:`femice.output.vtu.VtuWriter`), which meshio,
    ``skfem.Mesh.load`` and ParaView read.  Give all frames of a run one ``writer``: the
    arrays they share are compressed once.

    A result loaded from a folder has no solver: its P1 frames are rebuilt on the container.
    """
    import meshio

    from .vtu import VtuWriter

    solver = result.solver
    if solver is not None:
        mesh = solver.frame_mesh(snapshot.temperature_nodes, snapshot.W, snapshot.alpha)
    else:
        c = result.container
        if np.shape(snapshot.temperature_nodes) != (c.n_nodes,):
            raise OutputError("this result was loaded from a folder and its heat frames are not "
                              "on the container's nodes (P2 or FD): save it with output.snapshots "
                              "= 0, or save the run's own result")
        mesh = meshio.Mesh(np.asarray(c.p, np.float64), [("tetra", np.asarray(c.t))],
                           point_data={"temperature": np.asarray(snapshot.temperature_nodes,
                                                                 np.float64)},
                           cell_data={"W": [np.asarray(snapshot.W, np.float64)],
                                      "alpha": [np.asarray(snapshot.alpha, np.float64)]})
    return (writer or VtuWriter()).to_bytes(mesh)


def frame_bubbles(result, snapshot):
    """States and bubbles of one frame, as the run evaluated them when it took the frame."""
    return snapshot.state, snapshot.bubbles

# --------------------------------------------------------------------------- #
# a Result in memory, for pyvista and meshio users (Result.to_pyvista / to_meshio / plot)
# --------------------------------------------------------------------------- #
def result_multiblock(result):
    """``pyvista.MultiBlock`` of a Result: container, particles, bubbles, field."""
    import pyvista as pv

    p = result.particles
    blocks = pv.MultiBlock()
    blocks["container"] = container_grid(result.container)
    blocks["particles"] = particles_polydata(
        p.x, phase=p.phase, state=result.state, air=p.air, temperature=p.temperature,
        freeze_time=p.freeze_time, direction=p.direction, particle_volume=p.volume,
        front_speed=p.front_speed)
    blocks["bubbles"] = bubbles_polydata(result.bubbles)
    blocks["field"] = field_imagedata(result.field)
    return blocks


def result_meshio(result):
    """``meshio.Mesh`` of a Result's container (see :meth:`femice.result.Result.to_meshio`)."""
    c = result.container
    point_data = {}
    if result.snapshots and np.shape(result.snapshots[-1].temperature_nodes) == (c.n_nodes,):
        point_data["temperature"] = np.asarray(result.snapshots[-1].temperature_nodes, float)
    return container_mesh(c, point_data)


def plot_result(result, **show):
    """The container, the particles by state and the bubbles in a pyvista window."""
    import pyvista as pv

    from ..bubbles import BUBBLE, CLEAR, CLOUDY

    blocks = result_multiblock(result)
    pl = pv.Plotter(off_screen=bool(show.pop("off_screen", False)))
    walls = blocks["container"].extract_cells(np.flatnonzero(
        np.asarray(blocks["container"].cell_data["tag"]) >= 0))
    pl.add_mesh(walls, color="lightblue", opacity=0.15)
    particles = blocks["particles"]
    colours = {CLEAR: "white", CLOUDY: "grey", BUBBLE: "tomato"}
    state = np.asarray(result.state)
    for code, colour in colours.items():
        keep = np.flatnonzero(state == code)
        if len(keep) and code != CLEAR:
            pl.add_points(particles.extract_points(keep, adjacent_cells=False), color=colour,
                          point_size=3, render_points_as_spheres=True)
    if result.bubbles.n:
        import vtk

        sphere = vtk.vtkSphereSource()
        sphere.SetRadius(0.5)
        g = vtk.vtkTensorGlyph()
        bub = blocks["bubbles"]
        bub.GetPointData().SetActiveTensors("tensor")
        g.SetInputData(bub)
        g.SetSourceConnection(sphere.GetOutputPort())
        g.ExtractEigenvaluesOn()
        g.ColorGlyphsOff()
        g.SetScaleFactor(2.0)
        g.Update()
        pl.add_mesh(pv.wrap(g.GetOutput()), color="white")
    return pl.show(**show)
