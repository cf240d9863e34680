"""The impostor level: an octahedral impostor of LOD 0 (docs/lod.md, "Impostor").

``bake_impostor(tree, lod0_glb)`` renders the exported LOD 0 offscreen with the bundled wgpu
renderer (wind off, the default sun, no ground) from ``views x views`` directions on a
hemi-octahedron (lod/octahedral.py), nearly orthographically (the camera 100 radii away),
``supersample`` x supersampled, and reduces each view to a ``tile x tile`` tile of two atlases:

* colour + alpha: the mean linear HDR radiance of the subsamples that show bark or leaves
  (the renderer's id buffer), divided by ``radiance_scale`` and sRGB encoded; alpha the share
  of such subsamples (the tree's coverage of the texel); empty texels take the colour of the
  covered ones around them, so filtering shows no dark fringe;
* normal + depth: the crown's surface normal (world space, ``0.5 n + 0.5``), from the depth
  buffer smoothed over 2 texels, and the depth (towards the view, in radii, ``0.5 t + 0.5``)
  for the parallax step at draw time.

Drawn (vegbake/viewer/impostor.py, shaders/wgsl/impostor.wgsl, js/three/vegbake-three.js) as
one camera-facing quad of side ``2 radius`` about ``center``: the three views nearest the
direction to the camera are blended with barycentric weights, each looked up where the eye
ray meets that view's surface (one parallax step on the depth), and the radiance goes into
the HDR frame as the mesh levels' does, relit by the ratio of a wrapped Lambert term under
the current and the baking sun (1 under the default sun).

The quad sways with the level-0 motion at its height: ``ROWS`` bands up the quad, each moved
as the LOD-0 bark vertex of that height whose branch displacement over 10 s is nearest the
mean displacement of all bark at that height (``_row_sources``): the crown's motion, not just
the stem's.  A level sways until its largest sway at its switch height is under half a
pixel (``STATIC_PX``; ``Impostor.sway_px``), then it is written without wind.  The
glTF node also holds two crossed vertical cards textured with two horizon views of the colour
atlas (the fallback any engine draws, alpha MASK); their vertices carry the same wind
attributes, row by row (docs/format.md, ``VEGBAKE_impostor``).
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import octahedral

__all__ = ["Impostor", "bake_impostor", "ROWS", "VIEWS", "TILE", "SUBSET", "fallback_cards"]

#: Bands up the quad (and the fallback cards): the sway is interpolated between them.
ROWS = 6
#: Views per side of the hemi-octahedral grid, and texels per side of a view (measured:
#: docs/lod.md "Impostor"; 12 x 12 against 16 x 16 and 20 x 20 on five trees: "The view grid").
VIEWS = 12
TILE = 32
#: How the wind-phase and gain views are picked from the grid (``bake_impostor`` ``subset``;
#: on a 16 x 16 grid the flat-index spread is its diagonal, so "subgrid" there).
SUBSET = "spread"
#: A level sways until its largest sway at its switch height is under this many pixels.
STATIC_PX = 0.5
#: Camera distance of the views, in radii (perspective within 1 % of orthographic).
DISTANCE_RADII = 100.0
#: The colour and coverage are means over this many wind phases (0: the rest pose), spread
#: evenly over ``WIND_PERIOD`` seconds (docs/lod.md "Impostor": the rest pose is lit brighter
#: than the tree under the wind).
WIND_PHASES = 4
WIND_PERIOD = 10.0
#: ... rendered from this many views spread over the grid, their ratios to the rest pose
#: interpolated over the others (lod/impostor_tiles.py ``reduce_views``).
PHASE_VIEWS = 16


class Impostor:
    """An octahedral impostor and its fallback cards.

    Attributes
    ----------
    color : (views * tile, views * tile, 4) float32
        sRGB-encoded radiance / ``radiance_scale`` and coverage, in [0, 1].
    normal_depth : (views * tile, views * tile, 4) float32
        ``0.5 n + 0.5`` (world normal) and ``0.5 t + 0.5`` (depth in radii), in [0, 1].
    views, tile : int
    center : (3,) float64
    radius : float
    radiance_scale : float
    sun : (3,) float64
        Direction towards the sun the views were lit by.
    positions, normals : (n, 3) float64
        The fallback cards: 2 cards x (ROWS + 1) rows x 2 vertices.
    uvs : (n, 2) float64
    faces : (m, 3) int64
    weights, rows : (n, 4)
        Wind data of the LOD-0 bark vertex that moves as the tree does at the vertex's
        height.
    curve : (n, 4, 3) float32 or None
    pivot : (n, 4) float32
        The vertex itself (no petiole rotation or flutter), phase 0.
    source : (n,) int64
        That LOD-0 bark vertex (:func:`_row_sources`).
    switch_height : float
    seconds : float
    level_gain : (L, 4) float64
        Factors on the drawn colour (r, g, b) and coverage per mip level ``gain_first_lod``
        .. of the atlas (lod/impostor_tiles.py ``level_gains``).
    gain_first_lod : int
    view_gain : (views * views, L, 4) float64
        The same per view (view (column i, row j) is ``j * views + i``): the drawn quad
        blends the gains of its three views with their weights.
    """

    color: np.ndarray
    normal_depth: np.ndarray
    views: int
    tile: int
    center: np.ndarray
    radius: float
    radiance_scale: float
    sun: np.ndarray
    positions: np.ndarray
    normals: np.ndarray
    uvs: np.ndarray
    faces: np.ndarray
    weights: np.ndarray
    rows: np.ndarray
    curve: np.ndarray | None
    pivot: np.ndarray
    source: np.ndarray
    switch_height: float
    seconds: float
    level_gain: np.ndarray
    gain_first_lod: int
    view_gain: np.ndarray
    sway_m: float
    height: float
    #: set by the chain (lod/chain.py): the criteria at its switch height, the heights tried
    #: (height -> pass) and C1-C4 at each of them
    measured: dict | None = None
    tried: dict | None = None
    rungs: dict | None = None

    def __init__(self, **kw):
        self.__dict__.update(kw)

    @property
    def triangles(self) -> int:
        return int(len(self.faces))

    @property
    def n_rows(self) -> int:
        """Bands up the quad."""
        return ROWS

    @property
    def sway_px(self) -> float:
        """Largest sway (pixels) of the quad at the switch height."""
        return float(self.sway_m * self.switch_height / max(self.height, 1e-12))

    @property
    def sways(self) -> bool:
        """The quad sways unless its sway at the switch height is under half a pixel."""
        return self.sway_px >= STATIC_PX

    @property
    def atlas(self) -> np.ndarray:
        """The colour atlas (the fallback cards' base colour texture)."""
        return self.color


def _stem_source(tree, points: np.ndarray) -> np.ndarray:
    """LOD-0 trunk vertex (of a stem branch) nearest to each point."""
    from scipy.spatial import cKDTree

    br = tree.branches
    stem = np.where(br.parent[br.vertex_branch] < 0)[0]
    if len(stem) == 0:
        stem = np.arange(tree.trunk.n_vertices)
    _, i = cKDTree(tree.trunk.positions[stem]).query(points)
    return stem[i]


def _row_sources(tree, axis: np.ndarray, heights: np.ndarray, times: int = 12,
                 per_band: int = 1500) -> np.ndarray:
    """Per vertex of the cards, the LOD-0 bark vertex whose motion is the level-0 motion at
    the vertex's height: of the bark vertices in the band of that height (one row spacing
    tall), the one whose branch displacement over ``times`` samples of 10 s is nearest (least
    squares) to the band's mean displacement; the stem vertex nearest the axis point where a
    band has no bark.  Rows of the same height get the same vertex.

    Parameters
    ----------
    axis : (n, 3) float64
        The point on the tree's axis at each vertex's height.
    heights : (n,) float64

    Returns
    -------
    (n,) int64
    """
    from ..wind.animate import branch_displacement, decode_noise
    from ..wind.params import WindParams

    wd = tree.wind
    out = _stem_source(tree, axis)
    if wd is None or not len(wd.packed):
        return out
    params = WindParams.from_extension(wd.params)
    noise = decode_noise(wd.noise)
    y = tree.trunk.positions[:, 1]
    levels = np.unique(np.round(heights, 9))
    step = float(np.min(np.diff(levels))) if len(levels) > 1 else float(np.ptp(y) or 1.0)
    rng = np.random.default_rng(0)
    ts = np.linspace(0.0, 10.0, times, endpoint=False)
    for h in levels:
        band = np.where(np.abs(y - h) <= step / 2)[0]
        if len(band) < 4:
            continue
        if len(band) > per_band:
            band = np.sort(rng.choice(band, per_band, replace=False))
        curve = None if wd.curve is None else wd.curve[band]
        d = np.stack([branch_displacement(wd.weights[band], wd.rows[band], wd.packed, noise,
                                          params, float(t), wd.levels, curve) for t in ts],
                     axis=1)                                   # (band, times, 3)
        err = ((d - d.mean(axis=0, keepdims=True)) ** 2).sum(axis=(1, 2))
        out[np.isclose(heights, h, rtol=0, atol=1e-9)] = band[int(np.argmin(err))]
    return out


def _srgb(lin):
    lin = np.clip(lin, 0.0, 1.0)
    return np.where(lin <= 0.0031308, lin * 12.92, 1.055 * np.power(lin, 1 / 2.4) - 0.055)


def _half_side(pts: np.ndarray, center: np.ndarray, dirs: np.ndarray) -> float:
    """Half the side of the square that holds the tree in every view (2 % margin for the
    directions between views): the largest |offset . right| or |offset . up| (metres)."""
    sel = pts[:: max(1, len(pts) // 20000)] - center
    right, up = octahedral.view_basis(dirs.reshape(-1, 3))
    ext = max(float(np.abs(sel @ right.T).max()), float(np.abs(sel @ up.T).max()))
    return 1.02 * max(ext, 1e-6)


def subgrid_views(views: int, k: int) -> np.ndarray:
    """About ``k`` views of a ``views x views`` grid on an evenly spaced sub-grid: rows and
    columns ``round(linspace(0, views - 1, m))``, m = round(sqrt(k)); (m^2,) int64 indices
    ``row * views + column``."""
    m = max(2, int(round(math.sqrt(k))))
    idx = np.unique(np.round(np.linspace(0, views - 1, m)).astype(np.int64))
    return (idx[:, None] * views + idx[None, :]).reshape(-1)


def fallback_cards(center, radius, views: int, tile: int, low: float, high: float):
    """Two crossed vertical cards showing the horizon views towards +X and +Z.

    Returns
    -------
    positions, normals : (2 (ROWS + 1) 2, 3) float64
    uvs : (.., 2) float64
    faces : (4 ROWS, 3) int64
    """
    n = views
    positions, uvs, normals, faces = [], [], [], []
    for col, row in ((n - 1, n - 1), (n - 1, 0)):       # q = (1, 1): +X; q = (1, -1): +Z
        d = octahedral.view_directions(n)[row, col]
        right, up = octahedral.view_basis(d)
        base = len(positions)
        for r in range(ROWS + 1):
            v = r / ROWS                                  # 0 at the top of the tile
            for u in (0.0, 1.0):
                positions.append(center + right * (2 * u - 1) * radius + up * (1 - 2 * v) * radius)
                uvs.append(((col + u) / n, (row + v) / n))
                normals.append(d)
        for r in range(ROWS):
            i = base + 2 * r
            faces += [(i, i + 2, i + 1), (i + 1, i + 2, i + 3)]
    return (np.asarray(positions), np.asarray(normals), np.asarray(uvs),
            np.asarray(faces, np.int64))


def bake_impostor(tree, lod0_glb: bytes, *, views: int = VIEWS, tile: int = TILE,
                  supersample: int = 4, switch_height: float = 16.0,
                  shadow_size: int = 2048, wind_phases: int = WIND_PHASES,
                  phase_views: int | None = PHASE_VIEWS, gain_views: str = "grid",
                  view_gains: bool = True, subset: str = SUBSET) -> Impostor:
    """Render the views of ``lod0_glb`` (the exported LOD 0) and build the impostor.

    Parameters
    ----------
    tree : Tree
        Its wind gives the sway (the bark vertices).
    lod0_glb : bytes
        The GLB of LOD 0 alone, as exported.
    views, tile : int
        Views per side of the hemi-octahedral grid (>= 2); texels per side of each view.
    supersample : int
    switch_height : float
        Pixels up to which the level is drawn (recorded only).
    wind_phases : int
        Colour and coverage averaged over the tree under the wind at this many times
        (:data:`WIND_PHASES`); 0: the rest pose.
    phase_views : int or None
        Views the phases are rendered from (:data:`PHASE_VIEWS`; None: every view, each
        texel the mean over the phases).
    gain_views : str
        Views the level gains are measured from: "grid" (16 spread over the grid) or
        "horizon" (16 on its border).
    view_gains : bool
        Also the gains per view (``view_gain``; False: None, the pooled gains only).
    subset : str
        How the phase and gain views are picked: "spread" (evenly along the grid's flat
        index: on a 16 x 16 grid that is its diagonal) or "subgrid" (the rows and columns of
        an evenly spaced sub-grid, :func:`subgrid_views`).

    Returns
    -------
    Impostor
    """
    import tempfile
    from pathlib import Path

    from ..viewer.gltf import load_scene
    from ..viewer.options import GROUND_RADIUS
    from ..viewer.render import Camera, RenderOptions
    from ..viewer import sky as skymodel
    from .impostor_tiles import GAIN_FIRST_LOD, level_gains, reduce_views
    from .impostor_views import ViewRenderer

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "lod0.glb"
        p.write_bytes(lod0_glb)
        scene = load_scene(p)
    pts = np.concatenate([q.positions for q in scene.primitives]).astype(np.float64)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    center = (lo + hi) / 2
    dirs = octahedral.view_directions(views)
    radius = _half_side(pts, center, dirs)
    distance = DISTANCE_RADII * radius
    fov = math.degrees(2 * math.atan(radius / distance))
    big = tile * supersample
    flat = dirs.reshape(-1, 3)                  # view (column i, row j) is j * views + i
    cams = [Camera(target=center, azimuth=math.degrees(math.atan2(-d[2], d[0])),
                   elevation=math.degrees(math.asin(min(1.0, d[1]))), distance=distance, fov=fov)
            for d in flat]
    vr = ViewRenderer(scene, cams, big, shadow_size=shadow_size)
    stack = vr.render()
    # the wind phases from PHASE_VIEWS views spread over the grid (None: every view): the
    # wind's effect on each tile's mean colour and coverage (each render costs LOD 0's
    # geometry once per view: paper's atlas is 80 % geometry)
    sub = None
    if phase_views is not None and phase_views < len(flat):
        sub = (subgrid_views(views, phase_views) if subset == "subgrid" else
               np.unique(np.round(np.linspace(0, len(flat) - 1, phase_views)).astype(np.int64)))
    phases = [vr.render((k + 0.5) * WIND_PERIOD / wind_phases, views=sub)
              for k in range(wind_phases if scene.wind is not None else 0)]
    ground_radius = max(float(np.linalg.norm(hi - lo)) * 1.5, GROUND_RADIUS)
    c, a, n, t = reduce_views(stack, flat, big, supersample, radius, distance, ground_radius,
                              phases, sub)
    gain_sub = None
    if subset == "subgrid":
        from .impostor_tiles import GAIN_VIEWS

        gain_sub = subgrid_views(views, GAIN_VIEWS)
    if gain_views == "horizon":                  # the grid's border: the views on the horizon
        border = np.flatnonzero(np.abs(flat[:, 1]) < 1e-9)
        gain_sub = border[np.unique(np.round(np.linspace(0, len(border) - 1, 16)).astype(int))]
    gains, per_view = level_gains(vr, stack, a, tile, views=gain_sub, dirs=flat)

    def atlas(x):
        x = x.reshape(views, views, tile, tile, *x.shape[3:]).swapaxes(1, 2)
        return x.reshape(views * tile, views * tile, *x.shape[4:])

    lin, alpha, normal, depth = atlas(c), atlas(a), atlas(n), atlas(t)
    opts = RenderOptions()
    covered = alpha > 0
    scale = float(np.percentile(lin[covered], 99.9)) if covered.any() else 1.0
    scale = max(scale, 1e-6)
    color = np.concatenate([_srgb(lin / scale), alpha[..., None]], axis=-1).astype(np.float32)
    nd = np.concatenate([normal * 0.5 + 0.5, np.clip(depth * 0.5 + 0.5, 0, 1)[..., None]],
                        axis=-1).astype(np.float32)
    sun = skymodel.sun_direction(opts.sun_elevation, opts.sun_azimuth)
    # the fallback cards and the sway rows: the bark vertex moving as the tree does there
    positions, normals, uvs, faces = fallback_cards(center, radius, views, tile, lo[1], hi[1])
    axis = np.repeat(center[None, :], len(positions), axis=0)
    axis[:, 1] = np.clip(positions[:, 1], lo[1], hi[1])
    wd = tree.wind
    if wd is not None:
        src = _row_sources(tree, axis, positions[:, 1])
        weights, rows = wd.weights[src], wd.rows[src]
        curve = None if wd.curve is None else wd.curve[src]
    else:
        src = np.zeros(len(positions), np.int64)
        weights = np.zeros((len(positions), 4), np.float32)
        rows, curve = -np.ones((len(positions), 4), np.float32), None
    pivot = np.zeros((len(positions), 4), np.float32)
    pivot[:, :3] = positions
    from .sway import max_sway

    sway_m = max_sway(tree, source=np.unique(src)) if wd is not None else 0.0
    return Impostor(level_gain=gains, view_gain=per_view if view_gains else None, gain_first_lod=GAIN_FIRST_LOD,
                    sway_m=float(sway_m), height=float(hi[1] - lo[1]), color=color,
                    normal_depth=nd, views=int(views), tile=int(tile),
                    center=center, radius=radius, radiance_scale=scale,
                    sun=np.asarray(sun, np.float64), positions=positions, normals=normals,
                    uvs=uvs, faces=faces, weights=weights, rows=rows, curve=curve, pivot=pivot,
                    source=src, switch_height=float(switch_height),
                    seconds=time.perf_counter() - t0)
