"""The example generator's leaves: petioles drawn along the twigs, quads turned about
them, and the check that each leaf sits nearest its own twig."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .branches import RETRIES, _UP, _Batch, _normalize, _perpendicular, _sample, _uniform
from .presets import LeafSpec

#: A leaf is kept when the nearest trunk vertex of another branch is this many times
#: farther from its petiole than the nearest vertex of its own twig ...
LEAF_MARGIN = 1.25
#: ... among this many nearest trunk vertices (none of its own among them: re-drawn).
LEAF_NEIGHBOURS = 16


def _draw_leaves(twigs: _Batch, rows, index, count, spec: LeafSpec, rng):
    """Petiole points and quads (4 corners) for leaves on ``twigs`` rows."""
    m = len(rows)
    lo, hi = spec.attach
    frac = lo + (hi - lo) * (index + rng.uniform(0.1, 0.9, m)) / count
    c, t, b1, b2, r = _sample(twigs, rows, frac)
    az = rng.uniform(0, 2 * np.pi, m)
    radial = np.cos(az)[:, None] * b1 + np.sin(az)[:, None] * b2
    petiole = c + r[:, None] * radial
    beta = np.radians(_uniform(rng, spec.angle, m))
    d = np.cos(beta)[:, None] * radial + np.sin(beta)[:, None] * t - spec.droop * _UP
    d = _normalize(d)
    side = _perpendicular(d, t)
    roll = rng.uniform(-0.6, 0.6, m)
    other = np.cross(d, side)
    side = np.cos(roll)[:, None] * side + np.sin(roll)[:, None] * other
    normal = np.cross(side, d)
    flip = normal[:, 1] < 0
    side[flip] *= -1
    return petiole, d, side, frac


def _leaf_quads(petiole, d, side, spec: LeafSpec, rng):
    """Corner positions (n, 4, 3), normals (n, 4, 3) of leaf quads."""
    n = len(petiole)
    scale = rng.uniform(0.8, 1.2, n)[:, None]
    length, width = spec.size
    half = 0.5 * width * scale * side
    tip = length * scale * d
    corners = np.stack([petiole - half, petiole + half, petiole + half + tip, petiole - half + tip],
                       axis=1)
    normal = np.broadcast_to(_normalize(np.cross(side, d))[:, None, :], (n, 4, 3))
    return corners, normal


def _leaves(batches: dict, spec: LeafSpec, trunk_tree: cKDTree, vertex_branch, rng):
    """Leaves on the leaf levels; re-draw or drop any whose nearest trunk vertex is not
    on its own twig.

    Returns branch (n,), petiole (n, 3), corners (n, 4, 3), normals (n, 4, 3) and
    ``{"leaves_redrawn", "leaves_dropped"}`` (leaf positions; crossed pairs count once).
    """
    out_branch, out_pet, out_d, out_side, out_key = [], [], [], [], []
    stats = {"leaves_redrawn": 0, "leaves_dropped": 0}
    for level in spec.levels:
        twigs = batches.get(level)
        if twigs is None or len(twigs.length) == 0:
            continue
        count = rng.integers(spec.per_branch[0], spec.per_branch[1] + 1, len(twigs.length))
        rows = np.repeat(np.arange(len(count)), count)
        index = np.arange(len(rows)) - np.repeat(np.cumsum(count) - count, count)
        count = count[rows]
        pet, d, side, frac = _draw_leaves(twigs, rows, index, count, spec, rng)
        own = twigs.ids[rows]

        def misplaced(p, who):
            dist, nearest = trunk_tree.query(p, k=LEAF_NEIGHBOURS)
            own = vertex_branch[nearest] == who[:, None]
            d_own = np.where(own, dist, np.inf).min(axis=1)
            d_other = np.where(own, np.inf, dist).min(axis=1)
            return np.flatnonzero(~(LEAF_MARGIN * d_own < d_other))

        bad = misplaced(pet, own)
        stats["leaves_redrawn"] += len(bad)
        for _ in range(RETRIES):
            if len(bad) == 0:
                break
            p2, d2, s2, f2 = _draw_leaves(twigs, rows[bad], index[bad], count[bad], spec, rng)
            pet[bad], d[bad], side[bad], frac[bad] = p2, d2, s2, f2
            bad = misplaced(pet, own)
        keep = np.ones(len(rows), bool)
        keep[bad] = False
        stats["leaves_dropped"] += len(bad)
        out_branch.append(own[keep])
        out_pet.append(pet[keep])
        out_d.append(d[keep])
        out_side.append(side[keep])
        out_key.append(frac[keep])
    if not out_branch:
        z = np.zeros((0, 3))
        return np.zeros(0, np.int64), z, np.zeros((0, 4, 3)), np.zeros((0, 4, 3)), stats
    branch = np.concatenate(out_branch)
    pet = np.concatenate(out_pet)
    d = np.concatenate(out_d)
    side = np.concatenate(out_side)
    order = np.lexsort((np.concatenate(out_key), branch))
    branch, pet, d, side = branch[order], pet[order], d[order], side[order]
    if spec.crossed:
        # A second quad at 90 degrees about the leaf axis, same petiole midpoint.
        side2 = np.cross(d, side)
        side2[side2[:, 1] < 0] *= -1
        branch = np.repeat(branch, 2)
        pet = np.repeat(pet, 2, axis=0)
        d = np.repeat(d, 2, axis=0)
        side = np.stack([side, side2], axis=1).reshape(-1, 3)
    corners, normals = _leaf_quads(pet, d, side, spec, rng)
    return branch, pet, corners, normals, stats
