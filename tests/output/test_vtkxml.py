"""VTK XML files written without VTK (femice.output.vtkxml): VTK reads back every array,
type and shape as given, and as VTK's own writer would have stored them."""

import numpy as np
import pytest
import pyvista as pv

from femice.output.vtkxml import BLOCK, AppendedArrays, ImageData, PolyData


def vtk_bytes(polydata) -> bytes:
    """The file VTK's own XML writer makes of ``polydata`` (appended raw, LZ4): what femice
    wrote before femice.output.vtkxml."""
    import vtk

    w = vtk.vtkXMLPolyDataWriter()
    w.SetInputData(polydata)
    w.WriteToOutputStringOn()
    w.SetDataModeToAppended()
    w.EncodeAppendedDataOff()
    w.SetCompressorTypeToLZ4()
    assert w.Write()
    return bytes(w.GetOutputString())


def _read(data: bytes, suffix: str, tmp_path):
    p = tmp_path / f"f{len(list(tmp_path.iterdir()))}{suffix}"
    p.write_bytes(data)
    return pv.read(p)


def _same(a, b):
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape
    assert np.array_equal(a, b, equal_nan=True)


def _arrays(n, rng):
    return {"phase": rng.integers(0, 2, n).astype(np.int8),
            "ident": rng.integers(-2**40, 2**40, n),
            "final": rng.integers(0, 2, n).astype(np.uint8),
            "t": np.where(rng.random(n) < 0.1, np.nan, rng.random(n)),
            "direction": rng.normal(size=(n, 3)),
            "tensor": rng.normal(size=(n, 9)),
            "f32": rng.random(n).astype(np.float32)}


# sizes around the compression block: none, one value, a block exactly, a block and a bit
@pytest.mark.parametrize("n", [0, 1, BLOCK // 8, BLOCK // 8 + 1, 20_000])
def test_polydata_reads_back_through_vtk_as_given_and_as_vtks_writer_stored_it(n, tmp_path):
    rng = np.random.default_rng(n)
    pts = rng.normal(size=(n, 3))
    pd = PolyData(pts, _arrays(n, rng))
    mine = _read(pd.to_bytes(), ".vtp", tmp_path)
    theirs = _read(vtk_bytes(pd.to_pyvista()), ".vtp", tmp_path)
    for got in (mine, theirs):
        _same(got.points, pts)
        assert sorted(got.point_data.keys()) == sorted(pd.point_data)
        for k, v in pd.point_data.items():
            _same(got.point_data[k], v)
        assert got.n_lines == 0


def test_polylines_and_field_data(tmp_path):
    rng = np.random.default_rng(1)
    off = np.array([0, 3, 3 + 7, 3 + 7 + 2])
    pts = rng.random((3 + off[-1], 3))
    pd = PolyData(pts, {"radius": rng.random(len(pts))},
                  lines=(off, np.arange(off[-1]) + 3),
                  field_data={"n_bubbles": np.array([3], np.int32)})
    got = _read(pd.to_bytes(), ".vtp", tmp_path)
    ref = pd.to_pyvista()
    _same(got.lines, ref.lines)
    assert got.n_lines == 3
    _same(got.field_data["n_bubbles"], np.array([3], np.int32))
    _same(got.point_data["radius"], pd.point_data["radius"])


def test_imagedata_keeps_grid_order_and_geometry(tmp_path):
    rng = np.random.default_rng(2)
    dims = (5, 4, 3)
    dens = rng.random(dims)
    img = ImageData(dims, (-0.0123456789012345, 0.5, 1e-3), 0.0012345678901234567,
                    {"density": dens.ravel(order="F"), "micro_radius": rng.random(60)})
    got = _read(img.to_bytes(), ".vti", tmp_path)
    ref = img.to_pyvista()
    assert got.dimensions == ref.dimensions == dims
    assert got.origin == pytest.approx(ref.origin, abs=0, rel=0)   # repr: exact
    assert got.spacing == pytest.approx(ref.spacing, abs=0, rel=0)
    for k, v in img.point_data.items():
        _same(got.point_data[k], v)
    # x fastest: the value at point (i, j, k) is dens[i, j, k]
    i, j, k = 3, 1, 2
    assert got.point_data["density"][i + dims[0] * (j + dims[1] * k)] == dens[i, j, k]


def test_a_repeated_array_is_compressed_once_and_read_right(tmp_path):
    rng = np.random.default_rng(3)
    pts = rng.random((5000, 3))
    enc = AppendedArrays()
    a = PolyData(pts, {"t": rng.random(5000)}).to_bytes(enc)
    blob = enc._seen[("Points", pts.dtype.str, pts.shape)][1]
    b = PolyData(pts, {"t": rng.random(5000)}).to_bytes(enc)
    assert enc._seen[("Points", pts.dtype.str, pts.shape)][1] is blob   # reused
    for data in (a, b):
        _same(_read(data, ".vtp", tmp_path).points, pts)
    moved = pts + 1.0                                   # a changed array: compressed anew
    _same(_read(PolyData(moved).to_bytes(enc), ".vtp", tmp_path).points, moved)
