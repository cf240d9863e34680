"""A welded multi-stem base (hierarchy/welded_base.py: ``geodesic_from_base``, ``base_to_stems``,
``stems_on_base``).

ez-tree's Bush 1 and Bush 2 grow their stems from a trunk stub 0.1 m tall and twice as wide
as any stem, each stem starting on the stub's axis, its base cap poking out below the stub.
Welded, the geodesic distance taken from the lowest vertex alone (a stem's cap) climbed that
stem, which carried the base on; the stub had no piece and the other stems hung from it.
"""

import numpy as np
import pytest

pytest.importorskip("manifold3d")

from vegbake import metrics_weld as mw  # noqa: E402
from vegbake.hierarchy import welded_base  # noqa: E402


def _joined(tubes, parent):
    """Each tube welded to its parent and children only, as tests/welded_corpus.py joins
    ez-tree's (siblings pass through each other): ``welded_tubes``'s output."""
    import synthetic_weld as sw
    import welded_corpus

    mans, off = welded_corpus._manifolds(tubes)
    rel = [{p} if p >= 0 else set() for p in parent]
    for k, p in enumerate(parent):
        if p >= 0:
            rel[p].add(k)
    pos, faces, owner = welded_corpus.join_relatives(
        mans, off, rel, np.repeat(np.arange(len(tubes)), np.diff(off)))
    return (pos, faces, owner) + sw.ring_ids(pos, tubes)


def multi_stem_base(n=10, tilt=25.0):
    """Bush 2's base: a square stub (radius 0.58, 0.1 m tall) and ``n`` square stems (radius
    0.25, 19.6 m, 4 sections) leaving its axis at 0.07 m ``tilt`` degrees off the vertical,
    their base caps poking out below the stub; each welded to the stub only."""
    import synthetic_weld as sw

    y = np.linspace(0.0, 0.1, 3)
    tubes = [sw.tube(np.stack([np.zeros_like(y), y, np.zeros_like(y)], 1), np.full(3, 0.58), 4)]
    s = np.linspace(0.0, 19.6, 5)
    t = np.radians(tilt)
    for k in range(n):
        a = 2 * np.pi * k / n + 0.3
        d = np.array([np.sin(t) * np.cos(a), np.cos(t), np.sin(t) * np.sin(a)])
        tubes.append(sw.tube(np.array([0.0, 0.07, 0.0]) + s[:, None] * d,
                             np.linspace(0.25, 0.125, 5), 4))
    parent = [-1] + [0] * n
    return sw.tree_of(*_joined(tubes, parent), parent=parent, attach=[np.nan] + [1.4] * n,
                      name="welded multi-stem base")


@pytest.mark.parametrize("n", [8, 9, 10, 11])
def test_every_stem_of_a_welded_multi_stem_base_hangs_from_the_stub(n):
    """The stub is the one stem and every stem hangs from it (before: a stem was the root,
    the stub part of it, parents 0.0 on all four; at 30 degrees these 4 are still wrong:
    0.778 / 0.900 / 0.273 / 0.250)."""
    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.pipeline import Context

    tree, truth = multi_stem_base(n)
    assert tree.trunk.positions[:, 1].min() < -0.01          # the stems' caps poke out below
    built = hierarchy(tree, HierarchyOptions(), Context(verbosity=0))
    h = mw.weld_hierarchy_scores(built, truth)
    assert h["parent_frac"] == 1.0, (h["wrong_parent"], built.branches.parent)


def test_the_base_is_the_widest_part_near_the_lowest_vertex():
    """The sources: the vertices near the lowest one, but not a tip hanging as low far off."""
    from scipy import sparse

    # a ring of 6 at the foot (the base), a 2-vertex tip hanging 0.01 lower 5 m away, a top
    x = np.array([[np.cos(a), 0.0, np.sin(a)] for a in np.linspace(0, 5, 6)]
                 + [[5.0, -0.01, 0.0], [5.1, -0.01, 0.0], [0.0, 10.0, 0.0]])
    e = np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 5], [5, 0], [6, 7], [0, 8], [6, 8]])
    g = sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(9, 9)).tocsr()
    src, _ = welded_base.base_vertices(x, np.zeros(9, np.int64), 1, g + g.T)
    assert src.tolist() == [True] * 6 + [False] * 3


def test_a_welded_multi_stem_base_is_the_stems_parent(eztree_corpus, tmp_path):
    """bush_2_s1 welded: the trunk's stub is the one stem, and the stems hang from it (before:
    a stem was the root and carried the stub on, and 6 of the 10 stems hung from stems;
    parents 0.773; 0.955 since)."""
    import welded_corpus

    e = next(x for x in eztree_corpus if x.name == "bush_2_s1")
    tree, truth, _ = welded_corpus.welded_hierarchy([e], e.name, tmp_path)
    br = tree.branches
    lp, _, _ = mw.piece_logical(tree, truth)
    stems = np.nonzero(br.parent < 0)[0]
    assert len(stems) == 1 and lp[stems[0]] == 0, (stems, lp[stems])
    on_stub = {int(lp[p]) for p in np.nonzero(br.parent == stems[0])[0]}
    assert len(on_stub & set(range(2, 12))) >= 8, on_stub      # ez-tree's stems: 2-11
    assert mw.weld_hierarchy_scores(tree, truth)["parent_frac"] >= 0.9
