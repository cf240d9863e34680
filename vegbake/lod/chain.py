"""The LOD stage: ``lod_stage(tree, options, ctx) -> tree`` with ``tree.lods`` set.

The default chain (``method="measured"``): mesh levels at a share of LOD 0's triangles
(lod/targets.py: bark first), the impostor last, every switch height measured
(lod/measured.py).  The chains below (``method="halving"``, ``--lod-ratio``) place their
switches by error limits (lod/limits.py):

Level k keeps a target share of LOD 0, ``ratio ** k`` of its bark triangles and leaf
cards (``--lod-ratio``), and is drawn while the tree is at most ``switch_height[k]`` pixels
tall on screen (level 0 up to the closest view, ``screen_height``).  The switch height is
not fixed: it is the largest at which the level's predicted errors stay under their limits
(calibrated against the measured image error, docs/lod.md):

* bark: meshoptimizer's absolute error (metres, for the target triangle count) projects to
  at most ``error_px`` pixels;
* leaves: one card per grid cell (the smallest cell that meets the target card count),
  scaled to the cell's leaf area; the cell projects to at most ``cell_px`` pixels;
* then twigs narrower than ``twig_px`` pixels at that height go, with their leaves, unless
  they carry the kept card of a leaf cluster.

Every vertex of a level is a LOD-0 vertex (or, for a scaled leaf card, a LOD-0 vertex moved
about its own petiole), and carries that vertex's wind rows, weights, pivot and AO.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from ..tree import Mesh, Tree
from .leaves import leaf_areas, leaf_priority, orientation_bins
from .limits import _halved_level, _targeted_level
from .sway import max_sway
from ..options import LodOptions  # noqa: F401  (defined with the other stage options)

__all__ = ["LodOptions", "LodLevel", "lod_stage", "level_tree", "build_levels"]

STAGE = "lod"
#: With the budget choosing the number of levels, a level must save this share of the
#: triangles of the finer level it follows, or it is left out.
MIN_SAVING = 0.05


@dataclass(frozen=True, eq=False)
class LodLevel:
    """One level of detail.

    Attributes
    ----------
    index : int
    switch_height : float
        The level is drawn while the tree is at most this many pixels tall.
    trunk : Mesh
    leaves : Mesh or None
    trunk_source : (n,) int64
        LOD-0 trunk vertex of each vertex.
    leaf_source : (n_leaf,) int64
        LOD-0 leaf vertex of each leaf vertex.
    leaf_ids : (k,) int64
        LOD-0 leaf (card) of each kept card.
    leaf_scale : (k,) float64
        Scale of each kept card about its petiole.
    branches_kept : (b,) bool
    animated : bool
        False when the largest sway is below ``static_px`` at the switch height.
    errors : dict
        Predicted errors (pixels at the switch height) and counts for the report.
    """

    index: int
    switch_height: float
    trunk: Mesh
    leaves: Mesh | None
    trunk_source: np.ndarray
    leaf_source: np.ndarray
    leaf_ids: np.ndarray
    leaf_scale: np.ndarray
    branches_kept: np.ndarray
    animated: bool = True
    errors: dict = field(default_factory=dict)

    @property
    def triangles(self) -> int:
        return self.trunk.n_faces + (self.leaves.n_faces if self.leaves is not None else 0)


def _compact(faces: np.ndarray):
    """(source vertices, faces renumbered into them)."""
    src, inv = np.unique(faces.reshape(-1), return_inverse=True)
    return src.astype(np.int64), inv.reshape(-1, 3).astype(np.int64)


def _leaf_alpha(tree):
    """(H, W) bool: the opaque texels of the leaf texture (alpha MASK at 0.5), or None."""
    leaf = tree.leaf
    img = None if leaf is None else leaf.images.get("front_albedo")
    if img is None or img.ndim != 3 or img.shape[2] < 4:
        return None
    return np.asarray(img[..., 3]) > 0.5


#: Pixels up the tree of the coverage views the leaf scales are calibrated in.
COVERAGE_PX = 128


def _calibrate_coverage(tree, faces, kept, scale, cache):
    """(scale ** gamma, gamma): the kept cards' scales whose union coverage, in the views of
    lod/coverage.py (``COVERAGE_PX`` up the tree), equals LOD 0's (kept in ``cache``)."""
    from .coverage import Views, calibrate_gamma

    leaves, wd = tree.leaves, tree.wind
    alpha = _leaf_alpha(tree)
    uv = leaves.uvs if alpha is not None else None
    if not cache:
        pts = [tree.trunk.positions, leaves.positions]
        frame = (np.min([p.min(axis=0) for p in pts], axis=0),
                 np.max([p.max(axis=0) for p in pts], axis=0))
        cache["views"] = views = Views(frame, COVERAGE_PX)
        cache["target"] = views.covered([(tree.trunk.positions, tree.trunk.faces, None, None),
                                         (leaves.positions, leaves.faces, uv, alpha)])
    views, target = cache["views"], cache["target"]
    base = views.grids([(tree.trunk.positions, faces, None, None)])
    fkeep = kept[wd.leaf_of_vertex][leaves.faces].all(axis=1)
    lf = leaves.faces[fkeep]
    piv = np.asarray(wd.leaf_pivot[:, :3], np.float64)
    rel = leaves.positions - piv
    s_v = scale[wd.leaf_of_vertex]

    def covered(g):
        pos = piv + rel * (s_v ** g)[:, None]
        return views.covered([(pos, lf, uv, alpha)], base)

    gamma = calibrate_gamma(target, covered)
    return np.where(kept, scale ** gamma, scale), gamma


def _leaf_data(tree, ctx):
    """``(centre (L, 3), area (L,), rank (L,), origin (3,), orient (L,))`` of the leaf cards."""
    br, wd, leaves = tree.branches, tree.wind, tree.leaves
    n_leaves = len(wd.leaf_branch)
    area = leaf_areas(leaves.positions, leaves.faces, wd.leaf_of_vertex, n_leaves)
    # clusters by card centre: cards that share a petiole point different ways
    centre = np.stack([np.bincount(wd.leaf_of_vertex, weights=leaves.positions[:, j],
                                   minlength=n_leaves) for j in range(3)], axis=1)
    centre /= np.maximum(np.bincount(wd.leaf_of_vertex, minlength=n_leaves), 1)[:, None]
    # card normal: area-weighted mean of its triangles' (double sided: sign irrelevant)
    p, f = leaves.positions, leaves.faces
    fn = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    lf = wd.leaf_of_vertex[f[:, 0]]
    ref = np.zeros((n_leaves, 3))
    np.add.at(ref, lf, fn)
    fn = fn * np.where(np.einsum("ij,ij->i", fn, ref[lf]) < 0, -1.0, 1.0)[:, None]
    card_n = np.zeros((n_leaves, 3))
    np.add.at(card_n, lf, fn)
    orient = orientation_bins(card_n)
    rank = leaf_priority(np.asarray(br.radius)[wd.leaf_branch], ctx.rng(STAGE))
    origin = np.asarray(leaves.positions.min(axis=0), np.float64)
    return centre, area, rank, origin, orient


def _face_material(faces_lod0, mesh):
    """Per face of a level (LOD-0 vertex ids), the LOD-0 material of its vertices (the most
    common among its three; None when the mesh has one material)."""
    fm = getattr(mesh, "face_material", None)
    if fm is None:
        return None
    fm = np.asarray(fm, np.int64)
    vm = np.zeros(mesh.n_vertices, np.int64)
    vm[np.asarray(mesh.faces, np.int64).reshape(-1)] = np.repeat(fm, 3)
    m = vm[np.asarray(faces_lod0, np.int64)]
    return np.where(m[:, 1] == m[:, 2], m[:, 1], m[:, 0])


def _level(tree, k, h, faces, kept, scale, keep_branch, errors, animated):
    """The :class:`LodLevel` of bark ``faces`` (LOD-0 ids) and the ``kept`` cards scaled
    about their petioles by ``scale``."""
    wd, leaves = tree.wind, tree.leaves
    tsrc, tfaces = _compact(faces)
    t = tree.trunk
    trunk = Mesh(positions=t.positions[tsrc], normals=t.normals[tsrc], uvs=t.uvs[tsrc],
                 faces=tfaces, name=t.name, material=t.material,
                 face_material=_face_material(faces, t))
    lmesh, lsrc, ids, lscale = None, np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    if kept is not None:
        vkeep = kept[wd.leaf_of_vertex]
        fkeep = vkeep[leaves.faces].all(axis=1)
        lsrc, lfaces = _compact(leaves.faces[fkeep])
        ids = np.where(kept)[0]
        s = scale[wd.leaf_of_vertex[lsrc]]
        piv = np.asarray(wd.leaf_pivot[lsrc, :3], np.float64)
        pos = piv + (leaves.positions[lsrc] - piv) * s[:, None]
        fm = getattr(leaves, "face_material", None)
        lmesh = Mesh(positions=pos, normals=leaves.normals[lsrc], uvs=leaves.uvs[lsrc],
                     faces=lfaces, name=leaves.name, material=leaves.material,
                     face_material=None if fm is None else np.asarray(fm)[fkeep])
        lscale = scale[ids]
    return LodLevel(index=k, switch_height=h, trunk=trunk, leaves=lmesh, trunk_source=tsrc,
                    leaf_source=lsrc, leaf_ids=ids, leaf_scale=lscale, branches_kept=keep_branch,
                    animated=animated, errors=errors)


def _lod0(tree, switch, has_leaves, sway):
    br, wd, leaves = tree.branches, tree.wind, tree.leaves
    height = max(tree.height, 1e-9)
    return LodLevel(index=0, switch_height=switch, trunk=tree.trunk, leaves=leaves,
                    trunk_source=np.arange(tree.trunk.n_vertices),
                    leaf_source=np.arange(leaves.n_vertices) if leaves is not None
                    else np.zeros(0, np.int64),
                    leaf_ids=np.arange(len(wd.leaf_branch)) if has_leaves else np.zeros(0, np.int64),
                    leaf_scale=np.ones(len(wd.leaf_branch)) if has_leaves else np.zeros(0),
                    branches_kept=np.ones(br.n_branches, bool), animated=True,
                    errors={"bark_px": 0.0, "leaf_cell_px": 0.0, "twig_px": 0.0,
                            "sway_px": sway * switch / height, "sway_m": sway})


def share_levels(tree: Tree, shares, ctx, *, coverage: bool = True) -> tuple:
    """LOD 0 and one mesh level per share of LOD 0's triangles (lod/targets.py), each
    level's switch height still LOD 0's (the measurement places them: lod/measured.py)."""
    from .targets import share_level

    wd, leaves = tree.wind, tree.leaves
    has_leaves = leaves is not None and leaves.n_faces > 0 and wd is not None
    leaf_data = _leaf_data(tree, ctx) if has_leaves else None
    candidates: np.ndarray | None = None
    represented: np.ndarray | None = None
    if has_leaves:
        assert wd is not None and leaf_data is not None
        candidates = np.ones(len(wd.leaf_branch), dtype=np.bool_)
        represented = leaf_data[1].copy()
    sway = max_sway(tree)
    h0 = float("inf")
    levels = [_lod0(tree, h0, has_leaves, sway)]
    cache: dict = {}
    for k, share in enumerate(shares, start=1):
        t_level = time.perf_counter()
        faces, err_m, keep_branch, kept, scale, counts = share_level(
            tree, share, leaf_data, candidates, represented)
        gamma = 1.0
        if has_leaves:
            assert leaf_data is not None
            represented = np.where(kept, leaf_data[1] * scale ** 2, 0.0)
            candidates = kept
            if coverage and (scale[kept] > 1.0 + 1e-9).any():
                scale, gamma = _calibrate_coverage(tree, faces, kept, scale, cache)
        errors = {"bark_m": err_m, "share": float(share), "sway_m": sway,
                  "branches": int(keep_branch.sum()),
                  "leaves": int(kept.sum()) if has_leaves else 0,
                  "leaf_scale_gamma": float(gamma), **counts,
                  "seconds": time.perf_counter() - t_level}
        levels.append(_level(tree, k, h0, faces, kept, scale, keep_branch, errors, True))
    return tuple(levels)


def build_levels(tree: Tree, options: LodOptions, ctx) -> tuple:
    """The LOD chain of ``tree`` (after the wind stage; AO optional)."""
    wd = tree.wind
    height = max(tree.height, 1e-9)
    n_levels = int(options.levels)
    switch = [float(options.screen_height)]
    leaves = tree.leaves
    has_leaves = leaves is not None and leaves.n_faces > 0 and wd is not None
    if has_leaves:
        centre, area, rank, origin, orient = _leaf_data(tree, ctx)
        candidates = np.ones(len(area), bool)
        represented = area.copy()
    sway = max_sway(tree)
    coverage_cache: dict = {}
    levels = [_lod0(tree, switch[0], has_leaves, sway)]
    targeted = options.ratio is not None
    ratio = float(options.ratio) if options.ratio is not None else 1.0
    leaf_ratio = ratio if options.leaf_ratio is None else float(options.leaf_ratio)
    for k in range(1, n_levels):
        t_level = time.perf_counter()
        if not targeted:
            h, kept, scale, cell_m, faces, err_m, keep_branch = _halved_level(
                tree, options, k, height, candidates if has_leaves else None,
                (centre, area, rank, origin, orient) if has_leaves else None)
            switch.append(h)
            if has_leaves:
                candidates = kept
        else:
            h, kept, scale, cell_m, faces, err_m, keep_branch, candidates = _targeted_level(
                tree, options, k, height, switch[-1], ratio, leaf_ratio,
                candidates if has_leaves else None,
                (centre, area, rank, origin, orient) if has_leaves else None,
                represented if has_leaves else None)
            switch.append(h)
            if has_leaves:
                # the area each kept card now stands for (the next grid need not nest)
                represented = np.where(kept, area * scale ** 2, 0.0)
        px = height / h                                    # metres per pixel at the switch
        gamma = 1.0
        if has_leaves and options.coverage and (scale[kept] > 1.0 + 1e-9).any():
            # (``represented`` keeps the area-preserving scales: each level calibrates
            # against LOD 0 from those)
            scale, gamma = _calibrate_coverage(tree, faces, kept, scale, coverage_cache)
        sway_px = sway * h / height
        errors = {"bark_px": err_m / px, "bark_m": err_m, "leaf_cell_px": cell_m / px,
                  "leaf_cell_m": cell_m,
                  "twig_px": float(options.twig_px), "sway_px": sway_px,
                  "branches": int(keep_branch.sum()),
                  "leaves": int(kept.sum()) if has_leaves else 0,
                  "leaf_scale_gamma": float(gamma),
                  "seconds": time.perf_counter() - t_level}
        levels.append(_level(tree, k, h, faces, kept if has_leaves else None,
                             scale if has_leaves else None, keep_branch, errors,
                             sway_px >= options.static_px))
    return tuple(levels)


def _measured_stage(tree: Tree, options: LodOptions, ctx):
    """(levels, impostor) of the default chain: mesh levels at :data:`targets.SHARES` of LOD
    0's triangles and the impostor, each drawn from the largest height at which it passes
    C1-C4 (lod/measured.py) and passing at the next drawn level's height too; a mesh level
    that passes nowhere at 16 px or more, or fails there, is left out (``pick_chain``)."""
    from ..io.gltf_write import write_glb_bytes
    from .impostor_grid import measure_impostor_grids
    from .targets import level_shares

    shares = level_shares(options.levels, True)
    levels = share_levels(tree, shares, ctx, coverage=options.coverage)
    top = float(options.screen_height)
    t0 = time.perf_counter()
    cache = getattr(ctx, "cache", None)
    imp, imp_hit, heights, results, bake_s = measure_impostor_grids(
        tree, levels, write_glb_bytes(tree), top=top, cache=cache,
        log=lambda m, level=2: ctx.log(STAGE, m, level=level))
    t1 = t0 + bake_s
    ctx.counts["lod_measure"] = {"impostor_seconds": t1 - t0, "impostor_cached": imp_hit,
                                 "measure_seconds": time.perf_counter() - t1,
                                 **(results[-1].get("bench", {}) if results else {})}
    height = max(tree.height, 1e-9)
    lod0 = levels[0]
    kept = [dataclasses.replace(lod0, switch_height=top, errors={
        **lod0.errors, "sway_px": lod0.errors["sway_m"] * top / height})]
    left_out = []
    for lv, h, res in zip(levels[1:], heights, results):
        if h is None:
            why = res.get("left_out", "fails")
            nxt = res.get("next") or {}
            left_out.append({"share": lv.errors["share"], "triangles": lv.triangles,
                             "tried": res["tried"], "rungs": res["rungs"], "why": why,
                             **({"covered_by_next": True} if why == "covered" else {}),
                             **({"next": {"pixels": nxt["pixels"], **{
                                 c.upper(): round(float(nxt[c]), 4)
                                 for c in ("c1", "c2", "c3", "c4")}}} if nxt else {})})
            continue
        sway_px = lv.errors["sway_m"] * h / height
        kept.append(dataclasses.replace(
            lv, index=len(kept), switch_height=float(h),
            animated=sway_px >= options.static_px,
            errors={**lv.errors, "sway_px": sway_px, "measured": res["criteria"],
                    "measured_next": res.get("next"), "tried": res["tried"]}))
    imp.switch_height = float(heights[-1])
    imp.measured = results[-1]["criteria"]
    imp.tried = results[-1]["tried"]
    imp.rungs = results[-1]["rungs"]
    ctx.counts["lod_left_out"] = left_out
    for lo in left_out:
        what = f"the {lo['share']:.0%} level ({lo['triangles']} triangles)"
        if lo["why"] == "covered":
            ctx.log(STAGE, f"{what}: the next level passes from its switch height, so it is "
                           "left out")
        elif lo["why"] == "fails_below":
            ctx.log(STAGE, f"{what} fails C1-C4 at {lo['next']['pixels']:g} px, where the "
                           "next level is drawn from: left out, a finer level is drawn there")
        else:
            ctx.log(STAGE, f"{what} fails C1-C4 at every height from 16 px up: left out, "
                           "the impostor follows")
    return tuple(kept), imp


#: wgpu backends the bundled renderer runs on (OpenGL lacks depth-texture copies).
RENDER_BACKENDS = ("Vulkan", "Metal", "D3D12")


def _no_gpu() -> str | None:
    """None where the bundled renderer has a wgpu device on a backend it runs on, else why
    not (one line)."""
    from ..errors import GPUUnavailableError

    try:
        from ..viewer.gpu import get_device

        dev = get_device()
    except (GPUUnavailableError, ImportError, OSError, RuntimeError) as exc:
        return str(getattr(exc, "message", None) or exc).splitlines()[0] or type(exc).__name__
    info = dict(getattr(getattr(dev, "adapter", None), "info", None) or {})
    backend = str(info.get("backend_type", ""))
    if backend and backend not in RENDER_BACKENDS:
        return f"only an {backend} adapter, {info.get('device', '?')}"
    return None


def lod_stage(tree: Tree, options: LodOptions, ctx) -> Tree:
    """Attach the LOD chain (``tree.lods``); one level leaves the tree unchanged."""
    if (int(options.levels) <= 1 and not options.impostor) or tree.wind is None:
        return tree
    meta = dict(tree.meta)
    if options.ratio is None and options.method == "measured" and int(options.levels) > 1:
        missing = _no_gpu()
        if missing is not None and "levels" not in options.fixed:
            ctx.warn(STAGE, f"no usable wgpu adapter ({missing}): the default LOD chain is "
                            "rendered to place its switches, so this file has one level "
                            "(install a Vulkan driver such as mesa-vulkan-drivers, or pass "
                            "--lods 1 to build one level without this warning)")
            return tree
        if missing is not None:
            from ..errors import GPUUnavailableError

            raise GPUUnavailableError(
                f"--lods {int(options.levels)}: the LOD chain is rendered to place its "
                f"switches and there is no usable wgpu adapter ({missing})", stage=STAGE,
                fix="install a Vulkan driver (mesa-vulkan-drivers), or pass --lods 1")
        levels, imp = _measured_stage(tree, options, ctx)
        meta["impostor"] = imp
        return _attach(tree, levels, options, ctx, meta)
    levels = build_levels(tree, options, ctx)
    if options.budget and "levels" not in options.fixed:
        # the budget chose the count: a level that saves under MIN_SAVING of the triangles
        # of the one before costs its bytes for nothing, so the finer level covers its range
        kept = [levels[0]]
        for lv in levels[1:]:
            if lv.triangles <= (1.0 - MIN_SAVING) * kept[-1].triangles:
                kept.append(lv)
        dropped = [lv.switch_height for lv in levels if all(lv is not k for k in kept)]
        if dropped:
            ctx.log(STAGE, f"{len(dropped)} level(s) saved under {MIN_SAVING:.0%} of the "
                           "triangles of the finer one and were left out")
        ctx.counts["lod_dropped_switch_heights"] = dropped
        levels = tuple(dataclasses.replace(lv, index=i) for i, lv in enumerate(kept))
        if len(levels) == 1 and not options.impostor:
            return tree
    if options.impostor:
        from ..io.gltf_write import write_glb_bytes
        from .impostor import bake_impostor

        imp = bake_impostor(tree, write_glb_bytes(tree),
                            switch_height=levels[-1].switch_height / 2)
        meta["impostor"] = imp
    return _attach(tree, levels, options, ctx, meta)


def _attach(tree, levels, options, ctx, meta):
    imp = meta.get("impostor")
    if imp is not None:
        ctx.log(STAGE, f"impostor: {imp.triangles} triangles, atlas {imp.atlas.shape[1]}x"
                       f"{imp.atlas.shape[0]}, drawn up to {imp.switch_height:g} px, "
                       f"{imp.seconds:.1f} s", level=2)
    for lv in levels:
        ctx.log(STAGE, f"LOD {lv.index}: <= {lv.switch_height:.0f} px, {lv.triangles} triangles"
                       + ("" if lv.animated else " (static)"), level=2)
    ctx.counts["lod_triangles"] = [lv.triangles for lv in levels]
    meta["lod_options"] = dataclasses.asdict(options)
    return tree.replace(lods=levels, meta=meta)


def level_tree(tree: Tree, level: LodLevel) -> Tree:
    """The tree document of one level (what the exporter writes for it)."""
    wd = tree.wind
    ts, ls = level.trunk_source, level.leaf_source
    wind = None
    if wd is not None and level.animated:
        remap = np.full(len(wd.leaf_branch), -1, np.int64)
        remap[level.leaf_ids] = np.arange(len(level.leaf_ids))
        wind = dataclasses.replace(
            wd, weights=wd.weights[ts], rows=wd.rows[ts], leaf_weights=wd.leaf_weights[ls],
            leaf_rows=wd.leaf_rows[ls], leaf_pivot=wd.leaf_pivot[ls],
            leaf_of_vertex=remap[wd.leaf_of_vertex[ls]], leaf_branch=wd.leaf_branch[level.leaf_ids],
            curve=None if wd.curve is None else wd.curve[ts],
            leaf_curve=None if wd.leaf_curve is None else wd.leaf_curve[ls])
    ao = tree.ao
    if ao is not None:
        ao = dataclasses.replace(ao, trunk=ao.trunk[ts], leaves_front=ao.leaves_front[ls],
                                 leaves_back=ao.leaves_back[ls],
                                 leaves_bounce=None if ao.leaves_bounce is None else ao.leaves_bounce[ls])
    from ..io.gltf_accessors import _mesh_tangents

    trunk = dataclasses.replace(level.trunk, tangents=_mesh_tangents(tree.trunk)[ts])
    leaves = level.leaves
    if leaves is not None and tree.leaves is not None:
        leaves = dataclasses.replace(leaves, tangents=_mesh_tangents(tree.leaves)[ls])
    return tree.replace(trunk=trunk, leaves=leaves, wind=wind, ao=ao, lods=())
