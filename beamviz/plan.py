"""Which effects a prepared scene calls for, and why; the renderer follows this plan.

The plan is derived from the prepared scene alone, so a scene never pays for a stage it does
not contain, and `beamviz info` can say what will be simulated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from beamviz.raycast import MISS
from beamviz.scene.prepare import (
    DIELECTRIC,
    DIFFUSE,
    LIGHT_DIRECTIONAL,
    LIGHT_POINT,
    LIGHT_SPOT,
    MIRROR,
    PreparedScene,
)
from beamviz.tracing import walk


@dataclass(frozen=True)
class Effect:
    on: bool
    why: str


@dataclass(frozen=True)
class Plan:
    """One `Effect` per stage."""

    photon_beams: Effect
    multiple_scattering: Effect
    surface_direct_light: Effect
    medium_attenuation: Effect
    heterogeneous_media: Effect
    shadow_maps: Effect
    depth_of_field: Effect
    surface_photons: Effect
    camera_paths: Effect

    def stages(self) -> dict[str, Effect]:
        return dict(self.__dict__)

    def describe(self) -> str:
        lines = []
        for name, effect in self.__dict__.items():
            lines.append(f"{name.replace('_', ' '):22s} {'on ' if effect.on else 'off'}  "
                         f"{effect.why}")
        return "\n".join(lines)


STAGES = tuple(Plan.__dataclass_fields__)


def plan_for(prepared: PreparedScene) -> Plan:
    media = prepared.media
    names = media.names
    scattering = [n for n, s in zip(names, media.scatters, strict=True) if s]
    lit = bool(np.any(prepared.lights.power > 0))
    if not names:
        beams = Effect(False, "the scene has no medium")
    elif not scattering:
        beams = Effect(False, "every medium only absorbs (σs = 0): nothing scatters light")
    elif not lit:
        beams = Effect(False, "every light has zero power")
    else:
        beams = Effect(True, f"scattering media: {', '.join(scattering)}")

    max_b = prepared.settings.max_bounces
    has_scatterer = bool(scattering) or bool(np.any(prepared.surfaces.kind == DIFFUSE))
    if not beams.on:
        multi = Effect(False, "no photon beams are traced")
    elif max_b == 0:
        multi = Effect(False, "max_bounces = 0: single scattering only")
    elif not has_scatterer:
        multi = Effect(False, "nothing scatters a second time")
    else:
        multi = Effect(True, f"up to {max_b} scattering events per light path")

    diffuse = int(np.sum(prepared.surfaces.kind == DIFFUSE))
    surface = (Effect(True, f"{diffuse} diffuse surface(s), shadow rays to "
                            f"{prepared.lights.count} light(s)")
               if diffuse else Effect(False, "no diffuse surface"))
    attenuating = [n for n, st in zip(names, media.sigma_t, strict=True) if np.any(st > 0)]
    atten = (Effect(True, f"transmittance through {', '.join(attenuating)}")
             if attenuating else Effect(False, "no medium attenuates"))
    grids = [n for n, h in zip(names, media.heterogeneous, strict=True) if h]
    s = prepared.settings
    hetero = (Effect(True, f"grid media {', '.join(grids)}: delta tracking; progressive deep "
                           f"shadow maps on the GPU ({s.dsm_resolution} texels, "
                           f"{s.dsm_slices} slices) for the camera and each light")
              if grids else
              Effect(False, "every medium is homogeneous: no deep shadow maps are built"))
    kinds = {LIGHT_POINT: "point: cube map", LIGHT_SPOT: "spot: perspective map",
             LIGHT_DIRECTIONAL: "directional: orthographic map"}
    if surface.on:
        needed = sorted({kinds[int(k)] for k in prepared.lights.kind})
        shadows = Effect(True, f"one per light on the GPU ({'; '.join(needed)})")
    else:
        shadows = Effect(False, "no diffuse surface receives direct light")
    cam = prepared.camera
    dof = (Effect(True, f"thin lens of radius {cam.lens_radius:g} m focused at "
                        f"{cam.focus_distance:g} m, one lens sample per pass")
           if cam.lens_radius > 0 else Effect(False, "pinhole camera (lens_radius = 0)"))
    specular = int(np.sum(np.isin(prepared.surfaces.kind, (MIRROR, DIELECTRIC))))
    photons = _surface_photons(prepared, diffuse=diffuse, specular=specular,
                               scattering=scattering, lit=lit)
    return Plan(beams, multi, surface, atten, hetero, shadows, dof, photons,
                _camera_paths(prepared, specular))


PROBE_RAYS = 128  # pixel rays along each image side that look for visible delta surfaces
_PROBED: dict[int, tuple[PreparedScene, np.ndarray]] = {}  # the last views probed, by id
PROBES_KEPT = 4


def visible_specular(prepared: PreparedScene) -> np.ndarray:
    """Indices of the mirror and dielectric surfaces the camera sees directly, probed with
    up to PROBE_RAYS² pixel-centre rays (through null surfaces and medium boundaries). The
    plan is made every pass, so the answer is kept for the last few prepared views."""
    kept = _PROBED.get(id(prepared))
    if kept is not None and kept[0] is prepared:
        return kept[1]
    seen = _probe(prepared)
    _PROBED[id(prepared)] = (prepared, seen)
    while len(_PROBED) > PROBES_KEPT:
        _PROBED.pop(next(iter(_PROBED)))
    return seen


def _probe(prepared: PreparedScene) -> np.ndarray:
    cam = prepared.camera
    xs = np.linspace(0.5, cam.width - 0.5, min(cam.width, PROBE_RAYS))
    ys = np.linspace(0.5, cam.height - 0.5, min(cam.height, PROBE_RAYS))
    x, y = np.meshgrid(xs, ys)
    directions = cam.directions_at(x.ravel(), y.ravel())
    origins = np.broadcast_to(cam.position, directions.shape)
    seen = walk(prepared, origins, directions, np.full(len(directions), prepared.camera_medium))
    hit = seen.end_triangle[seen.end_triangle != MISS]
    surf = np.unique(prepared.triangle_surface[hit])
    return surf[np.isin(prepared.surfaces.kind[surf], (MIRROR, DIELECTRIC))]


def _camera_paths(prepared: PreparedScene, specular: int) -> Effect:
    """Camera rays go on through the mirrors and dielectrics the camera sees
    (beamviz/camera_paths.py); none of that work is done when none is seen."""
    depth = prepared.settings.camera_depth
    if depth == 0:
        return Effect(False, "camera_depth = 0: camera rays stop at the first surface")
    if not specular:
        return Effect(False, "no mirror or dielectric surface")
    seen = visible_specular(prepared)
    if len(seen) == 0:
        return Effect(False, f"the camera sees none of the {specular} mirror/dielectric "
                             "surface(s)")
    kinds = {MIRROR: "mirror", DIELECTRIC: "dielectric"}
    labels = [f"{prepared.surfaces.labels[i]} ({kinds[int(prepared.surfaces.kind[i])]})"
              for i in seen]
    return Effect(True, f"up to {depth} specular events per camera path, through "
                        f"{', '.join(labels)}")


def _surface_photons(prepared: PreparedScene, *, diffuse: int, specular: int,
                     scattering: list[str], lit: bool) -> Effect:
    """Surface photons carry the light on diffuse surfaces that the direct term cannot see:
    whatever arrives after a scattering event (a medium collision, a diffuse bounce, a mirror
    or a dielectric; beamviz/shoot/shooter.py). Every such event counts towards max_bounces,
    so with max_bounces = 0 no photon can arrive indirectly; with a diffuse surface and
    max_bounces ≥ 1 one always can (light bounces off the diffuse surfaces themselves)."""
    s = prepared.settings
    if not diffuse:
        return Effect(False, "no diffuse surface")
    if not lit:
        return Effect(False, "every light has zero power")
    if s.max_bounces == 0:
        return Effect(False, "max_bounces = 0: light reaches surfaces only directly (a mirror "
                             "or dielectric counts as a bounce)")
    via = ["diffuse interreflection"]
    if scattering:
        via.append(f"in-scattering from {', '.join(scattering)}")
    if specular:
        via.append(f"caustics via {specular} mirror/dielectric surface(s)")
    return Effect(True, f"indirect light on {diffuse} diffuse surface(s): {'; '.join(via)}; "
                        f"2D kernel, radius {prepared.surface_radius:.3g} m, "
                        f"α = {s.surface_alpha:g}")
