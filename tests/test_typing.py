"""The public API is typed (issue 23): every parameter and return of every public function,
method and property has an annotation, and ``mypy --strict`` accepts files that use the
API the way the docs do (``tests/typecheck/``).

The public API: the names of the ``__all__`` of ``femice`` and of its public packages
(:data:`PUBLIC_MODULES`), a public submodule (``femice.export``) standing for its own
``__all__``, the public methods and properties of the classes among them, and of the
classes those hand out (:data:`HANDED_OUT`: ``result.bubbles``, ``result.field``, ...).
"""

from __future__ import annotations

import importlib
import inspect
import os
import time
from pathlib import Path
from typing import Any, Iterator

import pytest

ROOT = Path(__file__).resolve().parent.parent
TYPECHECK = ROOT / "tests" / "typecheck"

#: the packages whose ``__all__`` is the public API
PUBLIC_MODULES = ["femice", "femice.scene", "femice.sweep", "femice.render", "femice.heat",
                  "femice.gas"]
#: classes the public API hands out and the docs use (``result.bubbles.axes``,
#: ``result.field.density``, ``result.container.locator``, ``render_photo(...).image``)
HANDED_OUT = ["femice.bubbles.Bubbles", "femice.airfield.AirField",
              "femice.geometry.particles.Particles", "femice.geometry.container.Container",
              "femice.geometry.locate.TetLocator", "femice.front.FreezeEvents",
              "femice.render.photo.Photo"]
#: the public names of ``femice/output/``: ``femice.export`` (its ``__all__``) and
#: ``femice.ResultFolder``; ``test_output_api_annotated`` lists what is missing there and
#: ``tests/typecheck/use_output_api.py`` uses them (``test_mypy_strict_on_output_usage``)
OUTPUT = ("femice.export.", "femice.ResultFolder")
#: dunder methods that are part of a class's public behaviour (``x[k]``, ``k in x``, ...);
#: the others (``__repr__``, a dataclass's ``__eq__``) are not checked
PUBLIC_DUNDERS = {"__init__", "__call__", "__getitem__", "__contains__", "__iter__",
                  "__len__", "__enter__", "__exit__"}


def _is_femice(obj: Any) -> bool:
    return str(getattr(obj, "__module__", "") or "").startswith("femice")


def _members(cls: type) -> Iterator[tuple[str, Any]]:
    """(name, attribute) of the public methods and properties ``cls`` has from femice
    classes (the nearest definition in the MRO), not those of ``dict``, ``Exception``..."""
    seen: set[str] = set()
    for klass in cls.__mro__:
        if not _is_femice(klass):
            continue
        for name, attr in vars(klass).items():
            if name in seen:
                continue
            seen.add(name)
            if name.startswith("_") and name not in PUBLIC_DUNDERS:
                continue
            yield name, attr


def _missing_in(qualname: str, func: Any, *, init: bool = False) -> list[str]:
    """What ``func`` lacks: ``qualname(param)`` per unannotated parameter (but self, cls),
    ``qualname -> return`` if its return is unannotated (not for ``__init__``)."""
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):  # pragma: no cover - a builtin slot
        return []
    out = [f"{qualname}({p.name})" for i, p in enumerate(sig.parameters.values())
           if p.annotation is inspect.Parameter.empty
           and not (i == 0 and p.name in ("self", "cls"))]
    if not init and sig.return_annotation is inspect.Signature.empty:
        out.append(f"{qualname} -> return")
    return out


def _missing_in_class(qualname: str, cls: type) -> list[str]:
    out = []
    for name, attr in _members(cls):
        where = f"{qualname}.{name}"
        if isinstance(attr, property):
            for part, f in (("", attr.fget), (".setter", attr.fset)):
                if f is not None:
                    out += _missing_in(where + part, f, init=part == ".setter")
        elif isinstance(attr, (classmethod, staticmethod)):
            out += _missing_in(where, attr.__func__)
        elif inspect.isfunction(attr):
            out += _missing_in(where, attr, init=name == "__init__")
        elif callable(getattr(attr, "func", None)):  # functools.cached_property
            out += _missing_in(where, attr.func)
    return out


def public_objects(modules: list[str] = PUBLIC_MODULES,
                   extra: list[str] = HANDED_OUT) -> dict[str, Any]:
    """Qualified public name -> object: the functions and classes of each module's
    ``__all__`` (a public submodule, ``femice.export``, stands for its own ``__all__``)
    and the classes ``extra``; each object once, under its first name."""
    out: dict[str, Any] = {}
    ids: set[int] = set()
    todo = [(m, importlib.import_module(m)) for m in modules]
    while todo:
        modname, mod = todo.pop(0)
        for name in mod.__all__:
            qual = f"{modname}.{name}"
            obj = getattr(mod, name)
            if inspect.ismodule(obj):
                todo.append((qual, obj))
                continue
            if not (inspect.isclass(obj) or inspect.isfunction(obj)) or id(obj) in ids:
                continue  # constants (VIEWS, SOLVERS, __version__), or seen already
            ids.add(id(obj))
            out[qual] = obj
    for qual in extra:
        modname, _, name = qual.rpartition(".")
        obj = getattr(importlib.import_module(modname), name)
        if id(obj) not in ids:
            ids.add(id(obj))
            out[qual] = obj
    return out


def missing_annotations(objects: dict[str, Any]) -> list[str]:
    """Every unannotated parameter and return of ``objects`` (see :func:`_missing_in`)."""
    out = []
    for qual, obj in objects.items():
        if inspect.isclass(obj):
            out += _missing_in_class(qual, obj)
        else:
            out += _missing_in(qual, obj)
    return out


def _report(missing: list[str]) -> str:
    return (f"{len(missing)} public parameters / returns without an annotation:\n  "
            + "\n  ".join(missing))


def test_walk_finds_the_public_api():
    objs = public_objects()
    for name in ("femice.run", "femice.Scene", "femice.load_result", "femice.sweep",
                 "femice.Summary", "femice.scene.validated_scene", "femice.render.render_all",
                 "femice.heat.FEHeatSolver", "femice.gas.GasModel", "femice.sweep.SweepSpec",
                 "femice.bubbles.Bubbles"):
        assert name in objs, sorted(objs)
    # femice/output/: femice.export stands for its __all__, ResultFolder is a class of femice's
    assert {"femice.ResultFolder", "femice.export.export_result", "femice.export.read_pvd",
            "femice.export.check_subdivisions"} <= set(objs)
    assert {"check", "manifest", "container", "__init__"} <= set(
        dict(_members(objs["femice.ResultFolder"])))
    # the class walk sees methods, properties and public dunders, not dict's or Exception's
    members = dict(_members(objs["femice.Result"]))
    assert {"save", "to_pyvista", "__init__"} <= set(members)
    assert "__repr__" not in members
    summary = dict(_members(objs["femice.Summary"]))
    assert {"get", "__getitem__", "__contains__"} <= set(summary) and "keys" not in summary
    assert "n_cells" in dict(_members(objs["femice.heat.FEHeatSolver"]))  # a property


def test_the_walk_finds_what_is_missing():
    def f(a, b: int, *args, c=1, **kw):
        pass

    class C:
        def __init__(self, x):
            pass

        @property
        def p(self):
            return 1

        @classmethod
        def make(cls, y: int) -> C:
            return cls(y)

    C.__module__ = f.__module__ = "femice.fake"
    assert missing_annotations({"f": f, "C": C}) == [
        "f(a)", "f(args)", "f(c)", "f(kw)", "f -> return", "C.__init__(x)", "C.p -> return"]


def test_public_api_annotated():
    missing = missing_annotations(public_objects())
    assert not missing, _report(missing)


def test_output_api_annotated():
    """femice/output/'s part of :func:`test_public_api_annotated`, on its own."""
    objs = public_objects(["femice"], extra=[])
    objs = {k: v for k, v in objs.items() if k.startswith(OUTPUT)}
    assert objs
    missing = missing_annotations(objs)
    assert not missing, _report(missing)


@pytest.fixture(scope="module")
def mypy_run():
    """One ``mypy --strict`` run over the usage files (tests/typecheck/mypy.ini: femice
    followed silently, so only the usage files' errors are reported): (errors by usage
    file, the whole output, seconds)."""
    api = pytest.importorskip("mypy.api")
    files = sorted(TYPECHECK.glob("use_*.py"))
    t0 = time.perf_counter()
    stdout, stderr, status = api.run([
        "--config-file", str(TYPECHECK / "mypy.ini"), "--strict", "--follow-imports=silent",
        "--cache-dir", os.devnull,
        "--no-error-summary", "--show-error-codes", *map(str, files)])
    took = time.perf_counter() - t0
    output = f"mypy status {status} ({took:.0f} s):\n{stdout}{stderr}"
    assert status in (0, 1) and not stderr.strip(), output  # 2: mypy itself failed
    errors: dict[str, list[str]] = {f.name: [] for f in files}
    for line in stdout.splitlines():
        if ": error:" in line:
            where = line.partition(": error:")[0]
            names = [n for n in errors if f"{n}:" in where]
            assert names, output  # errors are reported in the usage files only
            errors[names[0]].append(line)
    return errors, output, took


@pytest.mark.slow   # mypy takes 8-14 s: the quick suite keeps its 2 minutes; .ci/run runs it
def test_mypy_strict_on_usage(mypy_run):
    """``mypy --strict`` on tests/typecheck/use_public_api.py: every public function and
    method called as the docs call it, its result used as the annotations say (a call to
    an untyped public function is an error there)."""
    errors, output, _ = mypy_run
    assert errors["use_public_api.py"] == [], output


@pytest.mark.slow
def test_mypy_strict_on_output_usage(mypy_run):
    """``mypy --strict`` on tests/typecheck/use_output_api.py: :class:`femice.ResultFolder`
    and every public function of :mod:`femice.export` called as docs/api.md,
    docs/output.md and the docstrings call them."""
    errors, output, _ = mypy_run
    assert errors["use_output_api.py"] == [], output
