"""The offscreen (and windowed) renderer: wgpu pipelines built from the glTF scene.

Pass structure, once per frame (see docs/shaders.md):

1. animation (compute, ``animate.comp.wgsl``): wind into per-primitive vertex buffers
   (only with ``wind_path="compute"``; the vertex path evaluates ``wind.wgsl`` per pass);
2. shadow map of the bark (depth only, fitted to the tree's bounds);
3. leaf-layer map (the translucent shadow): the leaves' first and last light depth per texel
   and the first one's far depth (min-blended rgba16float, ``leaf_front_size`` texels, the
   first-leaf test of a leaf's sun: docs/translucency.md s22), then alpha-tested leaves (at
   the albedo's full resolution: each texel one ray) counted per light-depth slice between
   them (deep opacity maps), 8 slices in two additive rgba16float targets, so light through
   several leaves dims by the leaf's transmittance per layer and no leaf shadows itself;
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

import numpy as np

from .. import shaders
from ..errors import OptionsError
from . import sky as skymodel
from .camera import EYE_FRACTION, Camera, eye_height, look_at, orthographic, perspective
from .gltf import Scene
from .gpu import get_device
from .options import (DEPTH_FORMAT, GROUND_RADIUS, HDR_FORMAT, ID_FORMAT, IDS, LAYER_FORMAT,
                      LAYER_SLICES, LDR_FORMAT, SHAFT_STRENGTH, SUN_DISC_GAIN, SUN_DISC_RADIUS,
                      WIND_PATHS, RenderOptions)
from .pipelines import LAYER_TARGETS, MAIN_TARGETS, Pipelines
from .resources import SceneResources, compute_tangents

__all__ = ["RenderOptions", "Camera", "Renderer", "WIND_PATHS", "compute_tangents",
           "look_at", "perspective", "orthographic", "eye_height", "EYE_FRACTION", "IDS"]

# re-exported names of the modules this one was split into (callers import them from here)
_REEXPORTED = (DEPTH_FORMAT, GROUND_RADIUS, HDR_FORMAT, ID_FORMAT, LAYER_FORMAT, LDR_FORMAT,
               SUN_DISC_GAIN, SUN_DISC_RADIUS, LAYER_TARGETS, MAIN_TARGETS)


class Renderer(SceneResources, Pipelines):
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
        self._build_impostors()
        self._build_targets(options.width, options.height)
        self._build_shadow(options.shadow_size, options.layer_size, options.leaf_front_size)

    # ------------------------------------------------------------------ per frame
    def _build_impostors(self):
        """An octahedral impostor (``VEGBAKE_impostor``) is drawn as its own camera-facing
        quad (viewer/impostor.py) instead of its fallback cards, which only sway it."""
        from .impostor import ImpostorDraw

        self.impostor_draws = []
        for g in self.gpu_prims:
            g.hidden = False                     # set_lod_fade: a level faded out entirely
            g.is_impostor = getattr(g.prim, "impostor", None) is not None
            if g.is_impostor:
                self.impostor_draws.append(ImpostorDraw(self, g))

    def set_lod_fade(self, share: float) -> None:
        """Cross-fade of a scene made by :func:`vegbake.viewer.crossfade.fade_scene`: a share
        ``share`` (0..1) of the pixels, a 4 x 4 Bayer pattern, goes from the finer level's
        primitives to the coarser one's (``lod_fade.wgsl``); a level with no pixels left is
        not drawn at all, shadows included."""
        sides = getattr(self.scene, "fade_sides", None)
        if not sides:
            return
        share = float(min(max(share, 0.0), 1.0))
        q = self.device.queue
        for g, side in zip(self.gpu_prims, sides):
            fade = np.array([share, float(side), 1.0, 0.0], np.float32)
            g.hidden = (side == 0 and share >= 1.0) or (side == 1 and share <= 0.0)
            q.write_buffer(g.material_buf, 96, fade.tobytes())
            for imp in self.impostor_draws:
                if imp.g is g:
                    imp.fade = fade

    def set_options(self, **changes):
        """Change options between frames (size and shadow size rebuild their targets)."""
        old = self.options
        self.options = dataclasses.replace(old, **changes)
        if (self.options.width, self.options.height) != (old.width, old.height):
            self._build_targets(self.options.width, self.options.height)
        o = self.options
        if (o.shadow_size, o.layer_size, o.leaf_front_size) != (old.shadow_size, old.layer_size,
                                                                old.leaf_front_size):
            self._build_shadow(o.shadow_size, o.layer_size, o.leaf_front_size)
        self._stats_valid = False

    def set_params(self, params: dict):
        """New artist wind parameters (the glTF extension's ``parameters`` schema)."""
        self.params = dict(params)

    def _wind_margin(self) -> float:
        """Metres a vertex may sway from its rest position (and 5 % of the tree's size)."""
        if self.params is None:
            return 0.0
        lo, hi = self.bounds
        return float(np.sum(np.abs(self.params["amplitude"]))) * 2 * max(
            abs(self.params["strength"]) * self.options.strength_scale, 1.0) + 0.05 * float(
            np.linalg.norm(hi - lo))

    def light_matrix(self) -> np.ndarray:
        o = self.options
        sun = skymodel.sun_direction(o.sun_elevation, o.sun_azimuth)
        lo, hi = self.bounds
        center = (lo + hi) / 2
        radius = float(np.linalg.norm(hi - lo)) / 2 + self._wind_margin()
        eye = center + sun * radius * 2
        return orthographic(radius, radius * 0.5, radius * 3.5) @ look_at(eye, center)

    #: The tree's bounding sphere in the light's depth (near 0.5 r, far 3.5 r, centre at 2 r)
    #: spans [1/6, 5/6]: the leaf-layer slices share that range where there are no leaves.
    LAYER_DEPTH = (1.0 / 6.0, 5.0 / 6.0)

    def layer_depth(self, lvp: np.ndarray) -> tuple[float, float]:
        """The light-depth range (z0, z1) that the leaf-layer slices share: the leaves' own
        (LOD 0's rest positions through ``lvp`` (4, 4), widened by the wind's margin), not the
        bounding sphere's.  A narrow crown on a tall trunk fills 2-3 of the sphere's 8 slices,
        and leaves in a leaf's own slice never shadow it (lighting.vsl ``leaf_layers``): Aspen
        Small's backlit leaves were 1.36x Cycles' direct light with the sphere's range
        (docs/translucency.md §14)."""
        pts = getattr(self, "_leaf_points", None)
        if pts is None:
            level = self.scene.level(0) if self.scene.lods else self.scene
            leaf = [p.positions for p in level.primitives if p.is_leaves and len(p.positions)]
            pts = np.concatenate(leaf).astype(np.float64) if leaf else np.zeros((0, 3))
            self._leaf_points = pts
        if not len(pts):
            return self.LAYER_DEPTH
        z = pts @ lvp[2, :3] + lvp[2, 3]
        pad = self._wind_margin() * abs(lvp[2, 2]) + 1e-4
        z0, z1 = max(float(z.min()) - pad, 0.0), min(float(z.max()) + pad, 1.0)
        return (z0, z1) if z1 > z0 + 1e-6 else self.LAYER_DEPTH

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
                          int(o.sky_light) | 2 * int(o.sky_light and o.sky_transmission)
                          | 4 * int(o.bounce)
                          | 8 * int(o.deep_layers and o.layer_texel_range)
                          | 16 * int(o.layer_full_alpha)
                          | 32 * int(o.deep_layers and o.leaf_cover)],
                         np.uint32)
        ground = float(np.dot(skymodel.GROUND_ALBEDO, (0.2126, 0.7152, 0.0722))) if o.ground else 0.0
        sky_fit = skymodel.sky_irradiance_fit(sun, o.turbidity, ground_albedo=ground)
        z0, z1 = self.layer_depth(lvp)
        extra = np.zeros(12, np.float32)
        extra[0:4] = [z0, LAYER_SLICES / (z1 - z0), LAYER_SLICES,
                      o.layer_growth if o.deep_layers else 1.0]
        # the sun through leaf layers only where leaves transmit: translucency off, each
        # layer blocks it, as an opaque leaf does (and as Cycles' leaves without their
        # translucent BSDF; docs/translucency.md s21)
        extra[4:7] = self.leaf_tint if o.layer_transmission and o.translucency else 0.0
        extra[7] = sky_fit[4]
        extra[8] = o.haze
        extra[9:12] = sky_fit[1:4]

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
        for imp in self.impostor_draws:
            imp.write(q, vp, camera.eye, sun)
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

        for g in self.gpu_prims:
            if wind_on and g.has_wind and (path == "compute" or g.is_impostor):
                self.animators[g.leaves].encode(enc, g.anim_bind, g.n_vertices)

        def draw(rp, g, kind):
            if g.is_impostor or g.hidden:        # the impostor: its ImpostorDraw (main pass)
                return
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
            self.encode_light_maps(enc, self.gpu_prims, draw)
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
        for imp in self.impostor_draws:
            if not imp.g.hidden:
                imp.draw(rp, wind_on=wind_on)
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

    def encode_light_maps(self, enc, prims, draw):
        """The sun's passes: the bark's shadow map, the leaves' first and last light depth
        per texel (``front_tex``; with ``deep_layers`` off 0 and 1, the crown's range) and
        the leaf-layer map between them.  ``draw(rp, g, kind)`` draws one primitive of
        ``prims``; the impostor bake (lod/impostor_views.py) calls this with its own."""
        rp = enc.begin_render_pass(color_attachments=[], depth_stencil_attachment={
            "view": self.shadow_view, "depth_clear_value": 1.0, "depth_load_op": "clear",
            "depth_store_op": "store"})
        rp.set_bind_group(0, self.shadow_frame_bind)
        for g in prims:
            if not g.leaves:
                draw(rp, g, "shadow")
        rp.end()
        deep = self.options.deep_layers
        rp = enc.begin_render_pass(color_attachments=[{
            "view": self.front_view, "clear_value": (4.0, 4.0, 4.0, 0) if deep else (0, -1.0, 0, 0),
            "load_op": "clear", "store_op": "store"}])
        if deep:
            rp.set_bind_group(0, self.shadow_frame_bind)
            for g in prims:
                if g.leaves:
                    draw(rp, g, "front")
        rp.end()
        rp = enc.begin_render_pass(color_attachments=[{
            "view": v, "clear_value": (0, 0, 0, 0), "load_op": "clear", "store_op": "store"}
            for v in self.layer_views])
        rp.set_bind_group(0, self.layer_frame_bind)
        for g in prims:
            if g.leaves:
                draw(rp, g, "layers")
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

    def leaf_layer_counts(self) -> np.ndarray:
        """(n, n, 8) float32: the last frame's leaf-layer map, leaf fragments per slice and texel
        (n = ``layer_size``, row 0 at the light's top)."""
        return np.concatenate([self._read_texture(t, 8, np.float16).astype(np.float32)
                               for t in self.layer_tex], axis=-1)

    def leaf_mask(self) -> np.ndarray:
        """(h, w) bool: the pixels of the last frame where a leaf is the nearest surface."""
        return self.ids() == IDS["leaves"]

    def stats(self) -> tuple:
        from .gpu import read_buffer

        v = np.frombuffer(read_buffer(self.device, self.stats_buf, 16), np.float32)
        return float(v[0]), float(v[1])
