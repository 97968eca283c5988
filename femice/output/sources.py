"""What the exporters read: a saved result folder, or a :class:`~femice.result.Result` held
in memory.

The readers here (:func:`check_result_folder`, :func:`load_bubbles`, :func:`load_field`,
:func:`ice_surface`) are thin wrappers over :class:`femice.output.folder.ResultFolder`,
shared by :mod:`femice.output.export` and :mod:`femice.render`; nothing is meshed again.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .folder import ResultFolder

if TYPE_CHECKING:  # pragma: no cover - types only
    import pyvista
    from numpy.typing import ArrayLike, NDArray
    from typing_extensions import TypeIs

    from ..result import Result

__all__ = ["check_result_folder", "load_bubbles", "quaternion_to_matrix", "load_field",
           "ice_surface"]


def check_result_folder(folder: str | os.PathLike[str], *needed: str) -> Path:
    """Return ``folder`` as a Path after checking the ``needed`` files (default: all).

    Each file is checked against the folder's manifest (present, same size and
    CRC-32 as written).

    Raises
    ------
    OutputError
        No such folder, not a femice result, or a missing or damaged file (named).
    """
    return ResultFolder(folder).check(*needed)


def _is_result(source: object) -> TypeIs[Result]:
    return hasattr(source, "scene") and hasattr(source, "bubbles") and \
        not isinstance(source, (str, os.PathLike))


def load_bubbles(source: str | os.PathLike[str] | Result,
                 file: str | os.PathLike[str] | None = None) -> dict[str, NDArray[np.float64]]:
    """Bubble arrays of a result folder (or a Result).

    Parameters
    ----------
    source : str, os.PathLike or Result
        A result folder or a Result.
    file : str or os.PathLike, optional
        A bubbles file of the folder's layout to read instead of ``bubbles.vtp``
        (e.g. ``"frames/bubbles_0003.vtp"``; relative to the folder, or absolute inside it).

    Returns
    -------
    dict of str to ndarray
        ``center`` (n, 3), ``axes`` (n, 3) semi-axes along local x, y, z (y long),
        ``rotation`` (n, 3, 3) (columns = local axes in world), ``quaternion`` (n, 4)
        (w, x, y, z), ``volume`` (n,); n may be 0.
    """
    if _is_result(source):
        b = source.bubbles
    else:
        rf = ResultFolder(source)
        if file is not None:
            file = Path(file)
            file = (file.relative_to(rf.path) if file.is_absolute() else file).as_posix()
        b = rf.bubbles(file or "bubbles.vtp")
    q = b.quaternion() if b.n else np.zeros((0, 4))
    return {"center": np.asarray(b.center, float).reshape(-1, 3),
            "axes": np.asarray(b.axes, float).reshape(-1, 3),
            "rotation": np.asarray(b.rotation, float).reshape(-1, 3, 3),
            "quaternion": np.asarray(q, float).reshape(-1, 4),
            "volume": np.asarray(b.volume, float).reshape(-1)}


def quaternion_to_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """(n, 3, 3) rotation matrices of unit quaternions (n, 4) in (w, x, y, z) order."""
    from scipy.spatial.transform import Rotation

    q = np.asarray(q, float).reshape(-1, 4)
    if not len(q):
        return np.zeros((0, 3, 3))
    return Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()  # scipy: scalar last


def load_field(source: str | os.PathLike[str] | Result) -> dict[str, Any]:
    """The dissolved-air field of a result folder (or a Result).

    Parameters
    ----------
    source : str, os.PathLike or Result
        A result folder or a Result.

    Returns
    -------
    dict of str to ndarray or float
        ``density`` (nx, ny, nz) float indexed [i, j, k] = x, y, z, ``origin`` (3,)
        (centre of voxel [0, 0, 0], metres) and ``spacing`` (float, metres).
    """
    f = source.field if _is_result(source) else ResultFolder(source).field()
    return {"density": np.asarray(f.density, float), "origin": np.asarray(f.origin, float),
            "spacing": float(f.spacing)}


def ice_surface(source: str | os.PathLike[str] | Result) -> pyvista.PolyData:
    """The container surface (= the outer surface of the ice) as a triangulated PolyData.

    Taken from the container mesh the result holds (``container.vtu``); never meshed again.
    With ``model.expansion`` and an open top, the top's nodes are raised by the rise and
    the dome of ``summary["expansion"]`` (:func:`femice.expansion.top_displacement`).

    Parameters
    ----------
    source : str, os.PathLike or Result
        A result folder or a Result.

    Raises
    ------
    OutputError
        Not a result folder, or its container file is missing or damaged.
    """
    if _is_result(source):
        c, summary = source.container, source.summary
    else:
        rf = ResultFolder(source)
        c = rf.container()
        summary = rf.summary() if (rf.path / "summary.json").is_file() else {}
    p = c.p
    ex = summary.get("expansion") if isinstance(summary, dict) else None
    if ex and ex.get("open_top"):   # model.expansion: the top rose, with its dome
        from ..expansion import top_displacement
        from ..geometry.files import TAG_CODES

        top = np.unique(c.facets[c.facet_tag == TAG_CODES["top"]])
        p = p.copy()
        p[top, 2] += top_displacement(p[top], ex)
    return _polydata(p, c.facets)


def _polydata(points: ArrayLike, tris: ArrayLike) -> pyvista.PolyData:
    import pyvista as pv

    tris = np.asarray(tris, dtype=np.int64)
    faces = np.hstack([np.full((len(tris), 1), 3, dtype=np.int64), tris]).ravel()
    return pv.PolyData(np.asarray(points, float), faces).clean()
