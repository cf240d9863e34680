"""vegbake.examples: counts, ground-truth consistency, geometry rules, files and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from vegbake import examples
from vegbake.cli import cli, main
from vegbake.errors import OptionsError, VegbakeError

_CACHE: dict = {}


def _tree(preset: str, seed: int = 0) -> examples.ExampleTree:
    """Each preset is generated once per test module (paper takes about a second)."""
    key = (preset, seed)
    if key not in _CACHE:
        _CACHE[key] = examples.generate(preset, seed)
    return _CACHE[key]


@pytest.fixture(scope="module")
def paper():
    return _tree("paper")


ALL = ["small", "bush", "conifer", "demo", "paper"]
#: Presets small enough for the O(branches^2) geometric checks.
SMALL = ["small", "bush", "conifer"]


def _rings(tree, b):
    """Ring vertex positions (K, S+1, 3), uvs, normals of truth branch ``b``."""
    s, k = b["sides"], b["rings"]
    faces = tree.trunk.faces[b["face_start"]:b["face_end"]]
    v0, v1 = int(faces.min()), int(faces.max()) + 1
    assert v1 - v0 == k * (s + 1)
    shape = (k, s + 1)
    return (tree.trunk.positions[v0:v1].reshape(*shape, 3),
            tree.trunk.uvs[v0:v1].reshape(*shape, 2),
            tree.trunk.normals[v0:v1].reshape(*shape, 3))


def _centre_line(tree, b):
    """Ring centres (K, 3) and radii (K,) measured from the vertices."""
    pos, _, _ = _rings(tree, b)
    ring = pos[:, :-1]
    centre = ring.mean(axis=1)
    radius = np.linalg.norm(ring - centre[:, None], axis=-1).mean(axis=1)
    return centre, radius


def _point_to_polyline(p, line):
    """Distance from p to a polyline, the segment index and the parameter on it."""
    a, b = line[:-1], line[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
    d = np.linalg.norm(p - (a + ab * t[:, None]), axis=-1)
    i = int(np.argmin(d))
    return float(d[i]), i, float(t[i])


# --------------------------------------------------------------------------- counts


@pytest.mark.parametrize("preset, branches, levels, leaves", [
    ("small", (20, 40), (3, 3), (150, 260)),
    ("bush", (80, 250), (3, 3), (400, 1500)),
    ("conifer", (150, 500), (3, 4), (1000, 4000)),
    # demo, seed 0: 544 branches, 3484 leaves (seeds 0-5: 504-544, 3203-3484); the bounds keep
    # the ratios the old ones had to the old preset (316, 1621): 0.70-1.27 and 0.49-1.85
    ("demo", (380, 690), (4, 4), (1700, 6400)),
])
def test_counts_in_advertised_ranges(preset, branches, levels, leaves):
    tree = _tree(preset)
    assert branches[0] <= tree.n_branches <= branches[1]
    assert levels[0] <= tree.n_levels <= levels[1]
    assert leaves[0] <= tree.n_leaves <= leaves[1]
    assert tree.leaves.n_faces == 2 * tree.n_leaves
    assert tree.leaves.n_vertices == 4 * tree.n_leaves


def test_paper_matches_the_papers_model_size(paper):
    c = paper.counts()
    assert 60_000 <= c["trunk_triangles"] <= 80_000
    assert 10_000 <= c["leaves"] <= 14_000
    assert 1_800 <= c["branches"] <= 2_200
    assert c["levels"] == 4
    assert {b["level"] for b in paper.truth["branches"]} == {0, 1, 2, 3}


def test_bush_has_several_stems_on_the_ground():
    tree = _tree("bush")
    stems = [b for b in tree.truth["branches"] if b["parent"] < 0]
    assert 3 <= len(stems) <= 5
    base = np.array([b["base"] for b in stems])
    assert np.all(base[:, 1] == 0.0)
    # near each other, but not touching: base rings are apart by more than the radii
    radius = np.array([b["base_radius"] for b in stems])
    gap = np.linalg.norm(base[:, None] - base[None], axis=-1) - radius[:, None] - radius[None]
    np.fill_diagonal(gap, np.inf)
    assert gap.min() > 0.0
    assert np.linalg.norm(base[:, [0, 2]], axis=1).max() < 0.5


def test_conifer_stem_is_a_chain_of_continuations():
    tree = _tree("conifer")
    br = tree.truth["branches"]
    chain = [b for b in br if b["level"] == 0]
    assert 3 <= len(chain) <= 5
    assert chain[0]["parent"] == -1 and not chain[0]["continuation"]
    for prev, seg in zip(chain, chain[1:]):
        assert seg["continuation"] and seg["parent"] == prev["id"]
        np.testing.assert_allclose(seg["base"], prev["tip"], atol=1e-6)
        assert seg["base_radius"] < prev["base_radius"]
        c_prev, r_prev = _centre_line(tree, prev)
        c_seg, r_seg = _centre_line(tree, seg)
        assert abs(r_seg[0] - r_prev[-1]) < 1e-5               # the taper continues
        d_prev = c_prev[-1] - c_prev[-2]
        d_seg = c_seg[1] - c_seg[0]
        cos = d_prev @ d_seg / np.linalg.norm(d_prev) / np.linalg.norm(d_seg)
        assert cos > np.cos(np.radians(3.0))                    # same direction
    # whorls of near-horizontal side branches
    side = [b for b in br if b["level"] == 1]
    dirs = np.array([np.subtract(b["tip"], b["base"]) for b in side])
    elevation = np.degrees(np.arcsin(dirs[:, 1] / np.linalg.norm(dirs, axis=1)))
    assert np.median(elevation) < 25.0


def test_conifer_leaves_are_crossed_pairs():
    tree = _tree("conifer")
    quads = tree.leaves.positions.reshape(-1, 2, 4, 3)
    pet = tree.petiole.reshape(-1, 2, 3)
    np.testing.assert_array_equal(pet[:, 0], pet[:, 1])
    np.testing.assert_array_equal(tree.leaf_branch[0::2], tree.leaf_branch[1::2])
    across = quads[:, :, 1] - quads[:, :, 0]
    cos = np.einsum("ij,ij->i", across[:, 0], across[:, 1])
    assert np.abs(cos).max() < 1e-9


# --------------------------------------------------------------------------- truth


@pytest.mark.parametrize("preset", ALL)
def test_truth_is_consistent(preset):
    tree = _tree(preset)
    br = tree.truth["branches"]
    assert [b["id"] for b in br] == list(range(len(br)))
    for b in br:
        p = b["parent"]
        if p < 0:
            assert b["level"] == 0 and not b["continuation"]
            continue
        assert p < b["id"]                                       # parents precede children
        expected = br[p]["level"] + (0 if b["continuation"] else 1)
        assert b["level"] == expected
    # face ranges tile the trunk faces exactly, in id order
    starts = np.array([b["face_start"] for b in br])
    ends = np.array([b["face_end"] for b in br])
    assert starts[0] == 0 and ends[-1] == tree.trunk.n_faces
    np.testing.assert_array_equal(starts[1:], ends[:-1])
    assert np.all(ends > starts)
    # ... and agree with the per-vertex branch ids
    face_branch = np.repeat(np.arange(len(br)), ends - starts)
    for corner in range(3):
        np.testing.assert_array_equal(tree.vertex_branch[tree.trunk.faces[:, corner]],
                                      face_branch)
    leaves = tree.truth["leaves"]
    assert [lf["id"] for lf in leaves] == list(range(len(leaves)))
    np.testing.assert_array_equal([lf["face_start"] for lf in leaves], 2 * np.arange(len(leaves)))
    np.testing.assert_array_equal([lf["face_end"] for lf in leaves], 2 * np.arange(len(leaves)) + 2)
    np.testing.assert_array_equal([lf["branch"] for lf in leaves], tree.leaf_branch)


@pytest.mark.parametrize("preset", ALL)
def test_each_petiole_is_nearest_to_its_own_twig(preset):
    tree = _tree(preset)
    dist, nearest = cKDTree(tree.trunk.positions).query(tree.petiole, k=8)
    np.testing.assert_array_equal(tree.vertex_branch[nearest[:, 0]], tree.leaf_branch)
    # with a margin: any other branch's vertex is clearly farther
    other = tree.vertex_branch[nearest] != tree.leaf_branch[:, None]
    d_other = np.where(other, dist, np.inf).min(axis=1)
    assert np.all(d_other >= examples.LEAF_MARGIN * dist[:, 0] * (1 - 1e-9))
    # the petiole is the midpoint of the quad's bottom edge, on the deepest levels only
    quad = tree.leaves.positions.reshape(-1, 4, 3)
    np.testing.assert_allclose(0.5 * (quad[:, 0] + quad[:, 1]), tree.petiole, atol=1e-12)
    levels = {tree.truth["branches"][b]["level"] for b in np.unique(tree.leaf_branch)}
    assert max(levels) == tree.n_levels - 1 and min(levels) >= tree.n_levels - 2


@pytest.mark.parametrize("preset", SMALL)
def test_petiole_lies_on_the_twig_surface(preset):
    tree = _tree(preset)
    br = tree.truth["branches"]
    lines = {}
    for leaf in range(0, tree.n_leaves, 7):
        b = int(tree.leaf_branch[leaf])
        if b not in lines:
            lines[b] = _centre_line(tree, br[b])
        centre, radius = lines[b]
        d, i, t = _point_to_polyline(tree.petiole[leaf], centre)
        r = radius[i] * (1 - t) + radius[i + 1] * t
        assert abs(d / r - 1.0) < 0.01


# --------------------------------------------------------------------------- geometry


@pytest.mark.parametrize("preset", SMALL)
def test_tubes_split_the_seam_and_point_normals_outward(preset):
    tree = _tree(preset)
    for b in tree.truth["branches"]:
        pos, uv, nrm = _rings(tree, b)
        np.testing.assert_array_equal(pos[:, -1], pos[:, 0])     # same position ...
        np.testing.assert_array_equal(uv[:, 0, 0], 0.0)            # ... u = 0 and u = 1
        np.testing.assert_array_equal(uv[:, -1, 0], 1.0)
        centre, radius = _centre_line(tree, b)
        radial = (pos - centre[:, None]) / radius[:, None, None]
        np.testing.assert_allclose(nrm, radial, atol=1e-9)
        assert np.all(np.diff(radius) < 0)                          # tapers to the tip
        np.testing.assert_allclose(centre[0], b["base"], atol=1e-6)
        np.testing.assert_allclose(radius[0], b["base_radius"], atol=1e-6)
        # v runs along the length
        assert np.all(np.diff(uv[:, 0, 1]) < 0)                    # glTF v: 1 - v_obj
    # triangles face outward: their normals agree with the vertex normals
    f = tree.trunk.faces
    p = tree.trunk.positions[f]
    face_n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.all(np.einsum("ij,ij->i", face_n, tree.trunk.normals[f].sum(axis=1)) > 0)


@pytest.mark.parametrize("preset", ["small", "conifer", "paper"])
def test_welding_by_position_gives_one_component_per_branch(preset):
    tree = _tree(preset)
    _, weld = np.unique(np.round(tree.trunk.positions, 6), axis=0, return_inverse=True)
    weld = weld.ravel()
    f = weld[tree.trunk.faces]
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]]])
    n = int(weld.max()) + 1
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    count, label = connected_components(graph, directed=False)
    assert count == tree.n_branches
    vertex_label = label[weld]
    # every component is exactly one branch
    pairs = np.unique(np.stack([vertex_label, tree.vertex_branch], axis=1), axis=0)
    assert len(pairs) == tree.n_branches


@pytest.mark.parametrize("preset", SMALL)
def test_side_branches_start_on_their_parent(preset):
    tree = _tree(preset)
    br = tree.truth["branches"]
    lines = [_centre_line(tree, b) for b in br]
    for b in br:
        p = b["parent"]
        if p < 0 or b["continuation"]:
            continue
        centre, radius = lines[b["id"]]
        p_centre, p_radius = lines[p]
        d, i, t = _point_to_polyline(centre[0], p_centre)
        frac = (i + t) / (len(p_centre) - 1)
        r_parent = p_radius[i] * (1 - t) + p_radius[i + 1] * t
        assert examples.ATTACH_MIN - 1e-6 <= frac <= examples.ATTACH_MAX + 1e-6
        assert radius[0] < 0.7 * r_parent
        # base ring centre on the parent's surface, pushed in by half its own radius
        assert abs((r_parent - d) / radius[0] - examples.PUSH_IN) < 0.02
        # leaving at 30-75 degrees from the parent's axis (the base ring's plane normal)
        ring = _rings(tree, b)[0][0, :-1] - centre[0]
        normal = np.cross(ring[0], ring[1])
        normal /= np.linalg.norm(normal)
        if normal @ (centre[1] - centre[0]) < 0:
            normal = -normal
        axis = p_centre[i + 1] - p_centre[i]
        axis /= np.linalg.norm(axis)
        angle = np.degrees(np.arccos(np.clip(normal @ axis, -1, 1)))
        assert 30.0 - 3.0 <= angle <= 75.0 + 3.0


@pytest.mark.parametrize("preset", SMALL)
def test_a_branch_touches_only_its_parent_and_children(preset):
    """Capsules around the measured ring centres: unrelated branches stay apart."""
    tree = _tree(preset)
    br = tree.truth["branches"]
    lines = [_centre_line(tree, b) for b in br]
    seg_a = np.concatenate([c[:-1] for c, _ in lines])
    seg_b = np.concatenate([c[1:] for c, _ in lines])
    seg_r = np.concatenate([np.maximum(r[:-1], r[1:]) for _, r in lines])
    owner = np.concatenate([np.full(len(c) - 1, k) for k, (c, _) in enumerate(lines)])
    parent = np.array([b["parent"] for b in br])
    for b in br:
        centre, radius = lines[b["id"]]
        others = ((owner != b["id"]) & (owner != b["parent"])
                  & (parent[owner] != b["id"]))
        a, e, r = seg_a[others], seg_b[others], seg_r[others]
        for k in range(len(centre)):
            ab = e - a
            t = np.clip(np.einsum("ij,ij->i", centre[k] - a, ab)
                        / np.einsum("ij,ij->i", ab, ab), 0, 1)
            d = np.linalg.norm(centre[k] - (a + ab * t[:, None]), axis=1)
            assert np.all(d > r + radius[k]), (b["id"], k)


# --------------------------------------------------------------------------- files


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path):
    a = examples.write_example(tmp_path / "a" / "tree.obj", "small", 7)
    b = examples.write_example(tmp_path / "b" / "tree.obj", "small", 7)
    c = examples.write_example(tmp_path / "c" / "tree.obj", "small", 8)
    for name in ("tree.obj", "tree.mtl", "tree.truth.json"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    assert a[0].read_bytes() != c[0].read_bytes()
    assert a[1].read_bytes() != c[1].read_bytes()
    assert a[1] == tmp_path / "a" / "tree.truth.json"


def test_obj_layout_and_truth_file(tmp_path):
    tree = _tree("small")
    obj, truth = examples.write_example(tmp_path / "tree.obj", "small", 0)
    lines = obj.read_text().splitlines()
    assert "mtllib tree.mtl" in lines
    assert (tmp_path / "tree.mtl").read_text().count("newmtl") == 2
    objects = [ln for ln in lines if ln.startswith(("o ", "usemtl "))]
    assert objects == ["o Trunk", "usemtl bark", "o Leaves", "usemtl leaf"]
    n_v = tree.trunk.n_vertices + tree.leaves.n_vertices
    assert sum(ln.startswith("v ") for ln in lines) == n_v
    assert sum(ln.startswith("vt ") for ln in lines) == n_v
    assert sum(ln.startswith("vn ") for ln in lines) == n_v
    faces = [ln for ln in lines if ln.startswith("f ")]
    assert len(faces) == tree.trunk.n_faces + tree.leaves.n_faces
    # global indices, v/vt/vn equal; the leaves follow the trunk
    first_leaf = faces[tree.trunk.n_faces].split()[1].split("/")
    assert first_leaf == [str(tree.trunk.n_vertices + 1)] * 3
    # vt is the OBJ convention: the petiole corners of a leaf have v = 0
    vt = [ln for ln in lines if ln.startswith("vt ")]
    leaf_vt = [tuple(map(float, ln.split()[1:])) for ln in vt[tree.trunk.n_vertices:][:4]]
    assert leaf_vt == [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
    assert tree.leaves.uvs[:2, 1].tolist() == [1.0, 1.0]          # glTF: petiole v = 1
    data = json.loads(truth.read_text())
    assert data == json.loads(json.dumps(tree.truth))
    assert data["up"] == "Y" and data["preset"] == "small" and data["seed"] == 0


def test_unknown_preset_is_an_options_error():
    with pytest.raises(OptionsError, match="preset 'nope' is invalid, it must be one of"):
        examples.generate("nope")
    try:
        examples.generate("nope")
    except VegbakeError as exc:
        assert exc.stage == "example"
        for name in examples.PRESETS:
            assert name in exc.message


# --------------------------------------------------------------------------- CLI


def test_cli_writes_both_files(tmp_path):
    out = tmp_path / "t" / "tree.obj"
    result = CliRunner().invoke(cli, ["example", str(out), "--preset", "small", "--seed", "3",
                                      "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.output)
    assert out.exists() and (tmp_path / "t" / "tree.truth.json").exists()
    assert (tmp_path / "t" / "tree.mtl").exists()
    tree = examples.generate("small", 3)
    assert report["branches"] == tree.n_branches
    assert report["trunk_triangles"] == tree.trunk.n_faces
    assert report["leaves"] == tree.n_leaves
    assert out.read_bytes() == examples.to_obj(tree, "tree.mtl").encode()

    result = CliRunner().invoke(cli, ["example", str(out)])
    assert result.exit_code == 0
    assert len(result.output.strip().splitlines()) == 1
    assert result.output.startswith("example: wrote") and "branches" in result.output
    result = CliRunner().invoke(cli, ["example", str(out), "-q"])
    assert result.exit_code == 0 and result.output == ""


def test_cli_bad_preset_exits_2_with_one_line(tmp_path, capsys):
    out = tmp_path / "tree.obj"
    with pytest.raises(SystemExit) as exit_info:
        main(["example", str(out), "--preset", "nope"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "example: preset 'nope' is invalid" in err
    assert not out.exists()


def test_to_tree_is_the_pipeline_document():
    tree = _tree("small")
    doc = tree.to_tree()
    assert doc.trunk is tree.trunk and doc.leaves is tree.leaves
    assert doc.trunk.name == "Trunk" and doc.leaves.material == "leaf"
    assert doc.meta["example"]["branches"] == tree.n_branches
    assert doc.height > 2.0
