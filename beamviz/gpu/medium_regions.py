"""The media regions of the surface pass's light legs: every boundary between media of
different σt, as the shading pass models it for analytic transmittance (passes/
surface_media.glsl). A box is a box; a sphere is the convex polytope of its tessellation
(which is what the CPU traces); a medium bounded by a mesh cannot be done that way, and the
reason says so, so the caller keeps the CPU's surface shading.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from beamviz.gpu.layouts import MAX_MEDIUM_REGIONS, REGION_BOX, REGION_POLYTOPE
from beamviz.raycast import MISS, RayEngine
from beamviz.scene import model as m
from beamviz.scene.prepare import NULL, PreparedScene

#: Entries of one block of the convexity check in `_polytope` (8 MB of float64).
_POLYTOPE_BLOCK = 1 << 20

_LABEL_RE = re.compile(r"^(shape|medium)\[(\d+)\]")


@dataclass(frozen=True)
class MediumRegion:
    """The inside of one medium boundary, as the shading pass sees it.

    kind : REGION_BOX or REGION_POLYTOPE.
    lo, hi : (3,) float64, box corners (box); for a polytope `lo` is its centre.
    radius : radius of a sphere about `lo` that holds the polytope (0 for a box).
    sigma_t : (3,) float64, σt inside minus σt outside, 1/m.
    planes : (P, 4) float64, (unit outward normal, offset from the centre); inside where
        n·(x - lo) <= offset (empty for a box).
    label : the boundary surface's label, e.g. "medium[0].box" or "shape[2]".
    """

    kind: int
    lo: np.ndarray
    hi: np.ndarray
    radius: float
    sigma_t: np.ndarray
    planes: np.ndarray
    label: str


def _polytope(
    tris: np.ndarray, normals: np.ndarray, center: np.ndarray, label: str
) -> tuple[np.ndarray, float] | str:
    """Planes (P, 4) and a bounding radius of the convex solid bounded by `tris`, or why the
    triangles are not one."""
    rel = tris - center
    offsets = np.einsum("tc,tc->t", normals, rel[:, 0])
    vertices = np.unique(rel.reshape(-1, 3), axis=0)  # a mesh's corners are shared
    radius = float(np.linalg.norm(vertices, axis=1).max())
    tol = 1e-9 * radius
    not_convex = f"{label} does not bound a convex solid around its centre"
    if np.any(offsets <= 0):
        return not_convex
    # Every corner inside every face's plane, checked a block of planes at a time: the whole
    # (corners x planes) table of a 5120-face icosphere would be 600 MB at once.
    block = max(1, _POLYTOPE_BLOCK // len(vertices))
    for first in range(0, len(normals), block):
        planes = slice(first, first + block)
        if np.any(vertices @ normals[planes].T > offsets[None, planes] + tol):
            return not_convex
    return np.concatenate([normals, offsets[:, None]], axis=1), radius * (1.0 + 1e-5)


def _inside_mesh(tris: np.ndarray, point: np.ndarray) -> bool:
    """Parity of the crossings of a ray from `point` with the closed surface `tris`."""
    engine = RayEngine(tris)
    direction = np.array([0.5773502691896258, 0.5831237718815221, 0.5714910599372694])
    direction /= np.linalg.norm(direction)
    extent = float(np.ptp(tris.reshape(-1, 3), axis=0).max()) or 1.0
    origin = np.asarray(point, float)[None].copy()
    crossings = 0
    for _ in range(len(tris) + 1):
        t, tri = engine.intersect(origin, direction[None])
        if tri[0] == MISS:
            break
        crossings += 1
        origin = origin + direction * (t[0] + 1e-7 * extent)
    return crossings % 2 == 1


def medium_regions(prepared: PreparedScene) -> tuple[tuple[MediumRegion, ...], str | None]:
    """The regions whose chords give a light leg's optical depth, or why there are none.

    Every surface whose two sides hold media of different σt bounds a region. Boundaries of
    NULL material (medium boxes, a sphere of fog) are crossed by light legs, so they must be
    modelled: boxes and spheres (convex polytopes) can be; meshes cannot, and the reason
    says so. Grid media are left to the light-space deep shadow maps. Opaque boundaries
    (diffuse, mirror, dielectric)
    stop every leg that would cross them (the shadow test), so with the camera outside them
    no seen point lies inside and they add nothing: they are dropped. With the camera inside
    one they are modelled like the rest. The camera is the prepared scene's; a pass whose
    camera moves into an opaque closed shape later keeps the regions chosen here.

    Returns
    -------
    regions : tuple of MediumRegion (empty when a reason is given)
    reason : None, or why this scene's light legs cannot be done analytically
    """
    return regions_seen_from(boundary_regions(prepared), prepared)


@dataclass(frozen=True)
class BoundaryRegion:
    """A boundary between media of different σt, as `medium_regions` models it, before the
    camera is placed: `region` (or why it cannot be one), whether it is opaque, and how to
    tell whether a point is inside it (`inside`)."""

    region: MediumRegion | str
    opaque: bool
    inside: Callable[[np.ndarray], bool]


def boundary_regions(prepared: PreparedScene) -> tuple[BoundaryRegion, ...] | str:
    """The camera-independent part of `medium_regions` (the polytopes' planes are the costly
    part), or why a boundary cannot be modelled."""
    scene = prepared.scene
    surfaces = prepared.surfaces
    media = prepared.media
    # Grid media vary inside their box: their part of a light leg comes from the light-space
    # deep shadow maps (passes/surface_grid.glsl), so here they count as vacuum.
    sigma = np.concatenate([media.sigma_t_uniform, np.zeros((1, 3))])  # index -1: vacuum
    out: list[BoundaryRegion] = []
    for s, label in enumerate(surfaces.labels):
        back, front = surfaces.back_medium[s], surfaces.front_medium[s]
        diff = sigma[back] - sigma[front]
        if not np.any(diff != 0):
            continue
        mask = prepared.triangle_surface == s
        tris, normals = prepared.triangles[mask], prepared.triangle_normal[mask]
        match = _LABEL_RE.match(label)
        assert match is not None, f"unexpected surface label {label!r}"
        index = int(match.group(2))
        if match.group(1) == "medium":
            geometry: object = scene.media[index].box
        else:
            geometry = scene.shapes[index].geometry
        region: MediumRegion | str
        inside: Callable[[np.ndarray], bool]
        if isinstance(geometry, m.AABB | m.BoxShape):
            lo, hi = np.asarray(geometry.min, float), np.asarray(geometry.max, float)
            inside = functools.partial(_inside_box, lo, hi)
            region = MediumRegion(REGION_BOX, lo, hi, 0.0, diff, np.zeros((0, 4)), label)
        elif isinstance(geometry, m.Sphere):
            center = np.asarray(geometry.center, float)
            poly = _polytope(tris, normals, center, label)
            if isinstance(poly, str):
                return poly
            planes, radius = poly
            inside = functools.partial(_inside_planes, center, planes)
            region = MediumRegion(REGION_POLYTOPE, center, center, radius, diff, planes, label)
        else:
            inside = functools.partial(_inside_mesh, tris)
            region = (
                f"{_side_names(prepared, s)} bounded by the mesh of {label}: light-leg "
                "transmittance through a mesh boundary has no analytic form on the GPU"
            )
        out.append(BoundaryRegion(region, bool(surfaces.kind[s] != NULL), inside))
    return tuple(out)


def regions_seen_from(
    boundaries: tuple[BoundaryRegion, ...] | str, prepared: PreparedScene
) -> tuple[tuple[MediumRegion, ...], str | None]:
    """`medium_regions` for `prepared`'s camera, from its `boundary_regions`."""
    if isinstance(boundaries, str):
        return (), boundaries
    eye = prepared.camera.position
    regions: list[MediumRegion] = []
    for boundary in boundaries:
        if boundary.opaque and not boundary.inside(eye):
            continue  # opaque, and the camera outside it: no visible leg crosses it
        if isinstance(boundary.region, str):
            return (), boundary.region
        regions.append(boundary.region)
    if len(regions) > MAX_MEDIUM_REGIONS:
        raise ValueError(
            f"{prepared.scene.source}: {len(regions)} medium boundaries "
            f"({', '.join(r.label for r in regions)}) exceed the surface pass's cap of "
            f"{MAX_MEDIUM_REGIONS}; render with the CPU surface shading or merge media"
        )
    return tuple(regions), None


def single_interval_sigma_t(regions: tuple[MediumRegion, ...]) -> np.ndarray | None:
    """σt (3,) inside the one region the camera rays can meet, where every pixel ray's optical
    depth is then σt times its length inside that region: None where that does not hold.

    `regions` are `regions_seen_from`'s, for the camera. It holds for one region of σt ≥ 0
    (σt inside minus outside): boxes and polytopes are convex, so a ray crosses the region
    in one interval at most; and the outside is vacuum wherever a camera ray goes, since a
    medium outside it would need a boundary of its own, which would be a second region or an
    opaque one the camera is outside of (and so never crossed by a camera ray). The beam
    pass then reads one texel per pixel instead of the optical-depth layers (passes/
    beams.glsl CAMERA_INTERVAL; BENCHMARKS.md "Camera optical depth in the beam
    fragment"). With no region at all (no homogeneous medium, or only grids) it is zero."""
    if not regions:
        return np.zeros(3)
    if len(regions) != 1 or np.any(regions[0].sigma_t < 0):
        return None
    return np.asarray(regions[0].sigma_t, float)


def _inside_box(lo: np.ndarray, hi: np.ndarray, point: np.ndarray) -> bool:
    return bool(np.all((point > lo) & (point < hi)))


def _inside_planes(center: np.ndarray, planes: np.ndarray, point: np.ndarray) -> bool:
    return not np.any(planes[:, :3] @ (point - center) > planes[:, 3])


def _side_names(prepared: PreparedScene, surface: int) -> str:
    """What lies on each side of a surface, for messages, e.g.
    "medium 'fog' (inside) and vacuum (outside) are"."""
    names = prepared.media.names

    def name(i: int) -> str:
        return f"medium {names[i]!r}" if i >= 0 else "vacuum"

    inside = name(int(prepared.surfaces.back_medium[surface]))
    outside = name(int(prepared.surfaces.front_medium[surface]))
    return f"{inside} (inside) and {outside} (outside) are"
