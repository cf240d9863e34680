"""Welded trunks: where a cut moves down to the child's tube (hierarchy/welded_pieces.py,
``refine_cuts``), on the welded ez-tree corpus (tests/welded_corpus.py) and in isolation."""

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
