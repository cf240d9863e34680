"""`vegbake check` and the uncertainty report (`--json`, `vegbake inspect`, `-v`)."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from vegbake.check import CheckOptions, check_file
from vegbake.cli.build import export_tree
from vegbake.pipeline import Context


def run(*args):
    return subprocess.run([sys.executable, "-m", "vegbake", *map(str, args)],
                          capture_output=True, text=True)


@pytest.fixture(scope="module")
def built(eztree_built, tmp_path_factory):
    """Bush 3 (evergreen, has ambiguous parents) exported without bakes."""
    e, tree, truth, ctx = eztree_built["bush_3_s1"]
    out = tmp_path_factory.mktemp("check") / "bush3.glb"
    export_tree(tree, out, "glb", Context(verbosity=0))
    return out, tree, ctx


def test_check_passes_a_good_tree_and_names_the_worst_places(built):
    out, tree, _ = built
    r = run("check", out, "--json", "--max-stretch", 50)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    assert rep["ok"] and rep["branches"] == tree.branches.n_branches
    assert 0 < rep["gap"]["worst"] < 1e-3
    assert 0 < rep["stretch"]["worst"] < 0.5
    assert len(rep["gap"]["where"]) == 3 and rep["gap"]["parent"] >= 0
    # a limit below the measured worst fails with exit code 1 and says FAIL
    r = run("check", out, "--max-gap", 100 * rep["gap"]["worst"] / 2, "--max-stretch", 50)
    assert r.returncode == 1 and "FAIL" in r.stdout and "over the limit" in r.stdout


def test_check_finds_a_torn_child(built, tmp_path):
    """Give one child its own weights from zero (no parent weight inherited): it tears."""
    out, tree, _ = built
    br, w = tree.branches, tree.wind
    kid = int(np.argmax(np.where(br.parent > 0, br.attach_s, 0)))
    weights = w.weights.copy()
    weights[br.vertex_branch == kid, : br.level[kid]] = 0.0
    torn = tree.replace(wind=dataclasses.replace(w, weights=weights))
    bad = tmp_path / "torn.glb"
    export_tree(torn, bad, "glb", Context(verbosity=0))
    good = check_file(out, CheckOptions(max_stretch=10.0))
    rep = check_file(bad, CheckOptions(max_stretch=10.0))
    assert not rep["gap"]["ok"] and rep["gap"]["worst"] > 10 * good["gap"]["worst"]
    assert rep["gap"]["worst"] > 1e-3
    # the worst place is on the torn child: its base, or the base of a twig of its own that
    # still inherits the weights the child lost
    assert np.linalg.norm(np.subtract(rep["gap"]["where"], br.base[kid])) <= br.length[kid]


@pytest.mark.parametrize("args,msg", [
    (["missing.glb"], "file not found"),
    (["notgltf.glb"], "not a readable glTF"),
    (["OUT", "--steps", "0"], "--steps must be >= 1"),
    (["OUT", "--strength", "nan"], "'--strength': nan is not a finite number"),
])
def test_check_bad_input_is_one_line(built, tmp_path, args, msg):
    (tmp_path / "notgltf.glb").write_bytes(b"not a gltf at all")
    args = [str(built[0]) if a == "OUT" else (str(tmp_path / a) if a.endswith(".glb") else a)
            for a in args]
    r = run("check", *args)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert msg in r.stderr


def test_check_a_folder_is_named_a_folder(tmp_path):
    """`vegbake check DIR.glb` on a folder says it is a folder (it said "file not found")."""
    (tmp_path / "tree.glb").mkdir()
    r = run("check", tmp_path / "tree.glb")
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert f"{tmp_path / 'tree.glb'}: is a directory" in r.stderr, r.stderr
    r = run("check", tmp_path / "missing.glb")
    assert r.returncode == 2 and "missing.glb: file not found" in r.stderr, r.stderr


def test_uncertainty_is_counted_listed_and_exported(built, eztree_corpus, tmp_path):
    out, tree, ctx = built
    br = tree.branches
    assert ctx.counts["ambiguous_parents"] == int(br.ambiguous.sum()) > 0
    assert ctx.counts["orphans"] == int(br.orphan.sum()) == br.orphans
    assert ctx.counts["far_leaves"] == 0
    info = json.loads(run("inspect", out, "--json").stdout)
    u = info["wind"]["uncertain"]
    assert u["ambiguousParents"]["count"] == ctx.counts["ambiguous_parents"]
    assert u["orphans"]["count"] == ctx.counts["orphans"]
    np.testing.assert_allclose(u["ambiguousParents"]["at"], br.base[br.ambiguous], atol=1e-5)
    text = run("inspect", out).stdout
    assert f"{ctx.counts['ambiguous_parents']} ambiguous parents" in text and "-v lists" in text
    listed = run("inspect", "-v", out).stdout
    assert listed.count("ambiguous parent: branch base at") == ctx.counts["ambiguous_parents"]
    assert listed.count("orphan: branch base at") == ctx.counts["orphans"]
    # the build's --json report holds the same lists, -v prints them
    e = next(e for e in eztree_corpus if e.name == "bush_3_s1")
    r = run("build", e.obj, "-o", tmp_path / "b.glb", "--no-ao", "--no-translucency", "--json", "-q")
    rep = json.loads(r.stdout)
    assert len(rep["uncertain"]["ambiguous_parents"]) == rep["counts"]["ambiguous_parents"]
    assert rep["counts"]["orphans"] == len(rep["uncertain"]["orphans"])
    # an orphan (since the ring skeletons follow bush_3's collapsed twigs, none is left in the
    # corpus): a twig that touches no branch, listed with the branch it was hung from
    from synthetic import merge, tube
    from test_properties import write_obj

    pos, _, _, fac = merge([tube([0, 0, 0], [0, 1, 0], 3.0, 0.15, 0.08, sides=10, rings=7),
                            tube([0.5, 2.0, 0], [1, 0.3, 0], 0.5, 0.03, 0.01, sides=6, rings=4)])
    write_obj(tmp_path / "orphan.obj", [("trunk", pos, fac)])
    r = run("build", tmp_path / "orphan.obj", "-o", tmp_path / "o.glb", "--no-ao", "--no-translucency",
            "--json", "-q")
    orphan = json.loads(r.stdout)
    assert orphan["counts"]["orphans"] == 1 and orphan["uncertain"]["orphans"][0]["parent"] == 0
    r = run("build", e.obj, "-o", tmp_path / "c.glb", "--no-ao", "--no-translucency", "-v")
    assert r.stderr.count("hierarchy: ambiguous parent: branch") == \
        rep["counts"]["ambiguous_parents"]


def test_check_animates_once_per_time(built, monkeypatch):
    """`vegbake check` computes the oracle's displacement once per sampled time, shared by
    its four measures (it was computed four times per time: 15-23 s on bush_3), and the
    shared displacements give the same figures as each measure computing its own."""
    from vegbake import metrics
    from vegbake.metrics_oracle import sampled_displacements
    from vegbake.wind import animate

    out, tree, _ = built
    calls = []
    real = animate.branch_displacement

    def counted(*a, **k):
        calls.append(1)
        return real(*a, **k)

    monkeypatch.setattr(animate, "branch_displacement", counted)
    rep = check_file(out, CheckOptions(steps=5))
    assert len(calls) == 5
    assert rep["steps"] == 5
    times = (0.0, 4.0, 9.5)
    disp = sampled_displacements(tree, times=times)
    for fn in (metrics.own_tear_gaps, metrics.surface_stretch, metrics.edge_change):
        for a, b in zip(fn(tree, times=times), fn(tree, times=times, displaced=disp)):
            np.testing.assert_array_equal(a, b)
