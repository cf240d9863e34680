"""The pipeline against the example generator's ground truth, on every preset."""

import json

import pytest

from truth import compare
from vegbake.examples import PRESETS, write_example
from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
from vegbake.io.load import LoadOptions, load_tree
from vegbake.pipeline import Context
from vegbake.wind.stage import WindOptions, wind


@pytest.mark.parametrize("preset,seed", [(p, 0) for p in sorted(PRESETS)]
                         + [("small", 1), ("bush", 2), ("conifer", 3)])
def test_every_branch_and_leaf_matches_the_truth(tmp_path, preset, seed):
    obj, truth_path = write_example(tmp_path / f"{preset}.obj", preset, seed)
    truth = json.loads(truth_path.read_text())
    ctx = Context(verbosity=0)
    tree = load_tree(obj, LoadOptions(), ctx)
    tree = wind(hierarchy(tree, HierarchyOptions(), ctx), WindOptions(noise_size=32), ctx)
    res = compare(tree, truth)
    assert res["n_found"] == res["n_true"]
    assert res["impure"] == 0 and res["unmatched"] == 0
    assert res["parent"] == 0, res
    assert res["level"] == 0, res
    assert res["continuation"] == 0, res
    assert res.get("leaf", 0) == 0, res
    assert tree.branches.n_levels == max(b["level"] for b in truth["branches"]) + 1
