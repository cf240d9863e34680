"""The Sapling corpus (Blender's Sapling Tree Gen, a Weber-Penn generator we did not write)
against its own ground truth (issue 20, item 5).

Seven trees are committed (``tests/data/sapling``, made by ``tools/sapling/generate.py`` in
Debian's Blender 3.4.1): quaking_aspen s0 and callistemon s0 as the presets make them,
douglas_fir, weeping_willow and white_birch seed 1 and japanese_maple and small_maple seed 0
capped at 2 levels (``--levels 2``; 2.7 MB in all).  They hold 4 of Sapling's 4 junction kinds:
lateral, split (a fork: 35-257 per tree), continuation and the trunk.  Where Blender is
installed the generator is checked against them.
"""

import json

import numpy as np
import pytest

import sapling
from vegbake import metrics

#: Targets of issue 20, on every corpus tree.
PARENT_MIN, LEAF_MIN, GAP_MAX, STRETCH_MAX, EDGE_MAX = 0.995, 0.99, 1e-3, 0.01, 0.05
#: Measured gaps from the targets (not met): none on the committed trees.
KNOWN_LEAF = {}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = {}
    for e in sapling.unpack(tmp_path_factory.mktemp("sapling")):
        tree, truth, ctx = sapling.build(e)
        out[e.name] = (e, tree, truth, ctx)
    return out


def test_corpus_holds_forks_and_every_junction_kind():
    kinds = set()
    for e in sapling.committed():
        truth = json.loads((sapling.DATA / e["truth"]).read_text())
        assert truth["generator"] == "sapling"
        kinds |= {b["kind"] for b in truth["branches"]}
        split = sum(b["kind"] == "split" for b in truth["branches"])
        assert split >= (0 if e["preset"] == "quaking_aspen" else 30), e["name"]
    assert kinds == {"root", "lateral", "split", "continuation"}
    assert sum(p.stat().st_size for p in sapling.DATA.iterdir()) < 3e6


def test_truth_lines_up_with_the_loaded_meshes(built):
    for name, (e, tree, truth, _) in built.items():
        assert len(truth.face_branch) == tree.trunk.n_faces, name
        assert np.all(np.diff(truth.face_branch) >= 0), name
        assert all((r >= 0).all() for r in truth.rings), name
        assert (truth.leaf_face_branch >= 0).all() and len(truth.leaf_face_branch) == \
            tree.leaves.n_faces, name
        # every child's first ring centre lies on its parent's ring-centre line (Sapling starts
        # side branches and fork arms on the parent's curve, continuations on its last point)
        pos = tree.trunk.positions
        for c in np.nonzero(truth.parent >= 0)[0]:
            p = truth.parent[c]
            centre = pos[truth.rings[c][0]].mean(axis=0)
            pr = [pos[r].mean(axis=0) for r in truth.rings[p]]
            a = truth.attach[c]
            i = int(min(np.floor(a), len(pr) - 2))
            f = a - i
            on = (1 - f) * pr[i] + f * pr[i + 1]
            radius = np.linalg.norm(pos[truth.rings[p][i]] - pr[i], axis=1).mean()
            assert np.linalg.norm(centre - on) <= 0.5 * radius + 1e-4, (name, c)


def test_hierarchy_leaves_and_joints_hold_on_every_tree(built):
    """Parents (splits count) >= 99.5 %, leaves >= 99 %, every junction kind within 0.1 % of
    the height of its TRUE parent's animated surface, stretch <= 1 %, trunk edges <= 5 %, and
    one stem (Sapling grows one trunk)."""
    failed = []
    for name, (e, tree, truth, ctx) in built.items():
        h = metrics.hierarchy_scores(tree, truth)
        lf = metrics.leaf_scores(tree, truth)
        gap = metrics.true_tear_gaps(tree, truth, strength=3.0)
        st = metrics.true_stretch(tree, truth, strength=3.0)
        _, edge, _ = metrics.edge_change(tree, strength=3.0)
        by_kind = metrics.junction_gaps_by_kind(gap, sapling.kinds(e.truth))
        assert h["impure"] == 0 and h["missing"] == 0, (name, h)
        assert ctx.counts["roots"] == 1, name
        leaf_min = min(LEAF_MIN, KNOWN_LEAF.get(name, 1.0) - 1e-4)
        if h["parent_frac"] < PARENT_MIN or lf["leaf_frac"] < leaf_min or gap.max() > GAP_MAX \
                or st.max() > STRETCH_MAX or edge.max() > EDGE_MAX:
            failed.append((name, h["parent_frac"], lf["leaf_frac"], float(gap.max()),
                           float(st.max()), float(edge.max()), h["wrong_parent"][:5]))
        assert "split" in by_kind or e.preset == "quaking_aspen", name
    assert not failed, failed


def test_check_passes_a_sapling_tree_and_sees_its_forks(built, tmp_path):
    from vegbake.check import check_file
    from vegbake.cli.build import export_tree
    from vegbake.pipeline import Context

    _, tree, _, _ = built["callistemon_s0"]
    out = tmp_path / "callistemon.glb"
    export_tree(tree, out, "glb", Context(verbosity=0))
    rep = check_file(out)
    assert rep["ok"], {k: rep[k] for k in ("gap", "stretch", "edges", "welds", "roots")}
    assert rep["roots"]["stems"] == 1
    assert rep["junctions"]["split"]["count"] >= 3  # the trunk's 3-way base split at least


@pytest.mark.skipif(sapling.blender() is None, reason="Debian's blender is not installed")
def test_generator_makes_the_committed_trees(tmp_path):
    import lzma

    e = [x for x in sapling.committed() if x["name"] == "quaking_aspen_s0"][0]
    truth = json.loads((sapling.DATA / e["truth"]).read_text())
    made = sapling.generate(tmp_path, presets=["quaking_aspen"], seeds=[0])[0]
    if json.loads(made.truth.read_text())["blender"] != truth["blender"]:
        pytest.skip(f"another Blender than the committed data's {truth['blender']}")
    assert made.obj.read_bytes() == lzma.decompress((sapling.DATA / e["obj"]).read_bytes())
    assert made.truth.read_bytes() == (sapling.DATA / e["truth"]).read_bytes()
