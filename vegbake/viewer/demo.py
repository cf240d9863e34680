"""A tiny procedural tree as a :class:`~vegbake.viewer.gltf.Scene`, built in code.

For tests and benchmarks that must run without the export pipeline: a trunk, a few side
branches and alpha-tested leaf quads, with wind data laid out exactly as ``docs/format.md``
(weights, rows, pivots, packed branch texels, 1/f^2 noise).
"""

from __future__ import annotations

import math

import numpy as np

from .gltf import Material, Primitive, Scene, WindExtension

__all__ = ["demo_scene", "frame_quaternion", "DEMO_PARAMETERS"]

DEMO_PARAMETERS = {
    "windDirection": [1.0, 0.0, 0.0], "strength": 1.0,
    "amplitude": [0.05, 0.08, 0.08, 0.06], "speed": [0.05, 0.09, 0.16, 0.3],
    "bend": [2.0, 1.5, 1.5, 1.5], "push": 0.4, "leafTurn": 0.35, "gust": 0.6,
    "flutter": 0.35, "flutterSpeed": 0.6, "gustSpeed": 3.0, "gustScale": 4.0,
}


def frame_quaternion(axis: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) turning (X, Y, Z) into (right, up, axis) of a branch."""
    a = axis / np.linalg.norm(axis)
    ref = np.array([0.0, 1.0, 0.0]) if abs(a[1]) < 0.95 else np.array([1.0, 0.0, 0.0])
    up = ref - a * (ref @ a)
    up /= np.linalg.norm(up)
    right = np.cross(up, a)
    m = np.stack([right, up, a], axis=1)
    tr = np.trace(m)
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k]) * 2
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i] = s / 4
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
    q = np.array(q)
    return q / np.linalg.norm(q)


def _cylinder(base, axis, length, r0, r1, rings=8, sides=10):
    a = axis / np.linalg.norm(axis)
    ref = np.array([0.0, 1.0, 0.0]) if abs(a[1]) < 0.95 else np.array([1.0, 0.0, 0.0])
    u = np.cross(a, ref)
    u /= np.linalg.norm(u)
    v = np.cross(a, u)
    s = np.linspace(0, 1, rings + 1)
    ang = np.linspace(0, 2 * np.pi, sides + 1)
    S, A = np.meshgrid(s, ang, indexing="ij")
    radial = np.cos(A)[..., None] * u + np.sin(A)[..., None] * v
    r = (r0 + (r1 - r0) * S)[..., None]
    pos = base + S[..., None] * length * a + r * radial
    nrm = radial
    tan = np.concatenate([np.broadcast_to(a, pos.shape), np.ones(pos.shape[:2] + (1,))], axis=-1)
    uv = np.stack([A / (2 * np.pi) * 2, S * length * 2], axis=-1)
    idx = []
    for i in range(rings):
        for j in range(sides):
            p = i * (sides + 1) + j
            q = p + sides + 1
            idx += [p, p + 1, q, p + 1, q + 1, q]
    return (pos.reshape(-1, 3), nrm.reshape(-1, 3), tan.reshape(-1, 4), uv.reshape(-1, 2),
            np.array(idx), S.reshape(-1))


def _leaf_textures(size=64):
    y, x = np.mgrid[0:size, 0:size] / (size - 1)
    cx = x - 0.5
    shape = (cx / 0.42) ** 2 + ((y - 0.5) / 0.5) ** 2 < 1.0
    vein = np.exp(-(cx / 0.02) ** 2)
    albedo = np.zeros((size, size, 4), np.float32)
    albedo[..., 0] = 0.05 + 0.03 * vein
    albedo[..., 1] = 0.16 + 0.05 * vein
    albedo[..., 2] = 0.03
    albedo[..., 3] = shape
    normal = np.zeros((size, size, 3), np.float32)
    normal[..., 0] = 0.5 + 0.15 * np.tanh(cx / 0.03) * np.exp(-(cx / 0.06) ** 2)
    normal[..., 1] = 0.5
    normal[..., 2] = 1.0
    hl2 = np.zeros((size, size, 3), np.float32)
    thick = 0.7 - 0.4 * vein
    hl2[...] = thick[..., None] * np.float32([0.9, 0.8, 0.8])
    trans = np.zeros((size, size, 3), np.float32)
    trans[...] = (0.35, 0.6, 0.08)
    back = albedo[..., :3] * 1.3
    return albedo, normal, hl2, trans, back


def demo_scene(*, n_leaves: int = 600, seed: int = 0, noise_size: int = 64) -> Scene:
    """A 4 m procedural tree with wind data (deterministic for a seed)."""
    from ..wind.noise import spectral_noise

    rng = np.random.default_rng(seed)
    height_trunk = 3.0
    parts = []
    # branch rows: 0 trunk, 1.. side branches
    axes = [np.array([0.0, 1.0, 0.0])]
    bases = [np.zeros(3)]
    lengths = [height_trunk]
    for i in range(7):
        az = 2 * np.pi * i / 7 + 0.3
        h = 1.4 + 1.4 * i / 6
        ax = np.array([math.cos(az), 0.8, -math.sin(az)])
        axes.append(ax / np.linalg.norm(ax))
        bases.append(np.array([0.0, h, 0.0]))
        lengths.append(1.3 - 0.3 * i / 6)
    rows_n = len(axes)
    table = np.zeros((rows_n, 4, 4), np.float32)
    phases = rng.uniform(0, 1, rows_n)
    for r in range(rows_n):
        q = frame_quaternion(axes[r])
        table[r, 0] = q * (1 + phases[r])
        table[r, 1, :3], table[r, 1, 3] = bases[r], lengths[r]
        table[r, 3, 3] = 0 if r == 0 else 1
    bark_p, bark_n, bark_t, bark_uv, bark_i, bark_w, bark_r = [], [], [], [], [], [], []
    off = 0
    for r in range(rows_n):
        r0, r1 = (0.16, 0.06) if r == 0 else (0.05, 0.01)
        p, n, t, uv, idx, s = _cylinder(bases[r], axes[r], lengths[r], r0, r1)
        w = np.zeros((len(p), 4))
        rows = -np.ones((len(p), 4))
        rows[:, 0] = 0
        if r == 0:
            w[:, 0] = s
        else:
            w[:, 0] = bases[r][1] / height_trunk
            w[:, 1] = s * lengths[r] / max(lengths[1:])
            rows[:, 1] = r
        bark_p.append(p), bark_n.append(n), bark_t.append(t), bark_uv.append(uv)
        bark_i.append(idx + off), bark_w.append(w), bark_r.append(rows)
        off += len(p)
    bp = np.concatenate(bark_p)
    bw = np.concatenate(bark_w)
    br = np.concatenate(bark_r)
    bark_tex = np.ones((16, 16, 4), np.float32)
    bark_tex[..., :3] = (0.12, 0.08, 0.05)
    bark_tex[..., :3] *= (0.8 + 0.4 * rng.random((16, 16, 1))).astype(np.float32)
    bark_normal = np.zeros((16, 16, 3), np.float32) + (0.5, 0.5, 1.0)
    bark_ao = np.clip(0.35 + 0.65 * bp[:, 1:2] / 4.0, 0, 1) * np.ones((1, 3))
    bark = Primitive("bark", bp.astype(np.float32), np.concatenate(bark_n).astype(np.float32),
                     np.concatenate(bark_uv).astype(np.float32),
                     np.concatenate(bark_i).astype(np.uint32),
                     Material(name="bark", albedo=bark_tex, normal=bark_normal),
                     tangents=np.concatenate(bark_t).astype(np.float32),
                     colors=bark_ao.astype(np.float32), weights=bw.astype(np.float32),
                     rows=br.astype(np.float32))
    # leaves: quads near the side branches' outer halves
    branch_of = rng.integers(1, rows_n, n_leaves)
    s = rng.uniform(0.35, 1.0, n_leaves)
    stem = np.array([bases[b] + s_i * lengths[b] * axes[b] for b, s_i in zip(branch_of, s)])
    stem += rng.normal(scale=0.12, size=stem.shape)
    size = rng.uniform(0.16, 0.24, n_leaves)
    d = rng.normal(size=(n_leaves, 3))
    d[:, 1] = np.abs(d[:, 1]) * 0.5
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    side = np.cross(d, rng.normal(size=(n_leaves, 3)))
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    normal = np.cross(side, d)
    corners_u = np.array([0.0, 1.0, 1.0, 0.0])
    corners_v = np.array([0.0, 0.0, 1.0, 1.0])
    lp = (stem[:, None] + (corners_u[None, :, None] - 0.5) * size[:, None, None] * 0.7 * side[:, None]
          + corners_v[None, :, None] * size[:, None, None] * d[:, None])
    ln = np.repeat(normal[:, None], 4, axis=1)
    lt = np.concatenate([np.repeat(side[:, None], 4, axis=1), np.ones((n_leaves, 4, 1))], axis=2)
    luv = np.stack([np.tile(corners_u, (n_leaves, 1)), np.tile(1 - corners_v, (n_leaves, 1))], axis=2)
    quad = np.array([0, 1, 2, 0, 2, 3])
    li = (np.arange(n_leaves)[:, None] * 4 + quad).reshape(-1)
    # weights/rows of the trunk vertex nearest the petiole
    from scipy.spatial import cKDTree

    _, near = cKDTree(bp).query(stem)
    lw = np.repeat(bw[near][:, None], 4, axis=1)
    lr = np.repeat(br[near][:, None], 4, axis=1)
    pivot = np.concatenate([stem, rng.uniform(0, 1, (n_leaves, 1))], axis=1)
    lpv = np.repeat(pivot[:, None], 4, axis=1)
    albedo, nmap, hl2, trans, back = _leaf_textures()
    lao = np.clip(0.4 + 0.6 * (lp[..., 1:2] - 1.5) / 2.5, 0.2, 1.0) * np.ones((1, 1, 3))
    leaf_mat = Material(name="leaves", albedo=albedo, normal=nmap, alpha_mode="MASK",
                        alpha_cutoff=0.5, double_sided=True, hl2=hl2, hl2_scale=(1, 1, 1),
                        hl2_bias=(0, 0, 0), translucency_color=(1, 1, 1), translucency=trans,
                        back_albedo=back, roughness=0.35, eta=1.45)
    f32 = np.float32
    leaves = Primitive("leaves", lp.reshape(-1, 3).astype(f32), ln.reshape(-1, 3).astype(f32),
                       luv.reshape(-1, 2).astype(f32), li.astype(np.uint32), leaf_mat,
                       tangents=lt.reshape(-1, 4).astype(f32), colors=lao.reshape(-1, 3).astype(f32),
                       weights=lw.reshape(-1, 4).astype(f32), rows=lr.reshape(-1, 4).astype(f32),
                       pivots=lpv.reshape(-1, 4).astype(f32))
    noise = spectral_noise(noise_size, rng=rng)
    # quantise like the 16-bit PNG would
    noise = np.round((noise + 1) / 2 * 65535) / 65535 * 2 - 1
    wind = WindExtension(levels=2, rows=rows_n, branch_table=table.reshape(-1, 4), noise=noise,
                         params=dict(DEMO_PARAMETERS), height=4.0)
    return Scene(primitives=[bark, leaves], wind=wind, path="<demo>")
