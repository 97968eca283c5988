"""VTU files of the heat mesh, in meshio's own layout, with the frames' shared arrays
compressed once.

A run's heat-mesh frames (``frames/mesh_*.vtu``) are one mesh with different
``temperature``, ``W`` and ``alpha``: the points, connectivity, offsets and cell types,
most of each file's bytes, are the same in every frame.  meshio compresses all of them
again for each frame (on the paper's 295k cube, 5.1 of its 11.6 s of saving went to zlib
for 11 frames).  :class:`VtuWriter` writes the XML meshio writes (``meshio.write(...,
file_format="vtu", compression="zlib")``: inline base64, zlib blocks of 32 KiB, a UInt32
header, the same element and attribute order; ``tests/output/test_vtu.py`` compares the
bytes), compresses an array's blocks over threads (``zlib`` releases the GIL;
:func:`femice._threads.threads`), and keeps the compressed bytes of an array it has seen,
so that a frame recompresses only its own data.  The only difference from meshio's file is
the comment that names the writer.
"""

from __future__ import annotations

import numpy as np

from .vtkxml import BYTE_ORDER, ArrayEncoder

__all__ = ["VtuWriter"]

#: VTK cell type numbers of the cells femice writes
_VTK_CELL = {"tetra": 10, "tetra10": 24, "hexahedron": 12, "triangle": 5}


class VtuWriter(ArrayEncoder):
    """Writes meshio meshes as VTU bytes (module notes); one writer per set of frames.

    Parameters
    ----------
    workers : int, optional
        Threads that compress an array's blocks (default :func:`femice._threads.threads`).
    """

    def __init__(self, workers: int | None = None):
        super().__init__(workers, level=-1)   # zlib's default level, as meshio writes

    def to_bytes(self, mesh) -> bytes:
        """``mesh`` (a :class:`meshio.Mesh` of one or more blocks of the cells above) as the
        bytes of a VTU file."""
        import meshio

        points = np.asarray(mesh.points)
        if points.shape[1] == 2:
            points = np.column_stack([points, np.zeros(len(points))])
        conn = np.concatenate([np.asarray(c.data).ravel() for c in mesh.cells])
        offsets = [c.data.shape[1] * np.arange(1, c.data.shape[0] + 1, dtype=conn.dtype)
                   for c in mesh.cells]
        for k in range(1, len(offsets)):
            offsets[k] += offsets[k - 1][-1]
        types = np.concatenate([np.full(len(c.data), _VTK_CELL[c.type]) for c in mesh.cells])
        n_cells = sum(len(c.data) for c in mesh.cells)
        out = ['<?xml version="1.0"?>\n',
               f'<VTKFile type="UnstructuredGrid" version="0.1" byte_order="{BYTE_ORDER}" '
               'compressor="vtkZLibDataCompressor">\n',
               f"<!--This file was created by femice (meshio v{meshio.__version__}'s "
               "layout)-->\n",
               "<UnstructuredGrid>\n",
               f'<Piece NumberOfPoints="{len(points)}" NumberOfCells="{n_cells}">\n',
               "<Points>\n", self.array("Points", points), "</Points>\n",
               "<Cells>\n", self.array("connectivity", conn),
               self.array("offsets", np.concatenate(offsets)),
               self.array("types", types), "</Cells>\n"]
        if mesh.point_data:
            out.append("<PointData>\n")
            out += [self.array(k, v) for k, v in mesh.point_data.items()]
            out.append("</PointData>\n")
        if mesh.cell_data:
            out.append("<CellData>\n")
            out += [self.array(k, np.concatenate(v)) for k, v in mesh.cell_data.items()]
            out.append("</CellData>\n")
        out += ["</Piece>\n", "</UnstructuredGrid>\n", "</VTKFile>\n"]
        return "".join(out).encode()
