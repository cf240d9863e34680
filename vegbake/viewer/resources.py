"""The scene's GPU resources: vertex buffers per primitive, material textures with their
cut-out-aware mip chains, the ground disc (a mix-in of :class:`vegbake.viewer.render.Renderer`)."""

from __future__ import annotations

import numpy as np

from .gltf import Material
from .gpu import ANIMATED_STRIDE, WindData, pack_rest_vertices
from .options import GROUND_RADIUS

__all__ = ["SceneResources", "compute_tangents"]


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


def _resample_weight(weight: np.ndarray, shape) -> np.ndarray:
    """The cutout weight (H, W) at a map's size ``shape`` (h, w): the box mean of each map
    texel's block where H, W are multiples of h, w (a 1024 px albedo over a 64 px HL2 map: the
    share of the texel inside the leaf), else the nearest weight texel."""
    h, w = shape
    H, W = weight.shape
    if (H, W) == (h, w):
        return weight
    if H % h == 0 and W % w == 0:
        return weight.reshape(h, H // h, w, W // w).mean(axis=(1, 3))
    rows = np.minimum(((np.arange(h) + 0.5) * H / h).astype(int), H - 1)
    cols = np.minimum(((np.arange(w) + 0.5) * W / w).astype(int), W - 1)
    return weight[np.ix_(rows, cols)]


def _mips(img: np.ndarray, alpha_cutoff: float | None = None, weight: np.ndarray | None = None,
          hashed: bool = False):
    """Box-filtered mip chain; with ``alpha_cutoff`` the alpha of each level is rescaled so
    the alpha-tested coverage stays that of level 0 (leaves do not fade out with distance).

    With ``weight`` ((H, W), the leaf's cutout alpha, at the albedo's size: resampled to the
    map's, :func:`_resample_weight`) the colour channels of each level are weighted means over
    the texels inside the leaf: texels outside the cutout (black, or anything) never bleed into
    a distant leaf's albedo, HL2 coefficients or translucency.  (Before the resampling a map of
    another size than the albedo, ez-tree's 64 px HL2 and translucency maps under its 1024 px
    albedo, got plain box mips, and its distant leaves transmitted the 0 outside the cutout:
    docs/translucency.md §14.)

    With ``hashed`` (and ``alpha_cutoff``) the alpha of levels 1 and up is instead the share of
    level 0's texels under it that pass the alpha test (the box filter of the test's 0/1 mask),
    which the leaf shaders test against a per-pixel hash (Wyman & McGuire 2017): the expected
    coverage is then exactly level 0's at every level, without the rounding up of the 1x1 and
    2x2 levels."""
    levels = [img]
    coverage = float(np.mean(img[..., 3] >= alpha_cutoff)) if alpha_cutoff else None
    mask = (img[..., 3] >= alpha_cutoff).astype(np.float32) if hashed and alpha_cutoff else None
    wl = None
    if weight is not None:
        wl = _resample_weight(np.asarray(weight, np.float32), img.shape[:2])[..., None]
    while min(levels[-1].shape[:2]) > 1:
        a = levels[-1]
        m = _box(a)
        if wl is not None:
            wsum = _box(wl)
            inside = _box(a[..., :3] * wl) / np.maximum(wsum, 1e-8)
            m = m.copy()
            m[..., :3] = np.where(wsum > 1e-8, inside, m[..., :3])
            wl = wsum
        if mask is not None:
            mask = _box(mask)
            m = m.copy()
            m[..., 3] = mask
        elif coverage is not None and coverage > 0:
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


class _GpuPrimitive:
    pass


class SceneResources:
    """Uploads the scene: :meth:`_build_static` (buffers, ground) and :meth:`_material`."""

    def _buffer(self, array, usage):
        data = np.ascontiguousarray(array).tobytes()
        return self.device.create_buffer_with_data(data=data, usage=usage)

    def _texture(self, img, *, fallback, alpha_cutoff=None, weight=None, hashed=False):
        wgpu = self.wgpu
        if img is None:
            img = np.asarray(fallback, np.float32).reshape(1, 1, -1)
        img = np.asarray(img, np.float32)
        rgba = np.ones(img.shape[:2] + (4,), np.float32)
        c = img.shape[2]
        rgba[..., : min(c, 4)] = img[..., :4]
        if c == 1:
            rgba[..., 1:3] = img[..., :1]
        levels = _mips(rgba, alpha_cutoff if c == 4 else None, weight, hashed=hashed)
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
        # the light (shadow map fit), the ground and the default camera follow LOD 0's bounds
        # on every level of a chain: a level switch (or cross-fade) changes no shadow
        lo, hi = scene.level(0).bounds if scene.lods else scene.bounds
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
            # front AO, back AO (interleaved); w: the inter-leaf bounce factor of that side
            colors = np.ones((n, 2, 4), np.float32)
            colors[:, :, 3] = 0.0
            if prim.bounce is not None:
                colors[:, :, 3] = prim.bounce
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

    def _material(self, g):
        wgpu = self.wgpu
        m: Material = g.prim.material
        has_hl2 = m.hl2 is not None and g.leaves
        alpha_test = g.leaves or m.alpha_mode == "MASK"
        f = np.zeros(20, np.float32)
        f[0:4] = m.base_color
        f[4:7] = m.translucency_color
        f[7] = m.alpha_cutoff
        f[8:11] = m.hl2_scale
        f[12:15] = m.hl2_bias
        f[16:20] = [m.roughness, m.eta, m.normal_scale, m.specular]
        hashed = bool(alpha_test and g.leaves and getattr(self.options, "hashed_alpha", False))
        u = np.array([int(g.leaves), int(g.prim.colors is not None), int(has_hl2),
                      2 if hashed else int(alpha_test)], np.uint32)
        # + the LOD cross-fade (lod_fade.wgsl), written by Renderer.set_lod_fade
        buf = self.device.create_buffer_with_data(
            data=f.tobytes() + u.tobytes() + np.zeros(4, np.float32).tobytes(),
            usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST)
        def either(a, b):
            return a if a is not None else b

        back = either(m.back_albedo, m.albedo[..., :3] if m.albedo is not None else None)
        # cut-out leaves: every map's mips average over the texels inside the leaf only
        cut = None
        if alpha_test and m.albedo is not None and m.albedo.shape[2] == 4:
            cut = (m.albedo[..., 3] >= m.alpha_cutoff).astype(np.float32)
        tex = lambda img, fb, **kw: self._texture(img, fallback=fb, weight=cut, **kw)  # noqa
        views = [tex(m.albedo, (1, 1, 1, 1), alpha_cutoff=m.alpha_cutoff if alpha_test else None,
                     hashed=hashed),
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
