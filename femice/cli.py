"""Command line: ``femice run``, ``femice scene``, ``femice render``, ``femice export``,
``femice sweep``, ``femice samples``.

Exit status (also in ``femice --help`` and docs/cli.md):

    0    success
    1    runtime error (the run failed, a file could not be written or read, ...)
    2    usage or scene error (bad option, bad scene key or file, output folder refused)
    130  interrupted (Ctrl-C, SIGTERM, SIGHUP); nothing half-written is left

Errors femice raises on purpose (:class:`~femice.errors.FemiceError`) are printed
as one line without a traceback; an unexpected error is printed as one line too
(set ``FEMICE_TRACEBACK=1`` to see the traceback).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from datetime import datetime
from pathlib import Path

from ._progress import RunProgress as _RunProgress
from .errors import (ContainerError, FemiceError, NotAResultError, OutputRefusedError,
                     SceneError, UsageError)

__all__ = ["main", "build_parser", "EXIT_OK", "EXIT_RUNTIME", "EXIT_USAGE", "EXIT_INTERRUPTED"]

EXIT_OK, EXIT_RUNTIME, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
_EXIT_HELP = """exit status:
  0    success
  1    runtime error (the run failed, a file could not be written or read)
  2    usage or scene error (bad option, bad scene key or file, output folder refused)
  130  interrupted (Ctrl-C, SIGTERM, SIGHUP); nothing half-written is left
"""
DEFAULT_ROOT = "femice-out"  #: with no -o, each run writes a new folder under this one


# --------------------------------------------------------------------------- #
# scenes from the command line
# --------------------------------------------------------------------------- #
def _setting(text: str) -> tuple[str, object]:
    from .scene import parse_setting

    try:
        return parse_setting(text)
    except SceneError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _scene_from_args(args):
    from .scene import default_scene, load_scene, with_settings

    scene = load_scene(args.scene) if args.scene else default_scene()
    settings = dict(args.set or [])
    if getattr(args, "solver", None):
        settings["solver.kind"] = args.solver
    if getattr(args, "count", None) is not None:
        settings["particles.count"] = args.count
    if getattr(args, "freezer", None) is not None:
        settings["freezer.temperature"] = args.freezer
    if getattr(args, "repair", None):
        settings["container.repair"] = args.repair
    return with_settings(scene, settings) if settings else scene


def _new_outputs(scene_path):
    """``femice-out/<scene>-<YYYYmmdd-HHMMSS>``, then ``-2``, ``-3`` ...: the names a run
    without ``-o`` tries, in order, skipping those that exist or another run is claiming."""
    from .output._paths import _lock_path

    name = Path(scene_path).stem if scene_path else "default"
    base = Path(DEFAULT_ROOT) / f"{name}-{datetime.now():%Y%m%d-%H%M%S}"
    k = 1
    while True:
        out = base if k == 1 else base.with_name(f"{base.name}-{k}")
        if not (out.exists() or out.is_symlink() or _lock_path(out).exists()):
            yield out
        k += 1


def _claim_new_output(scene_path):
    """Claim the first free default folder (two runs in the same second get two names)."""
    from .output._paths import claim_output

    for tries, out in enumerate(_new_outputs(scene_path)):
        try:
            return out, claim_output(out)
        except OutputRefusedError:
            if tries >= 100:
                raise


def _add_scene_options(p) -> None:
    p.add_argument("scene", nargs="?", metavar="SCENE",
                   help="scene TOML file (default: the embedded 5 cm cube)")
    p.add_argument("--set", action="append", type=_setting, metavar="KEY=VALUE",
                   help="set a scene key, e.g. --set particles.count=5000 --set "
                        "freezer.temperature=-30 (dotted keys of the scene table; values "
                        "are TOML: 5000, -30.0, \"fd\", [0.05, 0.05, 0.1]); repeatable")
    p.add_argument("--count", type=int, metavar="N", help="shortcut for --set particles.count=N")
    p.add_argument("--freezer", type=float, metavar="C",
                   help="shortcut for --set freezer.temperature=C (degrees Celsius)")
    p.add_argument("--solver", choices=["fe", "fd"], help="shortcut for --set solver.kind=...")
    p.add_argument("--repair", choices=["auto", "never", "always"],
                   help="shortcut for --set container.repair=...: rebuild an open, "
                        "self-intersecting or Gmsh-refused container surface from its winding "
                        "number (auto, the default), refuse it (never), or rebuild any (always)")


# --------------------------------------------------------------------------- #
# commands
# --------------------------------------------------------------------------- #
def _cmd_run(args) -> int:
    from . import run
    from .output._paths import claim_output

    scene = _scene_from_args(args)
    # claim the folder before simulating: a refused or busy folder fails at once
    if args.output is not None:
        out = _output_arg(args.output)
        claim = claim_output(out, overwrite=args.force, argument="--force")
    else:
        out, claim = _claim_new_output(args.scene)
    with claim:
        progress = None
        if not args.quiet:
            src = args.scene or "default scene (5 cm cube of tap water, -18 C freezer)"
            sys.stderr.write(f"femice: {src}, solver {scene.solver.kind}, writing {out}/\n")
            progress = _RunProgress(sys.stderr)
        result = None
        try:
            result = run(scene, progress=progress)
        finally:
            if progress is not None:
                progress.close(result is not None, result and result.summary["freeze_time_s"])
        if not args.quiet:
            sys.stderr.write(f"femice: writing {out}/\n")
        result.save(out, overwrite=args.force)
    extra = getattr(args, "_after_save", None)
    if extra:
        extra(result, out)
    if not args.quiet:
        s = result.summary
        print(f"wrote {out}/ : {s['n_particles']} particles, {s['n_bubbles']} bubbles, "
              f"{s['n_cloudy']} cloudy, {s['n_clear']} clear; frozen after "
              f"{s['freeze_time_s']:.1f} s simulated in {s['n_steps']} steps, "
              f"{s['wall_time_s']:.1f} s wall")
        rel = abs(s["air_final"] - s["air_initial"]) / s["air_initial"]
        print(f"air budget: {s['air_initial']:.6g} m^3 in, {s['air_final']:.6g} m^3 out "
              f"(relative difference {rel:.1e})")
        nuc = s.get("nucleation")
        if nuc:
            print(f"supercooling: ice nucleated at {nuc['temperature']:.2f} C after "
                  f"{nuc['time_s'] / 60:.1f} min; {100 * nuc['slush_fraction']:.0f} % of the "
                  f"water was supercooled and became slush of {100 * nuc['ice_fraction']:.2f} % "
                  "ice (recalescence)")
        ex = s.get("expansion")
        if ex:
            print(expansion_line(ex))
        if not extra:
            print(f"next: femice render {out}   (pictures), paraview --script="
                  f"{out}/open_in_paraview.py, or femice export {out} --to blender")
    return EXIT_OK


def expansion_line(ex: dict) -> str:
    """One line on where the 9 % expansion went (``summary["expansion"]``)."""
    p = ex["pressure_if_held_pa"] / 1e6
    lo, hi = (v / 1e6 for v in ex["ice_tensile_strength_pa"])
    held = (f"enclosed water would reach {p:.0f} MPa if the ice held (ice breaks at "
            f"{lo:g}-{hi:g} MPa)")
    if not ex["open_top"]:
        return f"expansion: the top is closed, all the water froze enclosed: {held}"
    d = ex["dome"]
    dome = (f", a dome of {d['volume_m3'] * 1e6:.2f} mL, {d['height_m'] * 1e3:.1f} mm high and "
            f"{2e3 * d['radius_m']:.0f} mm across" if d else "")
    return (f"expansion: the top rose {ex['rise_m'] * 1e3:.2f} mm{dome}; "
            f"{100 * ex['enclosed_m3'] / max(ex['frozen_m3'], 1e-30):.0f} % of the water froze "
            f"enclosed: {held}")


def _output_arg(text: str) -> Path:
    """``-o`` as a Path; an empty name is a usage error (not "the default folder")."""
    if not text.strip():
        raise UsageError("-o '': the output folder name is empty; give a name, or leave -o "
                         f"out for a new {DEFAULT_ROOT}/<scene>-<date> folder")
    return Path(text)


def _cmd_scene(args) -> int:
    from .scene import starter_toml

    scene = _scene_from_args(args)
    sys.stdout.write(scene.to_toml() if args.full else starter_toml(scene))
    return EXIT_OK


def _cmd_samples(args) -> int:
    from ._samples import describe, sample_root, samples

    if args.folder is None:
        root = sample_root()
        for scene in samples():
            rel = scene.relative_to(root).as_posix()
            print(f"{rel:<32} {describe(scene)}")
        print(f"({root}; copy them with: femice samples DIR)")
        return EXIT_OK
    scenes = samples(_output_arg(args.folder), force=args.force)
    if not args.quiet:
        first = next((p for p in scenes if p.name == "sphere_mould.toml"), scenes[0])
        print(f"wrote {args.folder}/ : {len(scenes)} sample scenes with their surfaces; run one "
              f"with: femice run {first}")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    ap = argparse.ArgumentParser(prog="femice", description="Freeze water into opaque ice.",
                                 epilog=_EXIT_HELP,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--version", action="version", version=f"femice {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    r = sub.add_parser("run", help="run a scene and write a result folder (ParaView files)",
                       epilog=_EXIT_HELP, formatter_class=argparse.RawDescriptionHelpFormatter,
                       description="Run a scene and write a result folder. With no -o, each "
                                   f"run writes a new folder {DEFAULT_ROOT}/<scene>-<date>-"
                                   "<time> and prints where.")
    _add_scene_options(r)
    r.add_argument("-o", "--output", metavar="OUT",
                   help=f"output folder (default: a new {DEFAULT_ROOT}/<scene>-<timestamp>)")
    r.add_argument("--force", action="store_true",
                   help="replace OUT if it is a femice result (never anything else)")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress or report")
    r.set_defaults(func=_cmd_run)
    s = sub.add_parser("scene", help="print a commented starter scene (or --full: every key)",
                       description="Print a scene as TOML: a commented starter (keys that "
                                   "differ from the defaults set, every other key commented "
                                   "out with its meaning), or with --full the resolved scene.")
    _add_scene_options(s)
    s.add_argument("--full", action="store_true", help="the resolved scene, every key")
    s.set_defaults(func=_cmd_scene)
    m = sub.add_parser("samples", help="list the sample scenes, or copy them into DIR",
                       description="Without DIR: list the sample scenes shipped with femice. "
                                   "With DIR: copy them (scenes, their container surfaces, "
                                   "README.md) into DIR, a new or empty folder, to edit and run.")
    m.add_argument("folder", nargs="?", metavar="DIR", help="folder to copy the samples into")
    m.add_argument("--force", action="store_true",
                   help="copy into a folder that is not empty (files already there are "
                        "never replaced)")
    m.add_argument("-q", "--quiet", action="store_true", help="print nothing")
    m.set_defaults(func=_cmd_samples)
    from .render import add_cli  # registers `femice render` and `femice run --render`

    add_cli(sub, r)
    from .output.export import add_cli as add_export_cli  # `femice export OUT --to TARGET`

    add_export_cli(sub)
    from .sweep.cli import add_cli as add_sweep_cli  # registers `femice sweep`

    add_sweep_cli(sub)
    return ap


def _exit_status(e: FemiceError) -> int:
    return EXIT_USAGE if isinstance(e, (SceneError, ContainerError, OutputRefusedError,
                                      NotAResultError, UsageError)) \
        else EXIT_RUNTIME


def _interrupt(signum, frame):
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings as one line on stderr (``femice: warning: ...``), without the source line."""
    text = " ".join(str(message).split())
    (file or sys.stderr).write(f"femice: warning: {text}\n")


def main(argv=None) -> int:
    """Run the command line; return the exit status (see the module docstring)."""
    import warnings

    old = {}
    try:  # SIGTERM and SIGHUP clean up like Ctrl-C
        for sig in (signal.SIGTERM, signal.SIGHUP):
            old[sig] = signal.signal(sig, _interrupt)
    except ValueError:  # not the main thread
        pass
    shown = warnings.showwarning
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning
            args = build_parser().parse_args(argv)  # usage errors exit 2 here
            if getattr(args, "quiet", False):
                warnings.simplefilter("ignore")
            return args.func(args)
    except FemiceError as e:
        sys.stderr.write(f"femice: error: {e}\n")
        return _exit_status(e)
    except KeyboardInterrupt:
        sys.stderr.write("femice: interrupted; no output was written\n")
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # `femice ... | head`: the reader left; say so once, quietly
        try:
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):
            pass
        sys.stderr.write("femice: error: the output pipe was closed (what was written "
                         "to files is complete)\n")
        return EXIT_RUNTIME
    except MemoryError:
        sys.stderr.write("femice: error: out of memory (try fewer particles or a coarser "
                         "field.resolution)\n")
        return EXIT_RUNTIME
    except Exception as e:  # a bug: one line, the traceback on request
        if os.environ.get("FEMICE_TRACEBACK"):
            raise
        sys.stderr.write(f"femice: internal error: {type(e).__name__}: {e} "
                         "(FEMICE_TRACEBACK=1 shows where)\n")
        return EXIT_RUNTIME
    finally:
        warnings.showwarning = shown
        for sig, h in old.items():
            signal.signal(sig, h)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
