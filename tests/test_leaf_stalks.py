"""Leaf stalks as Blender's Sapling writes them (issue 20): a hexagonal leaf's stalk is its one
corner lowest in the texture, on its twig's axis.

* on a twig's closed tip (douglas_fir: a leaf on every twig tip, where the tube has closed to
  a point of radius 0) the stalk is inside no capsule, only on its axis;
* blades that share one stalk point (japanese_maple: five hexagons on one point) are one leaf
  component with five lowest corners welded into one: held by the committed japanese_maple
  tree in ``tests/test_sapling.py`` (98.61 % of its leaves right before, 100 % now).
"""

import numpy as np

from test_forks import link, ring_tube, straight, tree_of
from vegbake.wind.leaves import bind_leaves

HEX = np.array([[0, 0, 0], [0.5, 0, 1 / 3], [0.5, 0, 2 / 3], [0, 0, 1], [-0.5, 0, 2 / 3],
                [-0.5, 0, 1 / 3]])
HEX_F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]])
HEX_V = np.array([1.0, 0.75, 0.5, 0.0, 0.5, 0.75])  # glTF v: the stalk lowest in the image


def _hex(at, up, side, size):
    """A hexagonal leaf with its stalk corner at ``at``, its blade along ``up``."""
    up = np.asarray(up, float) / np.linalg.norm(up)
    side = np.asarray(side, float) / np.linalg.norm(side)
    p = np.asarray(at, float) + size * (HEX[:, [0]] * side + HEX[:, [2]] * up)
    return p, HEX_F.copy(), np.stack([np.zeros(6), HEX_V], axis=1)


def _bind(tree, leaves):
    br, _, _ = link(tree)
    pos = np.concatenate([p for p, _, _ in leaves])
    off = np.cumsum([0] + [len(p) for p, _, _ in leaves])[:-1]
    faces = np.concatenate([f + o for (_, f, _), o in zip(leaves, off)])
    uv = np.concatenate([u for _, _, u in leaves])
    size = float(np.linalg.norm(np.ptp(tree.trunk.positions, axis=0)))
    _, _, branch, _, _, _ = bind_leaves(pos, faces, br, weld_tol=1e-6 * size,
                                        rng=np.random.default_rng(0), leaf_uv=uv)
    return br, branch


def _twig_and_bough(leaf_at):
    """A trunk, a twig from it that closes to a point, and a bough passing 8 cm above the
    point ``leaf_at`` (t along the twig, 1: its tip): nearer the blade's lower edges than the
    twig is (2 mm thick), so an edge midpoint would bind the leaf to the bough."""
    trunk = ring_tube(*straight([0, 0, 0], [0, 1, 0], 3.0, 0.15, 0.08, rings=7))
    c, r, n = straight([0, 1.0, 0], [1, 0.5, 0], 0.8, 0.004, 0.0, rings=6)  # closes to a point
    twig = ring_tube(c, r, n)
    at = c[0] + leaf_at * (c[-1] - c[0])
    bough = ring_tube(*straight(at + [-0.6, 0.08, 0], [1, 0, 0], 1.2, 0.02, 0.02, rings=7))
    return [trunk, bough, twig], at


def test_a_leaf_on_a_twigs_closed_tip_binds_to_the_twig():
    parts, tip = _twig_and_bough(1.0)
    tree, nf = tree_of(parts)
    leaf = _hex(tip, [0, 1, 0], [0, 0, 1], 0.26)
    br, branch = _bind(tree, [leaf])
    twig_b = br.vertex_branch[tree.trunk.faces[nf[0] + nf[1], 0]]
    assert branch[0] == twig_b, (branch, twig_b)
