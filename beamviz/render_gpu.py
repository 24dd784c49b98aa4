"""The GPU backend: the GPU finds the camera rays' media, draws the surfaces and rasterizes
the beams.

Per pass: the surface pass rasterizes the visible distance; the camera-media pass
rasterizes the invisible medium boundaries with the same camera and turns each pixel's
crossings into its optical-depth layers (gpu/passes/camera_media); the surface pass then
shades the seen surfaces (direct light with shadow maps and transmittance on both legs:
analytic through homogeneous media, light-space deep shadow maps through grids); the beams
are packed eye-relative into a reused instance buffer and the splat
pass draws them, occluded by the surface distance, into an RGBA32F target; the targets are
read back and added to the float64 running sum. Surface photons, where the plan stores
them, are splatted onto the visible diffuse surfaces into the same target
(gpu/passes/surface_photons). What the camera sees through mirrors and dielectrics
is traced on the CPU (beamviz/camera_paths.py) and added to the pass image; the segments up
to the first surface stay rasterized. Scenes whose surface lighting the GPU cannot
do (media bounded by meshes) keep the CPU's camera walk and surface shading (the course's
hybrid "CPU camera tracing" stage). `adopt` takes a new view of the same world, keeping
every GL resource (the viewer's camera moves).

With `estimator="bp2d"` the medium term is the Beam×Point 2D estimate instead: the pass's
volume photons are splatted as discs (gpu/passes/points) in place of the beams, with the
r² radius rule; homogeneous media only, like the CPU estimator it mirrors.
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict

import moderngl
import numpy as np

from beamviz.beams import BeamBatch, PointBatch, SurfacePhotonBatch
from beamviz.camera_paths import check_estimator, specular_image
from beamviz.camera_trace import trace_camera
from beamviz.estimators import registry
from beamviz.gpu.context import create_headless
from beamviz.gpu.grid import GridTextures
from beamviz.gpu.layouts import pack_beams, pack_points, pack_surface_photons
from beamviz.gpu.medium_regions import single_interval_sigma_t
from beamviz.gpu.passes.beams import BeamSplatPass
from beamviz.gpu.passes.camera_media import CameraMediaPass
from beamviz.gpu.passes.grid_maps import GridMapPass
from beamviz.gpu.passes.points import PointSplatPass
from beamviz.gpu.passes.surface_photons import SurfacePhotonPass
from beamviz.gpu.passes.surfaces import SurfacePass
from beamviz.gpu.shaders import ShaderLibrary
from beamviz.gpu.targets import CameraTextures, PassTarget
from beamviz.plan import plan_for
from beamviz.progressive import parallel_radius, relative_widths
from beamviz.scene.camera import PinholeCamera
from beamviz.scene.prepare import PreparedScene
from beamviz.shoot.rng import (
    STREAM_ESTIMATOR,
    STREAM_LIGHT_MAPS,
    STREAM_SHADOW_MAP,
    STREAM_SHADOW_RAYS,
    pass_rng,
)

AHEAD_KEPT = 6  # packed batches kept for coming passes (two passes of three kinds)


def _pack(batch, eye: np.ndarray, prepared: PreparedScene) -> np.ndarray:
    """GPU instance records of a beam, volume-photon or surface-photon batch for `eye`."""
    if isinstance(batch, BeamBatch):
        return pack_beams(batch, eye, prepared.media,
                          relative_widths(batch, prepared.settings))
    if isinstance(batch, PointBatch):
        return pack_points(batch, eye, prepared.media)
    return pack_surface_photons(batch, eye)


class GpuBackend:
    """Evaluates pass images with OpenGL (see the module docstring)."""

    name = "gpu"
    blur_dimension = 1  # Beam×Beam 1D; the estimator's own D otherwise (2 for bp2d)
    needs_points = False  # True for bp2d

    def __init__(self, prepared: PreparedScene, ctx: moderngl.Context | None = None, *,
                 estimator: str = "bb1d", shaders: ShaderLibrary | None = None,
                 gpu_camera: bool = True) -> None:
        """`shaders`: a library whose compiled programs outlive this backend (the viewer's,
        so a camera move compiles nothing); default a library of its own. `gpu_camera`
        False walks the camera rays on the CPU even where the GPU could find their media
        (to compare the two)."""
        chosen = registry.check_supported(estimator, prepared.media, "gpu",  # before any GL
                                          prepared.settings.beam_width)
        check_estimator(estimator, prepared)
        self.estimator = estimator
        self.blur_dimension = chosen.dimension
        self.needs_points = chosen.needs_points
        self.prepared = prepared
        self.camera_paths = plan_for(prepared).camera_paths.on
        self.owns_context = ctx is None
        self.ctx = create_headless() if ctx is None else ctx
        cam = prepared.camera
        self.shaders = ShaderLibrary() if shaders is None else shaders
        self.target = PassTarget(self.ctx, cam.width, cam.height)
        self.camera_textures = CameraTextures(self.ctx, cam.width, cam.height)
        self.grid = GridTextures(self.ctx, prepared) if prepared.media.heterogeneous.any() \
            else None
        self.grid_maps = (GridMapPass(self.ctx, self.shaders, prepared, self.grid)
                          if self.grid is not None else None)
        kernel = prepared.settings.kernel
        self.surface_pass = SurfacePass(self.ctx, self.shaders, prepared)
        self.surface_pass.grid = self.grid
        # One interval of one σt per pixel ray: the beam fragments read a single texel for
        # the camera leg (gpu/medium_regions.py). `adopt` keeps the regions, so this holds.
        interval = (single_interval_sigma_t(self.surface_pass.regions)
                    if self.surface_pass.supported and estimator == "bb1d" else None)
        self.beam_pass = BeamSplatPass(
            self.ctx, self.shaders, kernel=kernel, grid=self.grid,
            adaptive_widths=prepared.settings.beam_width == "adaptive",
            interval_sigma_t=interval, grey=bool(prepared.media.grey.all())) \
            if estimator == "bb1d" else None
        self.point_pass = PointSplatPass(self.ctx, self.shaders, kernel=kernel) \
            if estimator == "bp2d" else None
        self.splat_pass = self.beam_pass or self.point_pass
        self.shadow_maps_built = 0
        # Where the GPU shades the surfaces it also finds the camera rays' medium boundaries,
        # so no pixel ray is walked on the CPU (gpu/passes/camera_media).
        self.camera_media = (CameraMediaPass(self.ctx, self.shaders, prepared,
                                             interval=interval is not None)
                             if self.surface_pass.supported and gpu_camera else None)
        extent = max(prepared.extent, 1e-6)
        self.near, self.far = 1e-4 * extent, 1e4 * extent
        self.stage_seconds: dict[str, float] = defaultdict(float)
        self.surface_photon_pass: SurfacePhotonPass | None = None  # made on first use
        self._ahead: dict[tuple, tuple] = {}  # (id(batch), eye) -> (batch, records)
        self._ahead_lock = threading.Lock()

    @property
    def reads_camera_interval(self) -> bool:
        """Whether the beam pass reads each pixel's `CameraTextures.interval` instead of the
        optical-depth layers (so a CPU walk must upload it)."""
        return self.beam_pass is not None and self.beam_pass.interval_sigma_t is not None

    def render_pass(self, beams: BeamBatch, radius: float, jitter: tuple[float, float],
                    points: PointBatch | None = None, pass_index: int = 1,
                    camera: PinholeCamera | None = None, *,
                    surface_photons: SurfacePhotonBatch | None = None,
                    surface_radius: float = 0.0) -> np.ndarray:
        """Image (H, W, 3) of one pass seen from `camera` (default the scene's; a lens camera
        for depth of field); the medium term splats `beams` (bb1d) or `points` (bp2d);
        `surface_photons` add their indirect light with kernel radius `surface_radius`."""
        p = self.prepared
        cam = p.camera if camera is None else camera
        clock = time.perf_counter
        gpu_surfaces = self.surface_pass.supported
        t0 = clock()
        frame = None
        if self.camera_media is None:
            # The CPU walks the camera rays and shades the surfaces; its shadow rays march
            # grids with a per-pass phase.
            shadow_offset = float(pass_rng(p.settings.seed, pass_index,
                                           STREAM_SHADOW_RAYS).random())
            frame = trace_camera(p, jitter, shade_surfaces=not gpu_surfaces, camera=cam,
                                 shadow_offset=shadow_offset, march_grids=False)
            self.camera_textures.upload(
                frame.walk, p.media.sigma_t_uniform,
                p.media.scatters if self.point_pass is not None else None,
                interval=self.reads_camera_interval)
        t1 = clock()
        if self.grid is not None:
            self.build_grid_maps(pass_index, radius, cam)
        t_maps = clock()
        if self.point_pass is not None:
            points = points if points is not None else PointBatch.concatenate([])
            self.point_pass.upload(self._packed(points, cam))
        else:
            self.beam_pass.upload(self._packed(beams, cam))
        t2 = clock()
        self.surface_pass.draw_visibility(cam, jitter, self.near, self.far)
        if self.camera_media is not None:
            self.camera_media.execute(cam, jitter, self.surface_pass.distance,
                                      self.camera_textures, self.near, self.far)
        self.surface_pass.shade(cam, jitter, self.camera_textures)
        self.target.clear()
        if self.beam_pass is not None:
            self.beam_pass.execute(self.target, self.surface_pass.distance, self.camera_textures,
                                   cam, radius, jitter, self.near, self.far,
                                   parallel_radius=parallel_radius(radius, p.settings.radius))
        else:
            self.point_pass.execute(self.target, self.surface_pass.distance,
                                    self.camera_textures, cam, radius, jitter, self.near,
                                    self.far)
        if surface_photons is not None and len(surface_photons):
            self._splat_surface_photons(surface_photons, surface_radius, cam, jitter)
        self.ctx.finish()
        t3 = clock()
        medium = self.target.read()[..., :3].astype(np.float64)
        if gpu_surfaces:
            surface = self.surface_pass.read_radiance()[..., :3].astype(np.float64)
        else:
            surface = frame.surface.reshape(cam.height, cam.width, 3)
        t4 = clock()
        image = medium + surface
        if self.camera_paths:
            image += self._camera_paths(frame, cam, jitter, beams, radius, pass_index,
                                        surface_photons, surface_radius)
        t5 = clock()
        for stage, seconds in (("camera", t1 - t0), ("grid maps", t_maps - t1),
                               ("upload", t2 - t_maps), ("raster", t3 - t2),
                               ("readback", t4 - t3), ("camera paths", t5 - t4)):
            self.stage_seconds[stage] += seconds
        return image

    def _camera_paths(self, frame, cam: PinholeCamera, jitter: tuple[float, float],
                      beams: BeamBatch, radius: float, pass_index: int,
                      surface_photons: SurfacePhotonBatch | None,
                      surface_radius: float) -> np.ndarray:
        """What the pixels see through mirrors and dielectrics (H, W, 3), traced on the CPU
        from the CPU's walk of the pixel rays (beamviz/camera_paths.py): the course's hybrid
        camera tracing, next to the rasterized primary segments."""
        p = self.prepared
        grids = p.media.heterogeneous.any()
        if frame is None or grids:  # the paths need the primary rays' walk (and grid depth)
            march = float(pass_rng(p.settings.seed, pass_index, STREAM_ESTIMATOR).random())
            frame = trace_camera(p, jitter, shade_surfaces=False, camera=cam,
                                 march_offset=march, march_grids=grids)
        shadow_offset = float(pass_rng(p.settings.seed, pass_index, STREAM_SHADOW_RAYS).random())
        light = specular_image(
            p, cam.position, frame.directions, frame.walk, frame.grid_depth, pass_index, beams,
            radius, parallel_radius=parallel_radius(radius, p.settings.radius),
            surface_photons=surface_photons, surface_radius=surface_radius,
            shadow_offset=shadow_offset)
        return light.reshape(cam.height, cam.width, 3)

    def _splat_surface_photons(self, photons: SurfacePhotonBatch, radius: float,
                               camera: PinholeCamera, jitter: tuple[float, float]) -> None:
        """Add the photons' indirect light to the pass target, at the surfaces the surface
        pass found this pass (gpu/passes/surface_photons)."""
        if self.surface_photon_pass is None:
            self.surface_photon_pass = SurfacePhotonPass(
                self.ctx, self.shaders, kernel=self.prepared.settings.kernel, grid=self.grid)
        self.surface_photon_pass.upload(self._packed(photons, camera))
        self.surface_photon_pass.execute(self.target, self.surface_pass, self.camera_textures,
                                         camera, radius, jitter, self.near, self.far)

    def pack_ahead(self, batches: tuple, camera: PinholeCamera) -> None:
        """Pack a coming pass's photon batches into GPU instance records now (numpy only, no
        GL: safe on the renderer's shooting thread), so that `render_pass` finds them made
        and its critical path holds only the upload."""
        for batch in batches:
            if batch is not None and len(batch):
                key = (id(batch), tuple(camera.position))
                records = _pack(batch, camera.position, self.prepared)
                with self._ahead_lock:  # the render thread takes records meanwhile
                    self._ahead[key] = (batch, records)
                    while len(self._ahead) > AHEAD_KEPT:  # made for passes that never ran
                        self._ahead.pop(next(iter(self._ahead)))

    def _packed(self, batch, camera: PinholeCamera) -> np.ndarray:
        """`batch`'s instance records for `camera`: made ahead by `pack_ahead`, else now."""
        with self._ahead_lock:
            made = self._ahead.pop((id(batch), tuple(camera.position)), None)
        if made is not None and made[0] is batch:
            return made[1]
        return _pack(batch, camera.position, self.prepared)

    def build_grid_maps(self, pass_index: int, radius: float, camera: PinholeCamera) -> None:
        """March this pass's deep shadow maps of the grid medium on the GPU: the camera's,
        whose texels shrink with the radius (beamviz.hetero.dsm), and where the GPU shades
        the surfaces one per light, down to one texel per pixel of the film."""
        s = self.prepared.settings
        self.grid_maps.build(
            camera, base=s.dsm_resolution, slices=s.dsm_slices, shrink=radius / s.radius,
            camera_rng=pass_rng(s.seed, pass_index, STREAM_SHADOW_MAP),
            light_rng=(pass_rng(s.seed, pass_index, STREAM_LIGHT_MAPS)
                       if self.surface_pass.supported else None),
            max_texels=max(camera.width, camera.height))
        self.shadow_maps_built += 1

    def adopt(self, prepared: PreparedScene) -> bool:
        """Render `prepared` from now on, a new view of this backend's world (a camera move,
        new α or photons per pass: `prepare(reuse=)`), keeping every GL resource: programs,
        buffers, shadow maps, grid textures. False, and nothing changed, where one of them
        depends on what changed (the film size, see also `SurfacePass.adopt`): then build a
        new backend (the kernel and the beam widths choose the beam program too). Either way
        the passes equal those of a backend built for `prepared`."""
        if (prepared.engine is not self.prepared.engine
                or prepared.settings.kernel != self.prepared.settings.kernel
                or prepared.settings.beam_width != self.prepared.settings.beam_width
                or not self.surface_pass.adopt(prepared)):
            return False
        self.prepared = prepared
        self.camera_paths = plan_for(prepared).camera_paths.on
        if self.camera_media is not None:
            self.camera_media.prepared = prepared
        if self.grid_maps is not None:
            self.grid_maps.prepared = prepared
        extent = max(prepared.extent, 1e-6)
        self.near, self.far = 1e-4 * extent, 1e4 * extent
        return True

    def close(self) -> None:
        self.splat_pass.release()
        self.surface_pass.release()
        if self.camera_media is not None:
            self.camera_media.release()
        if self.surface_photon_pass is not None:
            self.surface_photon_pass.release()
        if self.grid is not None:
            self.grid_maps.release()
            self.grid.release()
        self.camera_textures.release()
        self.target.release()
        if self.owns_context:
            self.ctx.release()
