"""The time loop: the paper's Figure 2, once per step, until every particle is ice.

    1. heat step (FE or the FD grid reference)                       Sec. 4.1
    2. particles read temperature, u_p = P u; T < T_f -> ice;        Sec. 4.1
       freeze time, growth direction, front speed (femice.front)
    3. dissolved gas: the physical model (femice.gas.physical:      Sec. 4.2
       rejection, diffusion, nucleation, bubble growth) or the
       paper's Alg. 1 (femice.gas.paper, Eq. 4); femice.gas.registry
    4. per-cell ice fraction W -> alpha for the next heat step       Eq. 2-3
    then, at snapshots and at the end:
    5. states clear / cloudy / bubble and the bubbles                Table 1, Eq. 5-6
    6. the cloud field on a regular grid                             Sec. 4.4

The gas state does not feed back into the heat, so states and bubbles are
evaluated only when a frame is taken; with the physical gas model the frames are
rewritten at the end from the final ice (``PhysicalGas.finalised``): each shows the
particles frozen by then with their final state and the bubbles enclosed by then, so
the last frame is the final result.

Time steps are adaptive: a step is sized so that no node changes by more than
``solver.max_temperature_change`` and the median freezing particle's isotherm
moves at most one particle spacing; a step that overshoots twice the limit is
redone at half the length.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .airfield import cloud_field
from .geometry.container import Container, container_volume, mesh_container
from .errors import FemiceError
from .expansion import expansion
from .front import DeferredFront, detect_freezing, front_from_history
from .gas.registry import make_gas_model
from .geometry.particles import (ICE, MESH_PER_SPACING, Particles, neighbour_graph,
                                 seed_particles, spacing_for_count)
from .records import Progress, Snapshot
from .result import Result
from .run_summary import summarise, warn_if_no_bubbles
from .scene import Scene
from .heat.nucleation import Nucleation
from .heat.wall_layer import held_walls, wall_layer
from .heat.walls import wall_condition

__all__ = ["run", "build_solver"]



def build_solver(kind: str, container: Container, scene: Scene, particles: Particles,
                 elem: np.ndarray, bary: np.ndarray):
    """The heat solver registered as ``kind`` (:data:`femice.heat.SOLVERS`), ready to step."""
    from .heat import make_solver

    return make_solver(kind, container, scene, particles.x, elem, bary)


def _gas_steps(gas, released, particles) -> None:
    """Step the gas model with the steps :class:`femice.front.DeferredFront` released (each
    with its phase then), after storing their centred front speeds and directions."""
    for ev, ice, dt, t in released:
        particles.front_speed[ev.index] = ev.speed
        particles.direction[ev.index] = ev.direction
        gas.step(ice, ev, dt, t)


def _levels(n: int) -> np.ndarray:
    return np.linspace(0.0, 1.0, n) if n > 1 else np.array([1.0] if n == 1 else [])


def _checked_inputs(scene, container):
    """The scene ``run()`` may use: validated, the container checked against it, limits met.

    ``scene`` is a :class:`Scene` (hand-built ones included: it is rebuilt through
    :func:`femice.scene.validated_scene`) or a path to a scene TOML file.  A given
    ``container`` must be a :class:`Container` meshed for this scene: its
    ``ContainerSpec`` must equal the scene's ``container`` section key by key, and for
    a file its volume must match the file's within 5 %.  Then the particle resolution
    and the memory estimate are checked (:func:`femice.limits.check_run_limits`) before
    anything is meshed.

    Raises
    ------
    SceneError
        Naming the key (or ``container=``) and what was expected.
    """
    import dataclasses
    import os

    from .geometry.container import container_extent
    from .errors import SceneError
    from .limits import check_run_limits
    from .scene import load_scene, validated_scene

    scene = load_scene(scene) if isinstance(scene, (str, os.PathLike)) else validated_scene(scene)
    if container is not None:
        if not isinstance(container, Container):
            raise SceneError(f"container=: expected a femice Container, got "
                             f"{type(container).__name__}")
        for f in dataclasses.fields(scene.container):
            if f.name == "wall":      # thermal, not geometry: the mesh does not depend on it
                continue
            mine, theirs = getattr(container.spec, f.name), getattr(scene.container, f.name)
            if mine != theirs:
                raise SceneError(f"container=: meshed for container.{f.name} = {mine!r}, but the "
                                 f"scene has {theirs!r}; mesh this scene's container instead")
        if scene.container.shape == "file":
            v = container_volume(scene)
            if abs(container.volume - v) > 0.05 * v:
                raise SceneError(f"container=: its mesh holds {container.volume:.4g} m^3 but "
                                 f"{scene.container_file()} encloses {v:.4g} m^3 (another file?)")
        volume = container.volume
        extent = container.bounds[1] - container.bounds[0]
    else:
        volume = container_volume(scene)
        extent = container_extent(scene)
    ps = scene.particles
    s = ps.spacing if ps.spacing > 0 else spacing_for_count(volume, ps.count)
    h = 0.0 if container is not None else (scene.container.mesh_size or MESH_PER_SPACING * s)
    check_run_limits(scene, volume=volume, extent=extent, spacing=s, mesh_size=h)
    return scene


def _run_with_bar(scene, container) -> "Result":
    """:func:`run` with femice's progress bar on stderr."""
    from ._progress import RunProgress

    bar = RunProgress()
    result = None
    try:
        result = run(scene, progress=bar, container=container)
    finally:
        bar.close(result is not None, result and result.summary["freeze_time_s"])
    return result


def _step_limit_error(scene: Scene, *, t_sim: float, frozen: float, dt: float,
                      spacing: float) -> FemiceError:
    """The error for ``solver.max_steps`` reached, with advice matching the cause.

    A Robin wall whose Biot number over one particle spacing, ``Bi = h s / k``, is far
    above 1 holds its surface at the air temperature: it behaves as a Dirichlet wall.
    Its boundary term then dominates the right-hand side, and a CG tolerance relative
    to that leaves the interior unconverged: the default cube with every wall at
    ``h = 1e11`` stalls at 57.7 % frozen with 373 s steps (t = 21 days), while
    ``cg_rtol = 1e-13`` or Dirichlet walls freeze it in 90 s.  Otherwise the step
    control is the limit.
    """
    head = (f"solver.max_steps = {scene.solver.max_steps} reached at t = {t_sim:.4g} s with "
            f"{100 * frozen:.1f}% frozen (last step {dt:.3g} s)")
    stiff = [(tag, bi) for tag, bi in held_walls(scene, spacing) if np.isfinite(bi)]
    if stiff:
        tag, bi = max(stiff, key=lambda x: x[1])
        h = wall_condition(scene, tag).h
        return FemiceError(f"{head}: freezer.{tag}.h = {h:g} W/(m^2 K) gives a Biot number h*s/k = "
                           f"{bi:.3g} over a particle spacing, so that wall behaves as a "
                           f"Dirichlet wall and its huge boundary term swamps the solver "
                           f"tolerance; set freezer.{tag}.type = \"dirichlet\" (the same "
                           "physics), or lower solver.cg_rtol")
    return FemiceError(f"{head}; raise solver.max_steps or solver.max_temperature_change")


def run(scene: Scene | str | os.PathLike[str], *,
        progress: Callable[[Progress], object] | bool | None = None,
        container: Container | None = None) -> Result:
    """Freeze the scene's water and return the result.

    Parameters
    ----------
    scene : Scene, str or os.PathLike
        A scene (validated again here, so a hand-built one is checked too) or the path of
        a scene TOML file (see :func:`femice.load_scene`).
    progress : callable or bool, optional
        Called with a :class:`Progress` after every accepted step; True shows a progress
        bar on stderr (tqdm on a terminal, a line every 5 s in a log).
    container : Container, optional
        A mesh to reuse (its shape must match the scene); meshed from the scene if omitted.

    Returns
    -------
    Result

    Examples
    --------
    >>> import femice
    >>> scene = femice.default_scene().replaced(particles={"count": 2000})
    >>> result = femice.run(scene)
    >>> result.summary["n_ice"] == result.summary["n_particles"]
    True
    """
    if progress is True or progress is False:  # a bar (tqdm on a terminal) or nothing
        return _run_with_bar(scene, container) if progress else run(scene, container=container)
    if progress is not None and not callable(progress):
        from .errors import UsageError

        raise UsageError(f"progress = {progress!r}: expected a callable, True (a progress bar) "
                         "or None")
    scene = _checked_inputs(scene, container)
    timings = {}
    wall0 = time.perf_counter()
    container, particles, elem, bary = _container_and_particles(scene, container, timings)
    t0 = time.perf_counter()
    setup = _precompute(scene, container, particles, elem, bary)
    timings["setup"] = time.perf_counter() - t0
    loop = _TimeLoop(scene, container, particles, setup, progress, wall0)
    timings["loop"] = loop.run()
    timings.update({f"loop_{k}": v for k, v in loop.tl.items()})
    t0 = time.perf_counter()
    g, fld = _finish(scene, container, particles, setup, loop)
    # model.expansion: where the 9 % went, after the run, from the freeze times
    exp = expansion(scene, container, particles, setup.graph) if setup.graph is not None else None
    timings["finish"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - wall0
    summary = summarise(scene, container, particles, setup.solver, g, fld, timings,
                        is_ice=loop.is_ice, air0=loop.air0, t_sim=loop.t_sim, n_steps=loop.step,
                        n_rejected=loop.rejected, iterations=loop.iterations)
    if loop.nuc.record is not None:
        summary["nucleation"] = loop.nuc.record
    if exp is not None:
        summary["expansion"] = exp.summary()
    warn_if_no_bubbles(scene, summary, particles.front_speed)
    return Result(scene=scene, container=container, particles=particles, state=g.state,
                  bubbles=g.bubbles, field=fld, snapshots=loop.snapshots, summary=summary,
                  solver=setup.solver, timings=timings)


def _container_and_particles(scene: Scene, container: Container | None, timings: dict):
    """Mesh the container (unless given) and seed the particles (steps before the loop).

    Returns the container, the :class:`Particles` and each particle's element and
    barycentric coordinates; ``timings`` gets ``meshing`` and ``seeding`` [s].
    """
    t0 = time.perf_counter()
    volume = container_volume(scene) if container is None else container.volume
    ps = scene.particles
    s_guess = ps.spacing if ps.spacing > 0 else spacing_for_count(volume, ps.count)
    if container is None:
        h = scene.container.mesh_size or MESH_PER_SPACING * s_guess
        container = mesh_container(scene, mesh_size=h)
    timings["meshing"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    x, s, elem, bary = seed_particles(container, ps, volume=container.volume)
    particles = Particles.create(x, spacing=s, volume=container.volume / len(x),
                                 temperature=scene.water.initial_temperature,
                                 air_content=scene.water.dissolved_air())
    timings["seeding"] = time.perf_counter() - t0
    return container, particles, elem, bary


@dataclass
class _Setup:
    """What the loop needs, computed once before it (particles never move)."""

    solver: object                  #: the heat solver (femice.heat)
    layer: object                   #: the wall boundary layer (femice.heat.wall_layer) or None
    held: np.ndarray | None         #: (n,) bool particles the layer freezes, or None
    gas: object                     #: the gas model (femice.gas)
    history: tuple | None           #: (indptr, indices) of the neighbour graph, "history"
    graph: tuple | None             #: (indptr, indices), kept for model.expansion
    deferred: DeferredFront | None  #: the centred front estimate, "centred"


def _precompute(scene: Scene, container: Container, particles: Particles, elem: np.ndarray,
                bary: np.ndarray) -> _Setup:
    """Heat solver, wall layer, neighbour graph, gas model and front estimate, once."""
    x, s, ps = particles.x, particles.spacing, scene.particles
    solver = build_solver(scene.solver.kind, container, scene, particles, elem, bary)
    # the paper heat model's walls held at their temperature: the boundary layer below the
    # mesh, exactly (femice.heat.wall_layer)
    held_tags = [t for t, _ in held_walls(scene, s)] if scene.model.kind == "paper" else []
    layer = (wall_layer(container, scene, x, solver.wall_held_particles(held_tags), held_tags)
             if held_tags else None)
    held = layer.mask(len(x)) if layer is not None and layer.n else None
    graph = neighbour_graph(x, ps.neighbour_radius * s)
    gas = make_gas_model(scene.air_model(), scene, particles, graph)
    # model.front_speed = "history": speed and direction from the neighbours' freeze times;
    # "centred": from all neighbours' freeze times, the gas step waiting until they are known
    method = scene.front_speed_method()
    history = (graph[0], graph[1]) if method == "history" else None
    deferred = DeferredFront(x, graph[0], graph[1]) if method == "centred" else None
    kept = (graph[0], graph[1]) if scene.model.expansion else None
    del graph  # the model owns what it keeps of it (1M particles: 27M pairs)
    return _Setup(solver=solver, layer=layer, held=held, gas=gas, history=history,
                  graph=kept, deferred=deferred)


class _TimeLoop:
    """The time loop (module notes): heat step, freezing, gas step, frames, until all is ice.

    Holds the loop's state: the phase ``is_ice``, the particle temperatures before and
    after a step, the step ``dt`` [s], the simulated time ``t_sim`` [s], the counts of
    steps and rejected steps, CG iterations, the frames, and the loop's timings ``tl``.
    """

    def __init__(self, scene: Scene, container: Container, particles: Particles,
                 setup: _Setup, progress, wall0: float):
        sv = self.sv = scene.solver
        self.scene, self.particles, self.setup = scene, particles, setup
        self.solver, self.gas = setup.solver, setup.gas
        self.progress, self.wall0 = progress, wall0
        self.s = particles.spacing
        n = self.n = particles.n
        self.is_ice = np.zeros(n, dtype=bool)
        self.T_old = particles.temperature   # the temperature before the step (in place)
        self.T_new = np.empty(n)
        self.Tf = scene.model.freezing_point
        m = scene.model
        extent = float(np.min(container.bounds[1] - container.bounds[0]))
        dt = sv.dt_initial or 0.1 * self.s * self.s / max(m.alpha_ice, m.alpha_water)
        self.dt_max = sv.dt_max or 0.02 * extent ** 2 / min(m.alpha_ice, m.alpha_water)
        self.dt = min(dt, self.dt_max)
        self.air0 = float(particles.air.sum())
        self.levels = _levels(scene.output.snapshots)
        self.snapshots = []
        self.tl = {"matrix": 0.0, "solve": 0.0, "particles": 0.0, "gas": 0.0, "snapshots": 0.0}
        self.iterations = []
        self.t_sim, self.step, self.rejected, self.n_ice, self.next_level = 0.0, 0, 0, 0, 0
        #: supercooled water until ice nucleates (femice.heat.nucleation)
        self.nuc = Nucleation(scene, self.solver)

    def run(self) -> float:
        """Step until every particle is ice; return the loop's wall time [s]."""
        loop0 = time.perf_counter()
        if len(self.levels) and self.levels[0] == 0.0:
            self.frame()
            self.next_level = 1
        self.solver.set_phase(self.is_ice)
        while self.n_ice < self.n:
            if self.step >= self.sv.max_steps:
                raise _step_limit_error(self.scene, t_sim=self.t_sim,
                                        frozen=float(self.is_ice.mean()), dt=self.dt,
                                        spacing=self.s)
            st = self.solver.step(self.dt)
            self.tl["matrix"] += st.t_matrix
            self.tl["solve"] += st.t_solve
            if st.du_max > 2 * self.sv.max_temperature_change and self.dt > 1e-6:
                self.solver.undo()   # overshot twice the limit: redo at half the step
                self.dt *= 0.5
                self.rejected += 1
                continue
            shrink = self.nuc.overshoot(self.solver, self.dt) if self.nuc.supercooled else None
            if shrink is not None:
                self.solver.undo()   # far past T_n: redo shorter, to nucleate at T_n
                self.dt *= shrink
                self.rejected += 1
                continue
            self.accept(st)
        return time.perf_counter() - loop0

    def accept(self, st) -> None:
        """After an accepted heat step: freezing, the gas step, phase, time, frames."""
        self.iterations.append(st.iterations)
        c0 = time.perf_counter()
        if self.nuc.supercooled and self.nuc.reached():
            self.gas.slush(self.nuc.nucleate(self.solver, t=self.t_sim + self.dt, dt=self.dt))
        ev, dt_next = self.freezing(st)
        c1 = time.perf_counter()
        if self.setup.deferred is None:
            self.gas.step(self.is_ice, ev, self.dt, self.t_sim + self.dt)
        else:
            _gas_steps(self.gas, self.setup.deferred.push(ev, self.dt, self.t_sim + self.dt),
                       self.particles)
        self.tl["gas"] += time.perf_counter() - c1
        self.T_old[:] = self.T_new
        self.solver.set_phase(self.is_ice)
        self.t_sim += self.dt
        self.step += 1
        self.tl["particles"] += time.perf_counter() - c0
        while (self.next_level < len(self.levels)
               and self.n_ice / self.n >= self.levels[self.next_level] - 1e-12):
            self.frame()
            self.next_level += 1
        if self.progress is not None:
            self.progress(Progress(step=self.step, time=self.t_sim, dt=self.dt,
                                   frozen_fraction=self.n_ice / self.n,
                                   wall_time=time.perf_counter() - self.wall0))
        self.dt = min(dt_next, self.dt_max)

    def freezing(self, st):
        """Particles that froze in the step (paper step 2) and the next step's length.

        Their freeze time, front speed and growth direction (femice.front; from the
        front's history where asked, the wall layer's exact freeze where it holds), and
        ``is_ice`` / ``phase`` updated.  The next step keeps every node's change near
        ``solver.max_temperature_change`` and the median front within one spacing.
        Supercooled water (no ice nucleated yet) does not freeze.
        """
        p, setup, dt, t_sim = self.particles, self.setup, self.dt, self.t_sim
        self.solver.particle_temperature(out=self.T_new)
        ice = self.is_ice if setup.held is None else self.is_ice | setup.held
        if self.nuc.supercooled:
            ice = np.ones_like(ice)
        ev = detect_freezing(self.T_old, self.T_new, ice, freezing_point=self.Tf, t=t_sim,
                             dt=dt, gradient=self.solver.particle_gradient)
        limit = self.sv.max_temperature_change
        dt_next = dt * min(2.0, max(0.5, 0.9 * limit / max(st.du_max, 1e-12)))
        if ev.n:
            new = ev.index
            p.freeze_time[new] = ev.time
            if setup.history is not None:   # speed and direction from the front's history
                v_h, d_h = front_from_history(p.x, p.freeze_time, *setup.history, new)
                fit = np.isfinite(v_h)
                ev.speed[fit], ev.direction[fit] = v_h[fit], d_h[fit]
        if setup.held is not None:          # the wall layer's exact freeze (femice.heat.wall_layer)
            wl = setup.layer.events(t_sim, t_sim + dt)
            if wl.n:
                p.freeze_time[wl.index] = wl.time
                ev = ev.joined(wl)
        if ev.n:
            new = ev.index
            p.direction[new] = ev.direction
            p.front_speed[new] = ev.speed
            self.is_ice[new] = True
            p.phase[new] = ICE
            self.n_ice += ev.n
            vmed = float(np.median(ev.speed))
            if vmed > 0:
                dt_next = min(dt_next, max(self.s / vmed, 0.25 * dt))
        return ev, dt_next

    def frame(self) -> None:
        """Append a :class:`Snapshot` of the state now (states and bubbles evaluated)."""
        c0 = time.perf_counter()
        p, solver = self.particles, self.solver
        g = self.gas.state(self.is_ice, p.front_speed)
        self.snapshots.append(Snapshot(
            time=self.t_sim, frozen_fraction=float(self.is_ice.mean()),
            temperature_nodes=solver.u.astype(np.float32),
            W=solver.W.astype(np.float32), alpha=solver.alpha.astype(np.float32),
            phase=p.phase.copy(), air=g.air.astype(np.float32),
            temperature=p.temperature.astype(np.float32),
            state=g.state, bubbles=g.bubbles))
        self.tl["snapshots"] += time.perf_counter() - c0


def _finish(scene: Scene, container: Container, particles: Particles, setup: _Setup,
            loop: _TimeLoop):
    """States, bubbles and the cloud field of the final ice (paper steps 4-6).

    Returns the gas model's final :class:`femice.gas.GasState` and the
    :class:`~femice.airfield.AirField`; the physical model's frames are rewritten as the
    final ice (``finalised``) and the particles' air set to the final gas.
    """
    gas = setup.gas
    if setup.deferred is not None:
        _gas_steps(gas, setup.deferred.flush(), particles)
    gas.finish()
    g = gas.state(loop.is_ice, particles.front_speed)
    if hasattr(gas, "finalised"):   # frames as the final ice (the physical model)
        gas.finalised(loop.snapshots, g)
    particles.air[:] = g.air
    fld = cloud_field(particles.x, g.cloud_gas, g.cloud_radius, bounds=container.bounds,
                      resolution=scene.field.resolution, spacing=particles.spacing,
                      radius=scene.field.radius, particle_volume=particles.volume,
                      balanced=scene.air_model() == "physical",
                      inside=lambda pts: container.locator.locate(pts)[2])
    return g, fld
