"""Performance benchmark of femice: where the wall time and the memory go.

Run ``python validation/bench.py`` (full sizes, 7-18 minutes on 2 cores depending on the
load and on femice's version) to write
``validation/results/bench.json`` and ``validation/results/bench_scaling.png`` and
print a table; ``python validation/bench.py --quick`` (or
``from validation.bench import run_bench; run_bench(quick=True)``) runs the same
structure on tiny sizes in a few seconds (used by ``tests/test_bench.py``).

What is measured
----------------
Every case runs in a *fresh* process (``multiprocessing`` 'spawn', one task per
process), so ``resource.getrusage(...).ru_maxrss`` is the peak resident memory of
that case alone (it includes the ~150-250 MB of the imported libraries; the value
right after the imports is recorded as ``rss_import_mb``).  Per case and per
repeat the JSON holds femice's own timings (``Result.summary["timings_s"]``):

* ``meshing``  Gmsh tetrahedralisation
* ``seeding``  particle lattice, SDF and point-in-mesh tests
* ``setup``    point location, FE set-up (scikit-fem element data -> ``B``, CSR pattern,
  interior/Dirichlet maps, interpolation matrix ``P``) and the air-transfer neighbour
  lists; ``setup_detail`` re-times those three pieces separately after the run
* ``loop``     the time loop, split into ``loop_matrix`` (``K.data = B @ alpha``, system),
  ``loop_solve`` (CG), ``loop_particles`` (``P u``, freezing, air transfer, W -> alpha)
  and ``loop_snapshots``
* ``finish``   classification, bubbles, dissolved-air field
* ``total``    the whole :func:`femice.simulate.run`
* ``output``   :meth:`femice.result.Result.save` into a temporary folder (not in ``total``)

plus ``n_steps``, ``cg_iterations_mean`` (per accepted step), the mesh size and the
peak RSS.  The table and the ``median`` entries are medians over the repeats (the
machine is shared and noisy; single runs can be off by 2x).

Cases
-----
``default``      the default scene (5 cm cube, 30k particles, default mesh rule)
``cube_295k``    the cube with 295,000 particles on a ~125k-tet mesh (``mesh_size`` 1.62 mm
                 gives 119.7k tets; Gmsh jumps from 119.7k to 131.7k between 1.62 and 1.61 mm)
``cube_295k_blas1``  the same with numpy's OpenBLAS limited to one thread (see below)
``cube_295k_1thread``  the same with ``FEMICE_THREADS=1`` (the neighbour graph's blocks and
                 the point location on one thread; ``femice_threads`` below)
``cube_295k_fd``  the same scene with ``solver.kind = "fd"`` (the paper's 50^3 grid), one run
``sphere_100k``  sphere of radius 2.5 cm, ~100k particles
``cube_295k_p2``, ``sphere_100k_p2``  the same with ``solver.order = 2`` (P2; the sphere
                 on the curved mesh), one run each (the cube only with ``--p2-cube``
                 or in ``--quick``), not saved (``output`` NaN) until
                 ``femice.output.write`` writes the solver's ``frame_mesh`` (P2 frames are tetra10)
``egg_100k``     ``meshes/egg.stl``, ~100k particles
``scale_*``      the cube at 30k (= ``default``), 100k, 300k and 1M particles, default
                 mesh rule (total time and peak memory -> ``scaling`` and the PNG)

Comparisons, each measured inside one process
---------------------------------------------
``ratios.fe_vs_naive``  femice's FE step against a naive scikit-fem step of the same
model on the cube with 60k particles and ``mesh_size`` 3 mm (20.7k tets): every step
the naive one assembles ``alpha grad u . grad v`` (alpha a P0 field,
``basis.with_element(ElementTetP0()).interpolate``) and the mass with ``skfem.asm``,
lumps the mass (row sums, femice's default ``lumped_mass``), condenses the Dirichlet
nodes with ``skfem.condense`` and solves with ``scipy.sparse.linalg.spsolve``.  Both use
the accepted time steps of a real femice run of that scene (same dt, same number of
steps) and the *same* alpha field each step: femice's own per-element W -> alpha
(``FEHeatSolver.set_phase``) from the particles frozen by femice's temperature.  Steps
are interleaved (alternating which goes first), and the maximum nodal temperature
difference between the two is recorded.

``ratios.fe_vs_fd``  ``cube_295k_fd`` against the FE medians of ``cube_295k`` and
``cube_295k_blas1`` (separate processes of the same bench run, interleaved with them);
``{"skipped": reason}`` when ``femice.heat.fd`` is missing or the run fails.

The case runs are interleaved (repeat 1 of every case, then repeat 2, ...), so that a
burst of load from other users spreads over the cases.

``femice_threads``  ``cube_295k`` against ``cube_295k_1thread`` (medians of the same bench
run): seeding, set-up, loop and total on every core of the process and on one.

``blas_threads``  one mid-run heat step of ``cube_295k`` (state captured at 50% frozen),
repeated with numpy's OpenBLAS at its default thread count and at one thread, alternating.

``seeding_thin``  seeding a thin leg (2.3 % of its box) against a cube STL and the built-in
cube, per particle kept, at 30k and 300k particles, in one fresh process
(:mod:`validation.bench_seeding`; ``--seeding`` runs it alone into ``bench_seeding.json``).

``profile``  cProfile of ``cube_295k``, one profiler per phase (switched at the phase
boundaries by wrapping ``mesh_container``, ``seed_particles``, ``make_gas_model`` in
``femice.simulate``; femice's code is not changed): the top-15 cumulative entries of
the slowest phase, and of setup and loop.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import datetime
import io
import json
import multiprocessing as mp
import os
import platform
import re
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "validation" / "results"
EGG = ROOT / "meshes" / "egg.stl"

CUBE_295K_MESH = 0.00162   # 119,666 tets (Gmsh HXT, 1 thread); 0.0016 gives 131,671
NAIVE_MESH = 0.003         # 20,691 tets
QUICK_SECTIONS = {"output": {"snapshots": 2}, "field": {"resolution": 12}}
TIMING_KEYS = ("meshing", "seeding", "setup", "loop", "loop_matrix", "loop_solve",
               "loop_particles", "loop_snapshots", "finish", "total")
PHASES = ("meshing", "seeding", "setup", "loop", "finish")


# ---------------------------------------------------------------------------------
# case definitions
# ---------------------------------------------------------------------------------
def _cases(quick: bool, p2_cube: bool = True) -> dict:
    """name -> {"sections": Scene.replaced kwargs, "description", optional "blas_threads"}."""
    if quick:
        n_def, n_b, h_b, n_100k, scale = 1500, 3000, 0.005, 1500, (1500, 3000)
    else:
        n_def, n_b, h_b, n_100k, scale = 30000, 295000, CUBE_295K_MESH, 100000, \
            (30000, 100000, 300000, 1000000)
    cases = {
        "default": {"sections": {} if not quick else {"particles": {"count": n_def}},
                    "description": f"default scene (5 cm cube, {n_def} particles)"},
        "cube_295k": {"sections": {"particles": {"count": n_b}, "container": {"mesh_size": h_b}},
                      "description": f"5 cm cube, {n_b} particles, mesh_size {h_b} m"},
        "cube_295k_blas1": {"sections": {"particles": {"count": n_b},
                                         "container": {"mesh_size": h_b}},
                            "blas_threads": 1,
                            "description": "cube_295k with numpy's OpenBLAS at 1 thread"},
        "cube_295k_1thread": {"sections": {"particles": {"count": n_b},
                                           "container": {"mesh_size": h_b}},
                              "femice_threads": 1,
                              "description": "cube_295k with FEMICE_THREADS=1 (femice's "
                                             "k-d tree work on one thread)"},
        "cube_295k_fd": {"sections": {"particles": {"count": n_b},
                                      "container": {"mesh_size": h_b},
                                      # the paper's 50^3 grid (8^3 in the quick run)
                                      "solver": {"kind": "fd", "grid": 8} if quick else {"kind": "fd"}},
                         "repeats": 1, "check_import": "femice.heat.fd",
                         "description": "cube_295k with the FD grid solver (solver.kind = 'fd')"},
        "sphere_100k_p2": {"sections": {"container": {"shape": "sphere", "radius": 0.025},
                                        "particles": {"count": n_100k}, "solver": {"order": 2}},
                           "repeats": 1, "save": False,
                           "description": f"sphere r = 2.5 cm, {n_100k} particles, P2 on the "
                                          "curved mesh"},
        "sphere_100k": {"sections": {"container": {"shape": "sphere", "radius": 0.025},
                                     "particles": {"count": n_100k}},
                        "description": f"sphere r = 2.5 cm, {n_100k} particles"},
        "egg_100k": {"sections": {"container": {"shape": "file", "file": str(EGG)},
                                  "particles": {"count": n_100k}},
                     "description": f"meshes/egg.stl, {n_100k} particles"},
    }
    if p2_cube:
        cases["cube_295k_p2"] = {
            "sections": {"particles": {"count": n_b}, "container": {"mesh_size": h_b},
                         "solver": {"order": 2}},
            "repeats": 1, "save": False,
            "description": "cube_295k with P2 elements (solver.order = 2)"}
    for n in scale:
        if n == n_def:
            continue  # the default scene itself
        cases[f"scale_{_label(n)}"] = {"sections": {"particles": {"count": n}},
                                       "description": f"5 cm cube, {n} particles, default mesh rule"}
    if quick:  # few frames and a coarse air field: the quick run only checks the structure
        for spec in cases.values():
            spec["sections"] = {**spec["sections"], **QUICK_SECTIONS}
    scaling = [("default" if n == n_def else f"scale_{_label(n)}") for n in scale]
    return cases, scaling


def _label(n: int) -> str:
    return f"{n // 1000000}M" if n >= 1000000 and n % 1000000 == 0 else f"{n // 1000}k" \
        if n >= 1000 else str(n)


# ---------------------------------------------------------------------------------
# helpers that run in the child processes
# ---------------------------------------------------------------------------------
def _maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def _numpy_openblas():
    """ctypes handle on the OpenBLAS numpy links (for the thread count), or None."""
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return None
    libs = sorted({line.split()[-1] for line in maps.splitlines()
                   if "openblas" in line.lower() and line.split()[-1].startswith("/")})
    libs.sort(key=lambda p: "numpy" not in p)  # numpy's own copy first
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get, put in (("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_"),
                         ("openblas_get_num_threads64_", "openblas_set_num_threads64_"),
                         ("openblas_get_num_threads", "openblas_set_num_threads")):
            if hasattr(lib, get) and hasattr(lib, put):
                g, s = getattr(lib, get), getattr(lib, put)
                g.restype = ctypes.c_int
                s.argtypes = [ctypes.c_int]
                return {"path": path, "get": g, "set": s}
    return None


def _blas_threads(n=None):
    lib = _numpy_openblas()
    if lib is None:
        return None
    if n is not None:
        lib["set"](int(n))
    return int(lib["get"]())


def _case_worker(task: dict) -> dict:
    """One repeat of one case, in a fresh process."""
    rss_start = _maxrss_mb()
    import femice.simulate as S
    from femice.scene import Scene

    if task.get("blas_threads"):
        _blas_threads(task["blas_threads"])
    if task.get("femice_threads"):
        os.environ["FEMICE_THREADS"] = str(task["femice_threads"])
    rss_import = _maxrss_mb()
    out = {"blas_threads": _blas_threads(), "rss_start_mb": rss_start,
           "rss_import_mb": rss_import}
    marks = {}
    try:
        if task.get("check_import"):
            __import__(task["check_import"])
        scene = Scene().replaced(**task["sections"])
        t0 = time.perf_counter()
        with _rss_marks(S, marks):
            result = S.run(scene)
        out["run_wall_s"] = time.perf_counter() - t0
    except Exception as e:  # a case that cannot run (e.g. FD solver missing) is recorded
        return {"error": f"{type(e).__name__}: {e}"}
    out["rss_after_run_mb"] = _maxrss_mb()
    out["peak_rss_after_mb"] = marks  # running peak after each set-up stage
    sm = result.summary
    timings = {k: float(sm["timings_s"].get(k, 0.0)) for k in TIMING_KEYS}
    if task.get("save", True):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            result.save(Path(tmp) / "out")
            timings["output"] = time.perf_counter() - t0
    else:
        timings["output"] = float("nan")
    out["peak_rss_mb"] = _maxrss_mb()
    out.update(timings=timings, n_steps=int(sm["n_steps"]),
               n_rejected_steps=int(sm.get("n_rejected_steps", 0)),
               cg_iterations_mean=float(sm["cg_iterations_mean"]),
               n_particles=int(sm["n_particles"]), n_nodes=int(sm["mesh"]["n_nodes"]),
               n_elements=int(sm["mesh"]["n_elements"]), solver=sm.get("solver"),
               time_per_step_s=timings["loop"] / max(sm["n_steps"], 1))
    for key in ("grid", "fe"):   # what the solver's summary_info reported
        if key in sm:
            out[key] = sm[key]
    if task.get("setup_detail") and result.solver is not None:
        out["setup_detail"] = _setup_detail(result)
    return out


@contextlib.contextmanager
def _rss_marks(S, marks: dict):
    """Record the running peak RSS after meshing, seeding, solver set-up and neighbour lists
    (by wrapping the names femice.simulate.run looks up; femice itself is unchanged)."""
    names = {"mesh_container": "meshing", "seed_particles": "seeding",
             "build_solver": "locate_and_solver", "make_gas_model": "neighbour_lists"}
    orig = {n: getattr(S, n) for n in names}

    def wrap(n):
        def f(*a, **k):
            r = orig[n](*a, **k)
            marks[names[n]] = _maxrss_mb()
            return r
        return f

    for n in names:
        setattr(S, n, wrap(n))
    try:
        yield marks
    finally:
        for n, f in orig.items():
            setattr(S, n, f)


def _setup_detail(result) -> dict:
    """Re-time the three parts of the set-up phase on the finished run's objects."""
    from femice.geometry.particles import neighbour_graph
    from femice.heat import make_solver

    c, sc, x = result.container, result.scene, result.particles.x
    d = {}
    t0 = time.perf_counter()
    elem, bary, _ = c.locator.locate(x)
    d["locate_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    c.locator.interpolation_matrix(elem, bary)
    d["interpolation_matrix_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    make_solver(result.solver.kind, c, sc, x, elem, bary)
    # FE: skfem element data -> B, maps, P (P2: the curved mesh too); FD: grid, L, P
    d["solver_init_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    neighbour_graph(x, sc.particles.neighbour_radius * result.particles.spacing)
    d["neighbour_lists_s"] = time.perf_counter() - t0
    return d


def _short_path(line: str) -> str:
    line = re.sub(r"\S*/site-packages/", "", line)
    return line.replace(str(ROOT) + "/", "")


def _stats_lines(prof, sort: str, n: int) -> list[str]:
    import pstats

    s = io.StringIO()
    st = pstats.Stats(prof, stream=s)
    st.sort_stats(sort).print_stats(n + 10)
    lines = s.getvalue().splitlines()
    start = next((i for i, ln in enumerate(lines) if ln.strip().startswith("ncalls")), 0)
    # the benchmark's own phase-switching wrappers are not femice's time
    body = [_short_path(ln.rstrip()) for ln in lines[start + 1:]
            if ln.strip() and "validation/bench.py" not in ln]
    return [_short_path(lines[start].rstrip())] + body[:n]


def _profile_worker(task: dict) -> dict:
    """cProfile per phase of one run of a case, plus the OpenBLAS thread comparison."""
    import cProfile

    import femice.simulate as S
    from femice.scene import Scene

    scene = Scene().replaced(**task["sections"])
    profs = {ph: cProfile.Profile() for ph in ("meshing", "seeding", "setup", "loop")}
    cur = [None]
    captured = {}

    def switch(ph):
        if cur[0] is not None:
            profs[cur[0]].disable()
        cur[0] = ph
        if ph is not None:
            profs[ph].enable()

    orig_mesh, orig_seed = S.mesh_container, S.seed_particles
    orig_air, orig_build = S.make_gas_model, S.build_solver

    def mesh_w(*a, **k):
        switch("meshing")
        try:
            return orig_mesh(*a, **k)
        finally:
            switch(None)

    def seed_w(*a, **k):
        switch("seeding")
        r = orig_seed(*a, **k)
        switch("setup")  # the rest of the set-up phase until the neighbour lists exist
        return r

    def air_w(*a, **k):
        r = orig_air(*a, **k)
        switch("loop")
        return r

    def build_w(*a, **k):
        solver = orig_build(*a, **k)
        captured["solver"] = solver
        return solver

    def progress(p):
        if "mid" not in captured and p.frozen_fraction >= 0.5:
            sv = captured["solver"]
            captured["mid"] = (sv.u.copy(), sv.alpha.copy(), p.dt, p.step)
        if p.frozen_fraction >= 1.0:
            switch(None)

    S.mesh_container, S.seed_particles, S.make_gas_model, S.build_solver = \
        mesh_w, seed_w, air_w, build_w
    try:
        result = S.run(scene, progress=progress)
    finally:
        switch(None)
        S.mesh_container, S.seed_particles, S.make_gas_model, S.build_solver = \
            orig_mesh, orig_seed, orig_air, orig_build
    timings = {k: float(v) for k, v in result.summary["timings_s"].items()}
    phases = {}
    for ph, prof in profs.items():
        phases[ph] = {"top15_cumulative": _stats_lines(prof, "cumulative", 15),
                      "top10_tottime": _stats_lines(prof, "tottime", 10)}
    out = {"timings_profiled_s": timings, "phases": phases,
           "n_steps": int(result.summary["n_steps"]),
           "n_elements": int(result.summary["mesh"]["n_elements"]),
           "n_particles": int(result.summary["n_particles"])}
    out["blas_threads"] = _blas_step_comparison(captured, task.get("blas_repeats", 15),
                                                task.get("blas_loads", (0, 2)))
    return out


def _busy_processes(n: int) -> list:
    """n CPU-bound dummy processes, to reproduce a shared machine (killed by the caller)."""
    import subprocess

    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]


def _blas_step_comparison(captured: dict, repeats: int, loads=(0, 2)) -> dict:
    """Time one mid-run heat step with OpenBLAS at its default thread count and at 1,
    alternating, on the machine as it is and with ``n`` extra busy processes."""
    if "mid" not in captured or captured["solver"].kind != "fe":
        return {"skipped": "no mid-run FE state"}
    default = _blas_threads()
    if default is None:
        return {"skipped": "numpy's OpenBLAS not found (thread count cannot be set)"}
    sv = captured["solver"]
    u, alpha, dt, step = captured["mid"]
    counts = [default, 1] if default != 1 else [1]
    out = {"state_step": int(step), "dt_s": float(dt), "repeats": repeats,
           "default_threads": int(default), "conditions": {}}
    for n_busy in loads:
        times = {n: [] for n in counts}
        busy = _busy_processes(n_busy)
        try:
            load = os.getloadavg()[0]
            time.sleep(0.3 if n_busy else 0.0)
            for r in range(repeats):
                for n in (counts if r % 2 == 0 else counts[::-1]):
                    _blas_threads(n)
                    sv.u[:] = u
                    sv.alpha[:] = alpha
                    t0 = time.perf_counter()
                    st = sv.step(dt)
                    times[n].append(time.perf_counter() - t0)
        finally:
            _blas_threads(default)
            for p in busy:
                p.kill()
                p.wait()
        med = {n: float(np.median(v)) for n, v in times.items()}
        cond = {"extra_busy_processes": n_busy, "load_average_1min_before": load,
                "cg_iterations": int(st.iterations),
                "step_median_s": {str(n): med[n] for n in counts},
                "step_min_s": {str(n): float(np.min(times[n])) for n in counts}}
        if len(counts) == 2:
            cond["ratio_default_over_1"] = med[default] / med[1]
        out["conditions"]["as_is" if n_busy == 0 else f"{n_busy}_busy"] = cond
    return out


class NaiveSkfem:
    """The same heat model as FEHeatSolver (backward Euler, lumped mass, Dirichlet walls),
    assembled with skfem's public API every step and solved directly."""

    def __init__(self, container, scene):
        import skfem
        from skfem.helpers import dot, grad

        self.skfem = skfem
        self.mesh = skfem.MeshTet(container.p.T.copy(), container.t.T.copy())
        self.basis = skfem.Basis(self.mesh, skfem.ElementTetP1())
        self.basis0 = self.basis.with_element(skfem.ElementTetP0())

        @skfem.BilinearForm
        def stiffness(u, v, w):
            return w["alpha"] * dot(grad(u), grad(v))

        @skfem.BilinearForm
        def mass(u, v, w):
            return u * v

        self.stiffness, self.mass = stiffness, mass
        self.D = self.mesh.boundary_nodes()
        self.u = np.full(self.mesh.nvertices, scene.water.initial_temperature)
        self.u[self.D] = scene.freezer.temperature  # the default scene: every wall Dirichlet
        self.t_asm = self.t_solve = 0.0

    def step(self, dt: float, alpha: np.ndarray) -> np.ndarray:
        import scipy.sparse as sp
        from scipy.sparse.linalg import spsolve

        skfem = self.skfem
        t0 = time.perf_counter()
        K = skfem.asm(self.stiffness, self.basis, alpha=self.basis0.interpolate(alpha))
        M = skfem.asm(self.mass, self.basis)
        ML = sp.diags(np.asarray(M.sum(axis=1)).ravel())
        A = (ML + dt * K).tocsr()
        b = ML @ self.u
        A_II, b_I, x, I = skfem.condense(A, b, x=self.u, D=self.D)
        t1 = time.perf_counter()
        x = x.copy()
        x[I] = spsolve(A_II, b_I)
        t2 = time.perf_counter()
        self.t_asm += t1 - t0
        self.t_solve += t2 - t1
        self.u = x
        return x


def _naive_worker(task: dict) -> dict:
    """femice FE step vs the naive skfem step, interleaved in one process."""
    import femice.simulate as S
    from femice.heat.fem import FEHeatSolver
    from femice.scene import Scene

    scene = Scene().replaced(**task["sections"])
    dts = []
    ref = S.run(scene, progress=lambda p: dts.append(p.dt))
    dts = dts[:task["max_steps"]]
    c, x = ref.container, ref.particles.x
    elem, bary, _ = c.locator.locate(x)
    fe = FEHeatSolver(c, scene, x, elem, bary)
    naive = NaiveSkfem(c, scene)
    if not np.array_equal(np.sort(fe.dirichlet), np.sort(naive.D)):
        return {"error": "femice and skfem disagree on the Dirichlet nodes"}
    is_ice = np.zeros(len(x), dtype=bool)
    fe.set_phase(is_ice)
    Tf = scene.model.freezing_point
    t_fe, t_nv, t_phase, diffs, iters = [], [], [], [], []
    for k, dt in enumerate(dts):
        alpha = fe.alpha.copy()
        order = (0, 1) if k % 2 == 0 else (1, 0)
        for which in order:
            t0 = time.perf_counter()
            if which == 0:
                st = fe.step(dt)
                t_fe.append(time.perf_counter() - t0)
                iters.append(st.iterations)
            else:
                naive.step(dt, alpha)
                t_nv.append(time.perf_counter() - t0)
        diffs.append(float(np.abs(fe.u - naive.u).max()))
        t0 = time.perf_counter()
        is_ice |= fe.particle_temperature() < Tf
        fe.set_phase(is_ice)
        t_phase.append(time.perf_counter() - t0)
    n = len(dts)
    med_fe, med_nv = float(np.median(t_fe)), float(np.median(t_nv))
    return {
        "alpha_updates": "femice's per-element W -> alpha (FEHeatSolver.set_phase) from the "
                         "particles frozen by femice's temperature, fed to both solvers each step",
        "dt_source": "accepted steps of a femice run of the same scene (progress callback)",
        "mass": "lumped (row sums of skfem's mass), as femice's default",
        "n_steps": n, "n_steps_full_run": int(ref.summary["n_steps"]),
        "n_elements": int(c.n_elements), "n_nodes": int(c.n_nodes), "n_particles": int(len(x)),
        "frozen_fraction_end": float(is_ice.mean()),
        "fe_step_median_s": med_fe, "naive_step_median_s": med_nv,
        "fe_step_mean_s": float(np.mean(t_fe)), "naive_step_mean_s": float(np.mean(t_nv)),
        "naive_assembly_per_step_s": naive.t_asm / n, "naive_solve_per_step_s": naive.t_solve / n,
        "fe_cg_iterations_mean": float(np.mean(iters)),
        "alpha_update_per_step_s": float(np.median(t_phase)),
        "ratio_naive_over_fe": med_nv / med_fe,
        "max_abs_diff_K": float(max(diffs)), "final_abs_diff_K": float(diffs[-1]),
        "cg_rtol": float(scene.solver.cg_rtol),
    }


PRELOAD = ["validation.bench", "femice.simulate", "femice.output.save", "femice.heat.fem", "pyvista",
           "gmsh", "skfem", "trimesh", "scipy.sparse.linalg"]


def _pool_map(func, tasks: list, processes: int, method: str = "spawn") -> list:
    """Each task in its own new process (one task per process: peak RSS per task).

    'spawn' (the full run): a new interpreter per task.  'forkserver' (the quick run):
    forked from a server that has only imported the libraries, which saves ~1 s of
    imports per task; the peak RSS then starts from the server's (the same imports).
    """
    ctx = mp.get_context(method)
    if method == "forkserver":
        ctx.set_forkserver_preload(PRELOAD)
    with ctx.Pool(processes=max(1, processes), maxtasksperchild=1) as pool:
        return pool.map(func, tasks, chunksize=1)


# ---------------------------------------------------------------------------------
# driver
# ---------------------------------------------------------------------------------
def _median_of(runs: list[dict]) -> dict:
    ok = [r for r in runs if "error" not in r]
    if not ok:
        return {}
    med = {"timings": {k: float(np.median([r["timings"][k] for r in ok]))
                       for k in ok[0]["timings"]}}
    for k in ("peak_rss_mb", "rss_import_mb", "rss_after_run_mb", "n_steps",
              "cg_iterations_mean", "time_per_step_s", "run_wall_s"):
        med[k] = float(np.median([r[k] for r in ok]))
    for k in ("n_particles", "n_nodes", "n_elements", "solver", "blas_threads"):
        med[k] = ok[0][k]
    if ok[0].get("peak_rss_after_mb"):
        med["peak_rss_after_mb"] = {k: float(np.median([r["peak_rss_after_mb"][k] for r in ok]))
                                    for k in ok[0]["peak_rss_after_mb"]}
    if "setup_detail" in ok[0]:
        med["setup_detail"] = {k: float(np.median([r["setup_detail"][k] for r in ok]))
                               for k in ok[0]["setup_detail"]}
    return med


def run_bench(quick: bool = False, *, repeats: int | None = None, out_dir=None,
              processes: int | None = None, verbose: bool = True,
              p2_cube: bool | None = None) -> dict:
    """Run the benchmark and return its JSON-ready dict.

    Parameters
    ----------
    quick : bool
        Tiny sizes (a few seconds in all) with the same structure as the full run.
    repeats : int, optional
        Repeats per case (default 3; 1 in quick mode).  Cases of 1M particles or more
        run once.
    out_dir : path, optional
        Where ``bench.json`` and ``bench_scaling.png`` go; default ``validation/results``
        for the full run, nothing written for ``quick`` unless given.
    processes : int, optional
        Cases run at the same time (default 1 for the full run, so timings are not
        disturbed; 2 in quick mode).
    p2_cube : bool, optional
        Include ``cube_295k_p2`` (default: in quick mode only; at full size it runs for
        many minutes: ~850 steps of a 38k-dof P2 system took 225 s for the 100k sphere
        on the loaded development machine).
    """
    wall0 = time.perf_counter()
    repeats = repeats or (1 if quick else 3)
    processes = processes or (2 if quick else 1)
    if out_dir is None and not quick:
        out_dir = RESULTS
    cases, scaling = _cases(quick, quick if p2_cube is None else p2_cube)
    b_sections = cases["cube_295k"]["sections"]

    # round robin over the cases (repeat 1 of every case, then repeat 2, ...) so that a
    # burst of load from other users spreads over the cases instead of hitting one
    reps = {name: spec.get("repeats", 1 if _count(spec) >= 1_000_000 else repeats)
            for name, spec in cases.items()}
    tasks, owners = [], []
    for r in range(max(reps.values())):
        for name, spec in cases.items():
            if r < reps[name]:
                tasks.append({"sections": spec["sections"], "blas_threads": spec.get("blas_threads"),
                              "femice_threads": spec.get("femice_threads"),
                              "check_import": spec.get("check_import"), "setup_detail": True,
                              "save": spec.get("save", True)})
                owners.append(name)
    naive_sections = ({"particles": {"count": 2000}, "container": {"mesh_size": 0.008},
                       **QUICK_SECTIONS} if quick
                      else {"particles": {"count": 60000}, "container": {"mesh_size": NAIVE_MESH}})
    # NaiveSkfem implements the paper's model (no latent heat); say so explicitly
    naive_sections = {**naive_sections, "model": {"kind": "paper"}}
    naive_task = {"sections": naive_sections, "max_steps": 8 if quick else 400}
    prof_task = {"sections": b_sections, "blas_repeats": 3 if quick else 10,
                 "blas_loads": (0, 1) if quick else (0, 2)}

    if verbose:
        print(f"femice bench ({'quick' if quick else 'full'}): {len(tasks)} case runs, "
              f"profile and FE/naive runs, {processes} at a time", flush=True)
    if processes > 1:
        jobs = [(_case_worker, t) for t in tasks] + [(_profile_worker, prof_task),
                                                      (_naive_worker, naive_task)]
        res = _pool_map(_dispatch, jobs, processes, "forkserver" if quick else "spawn")
        case_res, (prof_res, naive_res) = res[:len(tasks)], res[len(tasks):]
    else:
        case_res = []
        for t, name in zip(tasks, owners):
            t0 = time.perf_counter()
            case_res.append(_pool_map(_case_worker, [t], 1)[0])
            if verbose:
                r = case_res[-1]
                msg = r["error"] if "error" in r else \
                    f"total {r['timings']['total']:.2f} s, peak {r['peak_rss_mb']:.0f} MB"
                print(f"  {name:16s} {msg}  ({time.perf_counter() - t0:.1f} s)", flush=True)
        prof_res = _pool_map(_profile_worker, [prof_task], 1)[0]
        naive_res = _pool_map(_naive_worker, [naive_task], 1)[0]
    seeding_res = _pool_map(_seeding_worker, [_seeding_task(quick)], 1)[0]

    out = {"meta": _meta(quick, repeats, processes), "cases": {}}
    for name, spec in cases.items():
        runs = [r for r, o in zip(case_res, owners) if o == name]
        out["cases"][name] = {"description": spec["description"], "scene": spec["sections"],
                              "repeats": len(runs), "median": _median_of(runs), "runs": runs}
    out["scaling"] = _scaling(out["cases"], scaling)
    out["ratios"] = {"fe_vs_naive": naive_res,
                     "fe_vs_fd": _fd_ratio(out["cases"], verbose)}
    bl = prof_res.pop("blas_threads")
    out["blas_threads"] = bl
    blas1 = out["cases"]["cube_295k_blas1"]["median"]
    base = out["cases"]["cube_295k"]["median"]
    if blas1 and base:
        out["blas_threads"]["cube_295k_runs"] = {
            k: {"default": base["timings"][k], "1 thread": blas1["timings"][k],
                "ratio": base["timings"][k] / max(blas1["timings"][k], 1e-12)}
            for k in ("loop_solve", "loop", "total")}
    one = out["cases"]["cube_295k_1thread"]["median"]
    if one and base:   # the k-d tree work on every core against one thread (femice._threads)
        out["femice_threads"] = {
            k: {"default": base["timings"][k], "1 thread": one["timings"][k],
                "speed-up": one["timings"][k] / max(base["timings"][k], 1e-12)}
            for k in ("seeding", "setup", "loop", "total")}
    out["seeding_thin"] = seeding_res
    out["profile"] = _profile_summary(prof_res, base)
    out["meta"]["bench_wall_s"] = time.perf_counter() - wall0
    out["meta"]["git_at_end"] = _git_state()
    if out["meta"]["git_at_end"] != out["meta"]["git"]:
        out["meta"]["warning"] = "femice changed while the benchmark ran: cases may mix versions"
        if verbose:
            print("WARNING: " + out["meta"]["warning"], flush=True)
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        png = out_dir / "bench_scaling.png"
        out["scaling"]["plot"] = str(png)
        _plot_scaling(out["scaling"], png)
        from femice.output.write import json_default   # summary.json's numpy-to-JSON rule

        path = out_dir / "bench.json"
        path.write_text(json.dumps(out, indent=1, default=json_default) + "\n")
        out["meta"]["json"] = str(path)
    if verbose:
        print(format_table(out))
        if out_dir is not None:
            print(f"\nwrote {out_dir / 'bench.json'} and {out_dir / 'bench_scaling.png'}")
    return out


def _seeding_task(quick: bool) -> dict:
    return {"counts": (3000,), "repeats": 3} if quick else {"counts": (30_000, 300_000), "repeats": 7}


def _seeding_worker(task: dict) -> dict:
    """The thin-shape seeding comparison (validation.bench_seeding), in a fresh process."""
    from validation.bench_seeding import seeding_comparison

    try:
        return seeding_comparison(task["counts"], task["repeats"])
    except Exception as e:  # recorded, as a case that cannot run
        return {"error": f"{type(e).__name__}: {e}"}


def run_seeding(quick: bool = False, out_dir=None, verbose: bool = True) -> dict:
    """Only the seeding comparison; writes ``bench_seeding.json`` into ``out_dir`` if given."""
    from validation.bench_seeding import format_seeding

    out = {"meta": _meta(quick, _seeding_task(quick)["repeats"], 1),
           "seeding_thin": _pool_map(_seeding_worker, [_seeding_task(quick)], 1)[0]}
    if out_dir is not None:
        from femice.output.write import json_default

        path = Path(out_dir) / "bench_seeding.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, indent=1, default=json_default) + "\n")
    if verbose:
        r = out["seeding_thin"]
        print(r["error"] if "error" in r else format_seeding(r))
    return out


def _dispatch(job):
    func, task = job
    return func(task)


def _meta(quick, repeats, processes) -> dict:
    import gmsh
    import scipy
    import skfem

    try:
        load = os.getloadavg()
    except OSError:
        load = None
    return {"date": datetime.datetime.now().isoformat(timespec="seconds"), "quick": quick,
            "git": _git_state(),
            "repeats": repeats, "processes_at_once": processes,
            "python": platform.python_version(), "numpy": np.__version__,
            "scipy": scipy.__version__, "skfem": skfem.__version__,
            "gmsh": getattr(gmsh, "__version__", "?"), "cpu_count": os.cpu_count(),
            "machine": platform.machine(), "load_average_at_start": load,
            "process_start": "forkserver (preloaded imports)" if quick else "spawn",
            "peak_rss_note": "ru_maxrss of a new process per case run (one task per process); "
                             "includes the imported libraries (rss_import_mb)",
            "statistic": "median over repeats"}


def _git_state() -> dict:
    """HEAD and whether femice/ differs from it (other people edit the tree while this runs)."""
    import subprocess

    def git(*a):
        try:
            return subprocess.run(["git", "-C", str(ROOT), *a], capture_output=True, text=True,
                                  timeout=10).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return None

    return {"head": git("rev-parse", "--short", "HEAD"),
            "femice_changes": git("status", "--porcelain", "--", "femice")}


def _scaling(cases: dict, names: list[str]) -> dict:
    rows = [(n, cases[n]["median"]) for n in names if cases[n]["median"]]
    return {"cases": [n for n, _ in rows],
            "n_particles": [m["n_particles"] for _, m in rows],
            "n_elements": [m["n_elements"] for _, m in rows],
            "n_steps": [m["n_steps"] for _, m in rows],
            "total_s": [m["timings"]["total"] for _, m in rows],
            "loop_s": [m["timings"]["loop"] for _, m in rows],
            "setup_s": [m["timings"]["setup"] for _, m in rows],
            "peak_rss_mb": [m["peak_rss_mb"] for _, m in rows],
            "rss_import_mb": [m["rss_import_mb"] for _, m in rows],
            "exponent_total": _slope([m["n_particles"] for _, m in rows],
                                     [m["timings"]["total"] for _, m in rows]),
            "exponent_peak_rss": _slope([m["n_particles"] for _, m in rows],
                                        [m["peak_rss_mb"] for _, m in rows])}


def _slope(x, y):
    """Least-squares exponent of y ~ x^p over the points (None with fewer than 2)."""
    if len(x) < 2:
        return None
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def _fd_ratio(cases: dict, verbose: bool) -> dict:
    fd_case = cases["cube_295k_fd"]
    if not fd_case["median"]:
        reason = next((r["error"] for r in fd_case["runs"] if "error" in r), "no run")
        if verbose:
            print(f"FE vs FD skipped: {reason}", flush=True)
        return {"skipped": reason}
    fd = fd_case["median"]
    out = {"fd_grid": fd_case["runs"][0].get("grid"), "fd_n_steps": fd["n_steps"],
           "fd_total_s": fd["timings"]["total"], "fd_loop_s": fd["timings"]["loop"],
           "fd_time_per_step_s": fd["time_per_step_s"], "fd_peak_rss_mb": fd["peak_rss_mb"],
           "note": "FD: one run, next to the first cube_295k runs; FE: median of the repeats "
                   "(against cube_295k with OpenBLAS at its default threads, as the FD run, and "
                   "against cube_295k_blas1)"}
    for ref in ("cube_295k", "cube_295k_blas1"):
        fe = cases[ref]["median"]
        if not fe:
            continue
        out[f"vs_{ref}"] = {
            "fe_total_s": fe["timings"]["total"], "fe_loop_s": fe["timings"]["loop"],
            "fe_n_steps": fe["n_steps"], "fe_time_per_step_s": fe["time_per_step_s"],
            "ratio_fd_over_fe_total": fd["timings"]["total"] / fe["timings"]["total"],
            "ratio_fd_over_fe_loop": fd["timings"]["loop"] / fe["timings"]["loop"],
            "ratio_fd_over_fe_per_step": fd["time_per_step_s"] / fe["time_per_step_s"]}
    return out


def _count(spec: dict) -> int:
    return spec["sections"].get("particles", {}).get("count", 30000)


def _profile_summary(prof: dict, base_median: dict) -> dict:
    t = base_median["timings"] if base_median else prof["timings_profiled_s"]
    slowest = max(("meshing", "seeding", "setup", "loop"), key=lambda k: t[k])
    return {"case": "cube_295k", "slowest_phase": slowest,
            "phase_times_unprofiled_median_s": {k: t[k] for k in PHASES},
            "phase_times_profiled_s": {k: prof["timings_profiled_s"][k] for k in PHASES},
            "n_steps": prof["n_steps"], "n_elements": prof["n_elements"],
            "n_particles": prof["n_particles"],
            "top15_cumulative": prof["phases"][slowest]["top15_cumulative"],
            "phases": prof["phases"]}


def _plot_scaling(sc: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = np.asarray(sc["n_particles"], dtype=float)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    ax = axes[0]
    ax.loglog(n, sc["total_s"], "o-", label="total")
    ax.loglog(n, sc["loop_s"], "s--", label="time loop")
    ax.loglog(n, sc["setup_s"], "^:", label="setup")
    if len(n):
        ref = sc["total_s"][0] * n / n[0]
        ax.loglog(n, ref, "k-", lw=0.6, alpha=0.5, label="∝ N")
    ax.set_xlabel("particles N")
    ax.set_ylabel("wall time [s]")
    ax.set_title(f"5 cm cube, default mesh rule (total ~ N^{sc['exponent_total'] or 0:.2f})")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    ax = axes[1]
    ax.loglog(n, sc["peak_rss_mb"], "o-", color="C3", label="peak RSS")
    ax.loglog(n, np.subtract(sc["peak_rss_mb"], sc["rss_import_mb"]), "s--", color="C4",
              label="peak - after imports")
    ax.legend()
    for x, y, e in zip(n, sc["peak_rss_mb"], sc["n_elements"]):
        ax.annotate(f"{e // 1000}k tets", (x, y), textcoords="offset points", xytext=(4, -10),
                    fontsize=8)
    ax.set_xlabel("particles N")
    ax.set_ylabel("peak RSS [MB]")
    ax.set_title("peak memory per run (fresh process)")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def format_table(out: dict) -> str:
    """The medians as a plain-text table, plus the comparisons."""
    cols = ("meshing", "seeding", "setup", "loop", "loop_matrix", "loop_solve", "loop_particles",
            "loop_snapshots", "finish", "total", "output")
    head = (f"{'case':16s} {'rep':>3s} {'particles':>9s} {'tets':>7s} {'steps':>5s} {'cg/st':>5s} "
            + " ".join(f"{c.replace('loop_', 'l.'):>8s}" for c in cols) + f" {'ms/step':>7s} {'peakMB':>7s}")
    lines = ["median wall times [s] (l. = inside the loop; output = Result.save, not in total)",
             head, "-" * len(head)]
    for name, c in out["cases"].items():
        m = c["median"]
        if not m:
            err = next((r.get("error") for r in c["runs"] if "error" in r), "failed")
            lines.append(f"{name:16s} {err}")
            continue
        lines.append(f"{name:16s} {c['repeats']:3d} {m['n_particles']:9d} {m['n_elements']:7d} "
                     f"{m['n_steps']:5.0f} {m['cg_iterations_mean']:5.1f} "
                     + " ".join(f"{m['timings'][k]:8.2f}" for k in cols)
                     + f" {1e3 * m['time_per_step_s']:7.1f} {m['peak_rss_mb']:7.0f}")
    sd = out["cases"].get("cube_295k", {}).get("median", {}).get("setup_detail")
    if sd:
        lines.append("cube_295k setup detail [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in sd.items()))
    for name in ("cube_295k", "scale_1M"):
        pm = out["cases"].get(name, {}).get("median", {})
        if pm.get("peak_rss_after_mb"):
            lines.append(f"{name} peak RSS [MB] after imports {pm['rss_import_mb']:.0f}, "
                         + ", ".join(f"{k} {v:.0f}" for k, v in pm["peak_rss_after_mb"].items())
                         + f", run {pm['rss_after_run_mb']:.0f}, save {pm['peak_rss_mb']:.0f}")
    sc = out["scaling"]
    if sc["cases"]:
        lines.append(f"scaling exponents (cube, default mesh rule): total ~ N^{sc['exponent_total']:.2f}, "
                     f"peak RSS ~ N^{sc['exponent_peak_rss']:.2f}")
    nv = out["ratios"]["fe_vs_naive"]
    if "error" in nv:
        lines.append(f"FE vs naive skfem: failed ({nv['error']})")
    else:
        lines.append(f"FE vs naive skfem ({nv['n_elements']} tets, {nv['n_steps']} steps): femice "
                     f"{1e3 * nv['fe_step_median_s']:.2f} ms/step, naive "
                     f"{1e3 * nv['naive_step_median_s']:.1f} ms/step (assembly "
                     f"{1e3 * nv['naive_assembly_per_step_s']:.1f}, spsolve "
                     f"{1e3 * nv['naive_solve_per_step_s']:.1f}) -> naive/FE = "
                     f"{nv['ratio_naive_over_fe']:.1f}x; max |T_fe - T_naive| = "
                     f"{nv['max_abs_diff_K']:.2e} K")
    fd = out["ratios"]["fe_vs_fd"]
    if "skipped" in fd:
        lines.append(f"FE vs FD: skipped ({fd['skipped']})")
    else:
        for ref in ("cube_295k", "cube_295k_blas1"):
            if f"vs_{ref}" in fd:
                r = fd[f"vs_{ref}"]
                lines.append(f"FD ({fd['fd_n_steps']:.0f} steps) / FE {ref} ({r['fe_n_steps']:.0f} "
                             f"steps): total {r['ratio_fd_over_fe_total']:.2f}x, loop "
                             f"{r['ratio_fd_over_fe_loop']:.2f}x, per step "
                             f"{r['ratio_fd_over_fe_per_step']:.2f}x")
    bl = out["blas_threads"]
    if "skipped" in bl:
        lines.append(f"OpenBLAS threads: skipped ({bl['skipped']})")
    else:
        for cname, c in bl["conditions"].items():
            s = c["step_median_s"]
            lines.append(f"one mid-run FE step of cube_295k ({c['cg_iterations']} CG it.), "
                         f"{c['extra_busy_processes']} extra busy processes: "
                         + ", ".join(f"{k} BLAS thread(s) {1e3 * v:.1f} ms" for k, v in s.items())
                         + (f" -> ratio {c['ratio_default_over_1']:.2f}x"
                            if "ratio_default_over_1" in c else ""))
        if "cube_295k_runs" in bl:
            r = bl["cube_295k_runs"]["loop_solve"]
            lines.append(f"cube_295k loop_solve: default threads {r['default']:.2f} s vs 1 thread "
                         f"{r['1 thread']:.2f} s ({r['ratio']:.2f}x)")
    st = out.get("seeding_thin")
    if st is not None:
        from validation.bench_seeding import format_seeding

        lines.append(f"seeding: failed ({st['error']})" if "error" in st else format_seeding(st))
    p = out["profile"]
    lines.append(f"profile of cube_295k, slowest phase '{p['slowest_phase']}' "
                 f"(top-15 cumulative in the JSON under profile.top15_cumulative)")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="tiny sizes, same structure")
    ap.add_argument("--repeats", type=int, default=None, help="repeats per case (default 3)")
    ap.add_argument("--out", default=None, help="output folder (default validation/results)")
    ap.add_argument("--processes", type=int, default=None, help="cases at the same time")
    ap.add_argument("--p2-cube", action="store_true",
                    help="also cube_295k with P2 (many minutes at full size)")
    ap.add_argument("--seeding", action="store_true",
                    help="only the thin-shape seeding comparison (bench_seeding.json)")
    a = ap.parse_args(argv)
    out_dir = a.out if a.out is not None else (RESULTS if not a.quick else None)
    if a.seeding:
        run_seeding(quick=a.quick, out_dir=out_dir)
        return 0
    run_bench(quick=a.quick, repeats=a.repeats, out_dir=out_dir, processes=a.processes,
              p2_cube=a.p2_cube or None)
    return 0


if __name__ == "__main__":
    # re-enter through the package so the spawned workers pickle validation.bench.*
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))
    from validation.bench import main as _main

    sys.exit(_main())
