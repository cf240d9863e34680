"""The offscreen (and windowed) renderer: wgpu pipelines built from the glTF scene.

Pass structure, once per frame (see docs/shaders.md):

1. animation (compute, ``animate.comp.wgsl``): wind into per-primitive vertex buffers
   (only with ``wind_path="compute"``; the vertex path evaluates ``wind.wgsl`` per pass);
2. shadow map of the bark (depth only, fitted to the tree's bounds);
3. leaf-layer map (the translucent shadow): alpha-tested leaves counted per light-depth slice,
   8 slices in two additive rgba16float targets, so light through several leaves dims by the
   leaf's transmittance per layer and no leaf shadows itself;
4. early-Z for the leaves (depth only, alpha-tested);
5. main (HDR rgba16float + r8uint ids): bark, leaves (depth less-equal, no writes), ground, sky;
6. post: downsample, log-average luminance (compute), bright pass, separable bloom, light
   shafts (occlusion mask of the circumsolar sky + radial blur, ``shafts.wgsl``), Reinhard
   tone mapping to 8-bit with an automatic key (``exposure.py``).

Units: the HDR frame is luminance in kcd/m^2, the sun's illuminance in klx (``exposure.py``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .. import shaders
from ..errors import OptionsError
from . import sky as skymodel
from .gltf import Material, Scene
from .gpu import ANIMATED_STRIDE, WindData, WindAnimator, get_device, pack_rest_vertices

__all__ = ["RenderOptions", "Camera", "Renderer", "WIND_PATHS", "compute_tangents",
           "look_at", "perspective"]

WIND_PATHS = ("compute", "vertex")
HDR_FORMAT = "rgba16float"
DEPTH_FORMAT = "depth32float"
LDR_FORMAT = "rgba8unorm"
ID_FORMAT = "r8uint"
LAYER_FORMAT = "rgba16float"
LAYER_SLICES = 8
#: Values of the id target (``Renderer.ids``): what each pixel shows.
IDS = {"sky": 0, "ground": 1, "bark": 2, "leaves": 3}
GROUND_RADIUS = 20000.0          # metres: far enough for the haze to hide its edge
SUN_DISC_RADIUS = 0.5            # degrees (the true sun's is 0.27: drawn larger to read on screen)
SUN_DISC_GAIN = 20.0             # disc radiance = sun irradiance x gain (tone-mapped to white)
SHAFT_STRENGTH = 0.2             # light shafts added to the HDR frame: strength x shafts.wgsl


@dataclass(frozen=True)
class RenderOptions:
    """Everything a frame depends on besides the scene and the camera."""

    width: int = 1024
    height: int = 768
    time: float = 0.0
    sun_elevation: float = 30.0       # degrees
    sun_azimuth: float = 200.0        # degrees about +Y (0 along +X, 90 along -Z)
    turbidity: float = 3.0
    translucency: bool = True
    shadows: bool = True
    specular: bool = True
    wind: bool = True
    wind_path: str = "compute"
    shadow_size: int = 4096
    layer_size: int = 1024            # leaf-layer map (translucent shadow), texels per side
    haze: float = 1.5e-3              # aerial-perspective extinction per metre (0: none)
    sun_disc: bool = True
    bloom: float = 0.12
    bloom_threshold: float = 1.5
    key: float | None = None          # Reinhard's a; None: automatic (exposure.auto_key)
    light_shafts: bool = True
    sky_light: bool = True            # leaves lit by the sky's irradiance facing them
    sky_transmission: bool = False    # and by the sky's light through them (translucency on;
                                      # off: front-lit leaves +19 %, docs/translucency.md §10)
    exposure: str = "rest"            # "rest": Lbar of the rest pose, fixed; "frame": per frame
    ground: bool = True
    strength_scale: float = 1.0

    def __post_init__(self):
        if self.wind_path not in WIND_PATHS:
            raise OptionsError(f"wind path {self.wind_path!r} is invalid, it must be one of "
                               f"{WIND_PATHS}", stage="viewer", fix="pass --wind-path compute")
        if self.exposure not in ("rest", "frame"):
            raise OptionsError(f"exposure {self.exposure!r} is invalid, it must be rest or frame",
                               stage="viewer")
        if self.width < 8 or self.height < 8 or self.width > 8192 or self.height > 8192:
            raise OptionsError(f"size {self.width}x{self.height} is invalid (8..8192)",
                               stage="viewer", fix="pass --size 1024x768")
        if self.shadow_size < 16 or self.shadow_size > 8192:
            raise OptionsError(f"shadow size {self.shadow_size} is invalid (16..8192)",
                               stage="viewer", fix="pass --shadow-size 4096")
        if self.layer_size < 16 or self.layer_size > 4096:
            raise OptionsError(f"leaf-layer map size {self.layer_size} is invalid (16..4096)",
                               stage="viewer", fix="pass --layer-size 1024")
        if not (0.0 <= self.haze < 1.0):
            raise OptionsError(f"haze {self.haze} is invalid, it must be in [0, 1) per metre",
                               stage="viewer", fix="pass --haze 0.0015")


#: The default eye height over the tree height: a person's 1.6 m eye before a 5 m tree, the
#: README picture's 3 m before the 9.45 m ``paper`` tree; scaled, so that every tree is seen
#: from the same relative height (a fixed 1.6 m eye looks steeply up a 100 m tree).
EYE_FRACTION = 0.32


def eye_height(scene: Scene) -> float:
    """Default eye height above the tree's base (metres): :data:`EYE_FRACTION` of its height."""
    lo, hi = scene.bounds
    return EYE_FRACTION * float(hi[1] - lo[1])


@dataclass
class Camera:
    """An orbit camera: angles in degrees (azimuth as the sun's), distance in metres."""

    target: np.ndarray
    azimuth: float = 20.0
    elevation: float = 8.0
    distance: float = 10.0
    fov: float = 40.0

    @classmethod
    def fit(cls, scene: Scene, *, azimuth: float = 20.0, elevation: float | None = None,
            fov: float = 40.0, aspect: float = 4 / 3,
            eye_height: float | None = None) -> "Camera":
        """The camera that frames the whole tree (its bounding sphere) from ``azimuth``.

        ``elevation`` None (the default): the eye stands :func:`eye_height` above the
        tree's base (``eye_height`` metres when given), a person's eye height scaled to the
        tree, looking at the tree's centre, so a 100 m tree and a 1 m bush are seen alike.
        """
        lo, hi = scene.bounds
        center = (lo + hi) / 2
        radius = float(np.linalg.norm(hi - lo)) / 2
        half = math.radians(fov) / 2
        half = min(half, math.atan(math.tan(half) * aspect))
        cam = cls(target=center, azimuth=azimuth, elevation=8.0 if elevation is None else elevation,
                  distance=radius / math.sin(half) * 1.05, fov=fov)
        if elevation is None:
            cam.elevation = cam.elevation_for_eye(scene, eye_height)
        return cam

    def elevation_for_eye(self, scene: Scene, height: float | None = None) -> float:
        """The orbit elevation (degrees) that puts the eye ``height`` metres above the tree's
        base (default :func:`eye_height`) at this camera's distance."""
        lo, hi = scene.bounds
        base = float(lo[1])
        h = eye_height(scene) if height is None else float(height)
        s = (base + h - float(self.target[1])) / self.distance
        return math.degrees(math.asin(max(-1.0, min(1.0, s))))

    @property
    def eye(self) -> np.ndarray:
        e, a = math.radians(self.elevation), math.radians(self.azimuth)
        return self.target + self.distance * np.array(
            [math.cos(e) * math.cos(a), math.sin(e), -math.cos(e) * math.sin(a)])

    def view_proj(self, aspect: float, near_far=None) -> np.ndarray:
        near = max(self.distance * 0.01, 0.01)
        far = self.distance * 10 + 2000
        if near_far:
            near, far = near_far
        return perspective(self.fov, aspect, near, far) @ look_at(self.eye, self.target)


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    f = np.asarray(target, float) - np.asarray(eye, float)
    f /= np.linalg.norm(f)
    u = np.asarray(up, float)
    if abs(f @ u) > 0.999:
        u = np.array([0.0, 0.0, 1.0])
    s = np.cross(f, u)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ np.asarray(eye, float)
    return m


def perspective(fov_deg, aspect, near, far) -> np.ndarray:
    """Right-handed perspective to wgpu clip space (depth 0..1)."""
    f = 1.0 / math.tan(math.radians(fov_deg) / 2)
    m = np.zeros((4, 4))
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[2, 2] = far / (near - far)
    m[2, 3] = near * far / (near - far)
    m[3, 2] = -1.0
    return m


def orthographic(half, near, far) -> np.ndarray:
    m = np.eye(4)
    m[0, 0] = m[1, 1] = 1.0 / half
    m[2, 2] = 1.0 / (near - far)
    m[2, 3] = near / (near - far)
    return m


def compute_tangents(positions, normals, uvs, indices) -> np.ndarray:
    """Per-vertex tangents (n, 4) float32 for a file without TANGENT: the export's own
    :func:`vegbake.geometry.tangents.vertex_tangents` (one copy of the maths)."""
    from ..geometry.tangents import vertex_tangents

    return vertex_tangents(np.asarray(positions, np.float64), np.asarray(normals, np.float64),
                           np.asarray(uvs, np.float64),
                           np.asarray(indices).reshape(-1, 3)).astype(np.float32)


def _box(a: np.ndarray) -> np.ndarray:
    h, w = a.shape[0] // 2 * 2, a.shape[1] // 2 * 2
    a = a[:h, :w]
    return 0.25 * (a[0::2, 0::2] + a[1::2, 0::2] + a[0::2, 1::2] + a[1::2, 1::2])


def _mips(img: np.ndarray, alpha_cutoff: float | None = None, weight: np.ndarray | None = None):
    """Box-filtered mip chain; with ``alpha_cutoff`` the alpha of each level is rescaled so
    the alpha-tested coverage stays that of level 0 (leaves do not fade out with distance).

    With ``weight`` ((h, w), the leaf's cutout alpha) the colour channels of each level are
    weighted means over the texels inside the leaf: texels outside the cutout (black, or
    anything) never bleed into a distant leaf's albedo, HL2 coefficients or translucency."""
    levels = [img]
    coverage = float(np.mean(img[..., 3] >= alpha_cutoff)) if alpha_cutoff else None
    wl = None
    if weight is not None and weight.shape == img.shape[:2]:
        wl = np.asarray(weight, np.float32)[..., None]
    while min(levels[-1].shape[:2]) > 1:
        a = levels[-1]
        m = _box(a)
        if wl is not None:
            wsum = _box(wl)
            inside = _box(a[..., :3] * wl) / np.maximum(wsum, 1e-8)
            m = m.copy()
            m[..., :3] = np.where(wsum > 1e-8, inside, m[..., :3])
            wl = wsum
        if coverage is not None and coverage > 0:
            lo_s, hi_s = 0.0, 16.0
            for _ in range(20):
                mid = 0.5 * (lo_s + hi_s)
                if np.mean(m[..., 3] * mid >= alpha_cutoff) < coverage:
                    lo_s = mid
                else:
                    hi_s = mid
            m = m.copy()
            m[..., 3] = np.clip(m[..., 3] * hi_s, 0.0, 1.0)
        levels.append(m)
    return levels


MAIN_TARGETS = [{"format": HDR_FORMAT}, {"format": ID_FORMAT}]
_ADD = {"operation": "add", "src_factor": "one", "dst_factor": "one"}
LAYER_TARGETS = [{"format": LAYER_FORMAT, "blend": {"color": _ADD, "alpha": _ADD}}] * 2


class _GpuPrimitive:
    pass


class Renderer:
    """Renders a :class:`Scene` offscreen (:meth:`render`) or into a canvas (:meth:`draw`).

    Parameters
    ----------
    scene : Scene
    options : RenderOptions
    device : wgpu device, optional (default: :func:`vegbake.viewer.gpu.get_device`)
    """

    def __init__(self, scene: Scene, options: RenderOptions = RenderOptions(), *, device=None,
                 output_format: str = LDR_FORMAT, shader_language: str = "wgsl"):
        import wgpu

        if shader_language not in shaders.LANGUAGES:
            raise OptionsError(f"shader language {shader_language!r} is invalid, it must be one "
                               f"of {shaders.LANGUAGES}", stage="viewer")
        # "glsl": the tree's vertex and fragment stages from shaders/glsl/ (SPIR-V through
        # glslangValidator); the compute path only, since naga's SPIR-V front end reads
        # GLSL's readonly storage buffers as writable, which a vertex stage may not have.
        self.shader_language = shader_language
        self.wgpu = wgpu
        self.scene = scene
        self.device = device or get_device()
        self.output_format = output_format
        self.options = options
        self.camera = Camera.fit(scene, aspect=options.width / options.height)
        self.params = dict(scene.wind.params) if scene.wind else None
        self._stats_valid = False
        self._build_static()
        self._build_pipelines()
        self._build_targets(options.width, options.height)
        self._build_shadow(options.shadow_size, options.layer_size)

    # ------------------------------------------------------------------ resources
    def _buffer(self, array, usage):
        data = np.ascontiguousarray(array).tobytes()
        return self.device.create_buffer_with_data(data=data, usage=usage)

    def _texture(self, img, *, fallback, alpha_cutoff=None, weight=None):
        wgpu = self.wgpu
        if img is None:
            img = np.asarray(fallback, np.float32).reshape(1, 1, -1)
        img = np.asarray(img, np.float32)
        rgba = np.ones(img.shape[:2] + (4,), np.float32)
        c = img.shape[2]
        rgba[..., : min(c, 4)] = img[..., :4]
        if c == 1:
            rgba[..., 1:3] = img[..., :1]
        levels = _mips(rgba, alpha_cutoff if c == 4 else None, weight)
        h, w = rgba.shape[:2]
        tex = self.device.create_texture(size=(w, h, 1), format="rgba16float",
                                         mip_level_count=len(levels),
                                         usage=wgpu.TextureUsage.TEXTURE_BINDING
                                         | wgpu.TextureUsage.COPY_DST)
        for lvl, a in enumerate(levels):
            lh, lw = a.shape[:2]
            self.device.queue.write_texture(
                {"texture": tex, "mip_level": lvl}, a.astype(np.float16).tobytes(),
                {"bytes_per_row": lw * 8, "rows_per_image": lh}, (lw, lh, 1))
        return tex.create_view()

    def _build_static(self):
        wgpu = self.wgpu
        dev = self.device
        BU = wgpu.BufferUsage
        scene = self.scene
        self.wind = None
        if scene.wind is not None:
            self.wind = WindData.create(dev, branch_table=scene.wind.branch_table,
                                        noise=scene.wind.noise, params=scene.wind.params,
                                        levels=scene.wind.levels)
        self.gpu_prims = []
        lo, hi = scene.bounds
        self.bounds = (lo.astype(np.float64), hi.astype(np.float64))
        for prim in scene.primitives:
            g = _GpuPrimitive()
            g.prim = prim
            g.leaves = prim.is_leaves
            n = len(prim.positions)
            g.n_vertices = n
            g.n_indices = len(prim.indices)
            tangents = prim.tangents if prim.tangents is not None else compute_tangents(
                prim.positions, prim.normals, prim.uvs, prim.indices)
            colors = np.ones((n, 2, 4), np.float32)     # front AO, back AO (interleaved)
            if prim.colors is not None:
                colors[:, 0, :3] = prim.colors
                colors[:, 1, :3] = prim.colors
            if prim.colors_back is not None:
                colors[:, 1, :3] = prim.colors_back
            weights = prim.weights if prim.weights is not None else np.zeros((n, 4), np.float32)
            rows = prim.rows if prim.rows is not None else -np.ones((n, 4), np.float32)
            pivots = prim.pivots if prim.pivots is not None else np.concatenate(
                [prim.positions, np.zeros((n, 1), np.float32)], axis=1)
            g.has_wind = self.wind is not None and prim.weights is not None and prim.rows is not None
            V = BU.VERTEX
            g.index = self._buffer(prim.indices.astype(np.uint32), BU.INDEX)
            g.position = self._buffer(prim.positions.astype(np.float32), V)
            g.normal = self._buffer(prim.normals.astype(np.float32), V)
            g.tangent = self._buffer(tangents.astype(np.float32), V)
            g.uv = self._buffer(prim.uvs.astype(np.float32), V)
            g.color = self._buffer(colors, V)
            # weights and rows interleaved (32-byte stride), so the leaves' wind-in-vertex path
            # with the curve offsets still fits the 8 vertex buffers WebGPU guarantees
            g.wind_attrs = self._buffer(np.stack([weights, rows], axis=1).astype(np.float32), V)
            g.pivot = self._buffer(pivots.astype(np.float32), V)
            curve = prim.curve if prim.curve is not None else np.zeros((n, 3, 4), np.float32)
            g.curve = self._buffer(curve.astype(np.float32), V)
            rest = np.zeros((n, ANIMATED_STRIDE // 16, 4), np.float32)
            rest[:, 0, :3], rest[:, 0, 3] = prim.positions, 1.0
            rest[:, 1, :3] = prim.normals
            rest[:, 2] = tangents
            rest[:, 3] = rest[:, 0]                    # previous position: at rest
            g.static = self._buffer(rest, V)           # AnimatedVertex layout, rest pose
            if g.has_wind:
                g.rest = dev.create_buffer_with_data(
                    data=pack_rest_vertices(prim.positions, prim.normals, weights, rows,
                                            tangents, pivots if g.leaves else None, curve),
                    usage=BU.STORAGE)
                g.animated = dev.create_buffer(size=max(n, 1) * ANIMATED_STRIDE,
                                               usage=BU.STORAGE | BU.VERTEX)
            self.gpu_prims.append(g)
        # the leaves' per-layer transmittance (AO's): the first leaf material that has one
        tint = next((p.material.layer_transmittance for p in scene.primitives
                     if p.is_leaves and p.material.layer_transmittance is not None), None)
        self.leaf_tint = np.asarray(tint if tint is not None else (0.0, 0.0, 0.0), np.float32)
        # ground disc under the tree, out to where the haze hides its edge
        center = (lo + hi) / 2
        r = max(float(np.linalg.norm(hi - lo)) * 1.5, GROUND_RADIUS)
        self.ground_radius = r
        ang = np.linspace(0, 2 * np.pi, 49)[:-1]
        ring = np.stack([center[0] + r * np.cos(ang), np.full_like(ang, lo[1]),
                         center[2] + r * np.sin(ang)], axis=1)
        verts = np.concatenate([[[center[0], lo[1], center[2]]], ring]).astype(np.float32)
        idx = np.array([[0, 1 + (i + 1) % 48, 1 + i] for i in range(48)], np.uint32).reshape(-1)
        self.ground_vb = self._buffer(verts, BU.VERTEX)
        self.ground_ib = self._buffer(idx, BU.INDEX)
        self.ground_n = len(idx)

    def _build_pipelines(self):
        wgpu = self.wgpu
        dev = self.device
        SS = wgpu.ShaderStage
        VF = SS.VERTEX | SS.FRAGMENT
        self.frame_layout = dev.create_bind_group_layout(entries=[
            {"binding": 0, "visibility": VF, "buffer": {"type": "uniform"}},
            {"binding": 1, "visibility": SS.FRAGMENT,
             "texture": {"sample_type": "depth", "view_dimension": "2d"}},
            {"binding": 2, "visibility": SS.FRAGMENT, "sampler": {"type": "comparison"}},
            {"binding": 3, "visibility": SS.FRAGMENT, "sampler": {"type": "filtering"}},
            {"binding": 4, "visibility": SS.FRAGMENT,
             "texture": {"sample_type": "float", "view_dimension": "2d"}},
            {"binding": 5, "visibility": SS.FRAGMENT,
             "texture": {"sample_type": "float", "view_dimension": "2d"}},
        ])
        tex_entry = {"sample_type": "float", "view_dimension": "2d"}
        self.material_layout = dev.create_bind_group_layout(entries=[
            {"binding": 0, "visibility": SS.FRAGMENT, "buffer": {"type": "uniform"}}] + [
            {"binding": i, "visibility": SS.FRAGMENT, "texture": tex_entry} for i in range(1, 9)])
        self.wind_layout = dev.create_bind_group_layout(entries=WindData.layout_entries(SS.VERTEX))
        self.pl_animated = dev.create_pipeline_layout(
            bind_group_layouts=[self.frame_layout, self.material_layout])
        self.pl_wind = dev.create_pipeline_layout(
            bind_group_layouts=[self.frame_layout, self.material_layout, self.wind_layout])
        mod = lambda name: dev.create_shader_module(  # noqa: E731
            label=name, code=shaders.load(name, "wgsl", WIND_GROUP=2))
        self.mod_vert = mod("tree.vert.wgsl")
        self.mod_leaves = mod("leaves.frag.wgsl")
        self.mod_bark = mod("bark.frag.wgsl")
        self.glsl_mods = {}
        if self.shader_language == "glsl":
            from .gpu import compile_glsl

            for key, (name, stage, variables) in {
                    "vert": ("tree.vert", "vert", dict(WIND_IN_VERTEX=0, LEAVES=0, WIND_GROUP=2)),
                    "bark": ("bark.frag", "frag", {}), "leaves": ("leaves.frag", "frag", {}),
                    "depth": ("leaves_depth.frag", "frag", {}),
                    "layers": ("leaves_layers.frag", "frag", {})}.items():
                self.glsl_mods[key] = dev.create_shader_module(
                    label=name, code=compile_glsl(shaders.load(name, "glsl", **variables), stage))
        self.mod_ground = dev.create_shader_module(
            label="ground.wgsl", code=shaders.load("ground.wgsl", "wgsl"))
        self.animators = {}
        if self.wind is not None:
            self.animators = {False: WindAnimator(dev, leaves=False),
                              True: WindAnimator(dev, leaves=True)}
            for g in self.gpu_prims:
                if g.has_wind:
                    g.anim_bind = self.animators[g.leaves].bind(self.wind, g.rest, g.animated)
            self.wind_bind = dev.create_bind_group(layout=self.wind_layout,
                                                   entries=self.wind.bind_entries())
        self.samplers = {
            "material": dev.create_sampler(address_mode_u="repeat", address_mode_v="repeat",
                                           mag_filter="linear", min_filter="linear",
                                           mipmap_filter="linear"),
            "shadow": dev.create_sampler(compare="less-equal", mag_filter="linear",
                                         min_filter="linear"),
            "clamp": dev.create_sampler(mag_filter="linear", min_filter="linear"),
        }
        for g in self.gpu_prims:
            g.material_buf, g.material_bind = self._material(g)
        self._pipelines = {}
        # sky and post
        self.sky_layout = dev.create_bind_group_layout(entries=[
            {"binding": 0, "visibility": VF, "buffer": {"type": "uniform"}}])
        self.sky_buf = dev.create_buffer(size=64 + 16 * 8, usage=wgpu.BufferUsage.UNIFORM
                                         | wgpu.BufferUsage.COPY_DST)
        self.sky_bind = dev.create_bind_group(layout=self.sky_layout, entries=[
            {"binding": 0, "resource": {"buffer": self.sky_buf}}])
        sky_mod = dev.create_shader_module(label="sky", code=shaders.load("sky.wgsl"))
        # the sky uniform is group 1 (SKY_GROUP) in both the sky and the ground pass
        self.empty_layout = dev.create_bind_group_layout(entries=[])
        self.empty_bind = dev.create_bind_group(layout=self.empty_layout, entries=[])
        self.sky_pipe = dev.create_render_pipeline(
            layout=dev.create_pipeline_layout(bind_group_layouts=[self.empty_layout,
                                                                  self.sky_layout]),
            vertex={"module": sky_mod, "entry_point": "vs_sky"},
            fragment={"module": sky_mod, "entry_point": "fs_sky", "targets": MAIN_TARGETS},
            primitive={"topology": "triangle-list"},
            depth_stencil={"format": DEPTH_FORMAT, "depth_write_enabled": False,
                           "depth_compare": "less-equal"})
        self.post_layout = dev.create_bind_group_layout(entries=[
            {"binding": 0, "visibility": SS.FRAGMENT, "buffer": {"type": "uniform"}},
            {"binding": 1, "visibility": SS.FRAGMENT, "texture": tex_entry},
            {"binding": 2, "visibility": SS.FRAGMENT, "sampler": {"type": "filtering"}},
            {"binding": 3, "visibility": SS.FRAGMENT, "buffer": {"type": "read-only-storage"}},
            {"binding": 4, "visibility": SS.FRAGMENT, "texture": tex_entry},
            {"binding": 5, "visibility": SS.FRAGMENT,
             "texture": {"sample_type": "uint", "view_dimension": "2d"}},
            {"binding": 6, "visibility": SS.FRAGMENT, "texture": tex_entry}])
        post_mod = dev.create_shader_module(label="post", code=shaders.load("post.wgsl"))
        post_pl = dev.create_pipeline_layout(bind_group_layouts=[self.post_layout])

        shafts_mod = dev.create_shader_module(label="shafts", code=shaders.load("shafts.wgsl"))

        def post_pipe(entry, fmt, module=post_mod):
            return dev.create_render_pipeline(
                layout=post_pl, vertex={"module": module, "entry_point": "vs_fullscreen"},
                fragment={"module": module, "entry_point": entry, "targets": [{"format": fmt}]},
                primitive={"topology": "triangle-list"})

        self.post_pipes = {"downsample": post_pipe("fs_downsample", HDR_FORMAT),
                           "bright": post_pipe("fs_bright", HDR_FORMAT),
                           "blur": post_pipe("fs_blur", HDR_FORMAT),
                           "shafts_mask": post_pipe("fs_shafts_mask", HDR_FORMAT, shafts_mod),
                           "shafts_blur": post_pipe("fs_shafts_blur", HDR_FORMAT, shafts_mod),
                           "tonemap": post_pipe("fs_tonemap", self.output_format)}
        lum_mod = dev.create_shader_module(label="luminance",
                                           code=shaders.load("luminance.comp.wgsl"))
        self.lum_pipe = dev.create_compute_pipeline(
            layout="auto", compute={"module": lum_mod, "entry_point": "cs_luminance"})
        self.stats_buf = dev.create_buffer(size=16, usage=wgpu.BufferUsage.STORAGE
                                           | wgpu.BufferUsage.COPY_SRC | wgpu.BufferUsage.COPY_DST)
        self.frame_buf = dev.create_buffer(size=256, usage=wgpu.BufferUsage.UNIFORM
                                           | wgpu.BufferUsage.COPY_DST)
        self.shadow_frame_buf = dev.create_buffer(size=256, usage=wgpu.BufferUsage.UNIFORM
                                                  | wgpu.BufferUsage.COPY_DST)
        self.post_bufs = [dev.create_buffer(size=48, usage=wgpu.BufferUsage.UNIFORM
                                            | wgpu.BufferUsage.COPY_DST) for _ in range(7)]
        self.ground_pipe = dev.create_render_pipeline(
            layout=dev.create_pipeline_layout(bind_group_layouts=[self.frame_layout,
                                                                  self.sky_layout]),
            vertex={"module": self.mod_ground, "entry_point": "vs_ground",
                    "buffers": [{"array_stride": 12, "attributes": [
                        {"format": "float32x3", "offset": 0, "shader_location": 0}]}]},
            fragment={"module": self.mod_ground, "entry_point": "fs_ground",
                      "targets": MAIN_TARGETS},
            primitive={"topology": "triangle-list", "cull_mode": "none"},
            depth_stencil={"format": DEPTH_FORMAT, "depth_write_enabled": True,
                           "depth_compare": "less"})

    def _material(self, g):
        wgpu = self.wgpu
        m: Material = g.prim.material
        o = self.options
        has_hl2 = m.hl2 is not None and g.leaves
        alpha_test = g.leaves or m.alpha_mode == "MASK"
        f = np.zeros(20, np.float32)
        f[0:4] = m.base_color
        f[4:7] = m.translucency_color
        f[7] = m.alpha_cutoff
        f[8:11] = m.hl2_scale
        f[12:15] = m.hl2_bias
        f[16:20] = [m.roughness, m.eta, m.normal_scale, m.specular]
        u = np.array([int(g.leaves), int(g.prim.colors is not None), int(has_hl2),
                      int(alpha_test)], np.uint32)
        buf = self.device.create_buffer_with_data(data=f.tobytes() + u.tobytes(),
                                                  usage=wgpu.BufferUsage.UNIFORM)
        def either(a, b):
            return a if a is not None else b

        back = either(m.back_albedo, m.albedo[..., :3] if m.albedo is not None else None)
        # cut-out leaves: every map's mips average over the texels inside the leaf only
        cut = None
        if alpha_test and m.albedo is not None and m.albedo.shape[2] == 4:
            cut = (m.albedo[..., 3] >= m.alpha_cutoff).astype(np.float32)
        tex = lambda img, fb, **kw: self._texture(img, fallback=fb, weight=cut, **kw)  # noqa
        views = [tex(m.albedo, (1, 1, 1, 1), alpha_cutoff=m.alpha_cutoff if alpha_test else None),
                 tex(m.normal, (0.5, 0.5, 1.0)),
                 tex(m.hl2, (0, 0, 0)),
                 tex(m.translucency, (1, 1, 1)),
                 tex(back, (1, 1, 1)),
                 tex(either(m.back_normal, m.normal), (0.5, 0.5, 1.0)),
                 tex(either(m.back_hl2, m.hl2), (0, 0, 0)),
                 tex(either(m.back_translucency, m.translucency), (1, 1, 1))]
        bind = self.device.create_bind_group(layout=self.material_layout, entries=[
            {"binding": 0, "resource": {"buffer": buf}}] + [
            {"binding": i + 1, "resource": v} for i, v in enumerate(views)])
        return buf, bind

    def _vertex_state(self, leaves: bool, wind_path: str):
        if wind_path == "vertex":
            fmt = [("float32x3", 12, [0]), ("float32x3", 12, [1]), ("float32x4", 16, [2]),
                   ("float32x2", 8, [3]), ("float32x4", 32, [4, 5]), ("float32x4", 32, [6, 7])]
            if leaves:
                fmt.append(("float32x4", 16, [8]))
            fmt.append(("float32x4", 48, [9, 10, 11]))        # the curve offsets, interleaved
            buffers = [{"array_stride": s, "attributes": [
                {"format": f, "offset": 16 * j, "shader_location": loc}
                for j, loc in enumerate(locs)]} for f, s, locs in fmt]
            entry = "vs_leaves_wind" if leaves else "vs_bark_wind"
        else:
            buffers = [{"array_stride": ANIMATED_STRIDE, "attributes": [
                {"format": "float32x4", "offset": 0, "shader_location": 0},
                {"format": "float32x4", "offset": 16, "shader_location": 1},
                {"format": "float32x4", "offset": 32, "shader_location": 2}]},
                {"array_stride": 8, "attributes": [
                    {"format": "float32x2", "offset": 0, "shader_location": 3}]},
                {"array_stride": 32, "attributes": [
                    {"format": "float32x4", "offset": 0, "shader_location": 4},
                    {"format": "float32x4", "offset": 16, "shader_location": 5}]}]
            entry = "vs_animated"
        return {"module": self.mod_vert, "entry_point": entry, "buffers": buffers}

    def _pipeline(self, kind: str, leaves: bool, wind_path: str):
        """kind: main, prepass, shadow (bark) or layers (leaves)."""
        key = (kind, leaves, wind_path)
        if key in self._pipelines:
            return self._pipelines[key]
        layout = self.pl_wind if wind_path == "vertex" else self.pl_animated
        if self.glsl_mods:
            if wind_path == "vertex":
                raise OptionsError("the GLSL shaders run through wgpu with the compute wind path "
                                   "only", stage="viewer", fix="use wind_path='compute'")
            return self._glsl_pipeline(kind, leaves, layout)
        frag_mod = self.mod_leaves if leaves else self.mod_bark
        depth = {"format": DEPTH_FORMAT, "depth_write_enabled": True, "depth_compare": "less"}
        fragment = None
        if kind == "main":
            fragment = {"module": frag_mod, "entry_point": "fs_leaves" if leaves else "fs_bark",
                        "targets": MAIN_TARGETS}
            if leaves:
                depth = {"format": DEPTH_FORMAT, "depth_write_enabled": False,
                         "depth_compare": "less-equal"}
        elif kind == "layers":
            fragment = {"module": self.mod_leaves, "entry_point": "fs_leaf_layers",
                        "targets": LAYER_TARGETS}
            depth = None
        elif leaves:
            fragment = {"module": self.mod_leaves, "entry_point": "fs_leaves_depth",
                        "targets": []}
        if kind == "shadow":
            depth = dict(depth, depth_bias=2, depth_bias_slope_scale=2.0)
        pipe = self.device.create_render_pipeline(
            layout=layout, vertex=self._vertex_state(leaves, wind_path), fragment=fragment,
            primitive={"topology": "triangle-list", "cull_mode": "none"},
            depth_stencil=depth)
        self._pipelines[key] = pipe
        return pipe

    def _glsl_pipeline(self, kind: str, leaves: bool, layout):
        key = (kind, leaves, "glsl")
        if key in self._pipelines:
            return self._pipelines[key]
        vertex = self._vertex_state(leaves, "compute")
        vertex = dict(vertex, module=self.glsl_mods["vert"], entry_point="main")
        depth = {"format": DEPTH_FORMAT, "depth_write_enabled": True, "depth_compare": "less"}
        fragment = None
        if kind == "main":
            fragment = {"module": self.glsl_mods["leaves" if leaves else "bark"],
                        "entry_point": "main", "targets": MAIN_TARGETS}
            if leaves:
                depth = dict(depth, depth_write_enabled=False, depth_compare="less-equal")
        elif kind == "layers":
            fragment = {"module": self.glsl_mods["layers"], "entry_point": "main",
                        "targets": LAYER_TARGETS}
            depth = None
        elif leaves:
            fragment = {"module": self.glsl_mods["depth"], "entry_point": "main", "targets": []}
        if kind == "shadow":
            depth = dict(depth, depth_bias=2, depth_bias_slope_scale=2.0)
        pipe = self.device.create_render_pipeline(
            layout=layout, vertex=vertex, fragment=fragment,
            primitive={"topology": "triangle-list", "cull_mode": "none"}, depth_stencil=depth)
        self._pipelines[key] = pipe
        return pipe

    def _build_targets(self, width, height):
        wgpu = self.wgpu
        TU = wgpu.TextureUsage
        dev = self.device
        self.size = (int(width), int(height))
        w, h = self.size
        hw, hh = max(w // 2, 1), max(h // 2, 1)
        mk = lambda sz, fmt, usage: dev.create_texture(size=(sz[0], sz[1], 1), format=fmt,  # noqa
                                                       usage=usage)
        self.hdr = mk((w, h), HDR_FORMAT, TU.RENDER_ATTACHMENT | TU.TEXTURE_BINDING | TU.COPY_SRC)
        self.depth = mk((w, h), DEPTH_FORMAT, TU.RENDER_ATTACHMENT)
        self.half = mk((hw, hh), HDR_FORMAT, TU.RENDER_ATTACHMENT | TU.TEXTURE_BINDING)
        self.blur_a = mk((hw, hh), HDR_FORMAT, TU.RENDER_ATTACHMENT | TU.TEXTURE_BINDING)
        self.blur_b = mk((hw, hh), HDR_FORMAT, TU.RENDER_ATTACHMENT | TU.TEXTURE_BINDING)
        self.shaft_a = mk((hw, hh), HDR_FORMAT, TU.RENDER_ATTACHMENT | TU.TEXTURE_BINDING)
        self.shaft_b = mk((hw, hh), HDR_FORMAT, TU.RENDER_ATTACHMENT | TU.TEXTURE_BINDING
                         | TU.COPY_SRC)
        self.ldr = mk((w, h), self.output_format, TU.RENDER_ATTACHMENT | TU.COPY_SRC)
        self.id_tex = mk((w, h), ID_FORMAT, TU.RENDER_ATTACHMENT | TU.COPY_SRC
                         | TU.TEXTURE_BINDING)
        views = {k: getattr(self, k).create_view() for k in ("hdr", "half", "blur_a", "blur_b",
                                                             "shaft_a", "shaft_b")}
        views["ids"] = self.id_tex.create_view()
        self.views = views
        self.lum_bind = dev.create_bind_group(layout=self.lum_pipe.get_bind_group_layout(0), entries=[
            {"binding": 0, "resource": views["half"]},
            {"binding": 1, "resource": {"buffer": self.stats_buf}}])

        def pb(i, src, bloom="blur_a", shafts="shaft_b"):
            return dev.create_bind_group(layout=self.post_layout, entries=[
                {"binding": 0, "resource": {"buffer": self.post_bufs[i]}},
                {"binding": 1, "resource": views[src]},
                {"binding": 2, "resource": self.samplers["clamp"]},
                {"binding": 3, "resource": {"buffer": self.stats_buf}},
                {"binding": 4, "resource": views[bloom]},
                {"binding": 5, "resource": views["ids"]},
                {"binding": 6, "resource": views[shafts]}])

        # downsample (hdr -> half), bright (half -> blur_a), blur h (a -> b), blur v (b -> a),
        # tonemap (hdr + blur_a + shaft_b -> out), shafts mask (hdr + ids -> shaft_a), shafts
        # blur (shaft_a -> shaft_b); no texture slot of a pass aliases its target.
        self.post_binds = [pb(0, "hdr", "blur_b"), pb(1, "half", "blur_b"),
                           pb(2, "blur_a", "half"), pb(3, "blur_b", "half"), pb(4, "hdr", "blur_a"),
                           pb(5, "hdr", "blur_b"), pb(6, "shaft_a", "blur_b", "shaft_a")]
        self._stats_valid = False

    def _build_shadow(self, size, layer_size):
        wgpu = self.wgpu
        TU = wgpu.TextureUsage
        dev = self.device
        self.shadow_size = int(size)
        self.layer_size = int(layer_size)
        self.shadow_tex = dev.create_texture(size=(size, size, 1), format=DEPTH_FORMAT,
                                             usage=TU.RENDER_ATTACHMENT | TU.TEXTURE_BINDING)
        self.shadow_view = self.shadow_tex.create_view()
        self.layer_tex = [dev.create_texture(size=(layer_size, layer_size, 1), format=LAYER_FORMAT,
                                             usage=TU.RENDER_ATTACHMENT | TU.TEXTURE_BINDING)
                          for _ in range(2)]
        self.layer_views = [t.create_view() for t in self.layer_tex]
        dummy = dev.create_texture(size=(1, 1, 1), format=DEPTH_FORMAT,
                                   usage=TU.TEXTURE_BINDING | TU.RENDER_ATTACHMENT)
        dummy_layers = dev.create_texture(size=(1, 1, 1), format=LAYER_FORMAT,
                                          usage=TU.TEXTURE_BINDING | TU.COPY_DST)
        self._dummies = (dummy, dummy_layers)
        common = [{"binding": 2, "resource": self.samplers["shadow"]},
                  {"binding": 3, "resource": self.samplers["material"]}]
        self.frame_bind = dev.create_bind_group(layout=self.frame_layout, entries=[
            {"binding": 0, "resource": {"buffer": self.frame_buf}},
            {"binding": 1, "resource": self.shadow_view},
            {"binding": 4, "resource": self.layer_views[0]},
            {"binding": 5, "resource": self.layer_views[1]}] + common)
        # the light's passes write the maps, so they bind stand-ins
        self.shadow_frame_bind = dev.create_bind_group(layout=self.frame_layout, entries=[
            {"binding": 0, "resource": {"buffer": self.shadow_frame_buf}},
            {"binding": 1, "resource": dummy.create_view()},
            {"binding": 4, "resource": dummy_layers.create_view()},
            {"binding": 5, "resource": dummy_layers.create_view()}] + common)

    # ------------------------------------------------------------------ per frame
    def set_options(self, **changes):
        """Change options between frames (size and shadow size rebuild their targets)."""
        old = self.options
        self.options = dataclasses.replace(old, **changes)
        if (self.options.width, self.options.height) != (old.width, old.height):
            self._build_targets(self.options.width, self.options.height)
        if (self.options.shadow_size, self.options.layer_size) != (old.shadow_size,
                                                                   old.layer_size):
            self._build_shadow(self.options.shadow_size, self.options.layer_size)
        self._stats_valid = False

    def set_params(self, params: dict):
        """New artist wind parameters (the glTF extension's ``parameters`` schema)."""
        self.params = dict(params)

    def light_matrix(self) -> np.ndarray:
        o = self.options
        sun = skymodel.sun_direction(o.sun_elevation, o.sun_azimuth)
        lo, hi = self.bounds
        center = (lo + hi) / 2
        margin = 0.0
        if self.params is not None:
            margin = float(np.sum(np.abs(self.params["amplitude"]))) * 2 * max(
                abs(self.params["strength"]) * o.strength_scale, 1.0) + 0.05 * float(
                np.linalg.norm(hi - lo))
        radius = float(np.linalg.norm(hi - lo)) / 2 + margin
        eye = center + sun * radius * 2
        return orthographic(radius, radius * 0.5, radius * 3.5) @ look_at(eye, center)

    #: The tree's bounding sphere in the light's depth (near 0.5 r, far 3.5 r, centre at 2 r)
    #: spans [1/6, 5/6]: the leaf-layer slices share that range evenly.
    LAYER_DEPTH = (1.0 / 6.0, 5.0 / 6.0)

    def _write_uniforms(self, camera: Camera, *, time: float, wind_on: bool):
        o = self.options
        w, h = self.size
        near = max(camera.distance * 0.01, 0.01)
        vp = camera.view_proj(w / h, (near, max(camera.distance * 10 + 2000,
                                               self.ground_radius * 1.5)))
        lvp = self.light_matrix()
        sun = skymodel.sun_direction(o.sun_elevation, o.sun_azimuth)
        sun_rgb = skymodel.sun_color(sun, o.turbidity)
        ambient = skymodel.ambient_color(sun, o.turbidity)
        flags = np.array([int(o.translucency), int(o.shadows), int(o.specular),
                          int(o.sky_light) | 2 * int(o.sky_light and o.sky_transmission)],
                         np.uint32)
        sky_fit = skymodel.sky_irradiance_fit(sun, o.turbidity)
        z0, z1 = self.LAYER_DEPTH
        extra = np.zeros(12, np.float32)
        extra[0:4] = [z0, LAYER_SLICES / (z1 - z0), LAYER_SLICES, 0.0]
        extra[4:7] = self.leaf_tint
        extra[8] = o.haze
        extra[9:12] = sky_fit[1:]

        def frame_bytes(view_proj):
            f = np.zeros(48, np.float32)
            f[0:16] = view_proj.T.reshape(-1)
            f[16:32] = lvp.T.reshape(-1)
            f[32:35] = camera.eye
            f[36:39] = sun
            f[39] = 1.0 / self.shadow_size
            f[40:43] = sun_rgb
            f[43] = 0.0005
            f[44:47] = ambient
            f[47] = sky_fit[0]
            return f.tobytes() + flags.tobytes() + extra.tobytes()

        q = self.device.queue
        q.write_buffer(self.frame_buf, 0, frame_bytes(vp))
        q.write_buffer(self.shadow_frame_buf, 0, frame_bytes(lvp))
        coef, zen = skymodel.sky_uniform_values(sun, o.turbidity)
        s = np.zeros(16 + 4 * 8, np.float32)
        s[0:16] = np.linalg.inv(vp).T.reshape(-1)
        s[16:19] = sun
        s[19] = 1.0
        for i in range(5):
            s[20 + 4 * i: 23 + 4 * i] = coef[i]
        s[40:43] = zen
        if o.sun_disc and sun[1] > -0.01:
            s[44:47] = sun_rgb * SUN_DISC_GAIN
        s[47] = math.cos(math.radians(SUN_DISC_RADIUS))
        q.write_buffer(self.sky_buf, 0, s.tobytes())
        hw, hh = self.half.size[:2]
        srgb = 0.0 if self.output_format.endswith("srgb") else 1.0
        post = [(1 / w, 1 / h, 0, 0), (1 / hw, 1 / hh, 0, 0), (1 / hw, 1 / hh, 1, 0),
                (1 / hw, 1 / hh, 0, 1), (1 / w, 1 / h, 0, 0), (1 / hw, 1 / hh, 0, 0),
                (1 / hw, 1 / hh, 0, 0)]
        key = -1.0 if o.key is None else o.key
        shafts = self.sun_screen(camera)
        self._shafts_on = bool(shafts[2] > 0)
        for buf, tex in zip(self.post_bufs, post):
            q.write_buffer(buf, 0, np.array(list(tex) + [key, o.bloom, o.bloom_threshold, srgb]
                                            + list(shafts), np.float32).tobytes())
        if self.wind is not None:
            params = self.params or self.wind.params
            self.wind.update(self.device, time=time, params=params,
                             strength_scale=o.strength_scale if wind_on else 0.0)

    def sun_screen(self, camera: Camera | None = None) -> np.ndarray:
        """(4,) float32: the sun's uv on screen, the shafts' strength (0 when they are off
        or the sun is behind the camera or below the horizon), 1 when the sun is in front."""
        o = self.options
        camera = camera or self.camera
        w, h = self.size
        sun = skymodel.sun_direction(o.sun_elevation, o.sun_azimuth)
        clip = camera.view_proj(w / h) @ np.append(camera.eye + sun * 1e4, 1.0)
        front = clip[3] > 1e-6
        if not front:
            return np.array([0.5, 0.5, 0.0, 0.0], np.float32)
        ndc = clip[:2] / clip[3]
        on = o.light_shafts and sun[1] > 0.0
        return np.array([ndc[0] * 0.5 + 0.5, -ndc[1] * 0.5 + 0.5,
                         SHAFT_STRENGTH if on else 0.0, 1.0], np.float32)

    def _encode_scene(self, enc, *, wind_on: bool, path: str):
        """Animation, shadow, early-Z and main passes into self.hdr."""
        o = self.options
        use_vertex = wind_on and path == "vertex" and self.wind is not None

        def vertex_path(g):
            return "vertex" if (use_vertex and g.has_wind) else "compute"

        if wind_on and path == "compute":
            for g in self.gpu_prims:
                if g.has_wind:
                    self.animators[g.leaves].encode(enc, g.anim_bind, g.n_vertices)

        def draw(rp, g, kind):
            vp = vertex_path(g)
            rp.set_pipeline(self._pipeline(kind, g.leaves, vp))
            rp.set_bind_group(1, g.material_bind)
            if vp == "vertex":
                rp.set_bind_group(2, self.wind_bind)
                for i, b in enumerate([g.position, g.normal, g.tangent, g.uv, g.color,
                                       g.wind_attrs] + ([g.pivot] if g.leaves else [])
                                      + [g.curve]):
                    rp.set_vertex_buffer(i, b)
            else:
                src = g.animated if (wind_on and g.has_wind) else g.static
                rp.set_vertex_buffer(0, src)
                rp.set_vertex_buffer(1, g.uv)
                rp.set_vertex_buffer(2, g.color)
            rp.set_index_buffer(g.index, "uint32")
            rp.draw_indexed(g.n_indices)

        if o.shadows:
            rp = enc.begin_render_pass(color_attachments=[], depth_stencil_attachment={
                "view": self.shadow_view, "depth_clear_value": 1.0, "depth_load_op": "clear",
                "depth_store_op": "store"})
            rp.set_bind_group(0, self.shadow_frame_bind)
            for g in self.gpu_prims:
                if not g.leaves:
                    draw(rp, g, "shadow")
            rp.end()
            rp = enc.begin_render_pass(color_attachments=[{
                "view": v, "clear_value": (0, 0, 0, 0), "load_op": "clear", "store_op": "store"}
                for v in self.layer_views])
            rp.set_bind_group(0, self.shadow_frame_bind)
            for g in self.gpu_prims:
                if g.leaves:
                    draw(rp, g, "layers")
            rp.end()
        # early-Z for the leaves
        rp = enc.begin_render_pass(color_attachments=[], depth_stencil_attachment={
            "view": self.depth.create_view(), "depth_clear_value": 1.0, "depth_load_op": "clear",
            "depth_store_op": "store"})
        rp.set_bind_group(0, self.frame_bind)
        for g in self.gpu_prims:
            if g.leaves:
                draw(rp, g, "prepass")
        rp.end()
        rp = enc.begin_render_pass(color_attachments=[{
            "view": self.views["hdr"], "clear_value": (0, 0, 0, 1), "load_op": "clear",
            "store_op": "store"}, {
            "view": self.id_tex.create_view(), "clear_value": (0, 0, 0, 0), "load_op": "clear",
            "store_op": "store"}], depth_stencil_attachment={
            "view": self.depth.create_view(), "depth_load_op": "load", "depth_store_op": "store"})
        rp.set_bind_group(0, self.frame_bind)
        for g in self.gpu_prims:
            if not g.leaves:
                draw(rp, g, "main")
        for g in self.gpu_prims:
            if g.leaves:
                draw(rp, g, "main")
        if o.ground:
            rp.set_pipeline(self.ground_pipe)
            rp.set_bind_group(0, self.frame_bind)
            rp.set_bind_group(1, self.sky_bind)
            rp.set_vertex_buffer(0, self.ground_vb)
            rp.set_index_buffer(self.ground_ib, "uint32")
            rp.draw_indexed(self.ground_n)
        rp.set_pipeline(self.sky_pipe)
        rp.set_bind_group(0, self.empty_bind)
        rp.set_bind_group(1, self.sky_bind)
        rp.draw(3)
        rp.end()

    def _fullscreen(self, enc, pipe, bind, view):
        rp = enc.begin_render_pass(color_attachments=[{
            "view": view, "clear_value": (0, 0, 0, 1), "load_op": "clear", "store_op": "store"}])
        rp.set_pipeline(self.post_pipes[pipe])
        rp.set_bind_group(0, bind)
        rp.draw(3)
        rp.end()

    def _encode_stats(self, enc):
        self._fullscreen(enc, "downsample", self.post_binds[0], self.views["half"])
        cp = enc.begin_compute_pass()
        cp.set_pipeline(self.lum_pipe)
        cp.set_bind_group(0, self.lum_bind)
        cp.dispatch_workgroups(1)
        cp.end()

    def _encode_post(self, enc, out_view, *, stats: bool):
        if stats:
            self._encode_stats(enc)
        else:
            self._fullscreen(enc, "downsample", self.post_binds[0], self.views["half"])
        self._fullscreen(enc, "bright", self.post_binds[1], self.views["blur_a"])
        self._fullscreen(enc, "blur", self.post_binds[2], self.views["blur_b"])
        self._fullscreen(enc, "blur", self.post_binds[3], self.views["blur_a"])
        if self._shafts_on:
            self._fullscreen(enc, "shafts_mask", self.post_binds[5], self.views["shaft_a"])
            self._fullscreen(enc, "shafts_blur", self.post_binds[6], self.views["shaft_b"])
        self._fullscreen(enc, "tonemap", self.post_binds[4], out_view)

    def encode_frame(self, out_view, *, camera: Camera | None = None, time: float | None = None):
        """Submit one full frame into ``out_view`` (a view of ``output_format``)."""
        o = self.options
        camera = camera or self.camera
        t = o.time if time is None else float(time)
        wind_on = o.wind and self.wind is not None
        if o.exposure == "rest" and not self._stats_valid:
            # Lbar of the rest pose: a fixed exposure, so moving leaves never change the sky.
            self._write_uniforms(camera, time=t, wind_on=False)
            enc = self.device.create_command_encoder()
            self._encode_scene(enc, wind_on=False, path="compute")
            self._encode_stats(enc)
            self.device.queue.submit([enc.finish()])
            self._stats_valid = True
        self._write_uniforms(camera, time=t, wind_on=wind_on)
        enc = self.device.create_command_encoder()
        self._encode_scene(enc, wind_on=wind_on, path=o.wind_path)
        self._encode_post(enc, out_view, stats=o.exposure == "frame")
        self.device.queue.submit([enc.finish()])

    def invalidate_exposure(self):
        self._stats_valid = False

    def _read_texture(self, tex, bpp, dtype, channels=4):
        wgpu = self.wgpu
        w, h = tex.size[:2]
        bpr = (w * bpp + 255) // 256 * 256
        buf = self.device.create_buffer(size=bpr * h, usage=wgpu.BufferUsage.COPY_DST
                                        | wgpu.BufferUsage.MAP_READ)
        enc = self.device.create_command_encoder()
        enc.copy_texture_to_buffer({"texture": tex}, {"buffer": buf, "bytes_per_row": bpr,
                                                      "rows_per_image": h}, (w, h, 1))
        self.device.queue.submit([enc.finish()])
        buf.map_sync(wgpu.MapMode.READ)
        raw = np.frombuffer(bytes(buf.read_mapped()), np.uint8).reshape(h, bpr)[:, : w * bpp]
        buf.unmap()
        buf.destroy()
        return raw.copy().view(dtype).reshape(h, w, channels)

    def render(self, *, camera: Camera | None = None, time: float | None = None,
               hdr: bool = False) -> np.ndarray:
        """One frame offscreen: (h, w, 4) uint8 sRGB, or with ``hdr`` the linear float frame."""
        self.encode_frame(self.ldr.create_view(), camera=camera, time=time)
        if hdr:
            return self._read_texture(self.hdr, 8, np.float16).astype(np.float32)
        return self._read_texture(self.ldr, 4, np.uint8)

    def ids(self) -> np.ndarray:
        """What each pixel of the last frame shows: (h, w) uint8 of :data:`IDS` values."""
        return self._read_texture(self.id_tex, 1, np.uint8, channels=1)[..., 0]

    def leaf_mask(self) -> np.ndarray:
        """(h, w) bool: the pixels of the last frame where a leaf is the nearest surface."""
        return self.ids() == IDS["leaves"]

    def stats(self) -> tuple:
        from .gpu import read_buffer

        v = np.frombuffer(read_buffer(self.device, self.stats_buf, 16), np.float32)
        return float(v[0]), float(v[1])
