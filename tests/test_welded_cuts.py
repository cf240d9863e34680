"""Welded trunks: where a cut moves down to the child's tube (hierarchy/welded_pieces.py,
``refine_cuts``), the geodesic source at the foot (hierarchy/welded.base_sources) and the leaves
at a cut twig's base (wind/leaves.py), on the welded ez-tree corpus (tests/welded_corpus.py) and
in isolation."""

import numpy as np
import pytest

pytest.importorskip("manifold3d")

from vegbake import metrics_weld as mw  # noqa: E402


def test_twigs_at_a_tapered_tip_keep_their_own_piece(eztree_corpus, tmp_path):
    """pine_small_s1 welded: 3 of its 4 wrong branches were twigs leaving the trunk within
    its last ring section (ring 11.45-11.94 of 12), fused into the trunk's piece (parents
    0.957).  Moving the cut down took the trunk's vertices there into the twig: the twig's
    radius at its cut (4 mm, where the slanted cut takes in the trunk's surface, against
    0.6-0.9 mm on its own level sets) and the trunk's radius at the next skeleton point,
    its 0.5 mm cap.  The arm's own radius, and the parent's never taken at its cap: 0.989."""
    import welded_corpus

    tree, truth, _ = welded_corpus.welded_hierarchy(eztree_corpus, "pine_small_s1", tmp_path)
    assert mw.weld_hierarchy_scores(tree, truth)["parent_frac"] >= 0.985



def test_the_parents_radius_at_a_cut_is_never_its_caps():
    """Moving a cut compares a vertex's depth in the child with its depth in the parent, by
    the radius of the parent's next skeleton point; in the last segment that was the end
    point, the cap (0.5 mm here after 50 mm), so the vertices there were 100 radii deep."""
    import types

    from vegbake.hierarchy.welded_pieces import _radius_at

    sk = types.SimpleNamespace(cum=np.array([[0.0, 1.0, 2.0, 2.0]]), count=np.array([3]),
                               point_radius=np.array([[0.1, 0.05, 0.0005, 0.0005]]))
    r = _radius_at(sk, np.zeros(5, np.int64), np.array([0.0, 0.5, 1.0, 1.5, 2.5]))
    assert np.allclose(r, [0.1, 0.05, 0.05, 0.05, 0.05])


def test_a_twigs_cut_centre_is_its_seam_not_its_long_triangles_far_end():
    """A welded one-segment twig (ez-tree Oak's level 3) is its tip cluster and one seam
    vertex, all on the cut: every tip vertex has a long edge down to the parent.  The cut
    centre is the seam vertex's, where the twig leaves its parent; the centroid of all five
    cut vertices lay 4/5 of the way to the tip and ``orient_cut_pieces`` turned the twig
    upside down (oak_medium_s2: a 205.5 % trunk edge)."""
    from scipy import sparse
    from scipy.sparse import csgraph

    from vegbake.hierarchy.welded_pieces import finish

    # parent 0-3 along y; seam vertex 4 beside parent vertex 1; tip cluster 5-8, 6 away
    pos = np.array([[0, 0, 0], [0, 1, 0], [0, 2, 0], [0, 3, 0], [0.05, 1, 0],
                    [6, 1, 0], [6.001, 1, 0], [6, 1.001, 0], [6, 1, 0.001]], float)
    edges = np.array([[0, 1], [1, 2], [2, 3], [0, 2], [1, 3],     # parent
                      [1, 4], [2, 4],                              # seam
                      [1, 5], [1, 6], [2, 7], [2, 8],              # long edges to the parent
                      [4, 5], [4, 6], [4, 7], [4, 8],              # the twig's long triangles
                      [5, 6], [6, 7], [7, 8], [5, 7], [5, 8]])     # tip cluster
    ln = np.linalg.norm(pos[edges[:, 0]] - pos[edges[:, 1]], axis=1)
    g = sparse.coo_matrix((np.r_[ln, ln], (np.r_[edges[:, 0], edges[:, 1]],
                                           np.r_[edges[:, 1], edges[:, 0]])), shape=(9, 9)).tocsr()
    faces = np.array([[0, 1, 2], [1, 2, 3], [4, 5, 6], [5, 6, 7], [1, 4, 5], [2, 4, 7]])
    comp = np.array([0, 0, 0, 0, 1, 1, 1, 1, 1])
    f = csgraph.dijkstra(g, directed=False, indices=0)
    split = finish(pos, g, faces, comp, np.array([-1, 0]), np.array([True, True]), 1,
                   {"f": f})
    assert split.cut_dist[4:].max() == 0.0          # every twig vertex is on the cut
    assert np.allclose(split.cut_centre[1], pos[4]), split.cut_centre[1]
    assert np.isnan(split.cut_centre[0]).all()


def test_a_limb_hanging_below_the_foot_is_not_the_stem():
    """A limb drooping to 3.6 cm below the trunk's foot (as ez-tree Pine Small seed 1's
    lowest limb does, 4 cm): the geodesic source was the lowest vertex, the limb's tip, so
    the limb was the stem and the trunk hung from it (parents 0.5).  The source is the
    foot, the widest part near the lowest point (``welded.base_sources``)."""
    import synthetic_weld as sw
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.pipeline import Context

    y = np.linspace(0.0, 2.0, 21)
    trunk = sw.tube(np.stack([np.zeros_like(y), y, np.zeros_like(y)], 1), np.full(21, 0.1))
    s = np.linspace(0.0, 1.0, 13)
    limb = sw.tube(np.stack([1.3 * s, 1.2 - 1.23 * s ** 1.5, np.zeros_like(s)], 1),
                   np.linspace(0.04, 0.01, 13))
    tree, truth = sw.tree_of(*sw.welded_tubes([trunk, limb]), parent=[-1, 0],
                             attach=[np.nan, 12.0])
    assert tree.trunk.positions[:, 1].min() < -0.03
    br = hierarchy(tree, HierarchyOptions(), Context(verbosity=0)).branches
    assert br.parent.tolist() == [-1, 0]
    assert abs(br.skeleton[0, 0, 1]) < 0.05 and np.hypot(*br.skeleton[0, 0, [0, 2]]) <= 0.1
    built = tree.replace(branches=br)
    assert mw.weld_hierarchy_scores(built, truth)["parent_frac"] == 1.0



def test_a_leaf_at_a_welded_twigs_base_hangs_from_the_twig():
    """Generators start a twig on its parent's axis and grow leaves from its first ring, so a
    petiole can lie inside the parent, on the twig's axis (ez-tree Pine Small's limbs, Ash
    Small's twigs).  A welded twig's skeleton meets the parent's axis a little off the
    generator's start, and such a petiole stayed deepest in the parent: on a welded Y the
    three leaves 2-6 cm up the branch's axis (inside the 10 cm trunk) went to the trunk.
    Their leaves lie along the branch: they hang from it now; a leaf on the trunk's far side
    at that height stays on the trunk (wind/leaves._at_child_base)."""
    import synthetic_weld as sw
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.pipeline import Context
    from vegbake.wind.leaves import bind_leaves

    tree, _ = sw.y_tree()
    br = hierarchy(tree, HierarchyOptions(), Context(verbosity=0)).branches
    assert br.parent.tolist() == [-1, 0]
    d = np.array([np.sin(np.radians(45.0)), np.cos(np.radians(45.0)), 0.0])
    side = np.cross(d, [0.0, 0.0, 1.0])
    quads = []
    for p0, way in [(np.array([0.0, 1.0, 0.0]) + t * d, d) for t in (0.02, 0.04, 0.06)] + \
            [(np.array([-0.08, 1.05, 0.0]), np.array([-1.0, 0.0, 0.0]))]:
        quads.append([p0 - 0.02 * side, p0 + 0.02 * side, p0 + 0.3 * way + 0.02 * side,
                      p0 + 0.3 * way - 0.02 * side])
    pos = np.concatenate(quads)
    faces = np.concatenate([np.array([[0, 1, 2], [0, 2, 3]]) + 4 * i for i in range(len(quads))])
    uv = np.tile([[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]], (len(quads), 1))
    _, _, branch, s, _, _ = bind_leaves(pos, faces, br, weld_tol=1e-6, rng=np.random.default_rng(0),
                                        leaf_uv=uv, trunk=tree.trunk)
    assert branch.tolist() == [1, 1, 1, 0]
    assert (s[:3] >= 0).all() and (s[:3] < 0.5 * br.length[1]).all()


def test_a_twig_at_its_limbs_base_hangs_from_the_limb_not_the_trunk():
    """Generators start a side branch on its parent's axis; one near the base of a limb
    starts inside the trunk's tube, so the level sets cut it from the trunk together with the
    limb and it hung from its grandparent (ez-tree Ash Medium seed 1: 4 of 160 branches, all
    such).  It leaves at the limb's foot, shorter than the limb, at an acute angle to it and
    across the trunk (``welded_siblings.side_of_sibling``)."""
    import synthetic_weld as sw
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.pipeline import Context

    y = np.linspace(0.0, 3.0, 31)
    trunk = sw.tube(np.stack([np.zeros_like(y), y, np.zeros_like(y)], 1),
                    np.linspace(0.2, 0.08, 31))
    s = np.linspace(0.0, 1.0, 13)[:, None]
    o = np.array([0.0, 1.0, 0.0])
    d_limb = np.array([np.cos(np.radians(40)), np.sin(np.radians(40)), 0.0])
    limb = sw.tube(o + 2.0 * s * d_limb, np.linspace(0.15, 0.04, 13))
    d_twig = np.array([0.7, -0.25, 0.67]) / np.linalg.norm([0.7, -0.25, 0.67])
    twig = sw.tube(o + 0.05 * d_limb + 0.8 * s * d_twig, np.linspace(0.11, 0.03, 13))
    tree, truth = sw.tree_of(*sw.welded_tubes([trunk, limb, twig]), parent=[-1, 0, 1],
                             attach=[np.nan, 10.0, 0.3])
    br = hierarchy(tree, HierarchyOptions(), Context(verbosity=0)).branches
    assert br.n_branches == 3
    assert mw.weld_hierarchy_scores(tree.replace(branches=br), truth)["parent_frac"] == 1.0
