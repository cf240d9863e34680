"""The viewer's pipelines and render targets: bind group layouts, shader modules, the tree's
pipelines per pass and wind path, sky, ground and post passes, the HDR/id/bloom/shaft
targets and the shadow and leaf-layer maps (a mix-in of :class:`vegbake.viewer.render.Renderer`)."""

from __future__ import annotations

from .. import shaders
from ..errors import OptionsError
from .gpu import ANIMATED_STRIDE, WindAnimator, WindData
from .options import DEPTH_FORMAT, FRONT_FORMAT, HDR_FORMAT, ID_FORMAT, LAYER_FORMAT

__all__ = ["Pipelines", "MAIN_TARGETS", "LAYER_TARGETS"]

MAIN_TARGETS = [{"format": HDR_FORMAT}, {"format": ID_FORMAT}]
_ADD = {"operation": "add", "src_factor": "one", "dst_factor": "one"}
LAYER_TARGETS = [{"format": LAYER_FORMAT, "blend": {"color": _ADD, "alpha": _ADD}}] * 2
_MIN = {"operation": "min", "src_factor": "one", "dst_factor": "one"}
FRONT_TARGETS = [{"format": FRONT_FORMAT, "blend": {"color": _MIN, "alpha": _MIN}}]


class Pipelines:
    """Builds the pipelines (:meth:`_build_pipelines`) and targets (:meth:`_build_targets`,
    :meth:`_build_shadow`) of a renderer."""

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
            {"binding": 6, "visibility": SS.FRAGMENT,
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
                    "layers": ("leaves_layers.frag", "frag", {}),
                    "front": ("leaves_front.frag", "frag", {})}.items():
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
        """kind: main, prepass, shadow (bark), front or layers (leaves)."""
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
        elif kind in ("layers", "front"):
            fragment = {"module": self.mod_leaves, "entry_point": f"fs_leaf_{kind}",
                        "targets": LAYER_TARGETS if kind == "layers" else FRONT_TARGETS}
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
        elif kind in ("layers", "front"):
            fragment = {"module": self.glsl_mods[kind], "entry_point": "main",
                        "targets": LAYER_TARGETS if kind == "layers" else FRONT_TARGETS}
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

    def _build_shadow(self, size, layer_size, front_size):
        wgpu = self.wgpu
        TU = wgpu.TextureUsage
        dev = self.device
        self.shadow_size = int(size)
        self.layer_size = int(layer_size)
        self.shadow_tex = dev.create_texture(size=(size, size, 1), format=DEPTH_FORMAT,
                                             usage=TU.RENDER_ATTACHMENT | TU.TEXTURE_BINDING)
        self.shadow_view = self.shadow_tex.create_view()
        self.layer_tex = [dev.create_texture(size=(layer_size, layer_size, 1), format=LAYER_FORMAT,
                                             usage=TU.RENDER_ATTACHMENT | TU.TEXTURE_BINDING
                                             | TU.COPY_SRC)
                          for _ in range(2)]
        self.layer_views = [t.create_view() for t in self.layer_tex]
        # the first leaf's light depth per texel: at least the layer map's size (its slices
        # start there) and finer for leaf_cover's test (docs/translucency.md s22)
        front_size = max(int(front_size), self.layer_size)
        self.front_tex = dev.create_texture(size=(front_size, front_size, 1), format=FRONT_FORMAT,
                                            usage=TU.RENDER_ATTACHMENT | TU.TEXTURE_BINDING)
        self.front_view = self.front_tex.create_view()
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
            {"binding": 5, "resource": self.layer_views[1]},
            {"binding": 6, "resource": self.front_view}] + common)

        # the light's passes write the maps, so they bind stand-ins (the layer pass reads the
        # leaves' first depth that the pass before it wrote)
        def light_bind(front):
            return dev.create_bind_group(layout=self.frame_layout, entries=[
                {"binding": 0, "resource": {"buffer": self.shadow_frame_buf}},
                {"binding": 1, "resource": dummy.create_view()},
                {"binding": 4, "resource": dummy_layers.create_view()},
                {"binding": 5, "resource": dummy_layers.create_view()},
                {"binding": 6, "resource": front}] + common)

        self.shadow_frame_bind = light_bind(dummy_layers.create_view())
        self.layer_frame_bind = light_bind(self.front_view)
