"""The motion-vector debug view (``vegbake view --show motion``).

The animation pass writes each vertex's position now and at the previous frame's time
(``AnimatedVertex.previous``, docs/wind.md "Motion vectors"); this pass draws them with
``motion.wgsl``: a display colour (grey = still, red/green = motion along +x/+y, ``gain`` per
pixel) and the motion itself in pixels, which :meth:`MotionView.render` returns.  The camera is
the same for both frames: the view shows the wind's motion, what a TAA or motion-blur pass
would add to its camera motion.
"""

from __future__ import annotations

import numpy as np

from .. import shaders
from .gpu import ANIMATED_STRIDE

__all__ = ["MotionView", "DEFAULT_GAIN"]

#: Display gain: colour change per pixel of motion (0.2: 2.5 px per frame saturates).
DEFAULT_GAIN = 0.2
_DEPTH = "depth32float"


class MotionView:
    """Draws a :class:`vegbake.viewer.render.Renderer`'s animated primitives as motion vectors.

    Parameters
    ----------
    renderer : Renderer
        Its scene, camera, wind data and animation passes are used as they are.
    gain : float
        Display colour change per pixel of motion.
    """

    def __init__(self, renderer, *, gain: float = DEFAULT_GAIN):
        import wgpu

        self.r = renderer
        self.gain = float(gain)
        dev = renderer.device
        self.device = dev
        module = dev.create_shader_module(label="motion", code=shaders.load("motion.wgsl"))
        self.uniform = dev.create_buffer(size=80, usage=wgpu.BufferUsage.UNIFORM
                                         | wgpu.BufferUsage.COPY_DST)
        layout = dev.create_bind_group_layout(entries=[
            {"binding": 0, "visibility": wgpu.ShaderStage.VERTEX | wgpu.ShaderStage.FRAGMENT,
             "buffer": {"type": wgpu.BufferBindingType.uniform}}])
        self.bind = dev.create_bind_group(layout=layout, entries=[
            {"binding": 0, "resource": {"buffer": self.uniform}}])
        self.display_format = renderer.output_format
        self.pipeline = dev.create_render_pipeline(
            layout=dev.create_pipeline_layout(bind_group_layouts=[layout]),
            vertex={"module": module, "entry_point": "vs_motion", "buffers": [
                {"array_stride": ANIMATED_STRIDE, "attributes": [
                    {"format": "float32x4", "offset": 0, "shader_location": 0},
                    {"format": "float32x4", "offset": 48, "shader_location": 1}]}]},
            primitive={"topology": "triangle-list", "cull_mode": "none"},
            depth_stencil={"format": _DEPTH, "depth_write_enabled": True,
                           "depth_compare": "less"},
            fragment={"module": module, "entry_point": "fs_motion", "targets": [
                {"format": self.display_format}, {"format": "rg32float"}]})
        self._targets = None

    def _ensure_targets(self, size):
        import wgpu

        if self._targets is not None and self._targets[0] == size:
            return self._targets
        w, h = size
        usage = wgpu.TextureUsage.RENDER_ATTACHMENT | wgpu.TextureUsage.COPY_SRC
        color = self.device.create_texture(size=(w, h, 1), format=self.display_format, usage=usage)
        pixels = self.device.create_texture(size=(w, h, 1), format="rg32float", usage=usage)
        depth = self.device.create_texture(size=(w, h, 1), format=_DEPTH,
                                           usage=wgpu.TextureUsage.RENDER_ATTACHMENT)
        self._targets = (size, color, pixels, depth)
        return self._targets

    def encode(self, out_view, *, camera=None, time: float | None = None, dt: float = 1 / 60,
               size=None):
        """Animate at ``time`` (previous frame ``time - dt``) and draw into ``out_view``."""
        r = self.r
        o = r.options
        camera = camera or r.camera
        t = o.time if time is None else float(time)
        w, h = size or r.size
        _, _, pixels, depth = self._ensure_targets((w, h))
        wind_on = o.wind and r.wind is not None
        r._write_uniforms(camera, time=t, wind_on=wind_on)
        if r.wind is not None:
            r.wind.update(self.device, time=t, previous_time=t - dt,
                          params=r.params or r.wind.params,
                          strength_scale=o.strength_scale if wind_on else 0.0)
        near = max(camera.distance * 0.01, 0.01)
        vp = camera.view_proj(w / h, (near, camera.distance * 10 + 2000))
        u = np.zeros(20, np.float32)
        u[0:16] = vp.T.reshape(-1)
        u[16:19] = (w, h, self.gain)
        self.device.queue.write_buffer(self.uniform, 0, u.tobytes())
        enc = self.device.create_command_encoder()
        if wind_on:
            for g in r.gpu_prims:
                if g.has_wind:
                    r.animators[g.leaves].encode(enc, g.anim_bind, g.n_vertices)
        rp = enc.begin_render_pass(
            color_attachments=[
                {"view": out_view, "clear_value": (0.08, 0.08, 0.08, 1.0), "load_op": "clear",
                 "store_op": "store"},
                {"view": pixels.create_view(), "clear_value": (0, 0, 0, 0), "load_op": "clear",
                 "store_op": "store"}],
            depth_stencil_attachment={"view": self._targets[3].create_view(),
                                      "depth_clear_value": 1.0, "depth_load_op": "clear",
                                      "depth_store_op": "store"})
        rp.set_pipeline(self.pipeline)
        rp.set_bind_group(0, self.bind)
        for g in r.gpu_prims:
            animated = wind_on and g.has_wind
            rp.set_vertex_buffer(0, g.animated if animated else g.static)
            rp.set_index_buffer(g.index, "uint32")
            rp.draw_indexed(g.n_indices)
        rp.end()
        self.device.queue.submit([enc.finish()])

    def render(self, *, camera=None, time: float | None = None, dt: float = 1 / 60):
        """One frame offscreen.

        Returns
        -------
        image : (h, w, 4) uint8
            The display colours (in the renderer's output format, sRGB-encoded if it is one).
        pixels : (h, w, 2) float32
            Screen-space motion in pixels (x right, y down) between ``time - dt`` and ``time``.
        """
        size, color, pixels, _ = self._ensure_targets(self.r.size)
        self.encode(color.create_view(), camera=camera, time=time, dt=dt, size=size)
        img = self.r._read_texture(color, 4, np.uint8)
        px = self.r._read_texture(pixels, 8, np.float32, channels=2)
        return img, px
