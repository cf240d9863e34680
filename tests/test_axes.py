"""Up axis from the geometry (stem base to crown) on the whole ez-tree corpus and the example
presets turned Z-up, Y-up, X-up and upside down; `--up-axis auto` uses it where the file declares
none; a declared or given axis that disagrees gets a one-line warning with the fix; a tree of
implausible height gets one with the likely `--scale`."""

from __future__ import annotations

import re

import numpy as np
import pytest

from clirun import run_cli
from soup import write_obj, yaw
from vegbake.io.axes import AXIS_NAMES, ROTATIONS, detect_up
from vegbake.io.load import LoadOptions, load_tree
from vegbake.pipeline import Context

PRESETS = ["bush", "conifer", "demo", "paper", "small"]


@pytest.fixture(scope="module")
def presets(tmp_path_factory):
    d = tmp_path_factory.mktemp("presets")
    out = {}
    for p in PRESETS:
        code, _, err = run_cli(["example", str(d / f"{p}.obj"), "--preset", p])
        assert code == 0, err
        out[p] = load_tree(d / f"{p}.obj")
    return out


def _accuracy(trees, with_leaves=True):
    """(correct, total, misses): every tree in every signed-axis orientation, turned 0 and 37
    degrees about its own vertical."""
    ok, n, misses = 0, 0, []
    for name, tree in trees.items():
        for axis in AXIS_NAMES:
            for turn in (0.0, 37.0):
                m = ROTATIONS[axis].T @ yaw(turn)   # a Y-up tree -> stands along `axis`
                leaves = tree.leaves.positions @ m.T if with_leaves and tree.leaves else None
                g = detect_up(tree.trunk.positions @ m.T, tree.trunk.faces, leaves)
                n += 1
                if g.axis == axis:
                    ok += 1
                else:
                    misses.append((name, axis, turn, g.axis, round(g.cosine, 3)))
    return ok, n, misses


def test_detection_on_the_presets_is_exact(presets):
    ok, n, misses = _accuracy(presets)
    assert n == len(PRESETS) * 12 and ok == n, misses


def test_detection_on_the_whole_ez_tree_corpus(eztree_corpus):
    trees = {e.name: load_tree(e.obj) for e in eztree_corpus}
    assert len(trees) == 48
    ok, n, misses = _accuracy(trees)
    assert ok == n, misses          # measured: 576 of 576 (48 trees x 6 axes x 2 turns)


def test_trunk_only_fallback_on_the_presets(presets):
    """Without leaves the vertical comes from the trunk's normals and the sign from its root
    ring: weaker (docs/pipeline.md has the corpus figure), exact on the presets."""
    ok, n, misses = _accuracy(presets, with_leaves=False)
    assert ok == n, misses


def _load(path, **kw):
    ctx = Context()
    return load_tree(path, LoadOptions(**kw), ctx), ctx


def _warnings(ctx, word):
    return [m for (_, m) in ctx.warnings if word in m]


def test_auto_turns_a_z_up_obj_and_a_given_wrong_axis_warns(presets, tmp_path):
    tree = presets["small"]
    z = tmp_path / "z.obj"
    write_obj(z, tree, ROTATIONS["Z"].T)
    got, ctx = _load(z)
    assert got.meta["up_axis"] == "Z" and got.meta["up_axis_from"] == "detected"
    assert np.allclose(got.trunk.positions, tree.trunk.positions, rtol=0, atol=1e-9)
    assert not _warnings(ctx, "stands along")
    # the old default, given: the tree lies on its side, and the warning says what to pass
    _, ctx = _load(z, up_axis="Y")
    (msg,) = _warnings(ctx, "stands along")
    assert msg.startswith("the tree stands along Z") and msg.endswith("pass --up-axis Z")
    _, ctx = _load(z, up_axis="Z")
    assert not _warnings(ctx, "stands along")


def test_a_glb_declared_y_up_with_z_up_geometry_warns(presets, tmp_path):
    from test_formats import _glb_of
    from dataclasses import replace

    tree = presets["small"]
    m = ROTATIONS["Z"].T
    zt = tree.replace(trunk=replace(tree.trunk, positions=tree.trunk.positions @ m.T),
                      leaves=replace(tree.leaves, positions=tree.leaves.positions @ m.T))
    glb = _glb_of(zt, tmp_path / "z.glb")
    got, ctx = _load(glb)
    assert got.meta["up_axis_from"] == "declared"
    (msg,) = _warnings(ctx, "stands along")
    assert "declared up axis Y" in msg and msg.endswith("pass --up-axis Z")
    fixed, ctx = _load(glb, up_axis="Z")
    assert not _warnings(ctx, "stands along")
    assert np.allclose(fixed.trunk.positions, tree.trunk.positions, rtol=0, atol=1e-5)


def test_heights_that_need_a_scale_warn(presets, eztree_corpus, tmp_path):
    oak = next(e for e in eztree_corpus if e.preset == "Oak Large")
    _, ctx = _load(oak.obj)
    (msg,) = _warnings(ctx, "m tall")
    assert "taller than 100 m" in msg            # ~107 units
    assert re.search(r"if its units are decimetres pass --scale 0\.1 \(a 1\d\.\d m tree\), "
                     r"if centimetres 0\.01 \(1\.\d+ m\)$", msg), msg
    small = presets["small"]
    cm = tmp_path / "cm.obj"
    write_obj(cm, small, scale=100.0)
    _, ctx = _load(cm)
    (msg,) = _warnings(ctx, "m tall")
    assert "decimetres pass --scale 0.1 (a 33 m tree), if centimetres 0.01 (3.3 m)" in msg
    _, ctx = _load(cm, scale=0.01)
    assert not _warnings(ctx, "m tall")
    tiny = tmp_path / "km.obj"
    write_obj(tiny, small, scale=0.001)
    _, ctx = _load(tiny)
    (msg,) = _warnings(ctx, "m tall")
    assert "shorter than 5 cm" in msg and "kilometres pass --scale 1000 (a 3.3 m tree)" in msg
    _, ctx = _load(tmp_path / "km.obj", scale=1000)
    assert not _warnings(ctx, "m tall")


def test_cli_up_axis_choices_and_the_stamp(presets, tmp_path):
    """`--up-axis auto` is the default; the stamp records the axis it resolved to, so a default
    build's bytes equal those of the same build with that axis given, and `stale` accepts it."""
    tree = presets["small"]
    z = tmp_path / "z.obj"
    write_obj(z, tree, ROTATIONS["Z"].T)
    a, b = tmp_path / "auto.glb", tmp_path / "given.glb"
    base = ["--no-ao", "--no-translucency", "--noise-size", "16", "-q"]
    assert run_cli(["build", str(z), "-o", str(a), *base])[0] == 0
    assert run_cli(["build", str(z), "-o", str(b), "--up-axis", "z", *base])[0] == 0
    assert a.read_bytes() == b.read_bytes()
    code, out, err = run_cli(["stale", str(a), *base[:-1]])
    assert code == 0, out + err
    code, _, err = run_cli(["build", str(z), "-o", str(tmp_path / "w.glb"), "--up-axis", "W"])
    assert code == 2 and "--up-axis" in err


class _Bounds:
    def __init__(self, lo, hi):
        self.bounds = (np.asarray(lo, float), np.asarray(hi, float))


@pytest.mark.parametrize("lo,hi", [((-50, 0, -50), (50, 107, 50)),      # ez-tree's oak
                                   ((-0.4, 0, -0.4), (0.4, 1.0, 0.4)),  # a 1 m bush
                                   ((-3, 2, -2), (4, 11.45, 3))])       # off the origin
def test_default_camera_frames_the_tree_from_a_scaled_eye_height(lo, hi):
    from vegbake.viewer.render import EYE_FRACTION, Camera

    scene = _Bounds(lo, hi)
    height = hi[1] - lo[1]
    for aspect in (4 / 3, 1.0, 0.6):
        cam = Camera.fit(scene, aspect=aspect)
        assert cam.eye[1] == pytest.approx(lo[1] + EYE_FRACTION * height, rel=1e-9)
        corners = np.array([[x, y, z, 1.0] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])])
        clip = corners @ cam.view_proj(aspect).T
        ndc = clip[:, :3] / clip[:, 3:]
        assert np.all(clip[:, 3] > 0) and np.all(np.abs(ndc[:, :2]) <= 1.0), ndc
        assert np.abs(ndc[:, :2]).max() > 0.3     # framed (the bounding sphere), not a speck
    # the same tree scaled 100x is seen from the same angle
    big = Camera.fit(_Bounds(np.asarray(lo) * 100, np.asarray(hi) * 100))
    assert big.elevation == pytest.approx(Camera.fit(scene).elevation, abs=1e-9)


def test_one_mesh_of_tubes_and_cards_like_a_ply(presets, tmp_path):
    """A PLY is one mesh: its small pieces (cards of at most 8 vertices) are taken as the
    leaves.  Exact on the presets in every orientation (the corpus: 564 of 576, docs); and a
    Z-up PLY of the `small` preset loads upright with auto."""
    from dataclasses import replace

    merged = {}
    for name, t in presets.items():
        n = len(t.trunk.positions)
        one = replace(t.trunk, positions=np.concatenate([t.trunk.positions, t.leaves.positions]),
                      faces=np.concatenate([t.trunk.faces, t.leaves.faces + n]))
        merged[name] = t.replace(trunk=one, leaves=None)
    ok, n, misses = _accuracy(merged, with_leaves=False)
    assert ok == n, misses
    one = merged["small"].trunk
    p = one.positions @ ROTATIONS["Z"]          # Y-up -> Z-up
    ply = tmp_path / "small.ply"
    head = (f"ply\nformat ascii 1.0\nelement vertex {len(p)}\nproperty double x\nproperty double y\n"
            f"property double z\nelement face {len(one.faces)}\nproperty list uchar int "
            "vertex_indices\nend_header\n")
    body = "\n".join(f"{x!r} {y!r} {z!r}" for x, y, z in p.tolist()) + "\n" + "\n".join(
        f"3 {a} {b} {c}" for a, b, c in one.faces.tolist()) + "\n"
    ply.write_text(head + body)
    got, ctx = _load(ply)
    assert got.meta["up_axis"] == "Z" and got.meta["up_axis_from"] == "detected"
    assert np.allclose(np.sort(got.trunk.positions, axis=0), np.sort(one.positions, axis=0),
                       rtol=0, atol=1e-9)



def _row(tree, copies, spacing):
    """``copies`` of a Y-up tree side by side along X: (trunk, trunk faces, leaves, leaf faces)."""
    out = []
    for mesh in (tree.trunk, tree.leaves):
        n = len(mesh.positions)
        out.append(np.concatenate([mesh.positions + [c * spacing, 0.0, 0.0]
                                   for c in range(copies)]))
        out.append(np.concatenate([mesh.faces + c * n for c in range(copies)]))
    return out


@pytest.mark.parametrize("copies", [2, 8])
def test_a_row_of_copies_stands_up(presets, copies):
    """8 copies of paper 12 m apart (88 m along X, 9.5 m tall) read as one tree lying along
    X: the stem base furthest from the leaves' centroid was the first and last copies' bases,
    the crown the row's middle (X, cos 0.99; 2 copies: Y at cos 0.83).  Each plant (trunk
    pieces joined where their boxes overlap) now votes with its own base and crown, in each of
    the six signed-axis orientations, turned 37 degrees about the vertical."""
    trunk, faces, leaves, _ = _row(presets["paper"], copies, 12.0)
    for axis in AXIS_NAMES:
        m = ROTATIONS[axis].T @ yaw(37.0)
        g = detect_up(trunk @ m.T, faces, leaves @ m.T)
        assert g.axis == axis and g.cosine > 0.99, (axis, g)


def test_a_row_of_copies_loads_standing_up(presets, tmp_path):
    """The loader (``--up-axis auto`` on an OBJ) keeps a row of 8 Y-up copies Y-up: 9.5 m
    tall, not 89 m."""
    import types

    trunk, tf, leaves, lf = _row(presets["paper"], 8, 12.0)
    mesh = types.SimpleNamespace
    write_obj(tmp_path / "row.obj", mesh(trunk=mesh(positions=trunk, faces=tf),
                                         leaves=mesh(positions=leaves, faces=lf)))
    tree = load_tree(tmp_path / "row.obj", LoadOptions(), Context(verbosity=0))
    assert tree.meta["up_axis"] == "Y"
    assert tree.height < 10.0
