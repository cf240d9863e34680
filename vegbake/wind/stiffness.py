"""Default sway amplitudes limited by each level's own shape (docs/wind.md, "Stiffness").

The bend keeps lengths exactly along a straight branch; along a curved one the length changes
with the tangent turn (to second order over a whole branch, the first order being cancelled by
the bend-weighted axis).  Third-party trees (ez-tree's ashes and bushes) carry short, gnarled
branches whose default amplitude, a fraction of the tree height, turns them by a radian or more
at strength 3.  So the wind stage limits each level's *default* amplitude to the largest one
(at most the height-fraction default) under which no branch of that level stretches or
compresses by more than :data:`STRETCH_TARGET` at :data:`DESIGN_STRENGTH`, for the largest
sway the noise can produce (``|v| = A s (sqrt 2 + P)``) in any direction: a stiffer level
bends less.  Straight branches (vegbake's presets, ez-tree's pines) keep the full default.

The limit is a bake-time choice of the amplitudes written to the extension: the file format
and the shaders are unchanged.  Amplitudes given explicitly (``--config``) are not limited.
"""

from __future__ import annotations

import numpy as np

from ..tree import MAX_LEVELS
from .animate import SQRT2, X, Y, decode_packed, quat_rotate, rod_displacement, rod_terms

__all__ = ["limit_amplitudes", "level_stretch", "centre_lines", "worst_stretch", "DESIGN_STRENGTH",
           "STRETCH_TARGET"]

#: Strength at which the default amplitudes keep every branch within STRETCH_TARGET.
DESIGN_STRENGTH = 3.0
#: Largest relative length change of a branch's skeleton at DESIGN_STRENGTH (a margin below
#: the 1 % of issue #10 for the generator's own centre lines, which the skeleton follows).
STRETCH_TARGET = 0.008
#: Sway directions (in each branch's right/up plane) and magnitude fractions tried.
_DIRECTIONS = 8
_FRACTIONS = (0.5, 1.0)
_STEPS = 14
#: A surface line shorter than this share of its skeleton is replaced by the skeleton's
#: (:func:`centre_lines`).
SHORT_SURFACE = 0.5


def _polyline_lengths(points):
    return np.linalg.norm(np.diff(points, axis=1), axis=2).sum(axis=1)


def level_stretch(points, w, rows, packed, length, bend, mags, curve=None, pieces=False):
    """Worst relative length change of each branch when its level bends by each of ``mags``.

    Parameters
    ----------
    points : (b, k, 3) float
        Skeleton points of the level's branches.
    w : (b, k) float
        The level's weight at each point.
    rows : (b,) int
        Branch-table row of each branch at this level.
    packed : (r, 4) float
        Packed branch texels.
    length, bend : float
        The level's weight normaliser and bend exponent.
    mags : (m,) float
        Sway magnitudes (metres); every one is tried in :data:`_DIRECTIONS` directions.
    curve : (b, k, 3) float, optional
        The level's curve offset at each point (:mod:`vegbake.wind.curve`).
    pieces : bool
        Also each piece between two consecutive points (where points slide along a curved
        line the whole keeps its length but its pieces do not).

    Returns
    -------
    (b,) float64
        ``max |L / L0 - 1|`` over magnitudes and directions.
    """
    b, k, _ = points.shape
    q, _ = decode_packed(np.asarray(packed)[rows])
    right, up = quat_rotate(q, X), quat_rotate(q, Y)
    axis = np.cross(right, up)
    l_rest = _polyline_lengths(points)
    l0 = np.maximum(l_rest, 1e-12)
    # a line of one point (a welded stub's surface line, whose vertices all lie nearest one
    # skeleton point) has no length to keep: |0 / 1e-12 - 1| = 1 would hold every amplitude
    # of its level at 0
    measurable = l_rest > 1e-12
    p0 = np.linalg.norm(np.diff(points, axis=1), axis=2)
    # pieces shorter than a hundredth of their line are too short to measure a stretch by
    piece = p0 > 0.01 * l0[:, None]
    flat_w = np.asarray(w, np.float64).reshape(-1)
    flat_c = None if curve is None else np.asarray(curve, np.float64).reshape(-1, 3)
    worst = np.zeros(b)
    ax = np.repeat(axis, k, axis=0)
    # the bend's profile depends on the magnitude, not on the direction: once per magnitude
    terms = [rod_terms(flat_w, length, bend, np.full(len(flat_w), m)) for m in mags]
    for th in np.arange(_DIRECTIONS) * (2 * np.pi / _DIRECTIONS):
        toward = np.repeat(np.cos(th) * right + np.sin(th) * up, k, axis=0)
        for terms_m in terms:
            d = rod_displacement(*terms_m, ax, toward, flat_c)
            moved = points + d.reshape(b, k, 3)
            lt = _polyline_lengths(moved)
            worst = np.maximum(worst, np.where(measurable, np.abs(lt / l0 - 1.0), 0.0))
            if pieces:
                pt = np.linalg.norm(np.diff(moved, axis=1), axis=2)
                rel = np.where(piece, np.abs(pt / np.maximum(p0, 1e-30) - 1.0), 0.0)
                worst = np.maximum(worst, rel.max(axis=1, initial=0.0))
    return worst


def centre_lines(tree, point_weights, point_rows, weights, point_curve=None, curve=None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """The polylines whose lengths the limit holds: each branch's skeleton, and its surface's.

    The surface line runs through the mean of the trunk vertices nearest each skeleton point
    (a generator's ring centres, which on gnarled twigs zigzag about the smoothed skeleton),
    with those vertices' mean weights.

    Parameters
    ----------
    tree : Tree
        With ``branches`` and ``trunk``.
    point_weights, point_rows : (b * k, 4)
        Weights and rows of each skeleton point (:func:`branch_point_weights`).
    weights : (n_trunk, 4) float
        The trunk vertices' weights.
    point_curve : (b * k, 4, 3) float, optional
        Curve offsets of each skeleton point (:func:`vegbake.wind.curve.curve_offsets`).
    curve : (n_trunk, 4, 3) float, optional
        The trunk vertices' curve offsets (both or neither).

    Returns
    -------
    lines : (2 b, k, 3) float64
    w : (2 b, k, 4) float64
    rows : (2 b, k, 4) int64
    level : (2 b,) int64
    curve : (2 b, k, 4, 3) float64 or None
    """
    from ..metrics import _group_means, _surface_groups

    br = tree.branches
    b, k, _ = br.skeleton.shape
    grp, cnt, fill = _surface_groups(tree)
    surf = _group_means(np.asarray(tree.trunk.positions, np.float64), grp, cnt, fill)
    wv = np.asarray(weights, np.float64)
    sw = np.concatenate([_group_means(wv[:, i:i + 3], grp, cnt, fill) for i in (0, 1)],
                        axis=-1)[..., [0, 1, 2, 5]]
    pw = np.asarray(point_weights, np.float64).reshape(b, k, MAX_LEVELS)
    pr = np.asarray(point_rows).reshape(b, k, MAX_LEVELS)
    # a surface line much shorter than its skeleton does not follow the branch: a coarse
    # welded twig (hierarchy/welded.py) whose only own vertices are its tip ring (its long
    # triangles reach down to the parent's vertices) has a line of a millimetre whose
    # stretch held its whole level still; the skeleton's line stands for it (generator tubes:
    # every surface line is >= 0.97 of its skeleton on the 48 ez-tree trees and the presets)
    short = _polyline_lengths(surf) < SHORT_SURFACE * _polyline_lengths(br.skeleton)
    surf = np.where(short[:, None, None], br.skeleton, surf)
    sw = np.where(short[:, None, None], pw, sw)
    lc = None
    if curve is not None:
        cv = np.asarray(curve, np.float64)
        sc = np.stack([_group_means(cv[:, lv], grp, cnt, fill) for lv in range(MAX_LEVELS)],
                      axis=2)
        pc = np.asarray(point_curve, np.float64).reshape(b, k, MAX_LEVELS, 3)
        lc = np.concatenate([pc, np.where(short[:, None, None, None], pc, sc)])
    return (np.concatenate([br.skeleton, surf]), np.concatenate([pw, sw]),
            np.concatenate([pr, pr]), np.concatenate([br.level, br.level]), lc)


def limit_amplitudes(lines, w, rows, level, curve, packed, params, *,
                     strength: float = DESIGN_STRENGTH, target: float = STRETCH_TARGET):
    """Each level's amplitude, lowered where needed so its branches keep their length.

    Parameters
    ----------
    lines : (n, k, 3) float
        Centre lines of the branches (:func:`centre_lines`).
    w, rows : (n, k, 4)
        Weights and rows at each point.
    level : (n,) int
        Hierarchy level of each line's branch (levels >= 4 ride rigidly and are skipped).
    curve : (n, k, 4, 3) float or None
        Curve offsets at each point.
    packed : (r, 4) float
    params : WindParams
        Resolved (absolute amplitudes, ``level_length`` set).

    Returns
    -------
    amplitude : tuple of 4 float
        ``c_k A_k`` with the largest ``c_k`` in [0, 1] (bisection) for which the worst line
        of level k stays within ``target`` at ``strength``.
    scale : (4,) float64
        The factors ``c_k``.
    """
    scale = np.ones(MAX_LEVELS)
    for lv, amp, worst in _level_checks(lines, w, rows, level, curve, packed, params, strength):
        full = worst(1.0, None)
        if full.max() <= target:
            continue
        # the bisection on the lines over the target at the full amplitude only (a line's
        # stretch grows with its sway); checked on every line at the end, else done again on
        # all of them: the same factor, a fraction of the work (docs/wind.md, "Stiffness")
        over = np.nonzero(full > target)[0]
        lo = _bisect(lambda c: worst(c, over).max() <= target)
        if worst(lo, None).max() > target:
            lo = _bisect(lambda c: worst(c, None).max() <= target)
        scale[lv] = lo
    return tuple(float(a * c) for a, c in zip(params.amplitude, scale)), scale


def _bisect(ok) -> float:
    """The largest ``c`` in [0, 1] that :data:`_STEPS` halvings find with ``ok(c)``."""
    lo, hi = 0.0, 1.0
    for _ in range(_STEPS):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def worst_stretch(lines, w, rows, level, curve, packed, params, *,
                  strength: float = DESIGN_STRENGTH, pieces: bool = False,
                  stop: float | None = None) -> float:
    """The worst relative length change the limit measures, at the amplitudes of ``params``.

    The measure of :func:`limit_amplitudes` (same lines, sways and directions) over every level
    with data, without lowering anything: with ``curve=None`` it is the stretch the bend makes
    without the curve offsets (the wind stage drops them where this stays within the target).

    Levels are measured from the trunk up; with ``stop``, the first level whose worst
    stretch exceeds it ends the search (its figure is returned: a lower bound of the worst).

    Returns
    -------
    float
        ``max |L / L0 - 1|`` over the levels' lines (0 when no level sways).
    """
    out = 0.0
    for _, _, worst in _level_checks(lines, w, rows, level, curve, packed, params, strength,
                                     pieces):
        out = max(out, float(worst(1.0, None).max()))
        if stop is not None and out > stop:
            break
    return out


def _level_checks(lines, w, rows, level, curve, packed, params, strength, pieces=False):
    """Per level with lines and a sway: ``(level, amplitude, worst(c, sub))``, where
    ``worst(c, sub)`` is the stretch of the level's lines ``sub`` (None: all) at ``c`` times its
    amplitude, (l,) float64."""
    top = SQRT2 + params.push
    for lv in range(MAX_LEVELS):
        sel = np.nonzero((level == lv) & (rows[:, 0, lv] >= 0))[0]
        amp = params.amplitude[lv]
        if len(sel) == 0 or amp <= 0 or strength <= 0:
            continue
        pts, wl, rl = lines[sel], w[sel, :, lv], rows[sel, 0, lv]
        cl = None if curve is None else curve[sel, :, lv]
        length, bend = params.level_length[lv], params.bend[lv]

        def worst(c, sub, pts=pts, wl=wl, rl=rl, cl=cl, length=length, bend=bend, amp=amp):
            mags = [c * amp * strength * top * f for f in _FRACTIONS]
            if sub is not None:
                pts, wl, rl = pts[sub], wl[sub], rl[sub]
                cl = None if cl is None else cl[sub]
            return level_stretch(pts, wl, rl, packed, length, bend, mags, cl, pieces)

        yield lv, amp, worst
