"""Validation of a scene's keys: each value's type and range, and the rules across keys.

:func:`build` walks a nested dict (as read from TOML) against the dataclasses of
:mod:`femice.scene.spec`: an unknown key, a wrong type or a value its field's ``check``
refuses raises a :class:`~femice.errors.SceneError` that names the key and states the
accepted range, read from the check's own source (:func:`_range_text`).  The rules that
involve more than one key (:func:`check_consistency`, :func:`check_container_size`) run
on the built scene.  :func:`dotted_to_nested` and :func:`deep_update` merge dotted keys
and tables of keys into a scene's dict (``femice run --set``, ``Scene.replaced``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ..errors import ContainerError, SceneError
from .spec import BOUNDARY_TAGS, MIN_ELEMENTS_ACROSS, PLAUSIBLE_SIZE, ContainerSpec

__all__ = ["build", "check_consistency", "check_container_size", "dotted_to_nested",
           "deep_update"]


def _is_numpy_bool(value) -> bool:
    """numpy's bool scalar (``numpy.bool`` / ``numpy.bool_``), without importing numpy."""
    return type(value).__module__ == "numpy" and type(value).__name__ in ("bool", "bool_")


def _coerce(f: dataclasses.Field, value: Any, key: str):
    """Check the type of one value against the field's default and convert it."""
    default = f.default if f.default is not dataclasses.MISSING else None
    if isinstance(default, bool):
        if not isinstance(value, bool) and not _is_numpy_bool(value):
            raise SceneError(f"{key}: expected true or false, got {value!r}")
        return bool(value)
    if isinstance(default, int):
        # numbers.Integral: Python and numpy integers alike (np.int64 from an array)
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise SceneError(f"{key}: expected an integer, got {value!r}")
        return int(value)
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise SceneError(f"{key}: expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise SceneError(f"{key}: expected a finite number, got {value!r}")
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise SceneError(f"{key}: expected a string, got {value!r}")
        return value
    if isinstance(default, tuple):
        if not isinstance(value, (list, tuple)) or not all(
                isinstance(x, numbers.Real) and not isinstance(x, bool) for x in value):
            raise SceneError(f"{key}: expected a list of numbers, got {value!r}")
        value = tuple(float(x) for x in value)
        if not all(math.isfinite(x) for x in value):
            raise SceneError(f"{key}: expected finite numbers, got {list(value)!r}")
        return value
    return value


#: the range of the named checks, as the out-of-range message states it
_NAMED_RANGES = {"_positive": "{key} > 0", "_nonneg": "{key} >= 0"}


def _range_text(check, key: str) -> str:
    """The accepted range of a key, read from its check (``-100 <= freezer.temperature < 0``).

    A named check has its text in :data:`_NAMED_RANGES`; a lambda's body is read from the
    source of the module that defines it (:func:`_check_sources`: the dataclasses of
    :mod:`femice.scene.spec`) with ``v`` named as the key.  Falls back to "a valid value"
    where the source cannot be read.
    """
    name = getattr(check, "__name__", "")
    if name in _NAMED_RANGES:
        return _NAMED_RANGES[name].format(key=key)
    code = getattr(check, "__code__", None)
    body = _check_sources(getattr(code, "co_filename", "")).get(
        getattr(code, "co_firstlineno", -1))
    if body is None:
        return "a valid value"
    import ast

    node = ast.parse(body, mode="eval").body
    if isinstance(node, ast.Compare) and isinstance(node.ops[0], ast.In) \
            and isinstance(node.comparators[0], (ast.Tuple, ast.List)):
        return "one of " + ", ".join(ast.unparse(e) for e in node.comparators[0].elts)

    class _Name(ast.NodeTransformer):
        def visit_Name(self, n):
            return ast.Name(id=key, ctx=n.ctx) if n.id == "v" else n

    return ast.unparse(_Name().visit(node))


@functools.lru_cache(maxsize=None)
def _check_sources(filename: str) -> dict:
    """Line number -> source of the body of each one-argument lambda in the module
    ``filename`` (a check's ``__code__.co_filename``); empty where it cannot be read."""
    import ast

    sources: dict = {}
    try:
        tree = ast.parse(Path(filename).read_text(encoding="utf-8"))
    except (OSError, SyntaxError, UnicodeDecodeError, ValueError):
        return sources
    for n in ast.walk(tree):
        if isinstance(n, ast.Lambda) and [a.arg for a in n.args.args] == ["v"]:
            sources.setdefault(n.lineno, ast.unparse(n.body))
    return sources


def build(cls, data: Any, where: str):
    """A ``cls`` (a dataclass of :mod:`femice.scene.spec`, or the Scene) from a nested dict,
    every value type-checked, converted and range-checked; ``where`` is the dotted key of
    ``data`` (``""`` for the whole scene).

    Raises
    ------
    SceneError
        ``data`` is not a table, or holds an unknown key, a wrong type or an out-of-range
        value; the message names the key.
    """
    if not isinstance(data, dict):
        raise SceneError(f"{where}: expected a table, got {data!r}")
    fields = {f.name: f for f in dataclasses.fields(cls) if not f.metadata.get("internal")}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise SceneError(f"{where}.{unknown[0]}: unknown key (known keys: {', '.join(fields)})"
                         if where else f"{unknown[0]}: unknown section (known: {', '.join(fields)})")
    kwargs = {}
    for name, value in data.items():
        f = fields[name]
        key = f"{where}.{name}" if where else name
        sub = f.default_factory() if f.default_factory is not dataclasses.MISSING else None
        if dataclasses.is_dataclass(sub):
            kwargs[name] = build(type(sub), value, key)
            continue
        value = _coerce(f, value, key)
        check = f.metadata.get("check")
        if check is not None and not check(value):
            unit = f.metadata.get("unit")
            raise SceneError(f"{key} = {value!r} is out of range: expected "
                             f"{_range_text(check, key)}" + (f" [{unit}]" if unit else "")
                             + f" ({f.metadata['doc']})")
        kwargs[name] = value
    return cls(**kwargs)


def check_consistency(s) -> None:
    """Checks that involve more than one key, on a built Scene ``s``.

    Raises
    ------
    SceneError
        The first rule ``s`` breaks; the message names the key.
    """
    for tag in BOUNDARY_TAGS:
        if s.freezer.wall_temperature(tag) >= s.model.freezing_point:
            raise SceneError(f"freezer.{tag}.temperature: must be below the freezing point "
                             f"{s.model.freezing_point} C, got {s.freezer.wall_temperature(tag)}")
    for tag in ("top", "side"):
        if s.freezer.boundary(tag).type == "shelf":
            raise SceneError(f"freezer.{tag}.type = 'shelf': a shelf is under the container; "
                             "expected it on freezer.bottom only")
    if all(s.freezer.boundary(t).type == "insulated"
           or (s.freezer.boundary(t).type == "robin" and s.freezer.boundary(t).h == 0)
           for t in BOUNDARY_TAGS):
        raise SceneError("freezer: every wall is insulated, the water would never freeze")
    if s.container.shape == "file" and not s.container.file:
        raise SceneError("container.file: required when container.shape = 'file'")
    if s.container.shape == "file" and not s.container_file().is_file():
        f = s.container_file()
        raise SceneError(f"container.file: {str(f)!r} is " + (
            "a folder" if f.is_dir() else "not a regular file (a FIFO, socket or device)"
            if f.exists() else "no such file") + "; expected a surface or volume-mesh file")
    if s.model.supercooling > 0:
        if s.model.kind != "physical" or s.air_model() != "physical":
            raise SceneError("model.supercooling: needs model.kind = 'physical' and "
                             "air.model = 'physical' (latent heat, and a gas model with a rule "
                             f"for slush); got {s.model.kind!r} and {s.air_model()!r}")
        coldest = min(s.freezer.wall_temperature(t) for t in BOUNDARY_TAGS
                      if s.freezer.boundary(t).type != "insulated")
        t_n = s.model.freezing_point - s.model.supercooling
        if coldest >= t_n:
            raise SceneError(f"model.supercooling = {s.model.supercooling:g} K: ice nucleates "
                             f"at {t_n:g} C, but the coldest wall is at {coldest:g} C, so the "
                             "water would stay supercooled; expected a supercooling below "
                             f"{s.model.freezing_point - coldest:g} K")
    if s.water.initial_temperature <= s.model.freezing_point:
        raise SceneError("water.initial_temperature: must be above model.freezing_point")
    s.water.dissolved_air()  # the solubility table's range
    if s.bubbles.cloud_speed <= s.bubbles.cylinder_speed:
        raise SceneError("bubbles.cloud_speed: must be larger than bubbles.cylinder_speed")
    extent = _nominal_extent(s.container)
    if extent is not None:
        check_container_size(extent, s.container, where=f"container.shape = {s.container.shape!r}")
    if extent is not None and s.particles.spacing > 0 and s.particles.spacing * 2 > min(extent):
        raise SceneError(f"particles.spacing = {s.particles.spacing} m is larger than half the "
                         f"container's smallest extent ({min(extent)} m)")
    if extent is not None and s.container.mesh_size * MIN_ELEMENTS_ACROSS > min(extent):
        raise SceneError(f"container.mesh_size = {s.container.mesh_size} m gives fewer than "
                         f"{MIN_ELEMENTS_ACROSS} elements across the container's smallest side "
                         f"({min(extent)} m); expected at most {min(extent) / MIN_ELEMENTS_ACROSS:.4g} m")


def check_container_size(extent: Iterable[float], c: ContainerSpec, *, where: str) -> None:
    """Refuse a container whose largest side is outside :data:`PLAUSIBLE_SIZE`.

    Parameters
    ----------
    extent : sequence of 3 float
        Bounding-box side lengths [m] (after ``container.scale``).
    c : ContainerSpec
        ``any_size`` lifts the check; ``scale`` is used for the suggestion.
    where : str
        What the message names (the file, or ``container.shape``).

    Raises
    ------
    SceneError
        With the size in metres and, for a file, a ``scale`` that makes it plausible.
    """
    largest = float(max(extent))
    lo, hi = PLAUSIBLE_SIZE
    if c.any_size or lo <= largest <= hi:
        return
    what = "below 5 mm" if largest < lo else "above 2 m"
    if c.shape == "file":
        raw = largest / c.scale
        hint = next((f"container.scale = {f:g}" + (f" (the file is in {u})" if u else "")
                     for f, u in ((1e-3, "millimetres"), (1e-2, "centimetres"),
                                  (2.54e-2, "inches"), (1.0, "metres"), (1e-6, "micrometres"))
                     if lo <= raw * f <= hi), "a container.scale that turns it into metres")
        raise ContainerError(f"{where}: the container's largest side is {largest:.4g} m "
                             f"({what}, with container.scale = {c.scale:g}): probably a unit "
                             f"mistake; use {hint}, or set container.any_size = true")
    raise SceneError(f"{where}: the container's largest side is {largest:.4g} m ({what}): sizes "
                     "are in metres (0.05 = 5 cm); set container.any_size = true if this is meant")


def _nominal_extent(c: ContainerSpec):
    """Bounding-box side lengths [m] of a built-in shape."""
    if c.shape == "box":
        return c.size
    if c.shape == "sphere":
        return (2 * c.radius,) * 3
    if c.shape == "cylinder":
        return (2 * c.radius, 2 * c.radius, c.height)
    if c.shape == "ellipsoid":
        return tuple(2 * a for a in c.semi_axes)
    return None  # file: checked once the surface is loaded


def dotted_to_nested(settings: dict) -> dict:
    """``{"a.b": 1, "a.c": 2}`` -> ``{"a": {"b": 1, "c": 2}}``."""
    out: dict = {}
    for key, value in settings.items():
        if not isinstance(key, str) or not key:
            raise SceneError(f"{key!r}: expected a dotted scene key, e.g. 'particles.count'")
        *path, last = key.split(".")
        d = out
        for part in path:
            d = d.setdefault(part, {})
            if not isinstance(d, dict):
                raise SceneError(f"{key}: {part} is a key, not a table")
        d[last] = value
    return out


def deep_update(d: dict, values, where: str) -> None:
    """Set the keys of the table ``values`` in ``d``, table by table (``where``: its key).

    Raises
    ------
    SceneError
        ``values`` is not a table.
    """
    if not isinstance(values, dict):
        raise SceneError(f"{where}: expected a table of keys, got {values!r}")
    for k, v in values.items():
        if isinstance(v, dict) and isinstance(d.get(k), dict):
            deep_update(d[k], v, f"{where}.{k}")
        else:
            d[k] = v
