"""Time the ``photo`` view: 640x480 and 1280x960, default and high-quality samples.

    python docs/time_photo.py [FOLDER] [--count N] [--sizes 640x480 1280x960]
                              [--spp DEFAULT HIGH] [--keep DIR]

FOLDER is a result folder (default: run ``meshes/sphere_mould.toml`` at 30,000
particles into a temporary folder first).  Each render runs as
``femice render FOLDER --views photo -o ... --spp N --size WxH`` in a fresh process,
so the time includes what a user waits for: start-up, the variant probe, Mitsuba's
JIT compilation, the scene set-up and the samples.  Prints one line per render with
the wall time and the load average (1 min) before and after, then a Markdown table.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _femice(*args):
    return [sys.executable, "-m", "femice", *map(str, args)]


def main(argv=None):
    from femice.render.photo import DEFAULT_SPP, HIGH_SPP

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", nargs="?", help="a result folder (default: run the sphere mould)")
    ap.add_argument("--count", type=int, default=30000, help="particles of that run (30000)")
    ap.add_argument("--sizes", nargs="+", default=["640x480", "1280x960"])
    ap.add_argument("--spp", nargs=2, type=int, default=[DEFAULT_SPP, HIGH_SPP],
                    metavar=("DEFAULT", "HIGH"))
    ap.add_argument("--keep", help="write the pictures into this folder")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.folder
        if folder is None:
            folder = Path(tmp) / "sphere_mould"
            subprocess.run(_femice("run", ROOT / "meshes" / "sphere_mould.toml", "-q",
                                   "--count", args.count, "-o", folder), check=True)
        if args.keep:
            Path(args.keep).mkdir(parents=True, exist_ok=True)
        rows = []
        for size in args.sizes:
            for label, spp in zip(("default", "high quality"), args.spp):
                out = Path(args.keep or tmp) / f"photo-{size}-{spp}.png"
                load0 = os.getloadavg()[0]
                t0 = time.perf_counter()
                subprocess.run(_femice("render", folder, "--views", "photo", "-o", out, "-q",
                                       "--spp", spp, "--size", size), check=True)
                wall = time.perf_counter() - t0
                load1 = os.getloadavg()[0]
                rows.append((size, label, spp, wall, load0, load1))
                print(f"{size} {label} ({spp} spp): {wall:.1f} s, load average "
                      f"{load0:.2f} -> {load1:.2f}", flush=True)
    print(f"\n| size | setting | spp | wall time | load average (1 min, before -> after) |\n"
          f"|---|---|---|---|---|")
    for size, label, spp, wall, load0, load1 in rows:
        print(f"| {size} | {label} | {spp} | {wall:.0f} s | {load0:.1f} -> {load1:.1f} |")
    print(f"\n{os.cpu_count()} cores")


if __name__ == "__main__":
    main()
