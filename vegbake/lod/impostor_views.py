"""All the views of an impostor rendered into one atlas (docs/lod.md, "Impostor").

The bake needs LOD 0 from ``n`` directions, each ``big x big`` pixels.  One frame per view
(the renderer's :meth:`~vegbake.viewer.render.Renderer.render`) costs a shadow map, the
leaf-layer maps, the exposure pass and four read-backs per view, all the same for every view
(wind off, one sun): 1 440 submissions for 144 views.  Here the renderer's targets are one
atlas of ``cols x cols`` views; the shadow and leaf-layer maps are drawn once, then an
early-Z pass and a main pass draw each view into its own viewport (its own frame and sky
uniforms, the pipelines, buffers and materials built once), :data:`VIEWS_PER_SUBMISSION`
views a submission, and the HDR, id and depth atlases are read back once.  (All 144 views in
one submission made a software rasteriser bin every triangle of them first: the paper tree's
bake went from 650 to 1 712 MiB in that call, the Sapling conifer's default build peaked at
3.7 GiB; 4 views a submission: 1 015 MiB and 1.8 GiB, the same bits.)  The exposure of each view (Reinhard's log average and the largest
luminance of the view's half-size frame, ``luminance.comp.wgsl``) is taken from its tile on
the CPU, as the renderer's 2 x 2 downsample and compute pass take it from a frame.

With ``time`` the wind is on (the compute animation at that time, strength
``strength_scale``): the shadow and layer maps are drawn from the moved tree too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["ViewStack", "ViewRenderer", "render_views", "view_exposure"]

_LUMA = np.array([0.2126, 0.7152, 0.0722])
#: log(DELTA + l) in the exposure pass (luminance.comp.wgsl)
_DELTA = 1e-4


@dataclass
class ViewStack:
    """The views' frames.

    Attributes
    ----------
    hdr : (n, big, big, 3) float32
        Linear radiance (the HDR target, rgba16float).
    ids : (n, big, big) uint8
        What each pixel shows (``IDS``).
    ndc_depth : (n, big, big) float32
        The depth buffer's values.
    log_average, max_luminance : (n,) float64
        Each view's exposure statistics.
    """

    hdr: np.ndarray
    ids: np.ndarray
    ndc_depth: np.ndarray
    log_average: np.ndarray
    max_luminance: np.ndarray


#: Views drawn per submission (see :meth:`ViewRenderer.render`).
VIEWS_PER_SUBMISSION = 4


def view_exposure(hdr: np.ndarray):
    """Per view, the renderer's exposure statistics of a frame: the 2 x 2 box downsample into
    the half-size rgba16float target, then the log average of ``DELTA + l`` and the largest
    ``l`` (luminance, clamped at 0).

    Parameters
    ----------
    hdr : (n, h, w, 3) float

    Returns
    -------
    log_average, max_luminance : (n,) float64
    """
    n, h, w = hdr.shape[:3]
    hh, hw = h // 2, w // 2
    if hh and hw:
        half = hdr[:, : 2 * hh, : 2 * hw].astype(np.float32).reshape(n, hh, 2, hw, 2, 3)
        half = half.mean(axis=(2, 4)).astype(np.float16).astype(np.float64)
    else:                                         # a frame of one pixel row or column
        half = hdr.astype(np.float64)
    lum = np.maximum(half @ _LUMA, 0.0)
    return (np.exp(np.log(_DELTA + lum).mean(axis=(1, 2))), lum.max(axis=(1, 2)))


def _grid(n: int, big: int):
    cols = int(math.ceil(math.sqrt(n)))
    side = cols * big
    if side > 8192:
        from ..errors import OptionsError

        raise OptionsError(f"{n} impostor views of {big} pixels need a {side}-pixel atlas "
                           "(at most 8192)", stage="lod", fix="pass fewer views or a smaller tile")
    return cols, side


class ViewRenderer:
    """The renderer, its atlas targets and each view's uniforms, built once; :meth:`render`
    draws every view at rest or under the wind at a time.

    Parameters
    ----------
    scene : vegbake.viewer.gltf.Scene
    cameras : sequence of vegbake.viewer.camera.Camera
    big : int
        Pixels per side of each view.
    shadow_size : int
    strength_scale : float
        The wind's strength factor under the wind.
    """

    def __init__(self, scene, cameras, big: int, *, shadow_size: int = 2048,
                 strength_scale: float = 1.0, device=None):
        from ..viewer.gpu import get_device
        from ..viewer.render import Renderer, RenderOptions

        self.n = n = len(cameras)
        self.big = big
        self.cols, side = _grid(n, big)
        self.strength_scale = float(strength_scale)
        opts = RenderOptions(width=side, height=side, time=0.0, ground=False, wind=False,
                             shadow_size=shadow_size)
        self.r = r = Renderer(scene, opts, device=device or get_device())
        dev = r.device
        TU = r.wgpu.TextureUsage
        r.depth = dev.create_texture(size=(side, side, 1), format="depth32float",
                                     usage=TU.RENDER_ATTACHMENT | TU.COPY_SRC)
        # per view: its frame and sky uniforms (the renderer writes them where these point)
        BU = r.wgpu.BufferUsage
        self.frame_binds, self.sky_binds = [], []
        common = [{"binding": 1, "resource": r.shadow_view},
                  {"binding": 2, "resource": r.samplers["shadow"]},
                  {"binding": 3, "resource": r.samplers["material"]},
                  {"binding": 4, "resource": r.layer_views[0]},
                  {"binding": 5, "resource": r.layer_views[1]},
                  {"binding": 6, "resource": r.front_view}]
        frame_buf, sky_buf = r.frame_buf, r.sky_buf
        for cam in cameras:
            fb = dev.create_buffer(size=256, usage=BU.UNIFORM | BU.COPY_DST)
            sb = dev.create_buffer(size=64 + 16 * 8, usage=BU.UNIFORM | BU.COPY_DST)
            r.frame_buf, r.sky_buf = fb, sb
            r._write_uniforms(cam, time=0.0, wind_on=False)
            self.frame_binds.append(dev.create_bind_group(layout=r.frame_layout, entries=[
                {"binding": 0, "resource": {"buffer": fb}}] + common))
            self.sky_binds.append(dev.create_bind_group(layout=r.sky_layout, entries=[
                {"binding": 0, "resource": {"buffer": sb}}]))
        r.frame_buf, r.sky_buf = frame_buf, sky_buf
        self.prims = [g for g in r.gpu_prims if not g.is_impostor]

    def resize(self, big: int) -> None:
        """Views of ``big`` pixels from now on (the atlas targets rebuilt)."""
        r = self.r
        self.big = int(big)
        self.cols, side = _grid(self.n, self.big)
        r.set_options(width=side, height=side)
        TU = r.wgpu.TextureUsage
        r.depth = r.device.create_texture(size=(side, side, 1), format="depth32float",
                                          usage=TU.RENDER_ATTACHMENT | TU.COPY_SRC)

    def _draw(self, rp, g, kind, wind_on):
        rp.set_pipeline(self.r._pipeline(kind, g.leaves, "compute"))
        rp.set_bind_group(1, g.material_bind)
        rp.set_vertex_buffer(0, g.animated if (wind_on and g.has_wind) else g.static)
        rp.set_vertex_buffer(1, g.uv)
        rp.set_vertex_buffer(2, g.color)
        rp.set_index_buffer(g.index, "uint32")
        rp.draw_indexed(g.n_indices)

    def _viewport(self, rp, v):
        big = self.big
        x, y = (v % self.cols) * big, (v // self.cols) * big
        rp.set_viewport(x, y, big, big, 0.0, 1.0)
        rp.set_scissor_rect(x, y, big, big)

    def render(self, time: float | None = None, views=None) -> ViewStack:
        """Every view (or those of the indices ``views``, in that order), at rest (``time``
        None) or under the wind at ``time`` seconds (the shadow and leaf-layer maps drawn
        from the moved tree too)."""
        r, prims, draw = self.r, self.prims, self._draw
        dev = r.device
        wind_on = time is not None and r.wind is not None
        enc = dev.create_command_encoder()
        if wind_on:
            r.wind.update(dev, time=float(time), params=r.params,
                          strength_scale=self.strength_scale)
            for g in prims:
                if g.has_wind:
                    r.animators[g.leaves].encode(enc, g.anim_bind, g.n_vertices)
        if r.options.shadows:
            r.encode_light_maps(enc, prims, lambda rp, g, kind: draw(rp, g, kind, wind_on))
        depth_view = r.depth.create_view()
        order = list(range(self.n)) if views is None else [int(v) for v in views]
        # the views in chunks, one submission each: a software rasteriser (llvmpipe/lavapipe)
        # bins every triangle of a submission before it draws, so 144 views of LOD 0 in one
        # submission held ~1 GB of bins (paper: RSS 650 -> 1712 MiB in this call); the views
        # do not overlap, so the pixels are the same in any chunking
        slots = list(enumerate(order))
        for at in range(0, len(slots), VIEWS_PER_SUBMISSION):
            first = at == 0
            if not first:
                enc = dev.create_command_encoder()
            load = "clear" if first else "load"
            chunk = slots[at:at + VIEWS_PER_SUBMISSION]
            rp = enc.begin_render_pass(color_attachments=[], depth_stencil_attachment={
                "view": depth_view, "depth_clear_value": 1.0, "depth_load_op": load,
                "depth_store_op": "store"})
            for slot, v in chunk:
                self._viewport(rp, slot)
                rp.set_bind_group(0, self.frame_binds[v])
                for g in prims:
                    if g.leaves:
                        draw(rp, g, "prepass", wind_on)
            rp.end()
            rp = enc.begin_render_pass(color_attachments=[{
                "view": r.views["hdr"], "clear_value": (0, 0, 0, 1), "load_op": load,
                "store_op": "store"}, {
                "view": r.id_tex.create_view(), "clear_value": (0, 0, 0, 0), "load_op": load,
                "store_op": "store"}], depth_stencil_attachment={
                "view": depth_view, "depth_load_op": "load", "depth_store_op": "store"})
            for slot, v in chunk:
                self._viewport(rp, slot)
                rp.set_bind_group(0, self.frame_binds[v])
                for leaves in (False, True):
                    for g in prims:
                        if g.leaves == leaves:
                            draw(rp, g, "main", wind_on)
                rp.set_pipeline(r.sky_pipe)
                rp.set_bind_group(0, r.empty_bind)
                rp.set_bind_group(1, self.sky_binds[v])
                rp.draw(3)
            rp.end()
            dev.queue.submit([enc.finish()])
        hdr = r._read_texture(r.hdr, 8, np.float16)[..., :3]
        ids = r._read_texture(r.id_tex, 1, np.uint8, channels=1)[..., 0]
        ndc = r._read_texture(r.depth, 4, np.float32, channels=1)[..., 0]
        n, cols, big = len(order), self.cols, self.big

        def tiles(a):
            t = a.reshape(cols, big, cols, big, *a.shape[2:]).swapaxes(1, 2)
            return np.ascontiguousarray(t.reshape(cols * cols, big, big, *a.shape[2:])[:n])

        hdr_t = tiles(hdr).astype(np.float32)
        la, ml = view_exposure(hdr_t)
        return ViewStack(hdr=hdr_t, ids=tiles(ids), ndc_depth=tiles(ndc), log_average=la,
                         max_luminance=ml)


def render_views(scene, cameras, big: int, *, shadow_size: int = 2048, time: float | None = None,
                 strength_scale: float = 1.0, device=None) -> ViewStack:
    """Render ``scene`` from every camera of ``cameras`` (square frames ``big`` pixels wide)
    (:class:`ViewRenderer`); ``time`` None: at rest, wind off; else under
    the wind at ``time`` seconds, strength x ``strength_scale``.

    Returns
    -------
    ViewStack
    """
    return ViewRenderer(scene, cameras, big, shadow_size=shadow_size,
                        strength_scale=strength_scale, device=device).render(time)
