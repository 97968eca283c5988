"""femice: opaque ice in containers of any shape.

An implementation of "A Particle-Grid Method for Opaque Ice Formation" (Im, Park,
Kim, Kim, Computer Graphics Forum 32(2), 2013), with the heat equation solved by
P1 finite elements (scikit-fem) on a Gmsh tetrahedral mesh of the container, and
the paper's 50^3 finite-difference grid kept as a reference (``solver.kind = "fd"``).

Scene
    :class:`Scene`, :func:`load_scene`, :func:`default_scene`, :func:`scene_from_dict`
Run
    :func:`run` -> :class:`Result` (``result.save(folder)`` writes a result folder,
    :func:`load_result` reads it back; :class:`ResultFolder` reads its files one by one)
Export
    :mod:`femice.export` (Blender, Houdini, PLY, OBJ, GLB, OpenVDB)
Steps of the method (one module each)
    :mod:`femice.container` (Gmsh), :mod:`femice.particles`, :mod:`femice.heat` (FE and FD),
    :mod:`femice.air` (Alg. 1, Eq. 4), :mod:`femice.bubbles`
    (Table 1, Eq. 5-6), :mod:`femice.airfield` (Sec. 4.4), :mod:`femice.io`
Errors
    :class:`FemiceError` and its subclasses :class:`SceneError`, :class:`ContainerError`,
    :class:`OutputError`
"""

from .errors import ContainerError, FemiceError, OutputError, SceneError
from .scene import Scene, default_scene, load_scene, scene_from_dict
from .simulate import Progress, Result, Snapshot, Summary, run
from .io import ResultFolder, load_result
from . import export  # noqa: E402  (femice.export after `import femice`)
from .sweep import sweep

__version__ = "0.2.1"

__all__ = [
    "Scene",
    "load_scene",
    "default_scene",
    "scene_from_dict",
    "run",
    "sweep",
    "Result",
    "Snapshot",
    "Progress",
    "Summary",
    "load_result",
    "ResultFolder",
    "export",
    "FemiceError",
    "SceneError",
    "ContainerError",
    "OutputError",
    "__version__",
]
