"""Weeping trees and overlapping twigs, as Blender's Sapling writes them (issue 20).

* A weeping branch hangs below the foot of its trunk (weeping_willow seed 1: a tip 1.89 m
  under it); the lowest bark point is not the base (``hierarchy/base.py``).
* Two twig tubes that overlap exactly for their last rings (weeping_willow: a split arm two
  rings long written on its sibling's last rings) share welded triangles; they are two
  branches (``forks.split_pinches``).
"""

import numpy as np

from test_forks import link, part_of_branch, ring_tube, straight, tree_of
from vegbake.hierarchy.base import base_height
from vegbake.hierarchy.forks import split_pinches
from vegbake.hierarchy.segment import components, weld


def _weeping():
    trunk = ring_tube(*straight([0, 0, 0], [0, 1, 0], 4.0, 0.2, 0.08, rings=9))
    bough = ring_tube(*straight([0, 3.0, 0], [1, 0.2, 0], 1.5, 0.06, 0.03, rings=7))
    tip = np.array([0, 3.0, 0]) + 1.5 * np.array([1, 0.2, 0]) / np.linalg.norm([1, 0.2, 0])
    hang = ring_tube(*straight(tip, [0.05, -1, 0], 4.5, 0.03, 0.005, rings=10))  # to y < 0
    return [trunk, bough, hang]


def test_a_branch_hanging_below_the_base_is_not_the_stem():
    parts = _weeping()
    tree, nf = tree_of(parts)
    assert tree.trunk.positions[:, 1].min() < -1.0  # the hanging tip is the lowest point
    br, ctx, _ = link(tree)
    which, pure = part_of_branch(br, tree, nf)
    assert pure
    t, bough, hang = which
    assert br.parent[t] == -1 and ctx.counts["roots"] == 1      # was: the hanging branch
    assert br.parent[bough] == t and br.parent[hang] == bough


def test_base_height_skips_a_hanging_tip_only():
    # ends (y) and radii of a trunk (thick end down) and a hanging twig (thin end down)
    ends = np.array([[0.0, 4.0], [3.3, -1.2]])
    radii = np.array([[0.2, 0.08], [0.03, 0.005]])
    assert base_height(ends, radii, -1.21) == 0.0
    # a twig lying on the ground (thick end lowest) leaves the lowest point as the base
    assert base_height(np.array([[0.0, 4.0], [-0.1, 0.2]]),
                       np.array([[0.2, 0.08], [0.03, 0.005]]), -0.11) == -0.11


def test_tubes_overlapping_on_their_last_rings_are_two_branches():
    c, r, n = straight([0, 0, 0], [1, 0.2, 0], 1.0, 0.03, 0.01, rings=4)
    a = ring_tube(c, r, n, sides=6)
    b = ring_tube(c[2:], r[2:], n[2:], sides=6)  # the same vertices as a's rings 2 and 3
    trunk = ring_tube(*straight([0, -1, 0], [0, 1, 0], 1.2, 0.1, 0.05, rings=5))
    tree, nf = tree_of([trunk, a, b])
    pos, faces = tree.trunk.positions, tree.trunk.faces
    wid = weld(pos, 1e-6 * float(np.linalg.norm(np.ptp(pos, axis=0))))
    assert components(wid, faces)[0] == 2                  # a and b welded into one
    assert components(split_pinches(wid, faces), faces)[0] == 3
    br, _, _ = link(tree)
    which, pure = part_of_branch(br, tree, nf)
    assert pure and len(set(which)) == 3


def test_an_arm_whose_tip_hangs_back_into_its_parent_is_based_at_its_thick_end():
    """A weeping arm leaves the bough, arcs over and hangs its thin tip back into the bough,
    nearer the bough's axis than its own base: the base is still the thick end (Sapling
    weeping_willow s1: an arm based at its tip opened its junction by 2.7 % of the height)."""
    from test_forks import curved

    trunk = ring_tube(*straight([0, 0, 0], [0, 1, 0], 3.0, 0.15, 0.08, rings=7))
    bough = ring_tube(*straight([0, 2.5, 0], [1, 0, 0], 2.0, 0.05, 0.04, rings=9))
    start = np.array([0.8, 2.5 + 0.02, 0.0])  # 0.4 radii off the bough's axis
    c, r, n = curved(start, [0.3, 1, 0], [0.3, -1.12, 0], 0.9, 0.02, 0.002, rings=12)
    arm = ring_tube(c, r, n)
    tip_depth = abs(c[-1][1] - 2.5) / 0.045
    assert tip_depth < 0.4 and c[-1][0] < 2.0            # the tip is deeper in the bough
    tree, nf = tree_of([trunk, bough, arm])
    br, _, _ = link(tree)
    which, pure = part_of_branch(br, tree, nf)
    assert pure
    t, b, a = which
    assert br.parent[a] == b
    assert np.linalg.norm(br.base[a] - start) < 0.03, (br.base[a], start)
