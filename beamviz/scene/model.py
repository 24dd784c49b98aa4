"""The authored scene: frozen dataclasses holding exactly what a scene file says, with units.

Nothing here is derived; `beamviz.scene.prepare` computes render-time values (σt, albedo,
triangles, bounds). World unit = 1 m, colours are linear RGB triples.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, Literal

Vec3 = tuple[float, float, float]
RGB = tuple[float, float, float]

KERNELS = ("box", "epanechnikov")
BEAM_WIDTHS = ("fixed", "adaptive")


@dataclass(frozen=True)
class Film:
    """Output image size in pixels. Image row 0 is the top of the picture."""

    width: int = 256
    height: int = 256


@dataclass(frozen=True)
class Camera:
    """Camera. `fov` is the vertical field of view in degrees. A thin lens of `lens_radius` m
    (0: pinhole) focuses at `focus_distance` m along the view axis (default: the distance to
    look_at)."""

    position: Vec3 = (0.0, 1.0, 4.0)
    look_at: Vec3 = (0.0, 1.0, 0.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    fov: float = 40.0
    lens_radius: float = 0.0
    focus_distance: float | None = None


@dataclass(frozen=True)
class RenderSettings:
    """Progressive photon beam settings.

    passes : number of progressive passes.
    beams_per_pass : light paths traced per pass (each leaves one beam per medium segment).
    radius : initial (pass 1) beam radius r_1 in metres.
    alpha : radius reduction parameter in (0, 1]; 1 freezes the radius (biased mode).
    max_bounces : scattering events (medium or surface) allowed on a light path; 0 keeps only
        the beams leaving the lights, i.e. exact single scattering.
    camera_depth : mirror and dielectric events allowed on a camera path (reflections and
        refractions the camera sees through); 0 stops camera rays at the first visible
        surface. Independent of max_bounces, which counts light-path events.
    seed : base seed; pass i draws from the stream (seed, i).
    kernel : 1D blur kernel, "box" (1/(2r)) or "epanechnikov" (3(1-u²/r²)/(4r)).
    jitter : jitter the pixel sample inside each pixel every pass (anti-aliasing).
    dsm_resolution : texels of the GPU's deep shadow map across the longer image side at
        pass 1 (grid media only); the map refines as the radius shrinks.
    dsm_slices : depth samples of that map at pass 1.
    surface_radius : initial (pass 1) radius r_1 of the surface photons' 2D kernel in metres;
        None (the default) takes SURFACE_RADIUS_FRACTION of the scene's extent (prepare.py).
    surface_alpha : the surface photons' radius reduction in (0, 1]: r_{i+1}² = r_i² (i+α)/(i+1).
    beam_width : "fixed" (every beam has the radius r_1 at pass 1) or "adaptive" (each beam
        its own pass-1 width from its photon differential, docs/theory.md §7;
        shoot/differentials.py).
    beam_width_min, beam_width_max : the clamp [r_min, r_max] of the adaptive widths in
        metres; None (the default) takes radius / ADAPTIVE_WIDTH_SPAN and
        radius · ADAPTIVE_WIDTH_SPAN (`adaptive_width_range`).
    """

    passes: int = 64
    beams_per_pass: int = 10000
    radius: float = 0.02
    alpha: float = 0.8
    max_bounces: int = 16
    camera_depth: int = 8
    seed: int = 1
    kernel: str = "box"
    jitter: bool = True
    dsm_resolution: int = 64
    dsm_slices: int = 64
    surface_radius: float | None = None
    surface_alpha: float = 0.75
    beam_width: str = "fixed"
    beam_width_min: float | None = None
    beam_width_max: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """Every setting by its [render] key (`scene.load.render_settings` reads it back)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


# Default clamp of the adaptive beam widths: within this factor of the fixed radius either way.
ADAPTIVE_WIDTH_SPAN = 4.0


def adaptive_width_range(settings: RenderSettings) -> tuple[float, float]:
    """[r_min, r_max] of the adaptive beam widths at pass 1, m (`RenderSettings`)."""
    low, high = settings.beam_width_min, settings.beam_width_max
    return (settings.radius / ADAPTIVE_WIDTH_SPAN if low is None else low,
            settings.radius * ADAPTIVE_WIDTH_SPAN if high is None else high)


@dataclass(frozen=True)
class PointLight:
    """Isotropic point light; `power` is its flux in W, so its intensity is power/(4π)."""

    position: Vec3
    power: RGB
    type: Literal["point"] = "point"


@dataclass(frozen=True)
class SpotLight:
    """Spot light of uniform intensity power/(2π(1-cos θ)) inside a hard-edged cone.

    `cone_angle` is the half-angle θ in degrees; `power` is the flux into the cone in W.
    """

    position: Vec3
    direction: Vec3
    cone_angle: float
    power: RGB
    type: Literal["spot"] = "spot"


@dataclass(frozen=True)
class DirectionalLight:
    """Parallel light of `irradiance` (W/m², measured normal to `direction`) that enters the
    scene through a disk (the aperture) of `aperture_radius` m centred at `aperture_center`,
    perpendicular to the direction. Total flux = irradiance·π·radius²."""

    direction: Vec3
    irradiance: RGB
    aperture_center: Vec3
    aperture_radius: float
    type: Literal["directional"] = "directional"


Light = PointLight | SpotLight | DirectionalLight


@dataclass(frozen=True)
class AABB:
    """Axis-aligned box, corners in metres."""

    min: Vec3
    max: Vec3


@dataclass(frozen=True)
class HomogeneousMedium:
    """Homogeneous medium. Coefficients in 1/m; `g` is the Henyey–Greenstein asymmetry
    (g > 0 scatters forward). Bounded by `box`, or (box = None) by the interior of the closed
    shape(s) that name it."""

    name: str
    sigma_a: RGB
    sigma_s: RGB
    g: float = 0.0
    box: AABB | None = None
    type: Literal["homogeneous"] = "homogeneous"


@dataclass(frozen=True)
class NoiseDensity:
    """Procedural density: fractal value noise in [0, 1] on a `resolution` grid, remapped as
    max(0, (noise - threshold) / (1 - threshold)) so smoke has empty gaps."""

    seed: int = 1
    resolution: tuple[int, int, int] = (32, 32, 32)
    frequency: float = 4.0  # noise cells across the box
    octaves: int = 3
    threshold: float = 0.3


@dataclass(frozen=True)
class GridMedium:
    """Heterogeneous medium: σa(x) = sigma_a·density(x), σs(x) = sigma_s·density(x) inside
    `box`, with the density a (nx, ny, nz)-indexed float32 grid from a .npy file (`file`,
    relative to the scene) or from procedural noise, trilinearly interpolated between voxel
    centres. Extinction must be grey (sigma_a + sigma_s equal in all channels): delta
    tracking then needs one majorant."""

    name: str
    sigma_a: RGB
    sigma_s: RGB
    box: AABB
    g: float = 0.0
    file: str | None = None
    noise: NoiseDensity | None = None
    type: Literal["grid"] = "grid"


Medium = HomogeneousMedium | GridMedium


@dataclass(frozen=True)
class Diffuse:
    """Lambertian reflector of the given albedo (each channel in [0, 1])."""

    albedo: RGB = (0.8, 0.8, 0.8)
    type: Literal["diffuse"] = "diffuse"


@dataclass(frozen=True)
class Mirror:
    """Perfect specular reflector."""

    type: Literal["mirror"] = "mirror"


@dataclass(frozen=True)
class Dielectric:
    """Smooth dielectric interface (Fresnel reflection and refraction); `ior` is inside/outside."""

    ior: float = 1.5
    type: Literal["dielectric"] = "dielectric"


@dataclass(frozen=True)
class NullMaterial:
    """An invisible interface: only a medium boundary."""

    type: Literal["null"] = "null"


Material = Diffuse | Mirror | Dielectric | NullMaterial


@dataclass(frozen=True)
class Quad:
    """Rectangle of `size` = (w, h) m centred at `center`, facing `normal`. `tangent` gives the
    direction of the w edge (default: any vector perpendicular to the normal)."""

    center: Vec3
    normal: Vec3
    size: tuple[float, float]
    tangent: Vec3 | None = None
    type: Literal["quad"] = "quad"


@dataclass(frozen=True)
class Sphere:
    """Sphere (tessellated for ray casting and rasterization alike)."""

    center: Vec3
    radius: float
    type: Literal["sphere"] = "sphere"


@dataclass(frozen=True)
class BoxShape:
    """Axis-aligned box solid."""

    min: Vec3
    max: Vec3
    type: Literal["box"] = "box"


@dataclass(frozen=True)
class MeshShape:
    """Triangle mesh from an OBJ/PLY file (path relative to the scene file), transformed by
    scale, then rotate (Euler XYZ degrees), then translate."""

    file: str
    translate: Vec3 = (0.0, 0.0, 0.0)
    scale: Vec3 = (1.0, 1.0, 1.0)
    rotate: Vec3 = (0.0, 0.0, 0.0)
    type: Literal["mesh"] = "mesh"


Geometry = Quad | Sphere | BoxShape | MeshShape


@dataclass(frozen=True)
class Shape:
    """A surface: geometry, material, and the medium (by name) that fills it if it is closed."""

    geometry: Geometry
    material: Material = field(default_factory=Diffuse)
    interior: str | None = None


@dataclass(frozen=True)
class Scene:
    """A whole authored scene. `source` names where it came from (for error messages);
    `base_dir` is where relative mesh paths are resolved."""

    film: Film = field(default_factory=Film)
    camera: Camera = field(default_factory=Camera)
    render: RenderSettings = field(default_factory=RenderSettings)
    lights: tuple[Light, ...] = ()
    media: tuple[Medium, ...] = ()
    shapes: tuple[Shape, ...] = ()
    source: str = "<dict>"
    base_dir: str = "."
