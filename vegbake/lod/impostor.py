"""The impostor level (``--impostor``): four crossed cards textured with views of LOD 0.

An atlas of 2 x 2 views (camera azimuths 0, 45, 90 and 135 degrees, level, nearly
orthographic) is rendered offscreen by the bundled wgpu renderer from the file's own LOD 0,
4x supersampled; alpha is the tree's coverage of each texel (subsamples that differ from the
sky behind the tree) and colour the mean of the covered subsamples; the coverage is ordered-dithered into the 0/1 alpha of MASK,
and one gain per view and channel matches the drawn cards' mean colour to LOD 0's (the cards
are lit again when drawn).  Card k stands through
the tree's centre facing view k and shows it.  Each card is split into ``ROWS`` bands up
its height; a vertex carries the wind rows and weights of the LOD-0 stem vertex nearest to
it, and its own position as leaf pivot, so the whole card sways (without flutter) with the
level-0 motion at its height.  The cards are a leaves primitive (alpha MASK, double sided)
of their own material, ``impostor``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Impostor", "bake_impostor", "VIEWS", "ROWS"]

VIEWS = (0.0, 45.0, 90.0, 135.0)
ROWS = 6


class Impostor:
    """Cards and atlas of the impostor level.

    Attributes
    ----------
    positions, normals : (n, 3) float64
    uvs : (n, 2) float64
    faces : (m, 3) int64
    weights, rows : (n, 4)
        Wind data of the nearest LOD-0 stem vertex.
    curve : (n, 4, 3) float32 or None
        Its curve offsets.
    pivot : (n, 4) float32
        The vertex itself (no petiole rotation or flutter), phase 0.
    atlas : (2 s, 2 s, 4) float32
        RGBA in [0, 1] (sRGB colour, straight alpha).
    switch_height : float
    seconds : float
    """

    def __init__(self, **kw):
        self.__dict__.update(kw)

    @property
    def triangles(self) -> int:
        return int(len(self.faces))


def _stem_source(tree, points: np.ndarray) -> np.ndarray:
    """LOD-0 trunk vertex (of a stem branch) nearest to each point."""
    from scipy.spatial import cKDTree

    br = tree.branches
    stem = np.where(br.parent[br.vertex_branch] < 0)[0]
    if len(stem) == 0:
        stem = np.arange(tree.trunk.n_vertices)
    _, i = cKDTree(tree.trunk.positions[stem]).query(points)
    return stem[i]


def _bayer(size: int) -> np.ndarray:
    """4 x 4 ordered-dither thresholds in (0, 1), tiled to ``size`` x ``size``."""
    b = np.array([[0, 8, 2, 10], [12, 4, 14, 6], [3, 11, 1, 9], [15, 7, 13, 5]], np.float64)
    t = (b + 0.5) / 16.0
    return np.tile(t, (size // 4 + 1, size // 4 + 1))[:size, :size]


def _linear(srgb8):
    x = np.asarray(srgb8, np.float64) / 255.0
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def _srgb(lin):
    return np.where(lin <= 0.0031308, lin * 12.92, 1.055 * np.power(lin, 1 / 2.4) - 0.055)


def _card_scene(imp, scene):
    """The cards as a viewer scene (what the file will hold), for the colour calibration."""
    from ..viewer.gltf import Material, Primitive, Scene

    rgba = imp.atlas.astype(np.float32).copy()
    rgba[..., :3] = _linear(rgba[..., :3] * 255.0)
    mat = Material(name="impostor", albedo=rgba, alpha_mode="MASK", double_sided=True)
    prim = Primitive(name="impostor", positions=imp.positions.astype(np.float32),
                     normals=imp.normals.astype(np.float32), uvs=imp.uvs.astype(np.float32),
                     indices=imp.faces.reshape(-1).astype(np.uint32), material=mat,
                     weights=np.asarray(imp.weights, np.float32),
                     rows=np.asarray(imp.rows, np.float32), pivots=imp.pivot,
                     curve=None if imp.curve is None
                     else np.asarray(imp.curve, np.float32).transpose(0, 2, 1).copy())
    return type(scene)(primitives=[prim], wind=scene.wind, path=scene.path)


def bake_impostor(tree, lod0_glb: bytes, *, size: int = 128, supersample: int = 4,
                  switch_height: float = 16.0) -> Impostor:
    """Render the atlas from ``lod0_glb`` (the exported LOD 0) and build the cards."""
    import tempfile
    import time
    from pathlib import Path

    from ..viewer.gltf import load_scene
    from ..viewer.gpu import get_device
    from ..viewer.render import Camera, Renderer, RenderOptions
    from .measure import _away, share_exposure

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "lod0.glb"
        p.write_bytes(lod0_glb)
        scene = load_scene(p)
    lo, hi = scene.bounds
    centre = (lo + hi) / 2
    half = 0.52 * float(max(hi[1] - lo[1], hi[0] - lo[0], hi[2] - lo[2]))
    distance = 40.0 * half
    fov = math.degrees(2 * math.atan(half / distance))
    big = size * supersample
    opts = RenderOptions(width=big, height=big, time=0.0, ground=False, wind=False,
                         shadow_size=2048)
    device = get_device()
    tree_r = Renderer(scene, opts, device=device)
    sky_r = Renderer(_away(scene), opts, device=device)
    atlas = np.zeros((2 * size, 2 * size, 4), np.float32)
    positions, uvs, normals, faces = [], [], [], []
    for k, az in enumerate(VIEWS):
        cam = Camera(target=centre, azimuth=az, elevation=0.0, distance=distance, fov=fov)
        img = tree_r.render(camera=cam).astype(np.float64)[..., :3]
        share_exposure(tree_r, sky_r)
        sky = sky_r.render(camera=cam).astype(np.float64)[..., :3]
        cover = (np.abs(img - sky).max(axis=2) > 2.0).astype(np.float64)
        s = supersample
        a = cover.reshape(size, s, size, s).mean(axis=(1, 3))
        col = (img * cover[..., None]).reshape(size, s, size, s, 3).sum(axis=(1, 3))
        col = col / np.maximum(cover.reshape(size, s, size, s).sum(axis=(1, 3)), 1)[..., None]
        mean = col[a > 0].mean(axis=0) if (a > 0).any() else np.zeros(3)
        col[a == 0] = mean                     # no dark fringe in the mips
        ty, tx = divmod(k, 2)
        tile = atlas[ty * size:(ty + 1) * size, tx * size:(tx + 1) * size]
        tile[..., :3] = col / 255.0
        # alpha MASK keeps texels above one half: an ordered dither of the coverage keeps
        # the crown's see-through share instead of filling every half-covered texel
        tile[..., 3] = (a > _bayer(size)).astype(np.float32)
        # the card: image right and up through the centre, facing the camera
        fwd = centre - cam.eye
        fwd /= np.linalg.norm(fwd)
        right = np.cross(fwd, [0.0, 1.0, 0.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, fwd)
        base = len(positions)
        for r in range(ROWS + 1):
            v = r / ROWS                        # 0 at the top row of the image
            for u in (0.0, 1.0):
                positions.append(centre + right * (2 * u - 1) * half + up * (1 - 2 * v) * half)
                uvs.append(((tx + u) / 2, (ty + v) / 2))
                normals.append(-fwd)
        for r in range(ROWS):
            i = base + 2 * r
            faces += [(i, i + 2, i + 1), (i + 1, i + 2, i + 3)]
    positions = np.asarray(positions)
    src = _stem_source(tree, positions)
    wd = tree.wind
    pivot = np.zeros((len(positions), 4), np.float32)
    pivot[:, :3] = positions
    imp = Impostor(positions=positions, normals=np.asarray(normals), uvs=np.asarray(uvs),
                   faces=np.asarray(faces, np.int64), weights=wd.weights[src],
                   rows=wd.rows[src], pivot=pivot, atlas=atlas,
                   curve=None if wd.curve is None else wd.curve[src])
    # the cards are lit again when drawn: one gain per view and channel (linear light) makes
    # each drawn view's mean colour over the tree match LOD 0's
    for _ in range(2):
        gains = []
        card_r = Renderer(_card_scene(imp, scene), opts, device=device)
        share_exposure(tree_r, card_r)
        for k, az in enumerate(VIEWS):
            cam = Camera(target=centre, azimuth=az, elevation=0.0, distance=distance, fov=fov)
            want = _linear(tree_r.render(camera=cam)[..., :3])
            got = _linear(card_r.render(camera=cam)[..., :3])
            sky = _linear(sky_r.render(camera=cam)[..., :3])
            m0 = np.abs(want - sky).max(axis=2) > 0.01
            m1 = np.abs(got - sky).max(axis=2) > 0.01
            if m0.any() and m1.any():
                gains.append(want[m0].mean(axis=0) / np.maximum(got[m1].mean(axis=0), 1e-4))
            else:
                gains.append(np.ones(3))
        for k, g in enumerate(gains):
            ty, tx = divmod(k, 2)
            tile = atlas[ty * size:(ty + 1) * size, tx * size:(tx + 1) * size]
            tile[..., :3] = _srgb(np.clip(_linear(tile[..., :3] * 255.0) * g, 0, 1))
    return Impostor(positions=positions, normals=np.asarray(normals), uvs=np.asarray(uvs),
                    faces=np.asarray(faces, np.int64), weights=wd.weights[src],
                    rows=wd.rows[src], pivot=pivot, atlas=atlas, switch_height=switch_height,
                    curve=None if wd.curve is None else wd.curve[src],
                    seconds=time.perf_counter() - t0, source=src)
