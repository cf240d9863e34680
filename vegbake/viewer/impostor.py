"""The octahedral impostor in the viewer: what ``VEGBAKE_impostor`` holds and its draw.

The file's impostor level is a primitive of two crossed cards (the fallback other readers
draw) with ``extensions.VEGBAKE_impostor`` (docs/format.md).  The reader keeps the cards as
the primitive (their wind attributes sway it: the compute pass animates them) and attaches
:class:`ImpostorData`; the renderer then draws, instead of the cards, one camera-facing quad
(``shaders/wgsl/impostor.wgsl``) whose row ``r`` moves with card vertex ``2r`` / ``2r + 1``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .. import shaders

__all__ = ["EXTENSION", "ImpostorData", "read_impostor", "blended_gain", "ImpostorDraw",
           "UNIFORM_SIZE"]

EXTENSION = "VEGBAKE_impostor"
UNIFORM_SIZE = 368
#: Level gains the uniform holds (mip levels -2 .. 9).
MAX_GAINS = 12


@dataclass
class ImpostorData:
    """The extension's data.

    Attributes
    ----------
    color : (H, W, 4) float32
        Linear radiance / ``radiance_scale`` and coverage.
    normal_depth : (H, W, 4) float32
        ``0.5 n + 0.5`` and ``0.5 t + 0.5`` as stored.
    views, tile, rows : int
    center : (3,) float32
    radius, radiance_scale : float
    sun : (3,) float32
    level_gain : (L, 4) float32
        Factors on the drawn colour (r, g, b) and coverage per mip level
        ``gain_first_lod`` + i (1: none).
    gain_first_lod : int
    """

    color: np.ndarray
    normal_depth: np.ndarray
    views: int
    tile: int
    rows: int
    center: np.ndarray
    radius: float
    radiance_scale: float
    sun: np.ndarray
    level_gain: np.ndarray = dataclasses.field(
        default_factory=lambda: np.ones((1, 4), np.float32))
    gain_first_lod: int = 0
    view_gain: np.ndarray | None = None


def _linear(x):
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def _view_gain(ext: dict):
    """``viewLevelGain`` as (views^2, L, 4) float32 (L levels as ``levelGain``), or None."""
    vg = ext.get("viewLevelGain")
    if not vg:
        return None
    a = np.asarray(vg, np.float32)
    n = int(ext["views"]) ** 2
    if a.ndim != 2 or a.shape[0] != n or a.shape[1] % 4:
        return None
    return a.reshape(n, -1, 4)[:, :MAX_GAINS]


def blended_gain(data: "ImpostorData", eye) -> np.ndarray:
    """(L, 4) the level gains the quad is drawn with from ``eye``: the per-view gains of the
    three views it blends (lod/octahedral.py ``nearest3``, the shader's cell and weights,
    constant over the quad), weighted; the file's ``levelGain`` without per-view gains."""
    if data.view_gain is None:
        return np.asarray(data.level_gain, np.float32)
    from ..lod.octahedral import nearest3

    d = np.asarray(eye, np.float64) - np.asarray(data.center, np.float64)
    d /= max(float(np.linalg.norm(d)), 1e-12)
    cells, w = nearest3(d, data.views)
    idx = cells[:, 1] * data.views + cells[:, 0]
    return (w[:, None, None] * data.view_gain[idx]).sum(axis=0).astype(np.float32)


def read_impostor(ext: dict, image) -> ImpostorData:
    """:class:`ImpostorData` from the extension object; ``image(texture_index)`` returns a
    texture's decoded (H, W, C) values in [0, 1]."""
    color = np.asarray(image(int(ext["colorTexture"]["index"])), np.float32)
    nd = np.asarray(image(int(ext["normalDepthTexture"]["index"])), np.float32)
    color = color.copy()
    color[..., :3] = _linear(color[..., :3])
    return ImpostorData(color=color, normal_depth=nd, views=int(ext["views"]),
                        tile=int(ext["tileSize"]), rows=int(ext["rows"]),
                        center=np.asarray(ext["center"], np.float32),
                        radius=float(ext["radius"]), radiance_scale=float(ext["radianceScale"]),
                        sun=np.asarray(ext["sun"], np.float32),
                        level_gain=np.asarray(ext.get("levelGain", [[1.0] * 4]),
                                              np.float32).reshape(-1, 4)[:MAX_GAINS],
                        gain_first_lod=int(ext.get("levelGainFirstLod", 0)),
                        view_gain=_view_gain(ext))


class ImpostorDraw:
    """GPU resources and the draw of one impostor primitive.

    ``parallax``: steps of the parallax search on each view's depth (0-4; the uniform's
    grid.w): the eye ray's point at the depth looked up where the last step ended.  1: 2 steps
    were better on 14 and worse on 10 of 25 (tree, height) C4s, no pass gained or lost
    (docs/lod.md "Impostor").

    Parameters
    ----------
    renderer : vegbake.viewer.render.Renderer
    g : the renderer's GPU primitive of the fallback cards (``g.prim.impostor`` set)
    """

    parallax = 1
    #: The resolve block (pixels per side) the impostor spreads its coverage over (the
    #: shader's gain_info.z; 1: the noise test); None: the renderer's ``RenderOptions.resolve``.
    coverage_block = None

    def __init__(self, renderer, g):
        wgpu = renderer.wgpu
        dev = renderer.device
        self.g = g
        self.renderer = renderer
        data: ImpostorData = g.prim.impostor
        self.data = data
        self.fade = np.zeros(4, np.float32)
        rows = data.rows
        n = 2 * (rows + 1)                     # card 0: rows top to bottom, 2 vertices each
        rest = np.zeros((n, 2, 4), np.float32)
        rest[:, 0, :3] = g.prim.positions[:n]
        rest[:, 0, 3] = 1.0
        r = np.repeat(np.arange(rows + 1), 2)
        rest[:, 1, 0] = np.tile([-1.0, 1.0], rows + 1)
        rest[:, 1, 1] = 1.0 - 2.0 * r / rows
        BU = wgpu.BufferUsage
        self.corner = renderer._buffer(rest, BU.VERTEX)
        idx = []
        for k in range(rows):
            i = 2 * k
            idx += [i, i + 2, i + 1, i + 1, i + 2, i + 3]
        self.index = renderer._buffer(np.asarray(idx, np.uint32), BU.INDEX)
        self.n_indices = len(idx)
        self.uniform = dev.create_buffer(size=UNIFORM_SIZE, usage=BU.UNIFORM | BU.COPY_DST)
        # mips: coverage-weighted means (a texel 5 % covered weighs 5 %, not as much as a
        # covered one: the colour of a distant crown is that of what covers it)
        weight = data.color[..., 3].astype(np.float32)
        color = renderer._texture(data.color, fallback=(0, 0, 0, 0), weight=weight)
        nd = renderer._texture(data.normal_depth, fallback=(0.5, 1.0, 0.5, 0.5), weight=weight)
        sampler = dev.create_sampler(mag_filter="linear", min_filter="linear",
                                     mipmap_filter="linear", address_mode_u="clamp-to-edge",
                                     address_mode_v="clamp-to-edge")
        SS = wgpu.ShaderStage
        tex = {"sample_type": "float", "view_dimension": "2d"}
        layout = dev.create_bind_group_layout(entries=[
            {"binding": 0, "visibility": SS.VERTEX | SS.FRAGMENT, "buffer": {"type": "uniform"}},
            {"binding": 1, "visibility": SS.FRAGMENT, "texture": tex},
            {"binding": 2, "visibility": SS.FRAGMENT, "texture": tex},
            {"binding": 3, "visibility": SS.FRAGMENT, "sampler": {"type": "filtering"}}])
        self.bind = dev.create_bind_group(layout=layout, entries=[
            {"binding": 0, "resource": {"buffer": self.uniform}},
            {"binding": 1, "resource": color}, {"binding": 2, "resource": nd},
            {"binding": 3, "resource": sampler}])
        from .options import DEPTH_FORMAT
        from .pipelines import MAIN_TARGETS

        mod = dev.create_shader_module(label="impostor.wgsl",
                                       code=shaders.load("impostor.wgsl", "wgsl"))
        self.pipeline = dev.create_render_pipeline(
            layout=dev.create_pipeline_layout(bind_group_layouts=[layout]),
            vertex={"module": mod, "entry_point": "vs_impostor", "buffers": [
                {"array_stride": 64, "attributes": [
                    {"format": "float32x4", "offset": 0, "shader_location": 0}]},
                {"array_stride": 32, "attributes": [
                    {"format": "float32x4", "offset": 0, "shader_location": 1},
                    {"format": "float32x4", "offset": 16, "shader_location": 2}]}]},
            fragment={"module": mod, "entry_point": "fs_impostor", "targets": MAIN_TARGETS},
            primitive={"topology": "triangle-list", "cull_mode": "none"},
            depth_stencil={"format": DEPTH_FORMAT, "depth_write_enabled": True,
                           "depth_compare": "less"})

    def write(self, queue, view_proj: np.ndarray, eye, sun, *, relight: bool = True) -> None:
        """The per-frame uniform."""
        d = self.data
        f = np.zeros(UNIFORM_SIZE // 4, np.float32)
        f[0:16] = np.asarray(view_proj).T.reshape(-1)
        f[16:19] = eye
        f[20:23] = d.center
        f[23] = d.radius
        f[24:27] = sun
        f[28:31] = d.sun
        f[31] = d.radiance_scale
        f[32:36] = [d.views, d.tile, 1.0 if relight else 0.0, float(self.parallax)]
        f[36:40] = self.fade
        g = blended_gain(d, eye)
        f[40:40 + g.size] = g.reshape(-1)
        block = self.coverage_block
        if block is None:
            block = getattr(self.renderer.options, "resolve", 1)
        f[88:91] = [d.gain_first_lod, len(g), float(block)]
        queue.write_buffer(self.uniform, 0, f.tobytes())

    def draw(self, rp, *, wind_on: bool) -> None:
        g = self.g
        rp.set_pipeline(self.pipeline)
        rp.set_bind_group(0, self.bind)
        rp.set_vertex_buffer(0, g.animated if (wind_on and g.has_wind) else g.static)
        rp.set_vertex_buffer(1, self.corner)
        rp.set_index_buffer(self.index, "uint32")
        rp.draw_indexed(self.n_indices)
