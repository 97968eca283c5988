"""The files of a result folder, written in order into a new, empty folder (the layout:
:mod:`femice.output.folder`): the time series' frames, the final state, the ParaView
collections, the field, the container, the scene, the summary, and ``manifest.json``
last, listing every file with its size and CRC-32.

Each file goes through :func:`~femice.output._atomic.atomic_write` (looked up here when
written); :func:`femice.output.save.save_result` renames the folder into place.
"""

from __future__ import annotations

import json
import zlib
from pathlib import Path

import numpy as np

from ._atomic import atomic_write, os_error_text
from ._written import MANIFEST
from .folder import _LAYOUT, FORMAT
from .vtk import (bubbles_data, container_mesh, field_image, frame_bubbles, mesh_frame,
                  particles_data, write_pvd)
from ..errors import OutputError

__all__ = ["write_layout", "container_copy_name", "paraview_script", "json_default"]


def json_default(o):
    """``json.dumps``'s ``default`` for numpy values: integers, floats and arrays as Python's
    (what ``summary.json`` and ``validation/results/bench.json`` hold)."""
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))


def _scene_toml(scene, container_copy=None) -> bytes:
    """The resolved scene as TOML; a file container refers to its copy in the folder."""
    from ..scene import to_toml  # the scene package's TOML writer

    d = scene.to_dict()
    if container_copy:
        d["container"]["file"] = container_copy
    return to_toml(d).encode()


def _json(obj) -> bytes:
    return (json.dumps(obj, indent=2, default=json_default) + "\n").encode()


def container_copy_name(src: Path) -> str:
    """Name of the byte copy of a container file in a result folder.

    ``container.<ext>``, or ``container_source.<ext>`` where that would be one of the
    folder's own files (a ``.vtu`` volume mesh: ``container.vtu`` is femice's tagged mesh).
    """
    name = "container" + Path(src).suffix.lower()
    return "container_source" + Path(src).suffix.lower() if name in _LAYOUT else name


def paraview_script(folder: Path) -> bytes:
    """``open_in_paraview.py`` for a result folder that will live at ``folder``.

    The script finds its folder from ``__file__``; ``paraview --script=...`` runs it without
    one, so the script also reads the path from the command line, and as a last resort
    uses the absolute path written into it here.
    """
    from importlib.resources import files as _pkg_files

    text = (_pkg_files("femice.output") / "paraview.py").read_text(encoding="utf-8")
    marker = "SAVED_IN = None"
    assert marker in text, "femice/output/paraview.py lost its SAVED_IN line"
    return text.replace(marker, f"SAVED_IN = {str(Path(folder).resolve())!r}", 1).encode()


class _Files:
    """The files written into the new folder ``out``, with the size and CRC-32 of each in
    the order written (the manifest's ``files``)."""

    def __init__(self, out: Path):
        from .vtkxml import AppendedArrays

        self.out = out
        self.files: dict[str, dict] = {}
        #: the VTK XML arrays of every .vtp/.vti file (LZ4, appended); an array that
        #: repeats (the particles' positions in every frame) is compressed once
        self.enc = AppendedArrays()

    def put(self, name: str, data) -> None:
        """Write ``data`` (bytes, or a :mod:`femice.output.vtkxml` dataset) to ``out/name``."""
        data = data if isinstance(data, bytes) else data.to_bytes(self.enc)
        atomic_write(self.out / name, data)
        self.files[name] = {"bytes": len(data), "crc32": zlib.crc32(data)}


def write_layout(result, out: Path, *, final: Path) -> None:
    """Write every file of the layout into the (new, empty) folder ``out``, which is to be
    renamed to ``final`` (the ParaView script records where it will live)."""
    w = _Files(out)
    p, scene = result.particles, result.scene
    meta = {"particle_spacing_m": float(p.spacing), "particle_volume_m3": float(p.volume)}
    snaps = list(result.snapshots)
    series, frame_of = _write_frames(w, result, snaps)
    if snaps:
        meta["temperature_nodes_shape"] = list(np.shape(snaps[0].temperature_nodes))
    meta["snapshots"] = [{"time": float(s.time), "frozen_fraction": float(s.frozen_fraction),
                          "frame": k} for s, k in zip(snaps, frame_of)]
    solver = result.solver
    if solver is not None and hasattr(solver, "grid_shape"):
        meta["grid_shape"] = [int(v) for v in solver.grid_shape]
    _write_final_state(w, result, series, snaps)
    meta["field"] = _write_field(w, result.field)
    meta["container"] = _write_container(w, result.container)
    copy = _copy_container_file(w, scene) if scene.container.shape == "file" else None
    w.put("open_in_paraview.py", paraview_script(final))
    w.put("scene.toml", _scene_toml(scene, copy))
    w.put("summary.json", _json(result.summary))
    from .. import __version__

    atomic_write(out / MANIFEST, _json({"femice": __version__, "format": FORMAT,
                                        "files": w.files, "series": series, "meta": meta}))


def _write_frames(w: _Files, result, snaps) -> tuple[dict, list]:
    """The frames of the time series: one frame per distinct time (several frozen-fraction
    levels can pass in one step; those snapshots are the same state).  Returns the series
    {kind: [(time, file)]} and the frame of each snapshot."""
    from .vtu import VtuWriter

    series = {"mesh": [], "particles": [], "bubbles": []}
    frame_of = []
    vtu = VtuWriter()   # the frames' shared arrays compressed once
    for snap in snaps:
        if series["particles"] and snap.time == series["particles"][-1][0]:
            frame_of.append(len(series["particles"]) - 1)
            continue
        k = len(series["particles"])
        frame_of.append(k)
        w.put(f"frames/mesh_{k:04d}.vtu", mesh_frame(result, snap, writer=vtu))
        series["mesh"].append((snap.time, f"frames/mesh_{k:04d}.vtu"))
        state, b = frame_bubbles(result, snap)
        w.put(f"frames/particles_{k:04d}.vtp", _frame_particles(result.particles, snap, state))
        series["particles"].append((snap.time, f"frames/particles_{k:04d}.vtp"))
        w.put(f"frames/bubbles_{k:04d}.vtp", bubbles_data(b))
        series["bubbles"].append((snap.time, f"frames/bubbles_{k:04d}.vtp"))
    return series, frame_of


def _frame_particles(p, snap, state):
    """The particles of one frame: the snapshot's phase, air and temperature; freeze time,
    direction and front speed where frozen."""
    ice = snap.phase.astype(bool)
    return particles_data(
        p.x, phase=snap.phase, state=state, air=snap.air, temperature=snap.temperature,
        freeze_time=np.where(ice, p.freeze_time, np.nan),
        direction=np.where(ice[:, None], p.direction, 0.0), particle_volume=p.volume,
        front_speed=np.where(ice, p.front_speed, 0.0))


def _write_final_state(w: _Files, result, series: dict, snaps) -> None:
    """The final state, always written, also without snapshots (then it is the one frame
    of the particles and bubbles series), and the ParaView collections of the series."""
    p = result.particles
    t_end = float(result.summary["simulated_time_s"])
    w.put("particles.vtp", particles_data(
        p.x, phase=p.phase, state=result.state, air=p.air, temperature=p.temperature,
        freeze_time=p.freeze_time, direction=p.direction, particle_volume=p.volume,
        front_speed=p.front_speed))
    w.put("bubbles.vtp", bubbles_data(result.bubbles))
    if not snaps:
        series["particles"] = [(t_end, "particles.vtp")]
        series["bubbles"] = [(t_end, "bubbles.vtp")]
    for name, entries in series.items():
        if entries:
            w.put(f"{name}.pvd", write_pvd(None, [(t, Path(f).as_posix()) for t, f in entries]))


def _write_field(w: _Files, f) -> dict:
    """``airfield.vti``; returns the manifest's ``meta.field``."""
    w.put("airfield.vti", field_image(f))
    return {"shape": [int(v) for v in f.shape], "origin": [float(v) for v in f.origin],
            "spacing": float(f.spacing), "radius": float(f.radius)}


def _write_container(w: _Files, c) -> dict:
    """``container.vtu`` (meshio's layout: meshio and scikit-fem read it too); returns the
    manifest's ``meta.container``."""
    from .vtu import VtuWriter

    w.put("container.vtu", VtuWriter().to_bytes(container_mesh(c)))
    return {"volume_m3": float(c.volume), "t_dtype": str(c.t.dtype),
            "facets_dtype": str(c.facets.dtype),
            "facet_tag_dtype": str(np.asarray(c.facet_tag).dtype)}


def _copy_container_file(w: _Files, scene) -> str:
    """The byte copy of a file container's surface file; returns its name in the folder."""
    src = scene.container_file()
    name = container_copy_name(src)
    try:
        w.put(name, src.read_bytes())
    except OSError as e:
        if isinstance(e, OutputError):
            raise
        raise OutputError(f"{src}: cannot copy the container file into the result "
                          f"({os_error_text(e)})") from None
    return name
