"""Welded Sapling trees: the curves skinned into one mesh by Blender's Skin modifier (#20).

Two trees are committed (``tests/data/sapling_skin``, made by ``tools/sapling/skin.py`` in
Debian's Blender 3.4.1): quaking_aspen s0 and douglas_fir s1 at 2 levels, each one closed,
connected mesh, with the truth carried over from the skeleton the skin was made from
(``tests/sapling_skin.py``).  They are test data for the welded path
(``hierarchy/welded*.py``); its figures on them are measured here against floors (the
issue's targets are not met on them yet: docs/pipeline.md, "Sapling").
"""

import json

import numpy as np
import pytest

import sapling_skin
from vegbake import metrics_weld as mw
from vegbake.hierarchy.segment import components, weld

#: Measured on the committed skin trees (strength 3); floors a little under the figures.
FLOORS = {"quaking_aspen_s0_skin": {"parents": 1.0, "leaves": 1.0},
          "douglas_fir_s1_l2_skin": {"parents": 0.80, "leaves": 0.95}}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = {}
    for e in sapling_skin.unpack(tmp_path_factory.mktemp("skin")):
        out[e.name] = (e,) + sapling_skin.build(e)
    return out


def test_skin_trees_are_one_mesh_with_truth_on_every_triangle(built):
    assert sum(p.stat().st_size for p in sapling_skin.DATA.iterdir()) < 1.2e6
    for name, (e, tree, truth, _) in built.items():
        pos, faces = tree.trunk.positions, tree.trunk.faces
        wid = weld(pos, 1e-6 * float(np.linalg.norm(np.ptp(pos, axis=0))))
        assert components(wid, faces)[0] == 1, name               # welded: one surface
        data = json.loads(e.truth.read_text())
        assert data["generator"] == "sapling+skin"
        assert len(truth.face_branch) == tree.trunk.n_faces
        # every spline of more than two curve points has triangles of its own
        n = np.bincount(truth.face_branch, minlength=truth.n_segments)
        long = np.array([len(p) > 2 for p in data["skeleton"]["spline_points"]])
        assert (n[long] > 0).all(), (name, np.nonzero(long & (n == 0))[0])
        # the skin's square frame sits on the curve points: most ring vertices are alive
        alive = np.concatenate([a.ravel() for a in truth.rings_alive])
        assert alive.mean() > 0.9, (name, alive.mean())


def test_welded_path_on_the_skin_trees(built):
    for name, (e, tree, truth, ctx) in built.items():
        h = mw.weld_hierarchy_scores(tree, truth)
        lf = mw.weld_leaf_scores(tree, truth)
        assert ctx.counts["roots"] == 1, name
        assert tree.branches.n_branches >= 0.5 * h["n_logical"], name   # cut into pieces
        assert h["parent_frac"] >= FLOORS[name]["parents"], (name, h["parent_frac"])
        assert lf["leaf_frac"] >= FLOORS[name]["leaves"], (name, lf["leaf_frac"])


def test_the_skinned_aspen_moves_as_one_surface(built):
    """quaking_aspen s0 skinned, strength 3 at the check's times: the weld blend left 36 trunk
    edges changing by more than 5 % (worst 12.0 %).  Evened out over the mesh
    (wind/weld_smooth.py): none (4.7 %), and its junctions stay at the parent's surface
    (0.085 % of the height blended only, 0.096 % so; 0.50 % with the fill not anchored near
    the cut): issue 20's edge and junction targets."""
    _, tree, truth, _ = built["quaking_aspen_s0_skin"]
    assert mw.edge_stretch(tree).max() <= 0.05
    assert mw.weld_junction_gaps(tree, truth).max() <= 1e-3


@pytest.mark.skipif(sapling_skin.sapling.blender() is None,
                    reason="Debian's blender is not installed")
def test_skin_generator_makes_the_committed_tree(tmp_path):
    import lzma

    e = [x for x in sapling_skin.committed() if x["name"] == "quaking_aspen_s0_skin"][0]
    want = lzma.decompress((sapling_skin.DATA / (e["truth"] + ".xz")).read_bytes())
    made = sapling_skin.generate(tmp_path, presets=["quaking_aspen"], seeds=[0])[0]
    if json.loads(made.truth.read_text())["blender"] != json.loads(want)["blender"]:
        pytest.skip("another Blender than the committed data's")
    assert made.obj.read_bytes() == lzma.decompress((sapling_skin.DATA / e["obj"]).read_bytes())
    assert made.truth.read_bytes() == want
