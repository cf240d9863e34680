"""Welded trunks: the blended wind data evened out over the mesh (wind/weld_smooth.py), on
the welded ez-tree corpus (tests/welded_corpus.py) and in isolation."""

import numpy as np
import pytest

pytest.importorskip("manifold3d")

from vegbake import metrics_weld as mw  # noqa: E402
from vegbake.wind.stage import quantize_weights  # noqa: E402
from vegbake.wind.weld_smooth import merge_micro, smooth_bands  # noqa: E402


def _welded_built(corpus, name, outdir):
    import welded_corpus

    e = next(x for x in corpus if x.name == name)
    return welded_corpus.build(welded_corpus.weld(e.obj, e.truth, outdir))


def test_a_slanted_blend_band_does_not_step_across_an_edge(eztree_corpus, tmp_path):
    """aspen_small_s1 welded: the blend eases a limb's weights from its parent's in by the
    geodesic distance from its cut; around a slanted cut a ring's vertices lie at different
    distances, so a level's weight stepped around the ring and its worst trunk edge changed
    by 5.4 % at strength 3.  Evened out over the mesh (the data's Dirichlet energy, each
    edge's term its relative change squared, anchored near the cut): 2.6 %, the junctions
    within 0.1 %."""
    tree, truth, ctx = _welded_built(eztree_corpus, "aspen_small_s1", tmp_path)
    assert ctx.counts["weld_smoothed_vertices"] > 0
    assert mw.edge_stretch(tree).max() <= 0.04
    assert mw.weld_junction_gaps(tree, truth).max() <= 1e-3
    assert mw.weld_stretch(tree, truth).max() <= 0.01


def test_the_ends_of_a_micro_edge_round_to_one_weight(eztree_corpus, tmp_path):
    """ash_small_s1 welded: the union leaves edges of a few micrometres whose two ends have
    weights a 16-bit step apart once written: the worst trunk edge changed by 5.2 %.  Ends
    of edges under 0.1 % of the height that agree within two steps share their data: 3.2 %
    (2.5 % with the bands evened out too)."""
    tree, truth, ctx = _welded_built(eztree_corpus, "ash_small_s1", tmp_path)
    assert ctx.counts["weld_micro_merged"] > 0
    assert mw.edge_stretch(tree).max() <= 0.045
    assert mw.weld_junction_gaps(tree, truth).max() <= 1e-3


def test_micro_edge_clusters_share_weights_and_centres():
    """Three vertices 1 um apart (two edges) whose weights straddle a 16-bit code share one
    weight (so they round alike) and one centre per level; a fourth 1 m away, and a micro
    edge whose rows differ, keep theirs."""
    pos = np.array([[0, 0, 0], [1e-6, 0, 0], [2e-6, 0, 0], [1, 0, 0], [0, 1e-6, 0]], float)
    edges = np.array([[0, 1], [1, 2], [2, 3], [0, 4]])
    step = 1 / 65535
    w = np.zeros((5, 4))
    w[:, 1] = [32768.4 * step, 32768.6 * step, 32768.7 * step, 0.7, 0.5]
    rows = np.array([[0, 1, -1, -1]] * 4 + [[0, 2, -1, -1]])
    curve = np.zeros((5, 4, 3))
    curve[:, 0] = pos + [0, 0, 0.1]                   # centre (0, 0, -0.1) for all
    curve[:3, 1] = pos[:3] - [[0, 0, 0], [0, 0, 3e-6], [0, 0, 0]]
    assert len(np.unique(quantize_weights(w[:3])[:, 1])) == 2
    out_w, out_c, merged = merge_micro(pos, edges, w, rows, curve, 1e-3, 2 * step)
    assert merged == 3
    assert len(np.unique(quantize_weights(out_w[:3])[:, 1])) == 1
    np.testing.assert_allclose(out_w[3:], w[3:])
    np.testing.assert_allclose(pos[:3] - out_c[:3, 1], [[0, 0, 1e-6]] * 3, atol=1e-15)
    np.testing.assert_allclose(out_c[:, 0], curve[:, 0], atol=1e-15)
    np.testing.assert_allclose(out_c[3:], curve[3:])


def test_smoothing_spreads_a_step_over_the_free_vertices():
    """A path 0-1-2-3-4 of unit edges: the ends fixed at weights 0 and 1, the middle stepped
    (0, 0, 1): the minimiser is the straight ramp; a vertex on another branch's row at that
    level pulls its free neighbour's weight to 0; a vertex with no row keeps weight 0."""
    pos = np.array([[i, 0.0, 0.0] for i in range(5)] + [[1.0, 1.0, 0.0]])
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [1, 5]])
    w = np.zeros((6, 4))
    w[:, 1] = [0, 0, 0, 1, 1, 0.3]
    rows = np.array([[0, 1, -1, -1]] * 5 + [[0, 2, -1, -1]])
    free = np.array([False, True, True, True, False, False])
    curve = np.zeros((6, 4, 3))
    out, _ = smooth_bands(pos, edges, free, w, rows, curve)
    # vertex 1: neighbours 0 (0), 2, and 5 (other row: pulled to 0): 3 w1 = w2
    w1, w2, w3 = out[1:4, 1]
    np.testing.assert_allclose([3 * w1, 2 * w2, 2 * w3], [w2, w1 + w3, w2 + 1], atol=1e-6)
    assert 0 < w1 < w2 < w3 < 1
    assert np.all(out[:, 2:] == 0)


def test_a_micro_edge_ties_a_band_vertex_to_the_cut_vertex_beside_it():
    """A child's cut vertex (fixed, weight 0.3) 1 um from a free band vertex whose blend puts
    it at 0.2, 1 m from a fixed vertex at 0.2, anchored at 0.47 of its edge weights: counted
    in the anchor, the micro edge's own 1 / l^2 held the band vertex at 0.268 (a 0.032 step
    over 1 um); left out (``anchor_len``), the micro edge ties the two ends, and the 1 m
    edge takes the step."""
    pos = np.array([[0.0, 0.0, 0.0], [1e-6, 0.0, 0.0], [1.0, 0.0, 0.0]])
    edges = np.array([[0, 1], [1, 2]])
    w = np.zeros((3, 4))
    w[:, 1] = [0.3, 0.2, 0.2]
    rows = np.array([[0, 1, -1, -1]] * 3)
    free = np.array([False, True, False])
    curve = np.zeros((3, 4, 3))
    anchor = np.array([0.47])
    before, _ = smooth_bands(pos, edges, free, w, rows, curve, anchor=anchor)
    after, _ = smooth_bands(pos, edges, free, w, rows, curve, anchor=anchor, anchor_len=1e-3)
    assert abs(before[1, 1] - 0.268) < 1e-3
    assert abs(after[1, 1] - 0.3) < 1e-6
    # an edge as long as anchor_len or longer counts as before
    same, _ = smooth_bands(pos, edges, free, w, rows, curve, anchor=anchor, anchor_len=1e-6)
    np.testing.assert_allclose(same, before)


def test_a_parents_band_vertex_beside_a_cut_moves_with_it(eztree_corpus, tmp_path):
    """oak_medium_s35729 welded: a 0.7 mm edge (1e-5 of the height) joins a twig's cut vertex
    to its parent's vertex inside the parent's own band; the micro edge raised that vertex's
    anchor, so the two ends kept level-2 weights 0.05 apart and the edge changed by 1189 % at
    strength 3.  With a micro edge to a fixed vertex out of the anchor: 15.4 %."""
    tree, truth, ctx = _welded_built(eztree_corpus, "oak_medium_s35729", tmp_path)
    assert mw.edge_stretch(tree).max() <= 0.2
    assert mw.weld_junction_gaps(tree, truth).max() <= 3e-3
