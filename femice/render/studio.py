r"""The Mitsuba scene of the ``photo`` view: the ice, its bubbles and milky core, a studio.

What is in the scene (all lengths in metres, as the result folder has them):

* the ice: the container's surface as a smooth dielectric, refractive index
  1.309 (ice at 589 nm; Warren and Brandt 2008, J. Geophys. Res. 113, D14220)
  against air, normals outward;
* the bubbles: every bubble's ellipsoid (its semi-axes and orientation from the
  result) merged into one mesh, each an air-in-ice interface (index 1.0 inside,
  the ice outside; the ice's medium is their exterior);
* the cloudy core: a heterogeneous medium inside the ice, from the dissolved-air
  field.  The field is a gas volume fraction :math:`\phi` and a micro-bubble radius
  :math:`a` per voxel; read as spheres of radius :math:`a`, their number density is
  :math:`n = \phi / (4/3 \pi a^3)`, each meets light with the cross-section
  :math:`Q_{ext} \pi a^2`, and the extinction coefficient is

  .. math::  \sigma_t = n \, Q_{ext} \, \pi a^2 = \frac{3 \phi Q_{ext}}{4 a}

  (van de Hulst 1957, *Light Scattering by Small Particles*, Sec. 2.4; for bubbles
  much larger than the wavelength :math:`Q_{ext} \to 2`, the extinction paradox).
  Air bubbles in ice hardly absorb (single-scattering albedo ~1: ice absorbs
  ~0.01-0.1 /m in the visible, Warren and Brandt 2008, against the hundreds per
  metre of extinction here) and scatter forward, Henyey-Greenstein
  :math:`g \approx 0.8` (Mullen and Warren 1988, J. Geophys. Res. 93, 8403: g =
  0.75-0.85 for bubbles in lake ice).  The radius is the field's own
  (``micro_radius``: the gas-weighted mean of the particles' micro-bubbles); where
  the field has none, the scene's ``bubbles.cloud_radius`` (73 um: the bubbles that
  make ice milky are too small to be seen one by one, tens to hundreds of
  micrometres across; Carte 1961, Proc. Phys. Soc. 77, 757; Bari and Hallett 1974,
  J. Glaciol. 13, 489); an option sets one radius for all.  With :math:`Q_{ext} = 2`
  the coefficient is :math:`3 \phi / (2 a)`; the issue's
  :math:`3 \phi Q_{ext} / (2 a)` multiplies by :math:`Q_{ext}` once more (twice too
  large).  Voxels below the scene's
  ``air.clear_threshold`` are clear ice (the gas fraction below which femice calls
  ice clear);
* a studio: a dim environment that carries the lights itself, a large soft key,
  a rim and a backdrop glow (one emitter that Mitsuba importance-samples by power),
  or the user's HDR file; a dark diffuse floor under the ice for the contact
  shadow; the camera framed from the bounds.

The grid sits on voxel centres: its box starts half a voxel before the first
centre.  It is zeroed outside the container and cropped to its non-zero voxels
(plus one zero layer), so rays do not step through empty voxels; the medium's
``has_spectral_extinction`` is off (on, it underflows to black outside the box).
The extinction is capped at an optical depth of :data:`MAX_VOXEL_DEPTH` per voxel:
a denser voxel is opaque already, and the cap bounds the majorant that delta
tracking pays for in every voxel.  Shadow rays cannot cross the dielectric
surface, so the medium does not sample the emitters (``sample_emitters`` off):
light reaches the core through refracted paths only, the source of its grain.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import OutputError
from . import _common as c

__all__ = ["extinction_coefficient", "ice_mesh", "bubble_mesh", "medium_grid", "extinction_grid",
           "build_scene",
           "ICE_IOR", "Q_EXT", "ALBEDO", "HG_G"]

ICE_IOR = 1.309          # ice at 589 nm (Warren and Brandt 2008)
AIR_IOR = 1.000277       # air at 589 nm, 15 C
Q_EXT = 2.0              # extinction efficiency, large-sphere limit (van de Hulst 1957)
ALBEDO = 1.0             # single-scattering albedo of air bubbles in ice
HG_G = 0.8               # Henyey-Greenstein asymmetry (Mullen and Warren 1988)
FLOOR_ALBEDO = 0.04
MAX_VOXEL_DEPTH = 2.0    # extinction capped at this optical depth per voxel (see the notes)


def extinction_coefficient(gas_fraction, radius, q_ext=Q_EXT):
    r"""Extinction coefficient [1/m] of monodisperse spheres: :math:`3 \phi Q_{ext} / (4 a)`.

    Parameters
    ----------
    gas_fraction : float or array
        Volume fraction of the spheres (dimensionless).
    radius : float
        Sphere radius a [m].
    q_ext : float
        Extinction efficiency (cross-section / geometric cross-section).
    """
    if not radius > 0:
        raise OutputError(f"photo: bubble radius must be > 0 m, got {radius!r}")
    return 3.0 * np.asarray(gas_fraction, float) * float(q_ext) / (4.0 * float(radius))


# --------------------------------------------------------------------------- #
# geometry
# --------------------------------------------------------------------------- #
def _signed_volume(verts, faces) -> float:
    a, b, cc = (verts[faces[:, k]] for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, cc)).sum() / 6.0)


def ice_mesh(data):
    """(vertices (n, 3), faces (m, 3), normals (n, 3)) of the container, outward."""
    surf = data.surface
    verts = np.asarray(surf.points, float)
    faces = np.asarray(surf.faces).reshape(-1, 4)[:, 1:].astype(np.int64)
    normals = np.asarray(surf.point_data["Normals"], float)
    if _signed_volume(verts, faces) < 0:  # inward winding: flip it and its normals
        faces = faces[:, ::-1].copy()
        normals = -normals
    # the vertex normals must agree with the winding (VTK's split normals may not)
    a, b, cc = (verts[faces[:, k]] for k in range(3))
    fn = np.cross(b - a, cc - a)
    agree = np.zeros(len(verts))
    np.add.at(agree, faces.ravel(), np.repeat(np.einsum("ij,ij->i", fn, normals[faces[:, 0]]), 3))
    if (agree < 0).sum() > 0.5 * len(verts):
        normals = -normals
    return verts, faces, normals


def bubble_mesh(data, *, subdivisions: int = 2):
    """(vertices, faces, normals) of every bubble's ellipsoid in one mesh, outward."""
    from ..export import ellipsoid_mesh

    b = data.bubble_arrays
    if len(b["center"]) == 0:
        return None
    verts, faces = ellipsoid_mesh(b["center"], b["axes"], b["rotation"],
                                  subdivisions=subdivisions, preserve_volume=True)
    # the normal of the ellipsoid R diag(axes) u at the unit-sphere point u: R (u / axes)
    n_b = len(b["center"])
    uv = (verts.reshape(n_b, -1, 3) - b["center"][:, None])
    local = np.einsum("nji,nvj->nvi", b["rotation"], uv)            # R^T (v - c)
    normal = np.einsum("nij,nvj->nvi", b["rotation"], local / b["axes"][:, None] ** 2)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    return verts, faces, normal.reshape(-1, 3)


def medium_grid(data, clear_below=None):
    """The gas fraction on the voxels inside the container, cropped to its non-zero box.

    Voxels below ``clear_below`` (default: the scene's ``air.clear_threshold``, the
    gas fraction below which ice is clear) are clear: their air stays dissolved or
    in bubbles too few to see.

    Returns
    -------
    None, or (grid (nx, ny, nz) float, box_lo (3,), box_size (3,))
        ``grid`` indexed [i, j, k] = x, y, z with one zero layer around the non-zero
        voxels; the box spans the voxels' full extent (half a voxel beyond the first
        and last centres) [m].
    """
    got = _cropped(data, clear_below)
    return None if got is None else got[0]


def extinction_grid(data, *, q_ext=Q_EXT, radius=None, clear_below=None):
    r"""The extinction coefficient [1/m] on the cropped grid of :func:`medium_grid`.

    :math:`\sigma_t = 3 \phi Q_{ext} / (4 a)` per voxel, with the field's own
    micro-bubble radius :math:`a` (``micro_radius``, the gas-weighted mean radius of
    the particles' micro-bubbles; :meth:`femice.airfield.AirField.scattering`); where
    the field has no radius (0, e.g. a folder written before femice stored it), the
    scene's ``bubbles.cloud_radius``.  ``radius`` given: that one radius everywhere.

    Returns
    -------
    None, or (sigma (nx, ny, nz) float, box_lo (3,), box_size (3,))
    """
    got = _cropped(data, clear_below)
    if got is None:
        return None
    (phi, box_lo, box_size), a = got
    fallback = data.cloud_radius if radius is None else float(radius)
    extinction_coefficient(1.0, fallback, q_ext)  # checks the radius
    if radius is not None:
        a = np.full_like(phi, fallback)
    a = np.where(a > 0, a, fallback)
    from ..airfield import AirField

    sigma = AirField(density=phi, origin=box_lo, spacing=0.0, radius=0.0,
                     micro_radius=a).scattering(q_ext)
    return sigma, box_lo, box_size


def _cropped(data, clear_below=None):
    """((gas fraction, box_lo, box_size), micro_radius) cropped alike, or None."""
    f = data.field_arrays
    dens = np.where(np.isfinite(f["density"]), f["density"], 0.0).clip(min=0.0)
    limit = data.clear_threshold if clear_below is None else float(clear_below)
    dens = np.where(dens >= limit, dens, 0.0)
    nz = np.argwhere(dens > 0)
    if len(nz) == 0:
        return None
    centres = f["origin"] + f["spacing"] * nz
    inside = _inside(data, centres)
    dens = dens.copy()
    dens[tuple(nz[~inside].T)] = 0.0
    nz = nz[inside]
    if len(nz) == 0:
        return None
    lo = np.maximum(nz.min(axis=0) - 1, 0)
    hi = np.minimum(nz.max(axis=0) + 2, dens.shape)
    box = (slice(lo[0], hi[0]), slice(lo[1], hi[1]), slice(lo[2], hi[2]))
    grid = dens[box]
    box_lo = f["origin"] + f["spacing"] * (lo - 0.5)
    a = f.get("micro_radius", np.zeros_like(dens))[box]
    return (grid, box_lo, f["spacing"] * np.asarray(grid.shape, float)), np.where(grid > 0, a, 0.0)


def _inside(data, points) -> np.ndarray:
    """Points inside the container surface (VTK), or within a particle spacing of a particle."""
    import pyvista as pv
    from scipy.spatial import cKDTree

    try:
        sel = pv.PolyData(np.asarray(points, float)).select_interior_points(
            data.surface, check_surface=False)
        return np.asarray(sel.point_data["selected_points"]).astype(bool)
    except Exception:  # an open or odd surface
        dist, _ = cKDTree(np.asarray(data.particles.points, float)).query(points, k=1)
        return dist <= data.spacing


# --------------------------------------------------------------------------- #
# the scene
# --------------------------------------------------------------------------- #
def _mesh(mi, name, verts, faces, normals, props):
    m = mi.Mesh(name, len(verts), len(faces), has_vertex_normals=True, props=props)
    p = mi.traverse(m)
    p["vertex_positions"] = np.ascontiguousarray(verts, np.float32).ravel()
    p["faces"] = np.ascontiguousarray(faces, np.uint32).ravel()
    p["vertex_normals"] = np.ascontiguousarray(normals, np.float32).ravel()
    p.update()
    return m


AMBIENT = 0.2  # radiance of the studio's environment (its zenith; the horizon 0.3 x)
#: studio lights in the environment: (direction from the ice, half-width [rad], radiance).
#: Large and soft: light reaches the core only along refracted paths that happen to
#: leave the ice towards a light (no shadow ray crosses the dielectric), so a small
#: bright light makes each such path a speck.  Against the earlier small lights (key
#: 0.35 rad at 6, rim 0.15 rad at 14, ambient 0.08) these have about the same power
#: and a quarter of their relative noise (measured on the sphere mould, 32 spp).
STUDIO = (((-0.9, -1.0, 1.3), 0.8, 1.0),    # key: a large softbox, front left, above
          ((1.0, 1.4, 0.8), 0.45, 1.2),     # rim: behind right
          ((0.0, 1.0, 0.25), 0.9, 0.8))     # a broad backdrop behind the ice


def _studio_environment(mi, brightness=None, height=256):
    """A lat-long studio: a dim vertical gradient, a key, a rim and a backdrop glow.

    The lights are in the environment map (importance-sampled by Mitsuba as one
    emitter) rather than separate area lights: next-event estimation then picks
    them by their power, which keeps the floor's noise low.  Pixel (row, col) of
    Mitsuba's map looks along ``(sin t sin p, sin t cos p, cos t)`` in femice's z-up
    frame (t = pi (row + 1/2) / h, p = 2 pi (col + 1/2) / w) under the x rotation
    of :func:`_scene`.
    """
    brightness = AMBIENT if brightness is None else brightness
    h, w = int(height), 2 * int(height)
    t = (np.arange(h) + 0.5) / h * np.pi
    p = (np.arange(w) + 0.5) / w * 2 * np.pi
    d = np.stack([np.sin(t)[:, None] * np.sin(p)[None], np.sin(t)[:, None] * np.cos(p)[None],
                  np.cos(t)[:, None] * np.ones(w)[None]], axis=-1)
    up = d[..., 2]
    rgb = brightness * np.where(up >= 0, 0.3 + 0.7 * up, 0.15 * (1 + up))
    for direction, width, radiance in STUDIO:
        k = np.asarray(direction, float) / np.linalg.norm(direction)
        ang = np.arccos(np.clip(d @ k, -1, 1))
        rgb = rgb + radiance / (1 + (ang / width) ** 8)  # a soft-edged disc
    rgb = rgb[..., None] * np.array([0.96, 0.98, 1.0])
    return mi.Bitmap(rgb.astype(np.float32))


def build_scene(mi, data, *, size, ior, radius, q_ext, albedo, g, environment, max_depth,
           clear_below=None, similarity=True):
    """The Mitsuba scene (see the module notes); ``similarity``: the cloud's forward
    scattering by the similarity relation (van de Hulst 1980, *Multiple Light
    Scattering*; Zhao, Ramamoorthi and Bala 2014, ACM TOG 33, 104): isotropic scattering with the
    reduced coefficient ``sigma (1 - g)``.  It keeps the diffusion of light through an
    optically thick medium (the sphere mould's bubbles sit at a median optical depth
    of 25 inside its cloud) and needs 1 / (1 - g) = 5 x fewer scattering events per
    path: on the sphere mould at 32 spp the core's mean brightness moved by 2 % and
    the noise fell by a fifth."""
    T = mi.ScalarTransform4f
    lo, hi = data.bounds
    centre, extent = data.centre, data.extent
    objects = {"type": "scene",
               "integrator": {"type": "volpath", "max_depth": int(max_depth), "rr_depth": 12}}
    # camera: the bounding sphere fills the shorter side
    fov = 28.0
    d = c.VIEW_DIR / np.linalg.norm(c.VIEW_DIR)
    dist = 0.5 * extent / np.sin(np.radians(fov / 2)) * 1.05
    target = centre - np.array([0.0, 0.0, 0.06 * (hi[2] - lo[2])])
    objects["sensor"] = {
        "type": "perspective", "fov": fov, "fov_axis": "smaller",
        "near_clip": 1e-3 * extent, "far_clip": 1e3 * extent,
        "to_world": T().look_at(origin=(target + dist * d).tolist(), target=target.tolist(),
                                up=[0, 0, 1]),
        "film": {"type": "hdrfilm", "width": int(size[0]), "height": int(size[1]),
                 "pixel_format": "rgb"},
        "sampler": {"type": "independent", "sample_count": 1}}
    # lights
    env_rot = T().rotate([1, 0, 0], 90)  # Mitsuba's environment maps are y-up; femice is z-up
    if environment is not None:
        env = Path(environment)
        if not env.is_file():
            raise OutputError(f"{env}: no such environment map (an .exr or .hdr file)")
        objects["environment"] = {"type": "envmap", "filename": str(env), "to_world": env_rot}
    else:
        objects["environment"] = {"type": "envmap", "bitmap": _studio_environment(mi),
                                  "to_world": env_rot}
    objects["floor"] = {
        "type": "rectangle",
        "to_world": T().translate([float(centre[0]), float(centre[1]),
                                   float(lo[2]) - 1e-4 * extent]) @ T().scale(40.0 * extent),
        "bsdf": {"type": "diffuse",
                 "reflectance": {"type": "rgb", "value": [FLOOR_ALBEDO] * 3}}}
    # the ice, its medium and its bubbles
    medium = None
    grid = extinction_grid(data, q_ext=q_ext, radius=radius, clear_below=clear_below)
    if grid is not None:
        sigma, box_lo, box_size = grid
        dx = float(box_size[0] / sigma.shape[0])
        if similarity:
            sigma, g = sigma * (1.0 - g), 0.0
        sigma = np.minimum(sigma, MAX_VOXEL_DEPTH / dx)
        medium = mi.load_dict({
            "type": "heterogeneous", "has_spectral_extinction": False, "sample_emitters": False,
            "albedo": float(albedo), "scale": 1.0,
            "phase": {"type": "hg", "g": float(g)},
            "sigma_t": {"type": "gridvolume", "filter_type": "trilinear",
                        "grid": mi.VolumeGrid(np.ascontiguousarray(
                            sigma.transpose(2, 1, 0)[..., None], np.float32)),
                        "to_world": T().translate(box_lo.tolist()) @ T().scale(box_size.tolist())}})
    props = mi.Properties()
    props["bsdf"] = mi.load_dict({"type": "dielectric", "int_ior": float(ior),
                                  "ext_ior": AIR_IOR})
    if medium is not None:
        props["interior"] = medium
    objects["ice"] = _mesh(mi, "ice", *ice_mesh(data), props)
    bm = bubble_mesh(data)
    if bm is not None:
        props = mi.Properties()
        props["bsdf"] = mi.load_dict({"type": "dielectric", "int_ior": AIR_IOR,
                                      "ext_ior": float(ior)})
        if medium is not None:
            props["exterior"] = medium
        objects["bubbles"] = _mesh(mi, "bubbles", *bm, props)
    try:
        return mi.load_dict(objects)
    except Exception as e:  # Mitsuba raises RuntimeError on a bad file or mesh
        raise OutputError(f"photo: Mitsuba could not build the scene ({e})") from None
