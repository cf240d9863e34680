"""Cross-sections turn with the tangent, children with their parent's cross-section
(docs/wind.md, "Cross-sections"): every trunk edge keeps its length, junctions stay closed."""

import numpy as np
import pytest

from vegbake import metrics
from vegbake.metrics_oracle import blend_motion, group_motion, motion_at, sampled_displacements
from vegbake.wind import animate

TIMES = (0.0, 1.7, 3.3, 6.1, 9.4, 17.9)


def _turn(axis, angle):
    axis = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def test_group_motion_is_a_rings_turn_not_its_mean():
    """A ring turned by 0.4 rad about a line through its centre and moved: the fitted motion
    at a point of the ring's plane off the ring is the turned point (the mean alone is off by
    the turn times the offset); two rings blended move a point between them as the GPU draws
    the tube there."""
    th = np.linspace(0, 2 * np.pi, 9)[:-1]
    ring = np.stack([np.cos(th), np.zeros_like(th), np.sin(th)], 1) * 0.3
    rot = _turn([1.0, 0.2, 0.0], 0.4)
    shift = np.array([0.1, -0.2, 0.05])
    disp = ring @ rot.T + shift - ring
    c, a, m = group_motion(ring, disp, np.zeros(len(ring), np.int64), 1)
    x = np.array([[0.5, 0.0, -0.2]])
    want = x @ rot.T + shift - x
    np.testing.assert_allclose(motion_at(c, a, m, [0], x), want, atol=1e-12)
    assert np.linalg.norm(a[0] - want[0]) > 0.05                # the ring mean's answer
    # two parallel rings one apart, each moved rigidly: a point between them moves as the
    # blend of the two rings' motions at its offset from the chord
    rings = np.concatenate([ring, ring + [0, 1, 0]])
    rot2 = _turn([1.0, 0.0, 0.3], -0.2)
    disp2 = np.concatenate([disp, (ring @ rot2.T) + [0, 1, 0] + shift * 2 - (ring + [0, 1, 0])])
    grp = np.repeat([0, 1], len(ring))
    c, a, m = group_motion(rings, disp2, grp, 2)
    f = 0.25
    x = np.array([[0.3, 0.25, 0.0]])
    got = blend_motion(c, a, m, [0], [1], [f], x)
    o = x[0] - [0, 0.25, 0]
    want = (1 - f) * (o @ rot.T + shift - o) + f * (o @ rot2.T + 2 * shift - o)
    np.testing.assert_allclose(got[0], want, atol=1e-12)
    # a ring collapsed to one point (a closed tip) has no turn to fit: it turns as the other
    tip = np.concatenate([ring, np.tile([[0.0, 1.0, 0.0]], (3, 1))])
    dtip = np.concatenate([disp, np.tile(2 * shift, (3, 1))])
    c, a, m = group_motion(tip, dtip, np.repeat([0, 1], [len(ring), 3]), 2)
    assert np.isnan(m[1]).all() and not np.isnan(m[0]).any()
    got = blend_motion(c, a, m, [0], [1], [f], x)
    want = (1 - f) * (o @ rot.T + shift - o) + f * (o @ rot.T - o + 2 * shift)
    np.testing.assert_allclose(got[0], want, atol=1e-12)


def test_bent_straight_rod_keeps_its_diagonal_edges():
    """The diagonal edges of a straight tube (ring vertex j to the next ring's j + 1) keep
    their length only if the rings turn with the tangent: with each vertex's offset from the
    centre line in its curve offset, by no more than the bending strain of the tube's outer
    fibres (r kappa, 3.8 % here); translated rings (no offset) change them ten times more."""
    n_ring, n_side, length, radius = 11, 6, 1.0, 0.08
    s = np.linspace(0, length, n_ring)
    th = np.arange(n_side) * 2 * np.pi / n_side
    pos = np.array([[radius * np.cos(t), si, radius * np.sin(t)] for si in s for t in th])
    w = np.zeros((len(pos), 4))
    w[:, 0] = pos[:, 1] / length
    rows = np.full((len(pos), 4), -1)
    rows[:, 0] = 0
    # the row's frame: axis +Y (right = +X, up = -Z: quaternion of +90 degrees about X)
    packed = np.array([[np.sin(-np.pi / 4), 0.0, 0.0, np.cos(-np.pi / 4)]])
    from vegbake.wind.params import WindParams

    p = WindParams(amplitude=(0.25, 0, 0, 0), bend=(2.0, 2, 2, 2), push=1.0, strength=1.0,
                   level_length=(length, 1, 1, 1)).resolved(length, level_length=(length, 1, 1, 1))
    noise = np.zeros((4, 4, 3))
    ring = np.arange(len(pos)) // n_side
    side = np.arange(len(pos)) % n_side
    e = np.array([[i, j] for i in range(len(pos)) for j in range(len(pos))
                  if ring[j] == ring[i] + 1 and side[j] == (side[i] + 1) % n_side])
    l0 = np.linalg.norm(pos[e[:, 1]] - pos[e[:, 0]], axis=1)
    offset = pos - np.stack([np.zeros(len(pos)), pos[:, 1], np.zeros(len(pos))], 1)
    curve = np.zeros((len(pos), 4, 3))
    curve[:, 0] = offset
    changes = {}
    for name, cv in (("turned", curve), ("translated", None)):
        d = animate.branch_displacement(w, rows, packed, noise, p, 0.0, 1, cv)
        q = pos + d
        lt = np.linalg.norm(q[e[:, 1]] - q[e[:, 0]], axis=1)
        changes[name] = float(np.abs(lt / l0 - 1).max())
        tip = float(np.linalg.norm(d[ring == n_ring - 1], axis=1).mean())
    assert tip > 0.1 * length                                      # it does bend
    # a bent tube's surface strains by r kappa (its outer fibres): here kappa = beta / L
    beta = animate.BEND_LIMIT * np.tanh(2.0 * 0.25 / length / animate.BEND_LIMIT)
    assert changes["turned"] <= radius * beta / length, changes
    assert changes["translated"] > 10 * changes["turned"], changes


@pytest.mark.parametrize("name", ["oak_large_s2", "oak_large_s1", "ash_large_s29919",
                                  "ash_medium_s1", "oak_large_s23399"])
def test_ez_tree_trunk_edges_keep_their_length(eztree_built, name):
    """The three separate ez-tree trees whose trunk edges changed most with translated
    cross-sections (11.95, 11.92 and 9.09 %, bench/welded.json before): every edge within
    5 %, junctions within 0.1 % of the height, at strength 3.  And the two whose coarse
    twigs' first edge stretched most once the cross-sections turned (ash_medium_s1 5.77 %,
    oak_large_s23399 5.17 %: level 3's exponent 1.2 turns a twig's ring 1, a quarter of the
    way up, by 0.25^0.2 = 76 % of its tip's turn while ring 0 stays); with level 3's
    exponent 1.5 3.92 and 4.08 % (docs/wind.md, "The twigs' bend exponent")."""
    _, tree, truth, _ = eztree_built[name]
    disp = sampled_displacements(tree, times=TIMES)
    _, change, _ = metrics.edge_change(tree, times=TIMES, displaced=disp)
    assert change.max() <= 0.05, (name, change.max())
    assert metrics.true_tear_gaps(tree, truth, times=TIMES).max() <= 1e-3
    assert metrics.true_stretch(tree, truth, times=TIMES).max() <= 0.01


def test_children_turn_with_their_parent(eztree_built):
    """A child's vertices move rigidly at their parent's level (distances kept) and turn
    with it: not the translation the weights alone give."""
    _, tree, _, _ = eztree_built["oak_large_s2"]
    br, w = tree.branches, tree.wind
    kid = int(np.nonzero((br.level == 2) & ~br.continuation)[0][0])
    v = np.nonzero(br.vertex_branch == kid)[0]
    rows = np.asarray(w.rows[v]).copy()
    rows[:, 2:] = -1                                     # the parent's levels only
    p = metrics.oracle_params(tree, 3.0)
    noise = animate.decode_noise(w.noise)
    pos = tree.trunk.positions[v].astype(np.float64)
    d = animate.branch_displacement(w.weights[v], rows, w.packed, noise, p, 3.3, w.levels,
                                    w.curve[v])
    a, b = np.triu_indices(len(v), 1)
    l0 = np.linalg.norm(pos[a] - pos[b], axis=1)
    lt = np.linalg.norm(pos[a] + d[a] - pos[b] - d[b], axis=1)
    assert np.abs(lt - l0).max() <= 1e-4 * l0.max()
    spread = np.linalg.norm(d - d.mean(axis=0), axis=1).max()
    assert spread > 1e-3 * np.linalg.norm(np.ptp(pos, axis=0))    # not a translation
