"""Ties at a fork: a side branch starting exactly where a fork's arm leaves its parent (#20).

Blender's Sapling starts side branches of both the parent X and the arm A on the point P where
A leaves X (douglas_fir seed 1: 108 such side branches, 46 of A and 62 of X).  Each sits as
deeply in X as in A's base; the branching angle tells them apart (``hierarchy/ties.py``).
"""

import numpy as np

from test_forks import link, part_of_branch, ring_tube, straight, tree_of


def _turn(d, axis, deg):
    """``d`` turned by ``deg`` about ``axis`` (Rodrigues)."""
    d = np.asarray(d, float) / np.linalg.norm(d)
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    a = np.radians(deg)
    return d * np.cos(a) + np.cross(k, d) * np.sin(a) + k * (k @ d) * (1 - np.cos(a))


def _angle(a, b):
    return np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))


def _fork_with_ties():
    """Trunk, bough X with side twigs at 40 degrees, arm A leaving X at 20 degrees at a ring
    centre P of X with side twigs at 65 degrees, and at P two more twigs: ``la`` at 65 degrees
    to A (and 85 to X), ``lx`` at 40 degrees to X (and 49 to A)."""
    up = np.array([0.0, 0.0, 1.0])
    trunk = ring_tube(*straight([0, 0, 0], [0, 1, 0], 3.0, 0.15, 0.08, rings=7))
    dx = np.array([1.0, 0.3, 0.0]) / np.linalg.norm([1.0, 0.3, 0.0])
    x0 = np.array([0.0, 1.5, 0.0])
    bough = ring_tube(*straight(x0, dx, 2.0, 0.05, 0.02, rings=9))
    p = x0 + 1.0 * dx  # ring 4 of the bough
    da = _turn(dx, up, 20.0)
    arm = ring_tube(*straight(p, da, 1.2, 0.036, 0.015, rings=7))
    parts = [trunk, bough, arm]
    twigs = []
    for k, (s, spin) in enumerate(((0.35, 0), (0.6, 120), (1.4, 240), (1.7, 60))):  # on X
        d = _turn(_turn(dx, up, 40.0), dx, spin)
        twigs.append(ring_tube(*straight(x0 + s * dx, d, 0.3, 0.008, 0.004, rings=5)))
    for k, (s, spin) in enumerate(((0.3, 0), (0.6, 120), (0.9, 240))):  # on A
        d = _turn(_turn(da, up, 65.0), da, spin)
        twigs.append(ring_tube(*straight(p + s * da, d, 0.3, 0.008, 0.004, rings=5)))
    la = _turn(da, up, 65.0)
    lx = _turn(_turn(dx, up, 40.0), dx, 200.0)
    parts += twigs + [ring_tube(*straight(p, la, 0.3, 0.01, 0.004, rings=5)),
                      ring_tube(*straight(p, lx, 0.3, 0.01, 0.004, rings=5))]
    return parts, (dx, da, la, lx)


def test_side_branch_at_a_fork_goes_to_the_candidate_its_angle_fits():
    parts, (dx, da, la, lx) = _fork_with_ties()
    # the geometry the test relies on: la fits A's twigs (65), lx fits X's (40)
    assert abs(_angle(la, da) - 65) < 1e-6 and abs(_angle(la, dx) - 85) < 1e-6
    assert abs(_angle(lx, dx) - 40) < 1e-6 and abs(_angle(lx, da) - 40) > 5
    tree, nf = tree_of(parts)
    br, ctx, out = link(tree)
    which, pure = part_of_branch(br, tree, nf)
    assert pure and len(set(which)) == len(parts)
    x, a, tw_la, tw_lx = which[1], which[2], which[-2], which[-1]
    assert br.parent[a] == x
    assert br.parent[tw_la] == a, (br.parent[tw_la], x, a)   # was x (the sibling rule)
    assert br.parent[tw_lx] == x
    for t in which[3:7]:
        assert br.parent[t] == x
    for t in which[7:10]:
        assert br.parent[t] == a
    # the settled tie is reported as one: ambiguous, with X as the alternative
    amb = {e["branch"]: e["alternative"] for e in out.meta["uncertain"]["ambiguous_parents"]}
    assert amb.get(int(tw_la)) == x
