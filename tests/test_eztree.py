"""The ez-tree corpus (a generator we did not write) against its own ground truth.

The corpus is generated once per session (conftest ``eztree_corpus``: every preset ez-tree
1.1.0 ships, with 3 seeds each) and built once (``eztree_built``).
"""

import json

import numpy as np
import pytest

from vegbake import metrics


def test_corpus_covers_every_preset_with_three_seeds(eztree_corpus):
    presets = {}
    for e in eztree_corpus:
        presets.setdefault(e.preset, set()).add(e.seed)
    assert len(presets) >= 16  # ez-tree 1.1.0 ships 16 presets (Trellis included)
    assert all(len(s) >= 3 for s in presets.values()), presets
    kinds = set()
    for e in eztree_corpus:
        truth = json.loads(e.truth.read_text())
        assert truth["version"] == "1.1.0"
        kinds |= {b["kind"] for b in truth["branches"]}
    assert kinds == {"root", "child", "continuation"}


def test_generator_is_deterministic(eztree_corpus, tmp_path):
    from corpus import generate

    e = eztree_corpus[0]
    again = generate(tmp_path, presets=[e.preset], seeds=[e.seed])[0]
    assert again.obj.read_bytes() == e.obj.read_bytes()
    assert again.truth.read_bytes() == e.truth.read_bytes()


def test_truth_lines_up_with_the_loaded_meshes(eztree_built):
    for name, (_, tree, truth, _) in eztree_built.items():
        assert len(truth.face_branch) == tree.trunk.n_faces, name
        assert np.all(np.diff(truth.face_branch) >= 0), name
        assert all((r >= 0).all() for r in truth.rings), name
        assert (truth.leaf_face_branch >= 0).all(), name
        # the first ring of every child lies on its parent: ez-tree starts side branches on
        # the parent's axis (inside the tube) and continuations on the parent's last ring
        pos = tree.trunk.positions
        for c in np.nonzero(truth.parent >= 0)[0][:40]:
            p = truth.parent[c]
            centre = pos[truth.rings[c][0]].mean(axis=0)
            pr = truth.rings[p]
            a = truth.attach[c]
            i = int(min(np.floor(a), len(pr) - 1))
            j = min(i + 1, len(pr) - 1)
            f = a - i
            axis_pt = (1 - f) * pos[pr[i]].mean(axis=0) + f * pos[pr[j]].mean(axis=0)
            ring_r = np.linalg.norm(pos[pr[i]] - pos[pr[i]].mean(axis=0), axis=1).mean()
            assert np.linalg.norm(centre - axis_pt) <= 0.05 * max(ring_r, 1e-3) + 1e-4, (name, c)


def test_logical_branches_follow_continuation_chains():
    # 0 stem, 1 continues 0, 2 child of 1 (so of the stem's chain), 3 continues 2, 4 child of 3
    parent = np.array([-1, 0, 1, 2, 3])
    cont = np.array([False, True, False, True, False])
    logical, lparent, level = metrics.logical_branches(parent, cont)
    assert logical.tolist() == [0, 0, 2, 2, 4]
    assert lparent.tolist() == [-1, 0, 0, 2, 2]
    assert level.tolist() == [0, 0, 1, 1, 2]


def test_metrics_score_the_truth_itself_perfectly(eztree_built):
    """A hierarchy copied from the truth scores 100 %, one wrong parent costs one branch."""
    import dataclasses

    _, tree, truth, _ = eztree_built["aspen_medium_s18020"]
    br = tree.branches
    found_seg, found_first, impure = metrics.match_branches(tree, truth)
    assert not impure.any()
    logical, lparent, tlevel = metrics.logical_branches(truth.parent, truth.continuation)
    # vegbake branch of each logical branch's chain head
    head_of = {int(logical[s]): b for b, s in enumerate(found_first)
               if not truth.continuation[s] or truth.parent[s] < 0}
    par = np.array([head_of[int(lparent[s])] if lparent[s] >= 0 else -1 for s in found_first])
    fixed = dataclasses.replace(br, parent=par, level=tlevel[found_first])
    res = metrics.hierarchy_scores(tree.replace(branches=fixed), truth)
    assert res["parent_right"] == res["n_logical"] and res["level_right"] == res["n_logical"]
    kid = int(np.nonzero(par > 0)[0][0])
    par2 = par.copy()
    par2[kid] = 0 if par[kid] != 0 else 1
    res2 = metrics.hierarchy_scores(tree.replace(branches=dataclasses.replace(fixed, parent=par2)),
                                    truth)
    assert res2["parent_right"] == res["n_logical"] - 1
    assert res2["wrong_parent"] == [int(logical[found_first[kid]])]


#: Targets of issue 7, on every preset and seed.
PARENT_MIN, LEAF_MIN, TEAR_MAX = 0.995, 0.99, 1e-3


def test_hierarchy_leaves_and_joints_hold_on_every_preset_and_seed(eztree_built):
    """Parent right >= 99.5 %, leaves on the right branch >= 99 %, and no child's base more
    than 0.1 % of the tree height from its true parent's surface at wind strength 3."""
    failed = []
    for name, (_, tree, truth, _) in eztree_built.items():
        h = metrics.hierarchy_scores(tree, truth)
        lf = metrics.leaf_scores(tree, truth)
        gap = metrics.true_tear_gaps(tree, truth, strength=3.0)
        assert h["impure"] == 0 and h["missing"] == 0, (name, h)
        assert lf["n_leaves"] > 0, name
        if h["parent_frac"] < PARENT_MIN or lf["leaf_frac"] < LEAF_MIN or gap.max() > TEAR_MAX:
            failed.append((name, h["parent_frac"], lf["leaf_frac"], float(gap.max()),
                           h["wrong_parent"][:5]))
    assert not failed, failed


def test_own_tear_check_agrees_with_the_truth(eztree_built):
    """`vegbake check`'s gap (against the parent vegbake chose) tracks the true one."""
    for name in ("oak_large_s23399", "pine_small_s11744", "bush_1_s45590"):
        _, tree, truth, _ = eztree_built[name]
        own, _, _ = metrics.own_tear_gaps(tree)
        true = metrics.true_tear_gaps(tree, truth)
        assert own.max() < TEAR_MAX and true.max() < TEAR_MAX, name
        assert own.max() == pytest.approx(true.max(), abs=2e-4), name


def test_a_wrong_parent_shows_as_a_tear(eztree_built):
    """The tear metric can fail: hang one twig from the stem and its true gap jumps."""
    import dataclasses

    from vegbake.wind.stage import WindOptions, wind
    from vegbake.pipeline import Context

    _, tree, truth, _ = eztree_built["aspen_medium_s18020"]
    br = tree.branches
    twigs = np.nonzero(br.level == 2)[0]
    kid = int(twigs[np.argmax(br.attach_s[twigs])])  # far out on its parent: it sways most
    par = br.parent.copy()
    par[kid] = 0
    bad = tree.replace(branches=dataclasses.replace(br, parent=par, level=np.where(
        np.arange(br.n_branches) == kid, 1, br.level)), wind=None)
    bad = wind(bad, WindOptions(noise_size=32), Context(verbosity=0))
    gap = metrics.true_tear_gaps(bad, truth)
    assert gap.max() > 10 * TEAR_MAX
    assert metrics.hierarchy_scores(bad, truth)["parent_right"] < \
        metrics.hierarchy_scores(tree, truth)["parent_right"]
