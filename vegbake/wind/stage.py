"""The wind stage: ``wind(tree, options, ctx) -> tree`` (paper §5.1.2, §5.1.3, §5.3)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from ..errors import VegbakeError
from ..tree import MAX_LEVELS, Tree, WindData
from .animate import X, Y, decode_packed, quat_rotate
from .curve import curve_offsets, curve_table
from .curve import curve_scale as curve_scale_of
from .frames import bend_axes, branch_frames, pack_rows
from .leaves import bind_leaves
from .noise import encode_noise, spectral_noise
from .stiffness import (DESIGN_STRENGTH, STRETCH_TARGET, centre_lines, limit_amplitudes,
                        worst_stretch)
from .weld_blend import blend_length, blend_welds
from .weld_smooth import smooth_welds
from .weights import branch_point_weights, chains, data_rows, vertex_weights
from ..options import WindOptions  # noqa: F401  (defined with the other stage options)

__all__ = ["WindOptions", "wind", "quantize_weights", "max_displacement", "CURVE_MODES",
           "CURVE_TOLERANCE"]

#: ``--curve-offsets``: written where the bend needs them, always, or never.
CURVE_MODES = ("auto", "on", "off")
#: Curve offsets all below this fraction of the tree height are zeros (straight branches).
CURVE_TOLERANCE = 1e-6


def max_displacement(data, params, leaf_positions=None):
    """Largest wind displacement of the bark and of the leaves at strength 1 (metres).

    The exact bound of :func:`vegbake.wind.animate.displacement_bound`, maximised over each
    primitive's vertices: the extension declares it so engines can grow bounding boxes.

    Returns
    -------
    bark, leaves : float
    """
    from .animate import displacement_bound

    bark = displacement_bound(data.weights, data.rows, params, data.levels, curve=data.curve)
    leaves = np.zeros(0)
    if len(data.leaf_weights) and leaf_positions is not None:
        rel = np.linalg.norm(np.asarray(leaf_positions, np.float64)
                             - data.leaf_pivot[:, :3].astype(np.float64), axis=1)
        leaves = displacement_bound(data.leaf_weights, data.leaf_rows, params, data.levels,
                                    rel=rel, curve=data.leaf_curve)
    return float(bark.max(initial=0.0)), float(leaves.max(initial=0.0))


def quantize_weights(w: np.ndarray) -> np.ndarray:
    """Round weights in [0, 1] to 16-bit steps (``code / 65535``), as float32.

    Parameters
    ----------
    w : (n, 4) float

    Returns
    -------
    (n, 4) float32
    """
    return (np.round(np.clip(w, 0, 1) * 65535.0) / 65535.0).astype(np.float32)


def wind(tree: Tree, options: WindOptions, ctx) -> Tree:
    """Compute weights, rows, branch frames, leaf binding and the noise texture."""
    br = tree.branches
    if br is None:
        raise VegbakeError("run the hierarchy stage first", stage="wind")
    rng = ctx.rng("wind")
    root, offset, chain_length = chains(br)
    row_of_branch, row_branch = data_rows(br, root)
    weights, rows, level_length, att, brow = vertex_weights(br, root, offset, chain_length,
                                                       row_of_branch, options.params.bend)
    levels = int(min(br.n_levels, MAX_LEVELS))
    # frames of each row: the chain's axis weighted like the bend (docs/wind.md)
    exponent = np.asarray(options.params.bend)[np.minimum(br.level, MAX_LEVELS - 1)] - 1.0
    axis = bend_axes(br.skeleton, br.skeleton_s, root, offset, exponent)[row_branch]
    up, right = branch_frames(axis)
    phase = rng.random(len(row_branch))
    packed, table = pack_rows(axis, up, right, phase, br.base[row_branch],
                              chain_length[row_branch], br.level[row_branch])
    noise = encode_noise(spectral_noise(options.noise_size, beta=options.beta, channels=3,
                                        rng=rng))
    # curve offsets (docs/wind.md, "Curved branches"), about the axes the shaders decode
    q, _ = decode_packed(packed)
    row_axis = np.cross(quat_rotate(q, X), quat_rotate(q, Y))
    branch_axis = np.where((row_of_branch >= 0)[:, None],
                           row_axis[np.maximum(row_of_branch, 0)], [0.0, 1.0, 0.0])
    ctab = curve_table(br, offset, level_length, options.params.bend, branch_axis, att)
    curve = curve_offsets(ctab, br.vertex_branch, br.vertex_s, tree.trunk.positions)
    if br.weld_dist is not None:
        # a welded trunk's cuts: the parent's data eased into the child's (wind/weld_blend.py)
        weights, curve, blended, inherited = blend_welds(
            br, tree.trunk.positions, weights, curve, offset, att, brow, level_length, ctab,
            curve_offsets)
        ctx.counts["weld_blended_vertices"] = int(blended.sum())
        # ... then evened out over the mesh, so no trunk edge steps (wind/weld_smooth.py)
        weights, curve, counts = smooth_welds(br, tree.trunk.positions, tree.trunk.faces,
                                              weights, rows, curve, blend_length(br),
                                              float(tree.height))
        ctx.counts.update(counts)
    else:
        inherited = None
    leaves = tree.leaves
    if leaves is not None and leaves.n_faces:
        size = float(np.linalg.norm(np.ptp(tree.trunk.positions, axis=0))) or 1.0
        leaf_of_vertex, pivot, lbranch, ls, lphase, clear = bind_leaves(
            leaves.positions, leaves.faces, br, weld_tol=1e-6 * size, rng=rng,
            leaf_uv=leaves.uvs, trunk=tree.trunk)
        lw, lr = branch_point_weights(br, lbranch, ls, offset, att, brow, level_length)
        lc = curve_offsets(ctab, lbranch, ls, pivot)
        if inherited is not None:
            # a welded branch inherits its parent's blended data: its leaves with it
            lw = np.clip(lw + inherited[0][lbranch], 0.0, 1.0)
            lc = lc + inherited[1][lbranch]
        leaf_weights = lw[leaf_of_vertex]
        leaf_rows = lr[leaf_of_vertex]
        leaf_curve = lc[leaf_of_vertex]
        leaf_pivot = np.concatenate([pivot[leaf_of_vertex], lphase[leaf_of_vertex, None]],
                                    axis=1).astype(np.float32)
        leaf_branch = lbranch
        far = clear > 0.05 * size
        if far.any():
            ctx.warn("wind", "leaf petiole is far (> 5% of the tree size) from any branch",
                     int(far.sum()))
        # leaves farther than their own size from every branch: where the binding is a guess
        lo = np.full((len(pivot), 3), np.inf)
        hi = np.full((len(pivot), 3), -np.inf)
        for i in range(3):
            np.minimum.at(lo[:, i], leaf_of_vertex, leaves.positions[:, i])
            np.maximum.at(hi[:, i], leaf_of_vertex, leaves.positions[:, i])
        leaf_size = np.linalg.norm(hi - lo, axis=1)
        far_leaf = np.nonzero(clear > leaf_size)[0]
        ctx.counts["far_leaves"] = int(len(far_leaf))
        far_list: list[dict[str, Any]] = [{"leaf": int(i), "branch": int(lbranch[i]), "distance": float(clear[i]),
                     "leaf_size": float(leaf_size[i]), "at": [float(x) for x in pivot[i]]}
                    for i in far_leaf]
        for e in far_list:
            ctx.log("wind", f"far leaf: leaf {e['leaf']} at ({e['at'][0]:.3f}, {e['at'][1]:.3f}, "
                            f"{e['at'][2]:.3f}) is {e['distance']:.3f} from the nearest branch "
                            f"({e['branch']}), more than its size {e['leaf_size']:.3f}", level=2)
        tree = tree.replace(meta={**tree.meta, "uncertain": {
            **(tree.meta.get("uncertain") or {}), "far_leaves": far_list}})
        ctx.counts["leaves"] = int(len(pivot))
    else:
        leaf_of_vertex = np.zeros(0, np.int64)
        leaf_weights = np.zeros((0, 4), np.float32)
        leaf_rows = np.zeros((0, 4), np.int64)
        leaf_pivot = np.zeros((0, 4), np.float32)
        leaf_branch = np.zeros(0, np.int64)
        leaf_curve = np.zeros((0, MAX_LEVELS, 3), np.float32)
        ctx.counts["leaves"] = 0
        ctx.counts["far_leaves"] = 0
    # weights are stored as 16-bit normalised integers: quantise them here, so the document
    # holds exactly what the file holds (and the numpy oracle animates what shaders see)
    weights = quantize_weights(weights)
    leaf_weights = quantize_weights(leaf_weights)
    # the offsets stay float32 (a FLOAT file holds them as they are; --compact rounds them to
    # 16-bit steps of curveScale when it writes): each vertex's cross-section offset is part
    # of them, and 16-bit steps of the tree's size would move the ends of millimetre edges
    # apart (docs/wind.md, "Cross-sections")
    curve = np.asarray(curve, np.float32)
    leaf_curve = np.asarray(leaf_curve, np.float32)
    curve_scale = curve_scale_of(curve, leaf_curve)
    params = options.params.resolved(tree.height, level_length=tuple(float(x) for x in level_length))
    # the centre lines the stiffness limit and the curve check measure (docs/wind.md)
    bk = br.skeleton_s.shape[1]
    pb = np.repeat(np.arange(br.n_branches), bk)
    pw, pr = branch_point_weights(br, pb, br.skeleton_s.reshape(-1), offset, att, brow,
                                  level_length)
    pc = curve_offsets(ctab, pb, br.skeleton_s.reshape(-1))
    lines = centre_lines(tree, pw, pr, weights, pc, curve)
    if options.params.amplitude is None and options.limit_stretch:
        # default amplitudes: a level whose branches are curved bends less (docs/wind.md)
        amp, scale = limit_amplitudes(*lines, packed, params)
        params = dataclasses.replace(params, amplitude=amp)
        ctx.counts["amplitude_scale"] = [float(x) for x in scale[:levels]]
        if (scale < 1).any():
            ctx.log("wind", "amplitude per level limited by branch curvature: x " + ", ".join(
                f"{x:.3g}" for x in scale[:levels]), level=2)
    # curve offsets only where the bend needs them: the stretch without them, at the
    # amplitudes chosen with them, of the limit's lines *and of their pieces* within the
    # target (or all offsets zero).  Without the offsets points slide along a curved line: the
    # whole keeps its length, its pieces do not (docs/wind.md, "Curved branches")
    stretch = {"strength": DESIGN_STRENGTH, "target": STRETCH_TARGET}
    largest = max(float(np.abs(curve).max(initial=0.0)), float(np.abs(leaf_curve).max(initial=0.0)))
    if options.curve_offsets == "auto":
        stretch["withoutCurve"] = worst_stretch(*lines[:4], None, packed, params, pieces=True,
                                                stop=STRETCH_TARGET)
        ctx.counts["stretch_without_curve"] = stretch["withoutCurve"]
        write = (largest > CURVE_TOLERANCE * max(float(tree.height), 1e-12)
                 and stretch["withoutCurve"] > STRETCH_TARGET)
        ctx.log("wind", f"curve offsets {'written' if write else 'left out'}: without them a "
                        f"branch or piece would stretch by {'more than' if write else 'up to'} "
                        f"{100 * stretch['withoutCurve']:.3g} % at strength "
                        f"{DESIGN_STRENGTH:g} (target {100 * STRETCH_TARGET:g} %)", level=2)
    else:
        write = options.curve_offsets == "on"
    stretch["curveOffsets"] = bool(write)
    ctx.counts["curve_offsets"] = bool(write)
    kept = (curve, leaf_curve, curve_scale) if write else (None, None, None)
    data = WindData(
        levels=levels, row_of_branch=row_of_branch, weights=weights, rows=rows,
        leaf_weights=leaf_weights, leaf_rows=leaf_rows, leaf_pivot=leaf_pivot,
        leaf_branch=leaf_branch, leaf_of_vertex=leaf_of_vertex,
        phase=phase.astype(np.float32), up=up.astype(np.float32),
        right=right.astype(np.float32), table=table, packed=packed, noise=noise,
        params=params.to_extension(), curve=kept[0], leaf_curve=kept[1],
        curve_scale=kept[2], stretch=stretch)
    ctx.counts["rows"] = int(len(row_branch))
    ctx.counts["level_length"] = [float(x) for x in level_length[:levels]]
    ctx.counts["max_wind_displacement"] = [float(x) for x in max_displacement(
        data, params, None if leaves is None else leaves.positions)]
    return tree.replace(wind=data)
