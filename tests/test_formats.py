"""The formats users have: FBX (binary from Blender 4.2, ASCII 7.5 from assimp) and
Draco-compressed glTF (glTF-Transform's `draco`), each against the same ez-tree tree as OBJ;
the same tree Y-up and Z-up, in metres and centimetres, turned, as OBJ, glTF and FBX loads and
builds to the same geometry within 1e-5 of its height."""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import replace

import numpy as np
import pytest

from clirun import run_cli
from consumers import ROOT, bpy_python, has_node_module, node, requires
from gltf_make import Doc
from soup import soup_error, source_soup, tree_soup, write_obj, yaw
from vegbake.io.axes import ROTATIONS
from vegbake.io.gltf_read import read_gltf
from vegbake.io.load import LoadOptions, load_tree
from vegbake.pipeline import Context

EXPORT_FBX = ROOT / "tools/blender/export_fbx.py"
TOL = 1e-5  # of the tree height
ASSIMP = shutil.which("assimp")


@pytest.fixture(scope="module")
def ash(tmp_path_factory):
    """One ez-tree tree (Ash Small, seed 1) as the generator wrote it (OBJ, Y-up)."""
    from corpus import generate

    (entry,) = generate(tmp_path_factory.mktemp("ash"), presets=["Ash Small"], seeds=[1])
    return entry.obj


def _load(path, **kw):
    ctx = Context()
    return load_tree(path, LoadOptions(**kw), ctx), ctx


def _same(ref_tree, got_tree, matrix=np.eye(3)):
    """Worst corner error over the height, with ``got`` turned back by ``matrix``."""
    ref = tree_soup(ref_tree)
    got = tree_soup(got_tree) @ np.asarray(matrix)  # undo p @ M.T
    height = float(np.ptp(ref[..., 1]))
    err, extra, matched = soup_error(ref, got)
    assert extra == 0 and matched == len(ref), (extra, matched, len(ref))
    return err / height


def _blender(src, out, *args):
    proc = subprocess.run([bpy_python(), str(EXPORT_FBX), str(src), str(out), *args],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0 and out.is_file(), proc.stdout[-2000:] + proc.stderr[-2000:]
    return out


# --------------------------------------------------------------------------- FBX


BLENDER_VARIANTS = [("Y", "m", 0.0), ("Z", "m", 0.0), ("Y", "cm", 0.0), ("Z", "cm", 30.0)]


@requires(bpy_python() is not None, "the bpy 4.2 venv is missing (make bpy)")
@pytest.mark.parametrize("up,unit,turn", BLENDER_VARIANTS)
def test_blender_fbx_loads_as_the_obj(ash, tmp_path, up, unit, turn):
    fbx = _blender(ash, tmp_path / "ash.fbx", "--up", up, "--unit", unit, "--rotate", str(turn))
    ref, _ = _load(ash)
    got, ctx = _load(fbx)
    assert got.meta["format"] == "fbx" and got.meta["up_axis_from"] == "declared"
    assert got.meta["declared_up_axis"] == up
    assert got.meta["unit_m"] == (0.01 if unit == "cm" else 1.0)
    assert _same(ref, got, yaw(turn)) <= TOL
    assert not [m for (_, m) in ctx.warnings if "stands along" in m]
    assert got.trunk.n_faces == ref.trunk.n_faces and got.leaves.n_faces == ref.leaves.n_faces


@requires(bpy_python() is not None, "the bpy 4.2 venv is missing (make bpy)")
def test_fbx_builds_as_the_obj(ash, tmp_path):
    """The whole build of a Z-up centimetre FBX (turned 30 degrees) equals the OBJ's build
    turned the same way, vertex positions of every output triangle within 1e-5 of the height."""
    fbx = _blender(ash, tmp_path / "ash.fbx", "--up", "Z", "--unit", "cm", "--rotate", "30")
    outs = {}
    for label, src in (("obj", ash), ("fbx", fbx)):
        out = tmp_path / f"{label}.glb"
        code, _, err = run_cli(["build", str(src), "-o", str(out), "--no-ao", "--no-translucency", "-q"])
        assert code == 0, err
        outs[label] = source_soup(read_gltf(out))
    ref = outs["obj"]
    height = float(np.ptp(ref[..., 1]))
    err, extra, matched = soup_error(ref, outs["fbx"] @ yaw(30.0))
    assert extra == 0 and matched == len(ref)
    assert err / height <= TOL


@pytest.fixture(scope="module")
def ash_textured(tmp_path_factory):
    """Ash Small with ez-tree's own textures (OBJ + MTL + JPEG/PNG)."""
    from corpus import generate

    d = tmp_path_factory.mktemp("ash_tex")
    (entry,) = generate(d, presets=["Ash Small"], seeds=[1], textures=True)
    return entry.obj


@requires(bpy_python() is not None, "the bpy 4.2 venv is missing (make bpy)")
@pytest.mark.parametrize("external", [False, True])
def test_fbx_materials_keep_the_textures(ash_textured, external):
    """Blender's FBX of the textured tree: the same materials as the MTL (colour factor,
    texture bytes, the -s repeat as KHR_texture_transform), embedded or as files beside it."""
    from vegbake.io.inputs import side_files

    d = ash_textured.parent
    fbx = _blender(ash_textured, d / f"ash_{'ext' if external else 'emb'}.fbx",
                   *(["--external"] if external else []))
    ref, _ = _load(ash_textured)
    got, ctx = _load(fbx)
    mine = {m.name: m for m in got.materials}
    for m in ref.materials:
        g = mine[m.name]
        assert g.source == "fbx" and not g.problems
        assert np.allclose(g.base_color_factor, m.base_color_factor, atol=1e-6)
        for slot in ("base_color", "metallic_roughness"):   # Blender's OBJ import drops `norm`
            a, b = getattr(m, slot), getattr(g, slot)
            if a is None:
                assert b is None
                continue
            assert b.image.data == a.image.data and b.image.mime == a.image.mime
            assert (a.transform is None) == (b.transform is None)
            if a.transform:
                assert np.allclose(a.transform["scale"], b.transform["scale"], atol=1e-6)
                assert np.allclose(a.transform["offset"], b.transform["offset"], atol=1e-6)
    listed = {p.name for p in side_files(fbx)}
    if external:   # the depfile and the stamp list what the build reads
        assert {"bark_oak_color.jpg", "leaves_ash_color.png"} <= listed
        assert all(m.base_color.image.path for m in got.materials)
    else:
        assert all(m.base_color.image.path is None for m in got.materials)


def _assimp_ascii(src, out, unit_scale=None):
    proc = subprocess.run([ASSIMP, "export", str(src), str(out), "-ffbxa"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    text = out.read_text("utf-8")
    assert text.startswith("; FBX 7.5.0 project file")
    if unit_scale is not None:  # assimp declares centimetres for a unitless OBJ
        old = 'P: "UnitScaleFactor", "double", "Number", "", 1\n'
        assert old in text
        text = text.replace(old, f'P: "UnitScaleFactor", "double", "Number", "", {unit_scale}\n')
        out.write_text(text, "utf-8")
    return out


@requires(ASSIMP is not None, "assimp (Debian assimp-utils, .ci/run) is needed for ASCII FBX")
def test_ascii_fbx_from_assimp_loads_as_the_obj(ash, tmp_path):
    ref, _ = _load(ash)
    metres = _assimp_ascii(ash, tmp_path / "m.fbx", unit_scale=100)
    got, _ = _load(metres)
    assert got.meta["unit_m"] == 1.0 and got.meta["declared_up_axis"] == "Y"
    assert _same(ref, got) <= TOL
    # the same file as assimp wrote it declares centimetres: UnitScaleFactor is honoured
    cm, _ = _load(_assimp_ascii(ash, tmp_path / "cm.fbx"))
    assert cm.meta["unit_m"] == 0.01
    assert np.allclose(cm.trunk.positions * 100, got.trunk.positions, rtol=0, atol=1e-9 * 100)


def test_bad_fbx_is_one_line(tmp_path):
    bad = tmp_path / "tree.fbx"
    bad.write_bytes(b"Kaydara FBX Binary  \x00\x1a\x00" + bytes(range(256)) * 4)
    out = tmp_path / "out.glb"
    code, _, err = run_cli(["build", str(bad), "-o", str(out), "--no-ao", "--no-translucency"])
    assert code == 2 and not out.exists()
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "tree.fbx" in lines[0] and "FBX" in lines[0], err
    assert "Traceback" not in err


# --------------------------------------------------------------------------- Draco


def _glb_of(tree, path, node_trs=None):
    """A glb of the loaded tree (nodes trunk, leaves) written by the tests' own writer."""
    doc = Doc()
    for label, mesh in (("trunk", tree.trunk), ("leaves", tree.leaves)):
        prim = {"attributes": {"POSITION": doc.accessor(mesh.positions.astype(np.float32),
                                                        minmax=True),
                               "NORMAL": doc.accessor(mesh.normals.astype(np.float32)),
                               "TEXCOORD_0": doc.accessor(mesh.uvs.astype(np.float32))},
                "indices": doc.accessor(mesh.faces.astype(np.uint32).reshape(-1)),
                "material": doc.material("bark" if label == "trunk" else "leaf")}
        m = doc.mesh(label, [prim])
        if node_trs:
            child = doc.node(label, mesh=m, root=False)
            doc.node(f"{label}_root", children=[child], **node_trs)
        else:
            doc.node(label, mesh=m)
    path.write_bytes(doc.glb())
    return path


@requires(bool(node() and has_node_module("@gltf-transform/cli")),
          "node and @gltf-transform/cli are needed (npm ci)")
def test_draco_from_gltf_transform_equals_the_uncompressed_file(ash, tmp_path):
    tree, _ = _load(ash)
    plain = _glb_of(tree, tmp_path / "plain.glb")
    draco = tmp_path / "draco.glb"
    cli = ROOT / "node_modules/@gltf-transform/cli/bin/cli.js"
    proc = subprocess.run([node(), str(cli), "draco", str(plain), str(draco)],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    from vegbake.io.inputs import gltf_json

    assert "KHR_draco_mesh_compression" in gltf_json(draco)["extensionsRequired"]
    a, b = read_gltf(plain), read_gltf(draco)
    ref, got = source_soup(a), source_soup(b)
    err, extra, matched = soup_error(ref, got)
    # glTF-Transform's default: 14 position bits over the largest extent; a corner is off by
    # at most half a step in each coordinate
    step = float(np.ptp(a.positions, axis=0).max()) / (2 ** 14 - 1)
    assert extra == 0 and matched == len(ref)       # the same triangles, as sets of positions
    assert err <= step * np.sqrt(3) / 2, (err, step)
    assert err > 0                                    # it was really quantised
    # the load drops what quantisation collapsed (twig-tip triangles thinner than a step,
    # counted as degenerate), and nothing else
    built, ctx = _load(draco)
    assert built.trunk.n_faces + built.meta["dropped_degenerate"] == tree.trunk.n_faces
    assert built.leaves.n_faces == tree.leaves.n_faces


def test_draco_at_full_precision_equals_the_obj_within_1e_5_of_the_height(ash, tmp_path):
    """The decoder loses nothing of its own: a Draco file whose positions keep 24 bits (DracoPy's
    encoder; glTF-Transform's `draco` stops at 16, a step of 1.5e-5 of the extent) reads as the
    OBJ's tree within 1e-5 of its height, every triangle in place."""
    import DracoPy

    tree, _ = _load(ash)
    doc = Doc()
    for label, mesh in (("trunk", tree.trunk), ("leaves", tree.leaves)):
        pos = mesh.positions.astype(np.float32)
        blob = DracoPy.encode(pos, mesh.faces.astype(np.uint32), quantization_bits=24,
                              preserve_order=True, tex_coord=mesh.uvs.astype(np.float64))
        dec = DracoPy.decode(blob)
        pacc = doc.accessor(np.asarray(dec.points, np.float32), view=False, minmax=True)
        uacc = doc.accessor(np.zeros((len(dec.points), 2), np.float32), view=False)
        facc = doc.accessor(np.zeros(3 * len(mesh.faces), np.uint32), view=False)
        bv = doc.view(bytes(blob))
        m = doc.mesh(label, [{"attributes": {"POSITION": pacc, "TEXCOORD_0": uacc},
                              "indices": facc,
                              "material": doc.material("bark" if label == "trunk" else "leaf"),
                              "extensions": {"KHR_draco_mesh_compression": {
                                  # DracoPy's unique ids: the texture coordinates first
                                  "bufferView": bv, "attributes": {"POSITION": 1,
                                                                   "TEXCOORD_0": 0}}}}])
        doc.node(label, mesh=m)
    doc.require("KHR_draco_mesh_compression")
    path = tmp_path / "draco24.glb"
    path.write_bytes(doc.glb())
    built, _ = _load(path)
    height = float(np.ptp(tree.trunk.positions[:, 1]))
    for got, want in ((built.trunk, tree.trunk), (built.leaves, tree.leaves)):
        assert got.n_faces == want.n_faces
        a = np.sort(np.sort(want.positions[want.faces].reshape(len(want.faces), -1), axis=1),
                    axis=0)
        b = np.sort(np.sort(got.positions[got.faces].reshape(len(got.faces), -1), axis=1),
                    axis=0)
        assert np.abs(a - b).max() <= 1e-5 * height


def test_draco_bad_bitstream_is_one_line(ash, tmp_path):
    tree, _ = _load(ash)
    doc = Doc()
    pos = doc.accessor(np.zeros((3, 3), np.float32), view=False)
    bv = doc.view(b"DRACO" + bytes(64))
    doc.mesh("trunk", [{"attributes": {"POSITION": pos}, "extensions": {
        "KHR_draco_mesh_compression": {"bufferView": bv, "attributes": {"POSITION": 0}}}}])
    doc.node("trunk", mesh=0)
    doc.require("KHR_draco_mesh_compression")
    bad = tmp_path / "bad.glb"
    bad.write_bytes(doc.glb())
    code, _, err = run_cli(["build", str(bad), "-o", str(tmp_path / "o.glb"), "--no-ao"])
    assert code == 2 and "Draco" in err and len(err.strip().splitlines()) == 1, err


# --------------------------------------------------------------------------- one tree, every way


def test_same_tree_every_format_axis_unit_and_turn(ash, tmp_path):
    """OBJ Y-up and Z-up (auto detection), in centimetres with --scale 0.01, turned 30
    degrees; glTF plain, with a centimetre node scale and with a Z-up-to-Y-up root node; each
    loads to the OBJ's triangles (turned back) within 1e-5 of the height."""
    ref, _ = _load(ash)
    z_up = ROTATIONS["Z"].T  # Y-up -> Z-up (x, y, z) -> (x, -z, y)
    cases = {
        "obj-y": (tmp_path / "y.obj", np.eye(3), 1.0, {}),
        "obj-z": (tmp_path / "z.obj", z_up, 1.0, {}),
        "obj-z-cm": (tmp_path / "zcm.obj", z_up, 100.0, {"scale": 0.01}),
        "obj-z-turned": (tmp_path / "zt.obj", z_up @ yaw(30), 1.0, {}),
        "obj-x": (tmp_path / "x.obj", ROTATIONS["X"].T, 1.0, {}),
    }
    for label, (path, m, scale, opts) in cases.items():
        write_obj(path, ref, m, scale)
        got, ctx = _load(path, **opts)
        turn = yaw(30) if "turned" in label else np.eye(3)
        assert _same(ref, got, turn) <= TOL, label
        assert got.meta["up_axis_from"] == "detected"
    plain = _glb_of(ref, tmp_path / "plain.glb")
    assert _same(ref, _load(plain)[0]) <= TOL
    # centimetre geometry under a 0.01 scale node (what exporters write for cm scenes)
    cm_tree = ref.replace(trunk=replace(ref.trunk, positions=ref.trunk.positions * 100),
                          leaves=replace(ref.leaves, positions=ref.leaves.positions * 100))
    cm = _glb_of(cm_tree, tmp_path / "cm.glb", {"scale": [0.01, 0.01, 0.01]})
    assert _same(ref, _load(cm)[0]) <= TOL
    # Z-up geometry under a root node turning it Y-up (Blender's glTF exporter's +Y up)
    zt = ref.replace(trunk=replace(ref.trunk, positions=ref.trunk.positions @ z_up.T),
                     leaves=replace(ref.leaves, positions=ref.leaves.positions @ z_up.T))
    s = np.sqrt(0.5)
    rooted = _glb_of(zt, tmp_path / "rooted.glb", {"rotation": [-s, 0.0, 0.0, s]})
    assert _same(ref, _load(rooted)[0]) <= TOL
