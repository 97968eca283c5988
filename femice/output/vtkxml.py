"""VTK XML files from numpy arrays, without VTK: PolyData (``.vtp``) and ImageData (``.vti``).

The result folder's particles, bubbles and cloud field used to pass through VTK's own
writers, which made every ``femice run`` import VTK (and pyvista) to save: about 1.4 s of
a fresh process.  :class:`PolyData` and :class:`ImageData` hold what such a file holds
(points, point arrays, polylines, field data; or the grid and its point arrays) and write
it as VTK's XML writer did: appended raw data, a UInt64 header and LZ4 blocks of 32 KiB per
array (:class:`AppendedArrays`; an array that repeats from the previous file, such as the
particles' positions in every frame, compressed once).  VTK, pyvista and ParaView read them (``tests/output/test_vtkxml.py`` reads them
back through VTK, array by array, against the arrays VTK's own writer stored).  The same
objects give the pyvista datasets of a Result in memory (:meth:`PolyData.to_pyvista`),
so the two never disagree.  :class:`ArrayEncoder` writes the inline, zlib-compressed
arrays of meshio's layout (:class:`femice.output.vtu.VtuWriter`).
"""

from __future__ import annotations

import base64
import sys
import zlib
from dataclasses import dataclass, field

import numpy as np

__all__ = ["BLOCK", "VTK_TYPE", "ArrayEncoder", "AppendedArrays", "PolyData", "ImageData"]

#: block size of zlib-compressed VTK XML arrays [bytes] (meshio's)
BLOCK = 32768

#: VTK XML type names (meshio's ``numpy_to_vtu_type``)
VTK_TYPE = {np.dtype(k): v for k, v in (
    ("int8", "Int8"), ("int16", "Int16"), ("int32", "Int32"), ("int64", "Int64"),
    ("uint8", "UInt8"), ("uint16", "UInt16"), ("uint32", "UInt32"), ("uint64", "UInt64"),
    ("float32", "Float32"), ("float64", "Float64"))}

BYTE_ORDER = "LittleEndian" if sys.byteorder == "little" else "BigEndian"


class _Arrays:
    """What both array writers share: a ``<DataArray>``'s attributes, the blocks of its
    bytes, and the last array seen under each name (a frame's repeated arrays are
    compressed once)."""

    def __init__(self):
        self._seen: dict[tuple, tuple[bytes, object]] = {}

    @staticmethod
    def _attributes(name: str, data, tuples: bool) -> tuple[np.ndarray, str]:
        data = np.asarray(data)
        data = data.astype(data.dtype.newbyteorder("="), copy=False)
        comps = f' NumberOfComponents="{data.shape[1]}"' if data.ndim == 2 else ""
        count = f' NumberOfTuples="{len(data)}"' if tuples else ""
        return data, f'type="{VTK_TYPE[data.dtype]}" Name="{name}"{comps}{count}'

    def _packed(self, name: str, data: np.ndarray, pack, *, keep: bool = True):
        """``pack(raw, blocks)`` of the array's bytes in blocks of :data:`BLOCK`, or what it
        gave the last time it saw the same name, type, shape and bytes (``keep``: remember
        this one for the next time)."""
        raw = np.ascontiguousarray(data).tobytes()
        key = (name, data.dtype.str, data.shape)
        hit = self._seen.get(key)
        if hit is not None and hit[0] == raw:
            return hit[1]
        value = pack(raw, [raw[k:k + BLOCK] for k in range(0, len(raw), BLOCK)])
        if keep:
            self._seen[key] = (raw, value)
        return value


class ArrayEncoder(_Arrays):
    """``<DataArray>`` elements: UInt32 header and zlib blocks, base64, inline.

    Parameters
    ----------
    workers : int, optional
        Threads that compress an array's blocks (default :func:`femice._threads.threads`).
    level : int
        zlib level (-1: zlib's default, 6, as meshio writes; 1: the fastest).
    """

    def __init__(self, workers: int | None = None, level: int = -1):
        from .._threads import threads

        super().__init__()
        self.workers = threads() if workers is None else max(1, int(workers))
        self.level = int(level)

    def array(self, name: str, data: np.ndarray, *, tuples: bool = False) -> str:
        """One ``<DataArray>`` (2-D data: its columns are the components)."""
        data, attributes = self._attributes(name, data, tuples)
        return (f'<DataArray {attributes} format="binary">\n'
                + self._packed(name, data, self._zlib) + "\n</DataArray>\n")

    def _zlib(self, raw: bytes, blocks: list[bytes]) -> str:
        """Header and blocks, base64, as meshio's ``text_writer_compressed`` writes them."""
        from .._threads import in_order

        level = self.level

        def pack(b):
            return zlib.compress(b, level)

        packed = list(in_order(pack, blocks, self.workers if len(blocks) > 8 else 1))
        last = len(raw) - (len(blocks) - 1) * BLOCK
        header = np.array([len(blocks), BLOCK, last] + [len(b) for b in packed], dtype=np.uint32)
        return (base64.b64encode(header.tobytes()).decode()
                + base64.b64encode(b"".join(packed)).decode())


class AppendedArrays(_Arrays):
    """``<DataArray format="appended">`` elements and their raw data, LZ4 blocks (VTK's
    ``vtkLZ4DataCompressor``: a raw LZ4 block each, sizes in a UInt64 header).

    One object serves all the files of a folder: :meth:`start` begins a file.  The arrays
    named in ``repeated`` (default the points, the same in every frame) are remembered:
    one with the same name, type, shape and bytes as the last one seen under that name is
    not compressed again; the others are not kept (a frame's data changes, and keeping it
    would hold a copy of every array until the folder is written).  LZ4 runs at about
    1 GB/s here, so the blocks are compressed in order on one thread (a thread per block
    cost more than the compression).
    """

    def __init__(self, repeated: tuple[str, ...] = ("Points",)):
        super().__init__()
        self.repeated = frozenset(repeated)
        self.start()

    def start(self) -> None:
        """Begin a file: no appended data yet."""
        self.parts: list[bytes] = []
        self.offset = 0

    def array(self, name: str, data: np.ndarray, *, tuples: bool = False) -> str:
        """One ``<DataArray>`` element; its data goes to the file's appended section."""
        data, attributes = self._attributes(name, data, tuples)
        blob = self._packed(name, data, _lz4, keep=name in self.repeated)
        head = f'<DataArray {attributes} format="appended" offset="{self.offset}"/>\n'
        self.parts.append(blob)
        self.offset += len(blob)
        return head

    def appended(self) -> bytes:
        """The file's ``<AppendedData>`` section."""
        return b'<AppendedData encoding="raw">\n_' + b"".join(self.parts) + b"\n</AppendedData>\n"


def _lz4(raw: bytes, blocks: list[bytes]) -> bytes:
    """UInt64 header and raw LZ4 blocks (one thread: ~1 GB/s, less than a thread per block)."""
    import lz4.block

    packed = [lz4.block.compress(b, mode="default", store_size=False) for b in blocks]
    last = len(raw) - (len(blocks) - 1) * BLOCK if blocks else 0
    header = np.array([len(blocks), BLOCK, last] + [len(b) for b in packed], dtype=np.uint64)
    return header.tobytes() + b"".join(packed)


def _head(kind: str) -> list[str]:
    return ['<?xml version="1.0"?>\n',
            f'<VTKFile type="{kind}" version="1.0" byte_order="{BYTE_ORDER}" '
            'header_type="UInt64" compressor="vtkLZ4DataCompressor">\n',
            "<!--This file was created by femice-->\n"]


def _file(parts: list[str], enc: AppendedArrays) -> bytes:
    return "".join(parts).encode() + enc.appended() + b"</VTKFile>\n"


@dataclass
class PolyData:
    """Points with point arrays, optional polylines and field data (a ``.vtp`` file).

    Attributes
    ----------
    points : (n, 3) float
        [m].
    point_data : dict of str to (n,) or (n, k) array
    lines : (offsets (m + 1,), connectivity (offsets[-1],)) of int, optional
        Polyline ``i`` runs through points ``connectivity[offsets[i]:offsets[i + 1]]``.
    field_data : dict of str to (t,) array
    """

    points: np.ndarray
    point_data: dict = field(default_factory=dict)
    lines: tuple | None = None
    field_data: dict = field(default_factory=dict)

    def to_bytes(self, enc: AppendedArrays | None = None) -> bytes:
        """The ``.vtp`` file."""
        enc = enc or AppendedArrays()
        enc.start()
        pts = np.asarray(self.points, np.float64).reshape(-1, 3)
        n_lines = 0 if self.lines is None else len(self.lines[0]) - 1
        out = _head("PolyData") + ["<PolyData>\n"]
        if self.field_data:
            out.append("<FieldData>\n")
            out += [enc.array(k, np.asarray(v), tuples=True) for k, v in self.field_data.items()]
            out.append("</FieldData>\n")
        out.append(f'<Piece NumberOfPoints="{len(pts)}" NumberOfVerts="0" '
                   f'NumberOfLines="{n_lines}" NumberOfStrips="0" NumberOfPolys="0">\n')
        if self.point_data:
            out.append("<PointData>\n")
            out += [enc.array(k, _columns(v)) for k, v in self.point_data.items()]
            out.append("</PointData>\n")
        out += ["<Points>\n", enc.array("Points", pts), "</Points>\n"]
        if n_lines:
            off, conn = self.lines
            out += ["<Lines>\n", enc.array("connectivity", np.asarray(conn, np.int64)),
                    enc.array("offsets", np.asarray(off, np.int64)[1:]), "</Lines>\n"]
        out += ["</Piece>\n", "</PolyData>\n"]
        return _file(out, enc)

    def to_pyvista(self):
        """The same data as a ``pyvista.PolyData`` (points without vertex cells)."""
        import pyvista as pv
        import vtk
        from vtk.util.numpy_support import get_vtk_array_type, numpy_to_vtk

        pts = np.asarray(self.points, np.float64).reshape(-1, 3)
        pd = vtk.vtkPolyData()
        vp = vtk.vtkPoints()
        vp.SetDataTypeToDouble()
        if len(pts):
            vp.SetData(numpy_to_vtk(pts, deep=True))
        pd.SetPoints(vp)
        for name, a in self.point_data.items():
            a = _columns(a)
            if len(a):
                arr = numpy_to_vtk(np.ascontiguousarray(a), deep=True)
            else:  # numpy_to_vtk refuses empty arrays: one of the right type and width
                arr = vtk.vtkDataArray.CreateDataArray(get_vtk_array_type(a.dtype))
                arr.SetNumberOfComponents(a.shape[1] if a.ndim == 2 else 1)
            arr.SetName(name)
            pd.GetPointData().AddArray(arr)
        out = pv.wrap(pd)
        if self.lines is not None and len(self.lines[0]) > 1:
            off, conn = (np.asarray(v, np.int64) for v in self.lines)
            out.lines = np.insert(conn, off[:-1], np.diff(off))
        for name, a in self.field_data.items():
            out.field_data[name] = np.asarray(a)
        return out


@dataclass
class ImageData:
    """A regular grid with point arrays (a ``.vti`` file).

    Attributes
    ----------
    dimensions : (3,) int
        Points per axis.
    origin : (3,) float
        [m].
    spacing : float
        [m], the same on every axis.
    point_data : dict of str to (prod(dimensions),) array, x fastest (VTK's order)
    """

    dimensions: tuple
    origin: tuple
    spacing: float
    point_data: dict = field(default_factory=dict)

    def to_bytes(self, enc: AppendedArrays | None = None) -> bytes:
        """The ``.vti`` file."""
        enc = enc or AppendedArrays()
        enc.start()
        ext = " ".join(f"0 {int(d) - 1}" for d in self.dimensions)
        org = " ".join(repr(float(v)) for v in self.origin)
        sp = " ".join([repr(float(self.spacing))] * 3)
        out = _head("ImageData") + [
            f'<ImageData WholeExtent="{ext}" Origin="{org}" Spacing="{sp}" '
            'Direction="1 0 0 0 1 0 0 0 1">\n', f'<Piece Extent="{ext}">\n', "<PointData>\n"]
        out += [enc.array(k, _columns(v)) for k, v in self.point_data.items()]
        out += ["</PointData>\n", "<CellData>\n", "</CellData>\n", "</Piece>\n",
                "</ImageData>\n"]
        return _file(out, enc)

    def to_pyvista(self):
        """The same data as a ``pyvista.ImageData``."""
        import pyvista as pv

        g = pv.ImageData(dimensions=tuple(int(d) for d in self.dimensions),
                         spacing=(float(self.spacing),) * 3,
                         origin=tuple(float(v) for v in self.origin))
        for name, a in self.point_data.items():
            g.point_data[name] = np.asarray(a)
        return g


def _columns(a) -> np.ndarray:
    """An array of tuples: (n,) stays, (n, ...) becomes (n, k)."""
    a = np.asarray(a)
    return a.reshape(len(a), -1) if a.ndim > 2 else a
