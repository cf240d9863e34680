"""Welded trunks (one connected surface): segmentation into branches and the weld blend.

A synthetic Y welded by manifold3d (tests/synthetic_weld.py) has a known answer; a subset
of the ez-tree corpus welded by a boolean union of its tubes (tests/welded_corpus.py) is a
generator we did not write.  bench/bench_welded.py runs the whole corpus.
"""

import dataclasses

import numpy as np
import pytest

pytest.importorskip("manifold3d")

from vegbake import metrics_weld as mw  # noqa: E402
from vegbake.hierarchy import welded  # noqa: E402
from vegbake.hierarchy.stage import HierarchyOptions, hierarchy  # noqa: E402
from vegbake.pipeline import Context  # noqa: E402
from vegbake.wind.stage import WindOptions, wind  # noqa: E402


def _build(tree):
    ctx = Context(verbosity=0)
    return wind(hierarchy(tree, HierarchyOptions(), ctx), WindOptions(noise_size=32), ctx), ctx


@pytest.fixture(scope="module")
def y_built():
    import synthetic_weld

    tree, truth = synthetic_weld.y_tree()
    built, ctx = _build(tree)
    return tree, built, truth, ctx


def test_welded_y_is_one_component_with_exact_truth():
    import synthetic_weld
    from vegbake.hierarchy.segment import components, weld

    tree, truth = synthetic_weld.y_tree()
    pos = tree.trunk.positions
    wid = weld(pos, 1e-6 * float(np.linalg.norm(np.ptp(pos, axis=0))))
    assert components(wid, tree.trunk.faces)[0] == 1
    # every triangle lies on the tube the union says it came from
    c = pos[tree.trunk.faces].mean(axis=1)
    on_branch = truth.face_branch == 1
    d = np.array([np.sin(np.radians(45)), np.cos(np.radians(45)), 0.0])
    rel = c - np.array([0.0, 1.0, 0.0])
    along = rel @ d
    off_branch_axis = np.linalg.norm(rel - along[:, None] * d, axis=1)
    off_trunk_axis = np.linalg.norm(c[:, [0, 2]], axis=1)
    assert (off_branch_axis[on_branch] <= 0.051).all()
    assert (off_trunk_axis[~on_branch] <= 0.101).all()
    assert on_branch.any() and (~on_branch).any()


def test_welded_y_is_cut_into_trunk_and_branch(y_built):
    """The known answer: two pieces, the branch hangs from the trunk as a side branch, and
    almost all of each piece's area lies on its own tube."""
    _, tree, truth, ctx = y_built
    br = tree.branches
    assert ctx.counts["welded_splits"] == 1
    assert br.n_branches == 2
    assert br.parent.tolist() == [-1, 0] and br.level.tolist() == [0, 1]
    assert not br.continuation.any()
    h = mw.weld_hierarchy_scores(tree, truth)
    assert h["parent_frac"] == 1.0 and h["missing"] == 0
    assert h["min_purity"] >= 0.95, h          # measured 0.972: the cut sits near the seam
    assert h["area_right"] >= 0.96, h
    # the branch's skeleton runs from where it leaves the trunk out along its axis
    d = np.array([np.sin(np.radians(45)), np.cos(np.radians(45)), 0.0])
    axis = br.tip[1] - br.base[1]
    assert np.dot(axis / np.linalg.norm(axis), d) >= 0.99
    assert 0.9 <= br.length[1] + br.attach_s[1] - 1.0 <= 1.3


def test_welded_y_moves_as_one_surface(y_built):
    """No tear: the junction stays on the true parent's surface and no edge stretches."""
    _, tree, truth, ctx = y_built
    assert ctx.counts["weld_blended_vertices"] > 0
    gap = mw.weld_junction_gaps(tree, truth, strength=3.0)
    assert gap[1] <= 1e-3, gap                         # measured 2.6e-4 of the height
    assert mw.weld_stretch(tree, truth).max() <= 0.01
    edge = mw.edge_stretch(tree, strength=3.0)
    assert edge.max() <= 0.05, np.sort(edge)[-5:]     # measured 1.15 %


def test_without_the_blend_the_weld_tears(y_built):
    """The blend is what keeps the junction together: switched off, the cut's edges stretch
    and the junction leaves the parent's surface (this test fails if the blend does nothing)."""
    _, tree, truth, _ = y_built
    raw = tree.replace(branches=dataclasses.replace(tree.branches, weld_dist=None), wind=None)
    raw = wind(raw, WindOptions(noise_size=32), Context(verbosity=0))
    blended_edge = mw.edge_stretch(tree).max()
    raw_edge = mw.edge_stretch(raw).max()
    # measured: 11.6 % without, 1.15 % with the blend
    assert raw_edge > 0.05 and raw_edge > 2 * blended_edge, (raw_edge, blended_edge)
    # ... most of all across the cut itself
    e = mw.trunk_edges(tree)
    vb = tree.branches.vertex_branch
    across = vb[e[:, 0]] != vb[e[:, 1]]
    assert across.any()
    raw_cut, cut = mw.edge_stretch(raw)[across].max(), mw.edge_stretch(tree)[across].max()
    assert raw_cut > 2 * cut, (raw_cut, cut)


def test_blend_is_continuous_across_the_cut(y_built):
    """On the cut a child vertex carries exactly the parent's weights at its place along the
    parent; past the band the data are evened out over (wind/weld_smooth.py: 2 blend widths)
    it carries its own."""
    from vegbake.wind.weld_blend import blend_length
    from vegbake.wind.weld_smooth import SMOOTH_BANDS

    _, tree, _, _ = y_built
    br = tree.branches
    w = tree.wind.weights.astype(np.float64)
    kid = br.vertex_branch == 1
    on_cut = kid & (br.weld_dist == 0)
    far = kid & (br.weld_dist > SMOOTH_BANDS * blend_length(br)[1] + 1e-9)
    assert on_cut.any() and far.any()
    assert np.abs(w[on_cut, 1]).max() < 1e-4       # the child's own sway starts at 0 on the cut
    # past the band: the child's own ramp, growing with its arc length
    s = br.vertex_s[far]
    o = np.argsort(s)
    assert np.all(np.diff(w[far, 1][o]) >= -1e-4)


def test_a_part_joined_by_slivers_only_keeps_its_branch():
    """A vertex whose descent path steps along an edge that only degenerate triangles hold
    (no level-set node there) is anchored further down its path, on its own branch, not at
    the component's base (the trunk): before, the Y's outer branch part (49 of its 61
    vertices) became a third piece swaying as the trunk (worst edge 4.9 %; on bush_3_s2 a
    twig tip took a limb's weights and a 1 mm edge changed length by 14 444 %)."""
    import synthetic_weld

    tree, outer = synthetic_weld.bridged_y_tree()
    built, ctx = _build(tree)
    br = built.branches
    assert ctx.counts["welded_splits"] == 1
    assert br.n_branches == 2 and br.parent.tolist() == [-1, 0]
    assert (br.vertex_branch[outer] == 1).all()
    # the branch's outer part sways as the branch: its arc length runs on past the bridge
    assert br.vertex_s[outer].min() >= 0.75 and br.vertex_s[outer].max() <= br.length[1] + 1e-6
    edge = mw.edge_stretch(built)
    assert edge.max() <= 0.02, np.sort(edge)[-5:]     # measured 1.17 % (4.9 % before)


def test_descent_anchors_walk_past_a_step_without_a_level_node():
    """On a path 0-1-2-3 (f = 0, 1.5, 2.5, 3.5, h = 1) whose step 2 -> 1 is not a level-set
    edge, vertex 2 and 3 are anchored at vertex 1's crossing (level 1), not at the base."""
    f = np.array([0.0, 1.5, 2.5, 3.5])
    pred = np.array([-9999, 0, 1, 2])
    edges = np.array([[0, 1], [2, 3]])
    kv, ptr, edge, crossed = welded.descent_anchors(f, 1.0, pred, edges)
    assert kv.tolist() == [0, 1, 2, 3]
    assert crossed.tolist() == [False, True, False, True]
    assert ptr.tolist() == [0, 1, 1, 3]
    assert edge[1] == 0 and edge[3] == 1


def test_a_tube_tree_is_never_split(eztree_corpus):
    """Separate tubes (every ez-tree tree) never reach the welded segmentation."""
    import corpus

    e = next(x for x in eztree_corpus if x.name.startswith("aspen_small"))
    tree, _, ctx = corpus.build(e)
    assert "welded_splits" not in ctx.counts
    assert tree.branches.weld_dist is None
    assert "weld_blended_vertices" not in ctx.counts


def test_capped_single_branch_is_not_split():
    """A single capped tube (not a ring tube: closed ends) has no junction: one piece."""
    import synthetic_weld

    v, t, r = synthetic_weld.tube(np.stack([np.zeros(15), np.linspace(0, 1.5, 15),
                                            np.zeros(15)], 1), np.linspace(0.08, 0.03, 15))
    pos, faces, ft, rings, alive = synthetic_weld.welded_tubes([(v, t, r)])
    tree, _ = synthetic_weld.tree_of(pos, faces, ft, rings, alive, parent=[-1], attach=[np.nan])
    built, ctx = _build(tree)
    assert built.branches.n_branches == 1
    assert "welded_splits" not in ctx.counts


#: Welded corpus trees in the tests (the whole corpus: bench/bench_welded.py).
WELDED_SUBSET = ("aspen_small", "ash_small")


@pytest.fixture(scope="module")
def welded_built(eztree_corpus, tmp_path_factory):
    import welded_corpus

    out = {}
    d = tmp_path_factory.mktemp("welded")
    for prefix in WELDED_SUBSET:
        e = next(x for x in eztree_corpus if x.name.startswith(prefix))
        w = welded_corpus.weld(e.obj, e.truth, d)
        out[e.name] = (w, *welded_corpus.build(w))
    return out


def test_joined_corpus_welds_only_true_junctions(welded_built, tmp_path):
    """The joined corpus (the targets' corpus) welds a tube to its parent and children only:
    no trunk edge joins two unrelated branches; the union of all tubes glues ash_small's
    crossing twigs (measured: 4 logical branches on ash_small_s26867)."""
    import welded_corpus

    for name, (w, tree, truth, _) in welded_built.items():
        assert not mw.crossing_edges(tree, truth).any(), name
    name, (w, _, _, _) = next((k, v) for k, v in welded_built.items() if k.startswith("ash"))
    u = welded_corpus.weld(w.source_obj, w.source_truth, tmp_path, mode="union")
    tree, truth, _ = welded_corpus.build(u)
    assert mw.crossing_branches(tree, truth).sum() >= 2, name


def test_welded_corpus_is_one_surface_with_its_truth(welded_built):
    from vegbake.hierarchy.segment import components, weld

    for name, (_, tree, truth, _) in welded_built.items():
        pos = tree.trunk.positions
        wid = weld(pos, 1e-6 * float(np.linalg.norm(np.ptp(pos, axis=0))))
        assert components(wid, tree.trunk.faces)[0] == 1, name
        assert len(truth.face_branch) == tree.trunk.n_faces
        # each tube keeps triangles and its tip ring survives the union
        assert (np.bincount(truth.face_branch, minlength=truth.n_segments) > 0).all(), name
        # ... and the tip rings survive the union (but where a tip ends inside another tube)
        tips = np.array([a[-1].all() for a in truth.rings_alive])
        assert tips.mean() >= 0.9, (name, tips.mean())


#: The welded subset meets issue 20's parent target (0.995); its leaves are at 0.985-1.0 (the
#: target is 0.99; the whole corpus is below both: bench/bench_welded.py, docs/accuracy.md).
WELD_PARENT_MIN, WELD_LEAF_MIN = 0.995, 0.98


def test_welded_corpus_hierarchy(welded_built):
    """Parents and leaves of the welded subset against the generator's truth (measured:
    aspen_small_s36330 parents 1.0, leaves 1.0; ash_small_s26867 parents 1.0, leaves 0.985),
    junctions within 0.1 % of the height of the true parent's surface (0.007 and 0.011 %)."""
    failed = []
    for name, (_, tree, truth, ctx) in welded_built.items():
        assert ctx.counts.get("welded_splits") == 1, name
        h = mw.weld_hierarchy_scores(tree, truth)
        lf = mw.weld_leaf_scores(tree, truth)
        gap = mw.weld_junction_gaps(tree, truth)
        if h["parent_frac"] < WELD_PARENT_MIN or lf["leaf_frac"] < WELD_LEAF_MIN \
                or gap.max() > 1e-3:
            failed.append((name, h["parent_frac"], lf["leaf_frac"], float(gap.max()),
                           h["wrong_parent"][:5]))
    assert not failed, failed


def test_a_fork_gives_both_arms_to_the_stem():
    """A dichotomous fork (two equal arms from the stem's top, +-30 degrees): neither arm
    carries the stem on; both are side branches of it."""
    import synthetic_weld as sw

    y = np.linspace(0.0, 1.0, 11)
    stem = sw.tube(np.stack([np.zeros_like(y), y, np.zeros_like(y)], 1), np.full(11, 0.08))
    arms = []
    for sign in (1.0, -1.0):
        d = np.array([sign * np.sin(np.radians(30)), np.cos(np.radians(30)), 0.0])
        s = np.linspace(0.0, 1.0, 11)
        arms.append(sw.tube(np.array([0.0, 0.95, 0.0]) + s[:, None] * d,
                            np.linspace(0.07, 0.03, 11)))
    out = sw.welded_tubes([stem] + arms)
    tree, truth = sw.tree_of(*out, parent=[-1, 0, 0], attach=[np.nan, 9.5, 9.5])
    built, ctx = _build(tree)
    br = built.branches
    assert br.n_branches == 3, br.parent
    assert br.parent.tolist() == [-1, 0, 0] and br.level.tolist() == [0, 1, 1]
    h = mw.weld_hierarchy_scores(built, truth)
    assert h["parent_frac"] == 1.0, h


def test_crossing_branches_are_found():
    """Two unrelated tubes that cross (welded where they meet): the crossing metric flags the
    edges there and both branches; a Y has none."""
    import synthetic_weld as sw

    y = np.linspace(0.0, 2.0, 21)
    a = sw.tube(np.stack([np.zeros_like(y), y, np.zeros_like(y)], 1), np.full(21, 0.1))
    b1 = sw.tube(np.array([0.0, 0.8, 0.0]) + np.linspace(0, 1, 11)[:, None] * [0.7, 0.7, 0.0],
                 np.full(11, 0.05))
    # an unrelated twig of the branch crossing the trunk higher up
    b2 = sw.tube(np.array([0.5, 1.3, 0.0]) + np.linspace(0, 1, 11)[:, None] * [-0.9, 0.3, 0.0],
                 np.full(11, 0.03))
    out = sw.welded_tubes([a, b1, b2])
    tree, truth = sw.tree_of(*out, parent=[-1, 0, 1], attach=[np.nan, 8.0, 7.0])
    built, _ = _build(tree)
    cross = mw.crossing_branches(built, truth)
    assert cross[2] and not cross[1]
    edges = mw.crossing_edges(built, truth)
    assert edges.any() and edges.mean() < 0.1
    y_tree, y_truth = sw.y_tree()
    assert not mw.crossing_edges(_build(y_tree)[0], y_truth).any()


def test_a_welded_surface_with_a_hole_is_still_split():
    """A welded surface with one small hole (bush_3_s1's union has a 5-edge hole where
    degenerate triangles were dropped) has one boundary loop, as a generator's open tube
    does; its hop rings past the junction fall apart into one loop per arm, so it is not a
    tube and is cut (before: treated as one ring tube, bush_3_s1 came out as 11 pieces)."""
    import synthetic_weld as sw

    tree, truth = sw.y_tree()
    faces = tree.trunk.faces
    # drop one trunk triangle half way up the stem, away from the junction
    c = tree.trunk.positions[faces].mean(axis=1)
    k = int(np.argmin(np.abs(c[:, 1] - 0.4) + 10.0 * (truth.face_branch != 0)))
    keep = np.arange(len(faces)) != k
    holed = tree.replace(trunk=dataclasses.replace(tree.trunk, faces=faces[keep]))
    holed_truth = dataclasses.replace(truth, face_branch=truth.face_branch[keep])
    object.__setattr__(holed_truth, "rings_alive", truth.rings_alive)
    built, ctx = _build(holed)
    assert ctx.counts.get("welded_splits") == 1
    assert built.branches.n_branches == 2
    assert built.branches.parent.tolist() == [-1, 0]
    assert mw.weld_hierarchy_scores(built, holed_truth)["parent_frac"] == 1.0


def test_a_lone_lowest_vertex_does_not_become_the_stem(eztree_corpus, tmp_path):
    """bush_1_s45590 welded: the lowest vertex of the union is a lone corner from which the
    first level set leaves in two loops.  It was a stem of one vertex and no length, every
    level's amplitude came out 0 and the tree stood still (junction, stretch and edge
    change all 0); no piece has a zero length now.  Since the multi-stem base
    (hierarchy/welded_base.py) the stem is the trunk's stub (0.1 m tall), whose level the
    stretch limit holds nearly still (x0.002); its stems, level 1, sway in full."""
    import welded_corpus

    e = next(x for x in eztree_corpus if x.name == "bush_1_s45590")
    w = welded_corpus.weld(e.obj, e.truth, tmp_path)
    tree, truth, ctx = welded_corpus.build(w)
    br = tree.branches
    assert (br.length > 0).all(), np.nonzero(br.length <= 0)[0]
    stems = np.nonzero(br.parent < 0)[0]
    # a body, not a lone corner: the trunk's stub (before the multi-stem base a stem of 97
    # vertices that carried the stub on)
    lp, _, _ = mw.piece_logical(tree, truth)
    assert len(stems) == 1 and lp[stems[0]] == 0 and (br.vertex_branch == stems[0]).sum() > 10
    assert min(ctx.counts["amplitude_scale"][1:]) > 0.5, ctx.counts["amplitude_scale"]
    assert mw.edge_stretch(tree).max() > 0
    assert mw.weld_hierarchy_scores(tree, truth)["parent_frac"] >= 0.93    # measured 0.958


def test_coarse_welded_twigs_keep_their_sway(eztree_corpus, tmp_path):
    """oak_small_s1 welded: its twigs (3-sided, one section) keep only their tip ring as own
    vertices, so their surface lines were a millimetre long; the amplitude limit read their
    stretch as a tear and held levels 1-3 at x0.0002, x0.0002 and 0 (the tree stood still
    above its trunk).  The skeleton line stands for such a line: every level sways (measured
    x1, x1, x1, x0.62)."""
    import welded_corpus

    e = next(x for x in eztree_corpus if x.name == "oak_small_s1")
    w = welded_corpus.weld(e.obj, e.truth, tmp_path)
    _, _, ctx = welded_corpus.build(w)
    assert min(ctx.counts["amplitude_scale"]) >= 0.3, ctx.counts["amplitude_scale"]


@pytest.mark.parametrize("kw", [{}, {"bend": 25.0}, {"bend": 45.0, "side": 5.0}])
def test_a_bent_leader_carries_on_past_a_straight_side_branch(kw):
    """A leader that bends at a junction while a thinner, shorter side branch carries straight
    on: direction alone handed the trunk on to the side branch (parents 0.5: the leader's
    piece counted as the side branch's, purity 0.67-0.74); reach and diameter both name the
    leader and outvote it (hierarchy/welded.py)."""
    import synthetic_weld as sw

    tree, truth = sw.bent_leader_tree(**kw)
    built = hierarchy(tree, HierarchyOptions(), Context(verbosity=0))
    lp, purity, _ = mw.piece_logical(built, truth)
    assert built.branches.parent.tolist() == [-1, 0]
    assert lp.tolist() == [0, 1] and purity.min() > 0.9, (lp, purity)
    assert mw.weld_hierarchy_scores(built, truth)["parent_frac"] == 1.0


def test_reach_alone_does_not_outvote_direction():
    """A straight trunk that ends 0.5 m past a junction and a side branch reaching 2 m: reach
    names the side branch, diameter and direction the trunk; the trunk carries on."""
    import synthetic_weld as sw

    tree, truth = sw.y_tree(angle=30.0, at=1.5, length=2.0)
    built = hierarchy(tree, HierarchyOptions(), Context(verbosity=0))
    lp, _, _ = mw.piece_logical(built, truth)
    assert built.branches.parent.tolist() == [-1, 0] and lp.tolist() == [0, 1]


@pytest.mark.parametrize("kw", [{}, {"r_twig": 0.12, "r_below": 0.065}])
def test_a_tapered_limb_end_carries_on_past_a_thicker_twig(kw):
    """A limb whose end tapers past a cone twig thicker than it (ez-tree's oaks): the limb's
    end is under MAIN_RATIO of the twig's arm, so the twig alone was a candidate and carried
    the limb on (the limb's end a child of it: parents 0.5, both pieces the limb's); the
    limb's end is the most aligned arm, reaches further and is as thick as the limb below:
    direction and reach outvote thickness (hierarchy/welded.py)."""
    import synthetic_weld as sw

    tree, truth = sw.cone_twig_tree(**kw)
    built = hierarchy(tree, HierarchyOptions(), Context(verbosity=0))
    lp, _, _ = mw.piece_logical(built, truth)
    assert built.branches.parent.tolist() == [-1, 0] and lp.tolist() == [0, 1], lp
    assert mw.weld_hierarchy_scores(built, truth)["parent_frac"] == 1.0


def test_a_thin_straight_child_does_not_outvote_a_thick_short_leader():
    """A leader that bends and ends 0.5 m past a junction, and a side branch 0.4 as thick
    going straight on for 2 m (trellis, Bush 3): direction and reach name the side branch,
    but it is far thinner than the leader below the junction: the leader carries on."""
    import synthetic_weld as sw

    tree, truth = sw.bent_leader_tree(bend=35.0, side=5.0, r_side=0.04, leader=0.5, length=2.0)
    built = hierarchy(tree, HierarchyOptions(), Context(verbosity=0))
    lp, _, _ = mw.piece_logical(built, truth)
    assert built.branches.parent.tolist() == [-1, 0] and lp.tolist() == [0, 1], lp


def test_welded_oak_leaders_are_handed_on(eztree_corpus, tmp_path):
    """oak_small_s30895 welded: its leaders thin and curl past side branches as thick and
    straighter than they are (8 of its 20 wrong branches were such arms fused into their
    parent, parents 0.667); with reach and diameter voting, 0.867."""
    import welded_corpus

    tree, truth, _ = welded_corpus.welded_hierarchy(eztree_corpus, "oak_small_s30895", tmp_path)
    assert mw.weld_hierarchy_scores(tree, truth)["parent_frac"] >= 0.85


def test_welded_twig_leaves_bind_to_the_twig_surface(eztree_corpus, tmp_path):
    """oak_small_s1 welded: petioles on a coarse twig's axis near its base lie in no capsule
    (the piece's level-set skeleton runs a few radii off the axis there) and went to the thick
    parent's surface: leaves 0.621.  They bind to the piece of the nearest trunk triangle now
    (the child's on a cut triangle, wind/leaves.py)."""
    import welded_corpus

    e = next(x for x in eztree_corpus if x.name == "oak_small_s1")
    w = welded_corpus.weld(e.obj, e.truth, tmp_path)
    tree, truth, _ = welded_corpus.build(w)
    assert mw.weld_leaf_scores(tree, truth)["leaf_frac"] >= 0.85


def test_blend_spans_half_the_way_from_the_parents_axis_to_the_cut():
    """A thin twig whose cut lies 1 m along its skeleton (it starts on a thick parent's axis)
    blends over 0.5 m, not 4 of its radii (0.04 m); a thick one keeps 4 radii; at most half
    the piece's length; a piece without a cut keeps 4 radii."""
    radius = np.array([0.01, 0.2, 0.01, 0.01])
    length = np.array([5.0, 5.0, 0.6, 5.0])
    vb = np.array([0, 0, 1, 1, 2, 2, 3])
    s = np.array([1.0, 1.4, 1.0, 1.2, 1.0, 1.1, 2.0])
    d = np.array([0.0, 0.4, 0.0, 0.2, 0.0, 0.1, np.inf])
    out = welded.blend_lengths(radius, length, vb, s, d)
    np.testing.assert_allclose(out, [0.5, 0.8, 0.3, 0.04])


def test_welded_twigs_on_thick_limbs_do_not_tear_their_edges(eztree_corpus, tmp_path):
    """oak_small_s1 welded: its 3-sided twigs start on thick limbs' axes, so their cuts lie a
    limb radius along their skeletons, where their own sway has begun; blended over 4 twig
    radii the weight rose within millimetres and the worst trunk edge changed by 19 037 %.
    With the blend at least half the way to the cut: 20.9 %."""
    import welded_corpus

    e = next(x for x in eztree_corpus if x.name == "oak_small_s1")
    w = welded_corpus.weld(e.obj, e.truth, tmp_path)
    tree, truth, _ = welded_corpus.build(w)
    assert mw.edge_stretch(tree).max() < 0.5
    assert mw.weld_junction_gaps(tree, truth).max() < 1e-3


def _with_parts(tree, parts):
    """``tree`` with closed tubes ``parts`` appended to its trunk as separate shells."""
    from vegbake.io.mesh import _area_weighted_normals
    from vegbake.tree import Mesh

    pos, faces = tree.trunk.positions, tree.trunk.faces
    ids = []
    for v, t, _ in parts:
        ids.append(np.arange(len(pos), len(pos) + len(v)))
        faces = np.concatenate([faces, t + len(pos)])
        pos = np.concatenate([pos, v])
    trunk = Mesh(positions=pos, normals=_area_weighted_normals(pos, faces),
                 uvs=np.zeros((len(pos), 2)), faces=faces, name="trunk")
    return dataclasses.replace(tree, trunk=trunk), ids


def test_an_island_inside_a_branch_joins_it_and_a_separate_twig_does_not():
    """A welded Y with two separate shells beside it: a crumb poking out of the branch's
    surface (a child's base cap left outside a thin parent by a union, 5-7 triangles on the
    welded ez-tree trees) and a thin twig whose base sits inside the branch.  The crumb has
    no ring of its own: it joins the branch (it was hung as a branch of its own, a second
    first piece of whatever it touched: 149 such wrong branches on the 48 welded trees).
    The twig runs out of the branch's capsule: it stays a branch, hung from the branch."""
    import synthetic_weld as sw

    tree, truth = sw.y_tree(angle=45.0, at=1.0, length=1.2)
    d = np.array([np.sin(np.radians(45)), np.cos(np.radians(45)), 0.0])
    side = np.cross(d, [0.0, 0.0, 1.0])
    base = np.array([0.0, 1.0, 0.0])
    c = base + 0.4 * d + 0.8 * 0.05 * 0.8 * side       # branch radius 0.04 there
    crumb = sw.tube(c + np.linspace(-0.006, 0.006, 3)[:, None] * d, np.full(3, 0.008), sides=6)
    twig = sw.tube(base + 0.7 * d + np.linspace(0.0, 0.35, 8)[:, None] * np.array([0, 0, 1.0]),
                   np.linspace(0.012, 0.005, 8), sides=6)
    tree2, (crumb_v, twig_v) = _with_parts(tree, [crumb, twig])
    ctx = Context(verbosity=0)
    built = hierarchy(tree2, HierarchyOptions(), ctx)
    br = built.branches
    vb = br.vertex_branch
    n0 = len(tree.trunk.positions)
    main = np.bincount(vb[:n0][tree.trunk.faces[truth.face_branch == 1].ravel()]).argmax()
    assert br.n_branches == 3 and ctx.counts["islands_absorbed"] == 1
    assert (vb[crumb_v] == main).all()
    twig_b = np.bincount(vb[twig_v]).argmax()
    assert twig_b != main and (vb[twig_v] == twig_b).all() and br.parent[twig_b] == main


def test_welded_crumbs_join_the_branch_they_lie_in(eztree_corpus, tmp_path):
    """bush_2_s1 welded: 7 of its 13 wrong branches had a crumb of a few triangles (a base cap
    poking out of a thin parent) hung as a second first piece; parents 0.705.  Islands inside
    another piece's capsule join it: 0.750."""
    import welded_corpus

    tree, truth, ctx = welded_corpus.welded_hierarchy(eztree_corpus, "bush_2_s1", tmp_path)
    assert mw.weld_hierarchy_scores(tree, truth)["parent_frac"] >= 0.74
    assert ctx.counts["islands_absorbed"] >= 5


def test_a_child_inside_its_parents_band_takes_the_parents_blend(eztree_corpus, tmp_path):
    """aspen_large_s30631 welded: where a child leaves inside its parent's own blend band, its
    side of the cut took the parent's unblended weights while the parent's vertices beside it
    are blended towards the grandparent; its worst trunk edge changed by 16.9 % (every child-
    parent cut edge over 5 % on six trees had its parent vertex in such a band).  With the
    parent's blend correction carried over: 7.9 %."""
    import welded_corpus

    e = next(x for x in eztree_corpus if x.name == "aspen_large_s30631")
    w = welded_corpus.weld(e.obj, e.truth, tmp_path)
    tree, truth, _ = welded_corpus.build(w)
    assert mw.edge_stretch(tree).max() < 0.12
    assert mw.weld_junction_gaps(tree, truth).max() < 1e-3


def test_a_child_inside_its_parents_band_inherits_the_parents_blend(eztree_corpus, tmp_path):
    """oak_medium_s1 welded: a level-4 twig whose parent is blended where it leaves inherited
    the parent's unblended weights at its attachment; with the parent's correction only in
    the twig's own 3 cm band, the correction faded out within it and a trunk edge there
    changed by 515 %.  Every branch now inherits the correction at its base (its leaves too):
    28 %."""
    import welded_corpus

    e = next(x for x in eztree_corpus if x.name == "oak_medium_s1")
    w = welded_corpus.weld(e.obj, e.truth, tmp_path)
    tree, truth, _ = welded_corpus.build(w)
    assert mw.edge_stretch(tree).max() < 0.6
    assert mw.weld_stretch(tree, truth).max() < 0.01
