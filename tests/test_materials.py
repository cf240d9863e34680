"""The artist's materials kept (issue #19): MTL parsing, byte-identical textures, several
materials, bad textures."""

from __future__ import annotations

import io
import json
import struct
from pathlib import Path

import numpy as np
import pytest

from clirun import run_cli
from vegbake.io.inputs import gltf_json


def _jpeg(path: Path, rgb=(120, 80, 50), size=64, seed=0) -> bytes:
    from PIL import Image

    rng = np.random.default_rng(seed)
    a = np.clip(np.asarray(rgb)[None, None] + rng.normal(0, 20, (size, size, 3)), 0, 255)
    buf = io.BytesIO()
    Image.fromarray(a.astype(np.uint8)).save(buf, "JPEG", quality=85)
    path.write_bytes(buf.getvalue())
    return buf.getvalue()


def _leaf_png(path: Path, size=64) -> bytes:
    """A green ellipse with an alpha cutout and a lighter midrib."""
    from PIL import Image

    y, x = np.mgrid[0:size, 0:size] + 0.5
    u, v = (x - size / 2) / (0.3 * size), (y - size / 2) / (0.45 * size)
    inside = u * u + v * v < 1
    rgba = np.zeros((size, size, 4), np.uint8)
    rgba[..., 0], rgba[..., 1], rgba[..., 2] = 50, 110, 30
    rgba[np.abs(x - size / 2) < 1.2, 1] = 170
    rgba[..., 3] = np.where(inside, 255, 0)
    buf = io.BytesIO()
    Image.fromarray(rgba, "RGBA").save(buf, "PNG")
    path.write_bytes(buf.getvalue())
    return buf.getvalue()


def _glb_image(glb: Path, doc: dict, index: int) -> bytes:
    raw = glb.read_bytes()
    jl = struct.unpack_from("<I", raw, 12)[0]
    base = 20 + jl + 8
    view = doc["bufferViews"][doc["images"][index]["bufferView"]]
    return raw[base + view["byteOffset"]: base + view["byteOffset"] + view["byteLength"]]


@pytest.fixture(scope="module")
def small_obj(tmp_path_factory):
    d = tmp_path_factory.mktemp("small")
    obj = d / "small.obj"
    code, _, err = run_cli(["example", str(obj), "--preset", "small", "-q"])
    assert code == 0, err
    return obj


def _textured(small_obj: Path, d: Path, mtl: str, *, split_bark=False) -> Path:
    """The small example with ``mtl`` as its material library (and, with ``split_bark``, its
    trunk faces alternating between materials bark and bark2)."""
    text = small_obj.read_text()
    if split_bark:
        out, n = [], 0
        in_trunk = False
        for line in text.splitlines():
            if line.startswith("o "):
                in_trunk = "trunk" in line.lower()
            if in_trunk and line.startswith("f "):
                n += 1
                if n % 200 == 1:
                    out.append("usemtl bark" if (n // 200) % 2 == 0 else "usemtl bark2")
            out.append(line)
        text = "\n".join(out) + "\n"
    obj = d / "tree.obj"
    obj.write_text(text.replace(f"mtllib {small_obj.with_suffix('.mtl').name}", "mtllib tree.mtl"))
    (d / "tree.mtl").write_text(mtl)
    return obj


MTL = """newmtl bark
Kd 1 0.5 0.25
Pr 0.8
map_Kd -s 1 0.25 1 -o 0 0.5 bark.jpg
norm bark_n.jpg
newmtl leaf
Kd 1 1 1
map_Kd leaf.png
"""


def read_mtl_text(d: Path, text: str) -> dict:
    from vegbake.io.mtl import read_mtl

    (d / "t.mtl").write_text(text)
    return read_mtl([d / "t.mtl"], root=d, referrer=d / "t.mtl")


def test_mtl_parse_factors_maps_and_options(tmp_path):
    from vegbake.io.mtl import parse_map_options, read_mtl

    _jpeg(tmp_path / "bark.jpg")
    _jpeg(tmp_path / "bark_n.jpg", rgb=(128, 128, 255))
    _leaf_png(tmp_path / "leaf.png")
    (tmp_path / "m.mtl").write_text(MTL + "newmtl grey\nKd 0.5 0.5 0.5\nd 0.25\nNs 250\n")
    mats = read_mtl([tmp_path / "m.mtl"], root=tmp_path, referrer=tmp_path / "m.mtl")
    bark = mats["bark"]
    # Kd is sRGB (as three.js's MTLLoader reads it): 0.5 -> 0.2140, 0.25 -> 0.0508
    assert bark.base_color_factor == pytest.approx((1.0, 0.21404, 0.05088, 1.0), abs=1e-4)
    assert bark.roughness_factor == 0.8 and bark.metallic_factor == 0.0
    assert bark.base_color.image.mime == "image/jpeg"
    assert bark.base_color.image.data == (tmp_path / "bark.jpg").read_bytes()
    # -s 1 0.25, -o 0 0.5 in OBJ's v-up: glTF offset v = 1 - 0.25 - 0.5
    assert bark.base_color.transform == {"offset": [0.0, 0.25], "scale": [1.0, 0.25]}
    assert bark.normal is not None and bark.normal.provenance == "input"
    # no Ks: glTF's default specular; Ks 0 0 0: none; Ks 0.5: F0 = 0.214 (sRGB) = 0.04 x 5.35
    assert bark.specular_factor is None
    ks = read_mtl_text(tmp_path, "newmtl a\nKs 0 0 0\nnewmtl b\nKs 0.5 0.5 0.5\n")
    assert ks["a"].specular_factor == 0.0 and ks["a"].specular_color_factor is None
    assert ks["b"].specular_factor == 1.0
    assert ks["b"].specular_color_factor == pytest.approx((5.351,) * 3, abs=1e-3)
    grey = mats["grey"]
    assert grey.base_color_factor[3] == 0.25 and grey.alpha_mode == "BLEND"
    assert grey.roughness_factor == pytest.approx(1 - np.sqrt(0.25))
    assert not grey.has_textures
    assert parse_map_options("-bm 0.5 -clamp on my file.png") == (
        {"-bm": ["0.5"], "-clamp": ["on"]}, "my file.png")


def test_bump_height_map_becomes_normal_map_and_normal_bump_is_kept(tmp_path):
    from PIL import Image

    from vegbake.io.mtl import read_mtl

    h = (np.add.outer(np.arange(64), np.arange(64)) % 16 * 16).astype(np.uint8)
    Image.fromarray(h, "L").save(tmp_path / "height.png")
    _jpeg(tmp_path / "nrm.jpg", rgb=(128, 128, 250))
    (tmp_path / "m.mtl").write_text("newmtl a\nmap_Bump -bm 2 height.png\n"
                                    "newmtl b\nmap_Bump nrm.jpg\n")
    mats = read_mtl([tmp_path / "m.mtl"], root=tmp_path, referrer=tmp_path / "m.mtl")
    assert mats["a"].normal.provenance == "converted"
    assert mats["a"].normal.image.mime == "image/png"
    assert mats["b"].normal.provenance == "input"
    assert mats["b"].normal.image.data == (tmp_path / "nrm.jpg").read_bytes()


def test_roughness_map_passes_unchanged_or_is_packed_when_metallic(tmp_path):
    from vegbake.io.mtl import read_mtl
    from vegbake.io.textures import decode

    _jpeg(tmp_path / "r.jpg", rgb=(200, 200, 200))
    _jpeg(tmp_path / "m.jpg", rgb=(30, 30, 30), seed=1)
    (tmp_path / "a.mtl").write_text("newmtl a\nmap_Pr r.jpg\nnewmtl b\nmap_Pr r.jpg\nmap_Pm m.jpg\n")
    mats = read_mtl([tmp_path / "a.mtl"], root=tmp_path, referrer=tmp_path / "a.mtl")
    a, b = mats["a"], mats["b"]
    assert a.metallic_roughness.image.data == (tmp_path / "r.jpg").read_bytes()
    assert b.metallic_roughness.provenance == "converted"
    packed = decode(b.metallic_roughness.image)
    assert np.array_equal(packed[..., 1], decode(a.metallic_roughness.image)[..., 0])
    from vegbake.io.textures import load_image

    m, _ = load_image(tmp_path / "m.jpg", what="x")
    assert np.array_equal(packed[..., 2], decode(m)[..., 0])  # lossless: the same pixels


def test_textures_go_out_byte_identical_and_two_bark_materials_two_primitives(small_obj, tmp_path):
    jpg = _jpeg(tmp_path / "bark.jpg")
    _jpeg(tmp_path / "bark_n.jpg", rgb=(128, 128, 255))
    png = _leaf_png(tmp_path / "leaf.png")
    _jpeg(tmp_path / "bark2.jpg", rgb=(60, 60, 60), seed=3)
    obj = _textured(small_obj, tmp_path, MTL + "newmtl bark2\nKd 1 1 1\nmap_Kd bark2.jpg\n",
                    split_bark=True)
    glb = tmp_path / "out.glb"
    code, out, err = run_cli(["build", str(obj), "-o", str(glb), "--no-ao", "--leaf-size", "32",
                              "--json", "-q"])
    assert code == 0, err
    doc = gltf_json(glb)
    datas = [_glb_image(glb, doc, i) for i in range(len(doc["images"]))]
    assert jpg in datas and png in datas and (tmp_path / "bark2.jpg").read_bytes() in datas
    prims = doc["meshes"][0]["primitives"]
    mats = [doc["materials"][p["material"]]["name"] for p in prims]
    assert mats == ["bark", "bark2", "leaf"]
    # the two bark primitives share the vertices and split the faces
    assert prims[0]["attributes"] == prims[1]["attributes"]
    n = [doc["accessors"][p["indices"]]["count"] for p in prims[:2]]
    assert all(k > 0 for k in n)
    ext = doc["extensions"]["VEGBAKE_wind"]["primitives"]
    assert ext["barkAll"] == [[0, 0], [0, 1]] and ext["leaves"] == [0, 2]
    bark = doc["materials"][prims[0]["material"]]
    assert bark["pbrMetallicRoughness"]["baseColorTexture"]["extensions"][
        "KHR_texture_transform"] == {"offset": [0.0, 0.25], "scale": [1.0, 0.25]}
    assert "KHR_materials_specular" not in bark.get("extensions", {})  # the MTL has no Ks
    leaf = doc["materials"][prims[2]["material"]]
    assert leaf["alphaMode"] == "MASK" and "VEGBAKE_leaf" in leaf["extensions"]
    assert _glb_image(glb, doc, doc["textures"][leaf["pbrMetallicRoughness"][
        "baseColorTexture"]["index"]]["source"]) == png
    report = json.loads(out)
    by = {m["name"]: m for m in report["materials"]}
    assert by["bark"]["textures"]["base_color"]["provenance"] == "input"
    assert by["leaf"]["textures"]["base_color"]["provenance"] == "input"
    assert by["leaf"]["textures"]["normal"]["provenance"] == "generated"
    # the bundled viewer applies the colour map's KHR_texture_transform to the UVs
    from vegbake.viewer.gltf import load_scene

    scene = load_scene(glb)
    raw = scene.primitives[0]
    from vegbake.io.gltf_data import GltfData

    gd = GltfData.open(glb)
    uv0 = gd.accessor(prims[0]["attributes"]["TEXCOORD_0"], as_float=True)
    assert np.allclose(raw.uvs, uv0 * [1.0, 0.25] + [0.0, 0.25], atol=1e-6)
    # inspect reads the same from the file
    code, out, err = run_cli(["inspect", str(glb), "--json"])
    assert code == 0, err
    got = {m["name"]: m for m in json.loads(out)["materials"]}
    assert got["bark"]["textures"]["base_color"] == {"provenance": "input", "image": "bark.jpg"}
    assert got["bark2"]["textures"]["base_color"]["provenance"] == "input"
    assert got["leaf"]["textures"]["hl2"]["provenance"] == "generated"
    assert got["leaf"]["textures"]["base_color"]["image"] == "leaf.png"


@pytest.mark.parametrize("case", ["missing", "truncated", "not_image", "huge"])
def test_bad_texture_is_one_line_with_fallback_and_strict_is_exit_2(small_obj, tmp_path, case):
    from PIL import Image

    jpg = _jpeg(tmp_path / "good.jpg")
    _leaf_png(tmp_path / "leaf.png")
    bad = tmp_path / "bark.jpg"
    if case == "truncated":
        bad.write_bytes(jpg[: len(jpg) // 2])
    elif case == "not_image":
        bad.write_text("this is not a picture\n")
    elif case == "huge":
        Image.new("L", (16385, 8)).save(bad, "PNG")
    obj = _textured(small_obj, tmp_path, "newmtl bark\nmap_Kd bark.jpg\nnewmtl leaf\nmap_Kd leaf.png\n")
    out = tmp_path / "o.glb"
    code, _, err = run_cli(["build", str(obj), "-o", str(out), "--no-ao", "--leaf-size", "32"])
    assert code == 0, err
    lines = [ln for ln in err.splitlines() if "bark.jpg" in ln]
    assert len(lines) == 1, err
    assert "material 'bark' map_Kd" in lines[0] and "procedural bark" in lines[0]
    assert {"missing": "not found", "truncated": "truncated", "not_image": "not an image",
            "huge": "16384"}[case] in lines[0]
    out.unlink()
    code, _, err = run_cli(["build", str(obj), "-o", str(out), "--no-ao", "--leaf-size", "32",
                            "--strict-textures"])
    assert code == 2 and not out.exists()
    assert len(err.strip().splitlines()) == 1 and "bark.jpg" in err and "Traceback" not in err


def test_inspect_says_procedural_for_an_input_without_textures(small_obj, tmp_path):
    out = tmp_path / "o.glb"
    code, _, err = run_cli(["build", str(small_obj), "-o", str(out), "--no-ao", "--leaf-size", "32"])
    assert code == 0, err
    code, text, _ = run_cli(["inspect", str(out), "--json"])
    mats = {m["name"]: m for m in json.loads(text)["materials"]}
    assert mats["bark"]["source"] == "procedural" and mats["leaves"]["source"] == "procedural"
    assert mats["bark"]["textures"]["base_color"]["provenance"] == "generated"
    code, text, _ = run_cli(["inspect", str(out)])
    assert "material bark (procedural): base_color generated" in text


# --------------------------------------------------------------------------- glTF input

def test_gltf_materials_keep_bytes_transform_and_sampler(small_obj, tmp_path):
    """A glTF input's PBR materials (image in the GLB, KHR_texture_transform, sampler,
    factors) go out unchanged; a texture on TEXCOORD_1 is refused with one line."""
    from gltf_make import Doc

    from vegbake.io.load import load_tree

    jpg = _jpeg(tmp_path / "bark.jpg")
    png = _leaf_png(tmp_path / "leaf.png")
    tree = load_tree(small_obj)
    d = Doc()
    img_j = d.view(jpg)
    img_p = d.view(png)
    d.json["images"] = [{"bufferView": img_j, "mimeType": "image/jpeg", "name": "barkjpg"},
                        {"bufferView": img_p, "mimeType": "image/png", "name": "leafpng"}]
    d.json["samplers"] = [{"magFilter": 9728, "minFilter": 9728, "wrapS": 33648, "wrapT": 10497}]
    d.json["textures"] = [{"source": 0, "sampler": 0}, {"source": 1}]
    tt = {"KHR_texture_transform": {"offset": [0.25, 0.5], "scale": [2.0, 3.0], "rotation": 0.5}}
    d.json["materials"] = [
        {"name": "bark", "pbrMetallicRoughness": {"baseColorFactor": [0.9, 0.8, 0.7, 1.0],
                                                  "baseColorTexture": {"index": 0, "extensions": tt},
                                                  "metallicFactor": 0.0, "roughnessFactor": 0.7},
         "occlusionTexture": {"index": 0, "texCoord": 1},
         "extensions": {"KHR_materials_specular": {"specularFactor": 0.25,
                                                   "specularColorFactor": [1.0, 0.5, 0.5]}}},
        {"name": "leaf", "pbrMetallicRoughness": {"baseColorTexture": {"index": 1}}}]
    d.json["extensionsUsed"] = ["KHR_texture_transform"]
    for mesh, mat in ((tree.trunk, 0), (tree.leaves, 1)):
        attrs = {"POSITION": d.accessor(mesh.positions.astype(np.float32), minmax=True),
                 "NORMAL": d.accessor(mesh.normals.astype(np.float32)),
                 "TEXCOORD_0": d.accessor(mesh.uvs.astype(np.float32))}
        m = d.mesh(mesh.name, [{"attributes": attrs, "material": mat,
                                "indices": d.accessor(mesh.faces.astype(np.uint32).reshape(-1))}])
        d.node("trunk" if mat == 0 else "leaves", mesh=m)
    src = tmp_path / "in.glb"
    src.write_bytes(d.glb())
    out = tmp_path / "out.glb"
    code, _, err = run_cli(["build", str(src), "-o", str(out), "--no-ao", "--leaf-size", "32"])
    assert code == 0, err
    assert "TEXCOORD_1" in err and "occlusionTexture" in err
    doc = gltf_json(out)
    bark = doc["materials"][doc["meshes"][0]["primitives"][0]["material"]]
    pbr = bark["pbrMetallicRoughness"]
    assert pbr["baseColorFactor"] == [0.9, 0.8, 0.7, 1.0] and pbr["roughnessFactor"] == 0.7
    info = pbr["baseColorTexture"]
    assert info["extensions"]["KHR_texture_transform"] == tt["KHR_texture_transform"]
    tex = doc["textures"][info["index"]]
    assert doc["samplers"][tex["sampler"]] == {"magFilter": 9728, "minFilter": 9728,
                                               "wrapS": 33648, "wrapT": 10497}
    assert _glb_image(out, doc, tex["source"]) == jpg
    assert "occlusionTexture" not in bark
    assert bark["extensions"]["KHR_materials_specular"] == {"specularFactor": 0.25,
                                                           "specularColorFactor": [1.0, 0.5, 0.5]}
    assert "KHR_materials_specular" in doc["extensionsUsed"]
    leaf = doc["materials"][doc["meshes"][0]["primitives"][1]["material"]]
    assert _glb_image(out, doc, doc["textures"][leaf["pbrMetallicRoughness"]["baseColorTexture"][
        "index"]]["source"]) == png


# --------------------------------------------------------------------------- leaves

def test_two_leaf_materials_two_primitives_each_with_its_own_hl2(small_obj, tmp_path):
    from PIL import Image

    _leaf_png(tmp_path / "leaf.png")
    a = np.asarray(Image.open(tmp_path / "leaf.png")).copy()
    a[..., 0], a[..., 1], a[..., 2] = 150, 120, 20  # an autumn leaf: yellow-brown
    Image.fromarray(a, "RGBA").save(tmp_path / "leaf2.png")
    text = small_obj.read_text()
    lines, n, in_leaves = [], 0, False
    for line in text.splitlines():
        if line.startswith("o "):
            in_leaves = "lea" in line.lower()
        if in_leaves and line.startswith("f "):
            n += 1
            if n % 100 == 1:
                lines.append("usemtl leaf" if (n // 100) % 2 == 0 else "usemtl leaf2")
        lines.append(line)
    obj = tmp_path / "tree.obj"
    obj.write_text("\n".join(lines).replace(f"mtllib {small_obj.with_suffix('.mtl').name}",
                                            "mtllib tree.mtl") + "\n")
    (tmp_path / "tree.mtl").write_text("newmtl leaf\nmap_Kd leaf.png\nnewmtl leaf2\nmap_Kd leaf2.png\n")
    out = tmp_path / "out.glb"
    code, _, err = run_cli(["build", str(obj), "-o", str(out), "--no-ao", "--leaf-size", "32"])
    assert code == 0, err
    doc = gltf_json(out)
    prims = doc["meshes"][0]["primitives"]
    names = [doc["materials"][p["material"]]["name"] for p in prims]
    assert names == ["bark", "leaf", "leaf2"]
    assert doc["extensions"]["VEGBAKE_wind"]["primitives"]["leavesAll"] == [[0, 1], [0, 2]]
    exts = [doc["materials"][p["material"]]["extensions"]["VEGBAKE_leaf"] for p in prims[1:]]
    assert exts[0]["hl2Texture"]["index"] != exts[1]["hl2Texture"]["index"]
    # the transmitted colour follows each leaf's own albedo: the autumn leaf's is redder
    t = [e["optics"]["translucency_color_mean"] for e in exts]
    assert t[1][0] / t[1][1] > 2 * (t[0][0] / t[0][1])


def test_leaf_estimate_from_a_known_image():
    """Thickness falls toward the margin, a light vein is thicker, normals come from the
    height, the translucency follows the albedo through PROSPECT."""
    from vegbake.bake.leafestimate import estimate_leaf_inputs, fit_pigments
    from vegbake.bake.optics import LeafBiochemistry, leaf_optics, linear_to_srgb

    n = 128
    y, x = np.mgrid[0:n, 0:n] + 0.5
    inside = ((x - 64) / 40) ** 2 + ((y - 64) / 56) ** 2 < 1
    rgba = np.zeros((n, n, 4), np.float32)
    # a leaf PROSPECT can make: twice the reflectance of a leaf with 30 ug/cm2 chlorophyll
    lam = 2 * np.array(leaf_optics(LeafBiochemistry(cab=30.0)).reflectance_rgb)
    rgba[..., :3] = linear_to_srgb(lam)
    vein = inside & (np.abs(x - 64) < 1.5)
    rgba[vein, :3] = linear_to_srgb(1.6 * lam)
    rgba[..., 3] = inside
    est = estimate_leaf_inputs(rgba, size=128, extent_mm=60.0)
    th = est["thickness"]
    assert np.all(th[~inside] == 0) and np.all(th[inside] > 0.15)
    # lamina (off the vein): thickest at the medial line, thinnest at the margin
    row = 64
    lam = th[row, :60][inside[row, :60]]
    assert lam[-1] > lam[0] and np.all(np.diff(lam) >= -1e-6)
    assert th[row, 64] > th[row, 58] + 0.15  # the light vein is thicker by the vein term
    # normals: unit, flat at the centre of the lamina, tilted at the vein's flanks
    fn = est["front_normal"]
    assert np.allclose(np.linalg.norm(fn, axis=-1), 1, atol=1e-5)
    assert fn[40, 40, 2] > 0.999 and abs(fn[row, 62, 0]) > 0.05
    # the back height carries the vein (veins stand out on the underside)
    assert est["back_height"][row, 64] > est["front_height"][row, 64]
    # translucency = albedo x T/R of the fitted leaf: its chromaticity is PROSPECT's T colour
    fit = est["fit"]
    r, t = np.array(fit["reflectance_rgb"]), np.clip(np.array(fit["transmittance_rgb"]), 0, None)
    tr = est["translucency"][40, 40]
    alb = est["albedo"][40, 40]
    assert np.allclose(tr, np.clip(alb * t / r, 0, 1), rtol=1e-4)
    # the fit reproduces the albedo's chromaticity, and a default leaf fits near the default
    m = np.array(fit["albedo_mean"])
    assert np.allclose(r / r.sum(), m / m.sum(), atol=2e-3) and fit["residual"] < 0.02
    assert 20 < fit["cab"] < 40
    ref = np.array(leaf_optics(LeafBiochemistry()).reflectance_rgb)
    bio, r2, _, res = fit_pigments(ref)
    assert res < 1e-3 and abs(bio.cab - 40) < 8


def test_atlas_sub_rectangles_get_their_own_thickness():
    """Two leaf shapes in one texture (an atlas): each is its own leaf in the estimate (its
    thickness falls toward its own margin), in the image's UV space."""
    from vegbake.bake.leafestimate import estimate_leaf_inputs

    n = 128
    y, x = np.mgrid[0:n, 0:n] + 0.5
    left = ((x - 32) / 24) ** 2 + ((y - 64) / 50) ** 2 < 1
    right = ((x - 96) / 12) ** 2 + ((y - 64) / 30) ** 2 < 1
    rgba = np.zeros((n, n, 4), np.float32)
    rgba[..., :3] = (0.2, 0.45, 0.1)
    rgba[..., 3] = left | right
    est = estimate_leaf_inputs(rgba, size=64, extent_mm=100.0)
    th = est["thickness"]
    mask = est["alpha"] > 0.5
    assert mask[:, :32].any() and mask[:, 32:].any()
    # both centres reach the full lamina thickness although the right leaf is narrower
    assert th[32, 16] == pytest.approx(th[32, 48], rel=0.02)
    assert th[32, 48] > th[32, 43] > 0


def test_leaf_bake_accepts_a_colour_plus_alpha_image_alone(tmp_path):
    from vegbake.bake.leafset import read_leaf_bake

    _leaf_png(tmp_path / "leaf.png", size=96)
    code, _, err = run_cli(["leaf", "bake", str(tmp_path / "set"), "--albedo",
                            str(tmp_path / "leaf.png"), "--size", "48", "-q"])
    assert code == 0, err
    bake = read_leaf_bake(tmp_path / "set")
    assert bake.size == 48
    mask = bake.images["front_albedo"][..., 3] > 0.5
    assert 0.3 < mask.mean() < 0.6  # the ellipse's cutout
    assert bake.params["estimate"]["thickness"].startswith("d_ref")
    empty = bake.images["front_albedo"][..., 3] == 0
    assert (bake.images["thickness"][mask] > 0).all() and (bake.images["thickness"][empty] == 0).all()
    # without alpha: one line naming the fix
    _jpeg(tmp_path / "flat.jpg")
    code, _, err = run_cli(["leaf", "bake", str(tmp_path / "set2"), "--albedo",
                            str(tmp_path / "flat.jpg")])
    assert code == 2 and "--opacity" in err and len(err.strip().splitlines()) == 1


def test_separate_opacity_map_becomes_the_base_colour_alpha(small_obj, tmp_path):
    """MTL map_Kd (a JPEG, no alpha) + map_d (a grey cutout): the leaf's base colour is one
    RGBA PNG, the JPEG's pixels with the cutout as alpha; MASK works in any engine."""
    from PIL import Image

    from vegbake.io.textures import decode, load_image

    _jpeg(tmp_path / "leafc.jpg", rgb=(60, 120, 40), size=64)
    _leaf_png(tmp_path / "shape.png")
    a = np.asarray(Image.open(tmp_path / "shape.png"))[..., 3]
    Image.fromarray(a, "L").save(tmp_path / "cut.png")
    obj = _textured(small_obj, tmp_path, "newmtl bark\nKd 0.4 0.3 0.2\n"
                    "newmtl leaf\nmap_Kd leafc.jpg\nmap_d cut.png\n")
    out = tmp_path / "o.glb"
    code, _, err = run_cli(["build", str(obj), "-o", str(out), "--no-ao", "--leaf-size", "32"])
    assert code == 0, err
    doc = gltf_json(out)
    leaf = next(m for m in doc["materials"] if m["name"] == "leaf")
    png = _glb_image(out, doc, doc["textures"][leaf["pbrMetallicRoughness"]["baseColorTexture"][
        "index"]]["source"])
    from vegbake.io.textures import image_from_bytes

    img, problem = image_from_bytes(png, "x")
    assert problem is None and img.mime == "image/png"
    px = decode(img)
    src, _ = load_image(tmp_path / "leafc.jpg", what="x")
    assert np.array_equal(px[..., :3], decode(src)) and np.array_equal(px[..., 3], a / 255.0)
    assert leaf["extras"]["vegbake_textures"]["base_color"]["provenance"] == "converted"
    # the bark had no texture: vegbake's procedural bark, as before
    bark = next(m for m in doc["materials"] if m["name"] == "bark")
    assert "extras" not in bark


def test_webp_leaf_and_tga_bark(small_obj, tmp_path):
    """A WebP leaf stays the same WebP (EXT_texture_webp, validator-clean); a TGA bark, which
    glTF cannot hold, becomes a PNG of the same pixels (provenance converted)."""
    from PIL import Image

    from validator import problems, validate
    from vegbake.io.textures import decode, image_from_bytes

    _leaf_png(tmp_path / "leaf.png")
    Image.open(tmp_path / "leaf.png").save(tmp_path / "leaf.webp", "WEBP", lossless=True)
    webp = (tmp_path / "leaf.webp").read_bytes()
    rng = np.random.default_rng(5)
    bark = rng.integers(0, 255, (32, 32, 3), np.uint8)
    Image.fromarray(bark).save(tmp_path / "bark.tga")
    obj = _textured(small_obj, tmp_path, "newmtl bark\nmap_Kd bark.tga\nnewmtl leaf\nmap_Kd leaf.webp\n")
    out = tmp_path / "o.glb"
    code, _, err = run_cli(["build", str(obj), "-o", str(out), "--no-ao", "--leaf-size", "32"])
    assert code == 0, err
    doc = gltf_json(out)
    assert "EXT_texture_webp" in doc["extensionsUsed"]
    leaf = next(m for m in doc["materials"] if m["name"] == "leaf")
    tex = doc["textures"][leaf["pbrMetallicRoughness"]["baseColorTexture"]["index"]]
    src = tex["extensions"]["EXT_texture_webp"]["source"]
    assert doc["images"][src]["mimeType"] == "image/webp" and _glb_image(out, doc, src) == webp
    b = next(m for m in doc["materials"] if m["name"] == "bark")
    btex = doc["textures"][b["pbrMetallicRoughness"]["baseColorTexture"]["index"]]
    png, _ = image_from_bytes(_glb_image(out, doc, btex["source"]), "x")
    assert png.mime == "image/png" and np.array_equal(decode(png), bark / np.float32(255))
    assert doc["extensionsRequired"] == ["EXT_texture_webp"]  # no PNG fallback
    report = validate(out)[0]
    assert problems(report) == [], problems(report)
    # vegbake reads its own file back, and the bundled viewer decodes the WebP
    from vegbake.io.load import load_tree
    from vegbake.viewer.gltf import load_scene

    assert load_tree(out).leaves is not None
    leafprim = next(p for p in load_scene(out).primitives if p.material.name == "leaf")
    alpha = leafprim.material.albedo[..., 3]
    assert np.array_equal(alpha > 0.5, np.asarray(Image.open(tmp_path / "leaf.png"))[..., 3] > 127)


def test_a_texture_outside_the_model_folder_is_refused_unless_allowed(small_obj, tmp_path):
    """Texture names go through the shared confinement (vegbake/io/resources.py)."""
    d = tmp_path / "model"
    d.mkdir()
    jpg = _jpeg(tmp_path / "outside.jpg")
    _leaf_png(d / "leaf.png")
    obj = _textured(small_obj, d, "newmtl bark\nmap_Kd ../outside.jpg\nnewmtl leaf\nmap_Kd leaf.png\n")
    out = d / "o.glb"
    code, _, err = run_cli(["build", str(obj), "-o", str(out), "--no-ao", "--leaf-size", "32"])
    assert code == 2 and not out.exists() and "outside.jpg" in err and "Traceback" not in err
    code, _, err = run_cli(["build", str(obj), "-o", str(out), "--no-ao", "--leaf-size", "32",
                            "--allow-outside-resources"])
    assert code == 0, err
    doc = gltf_json(out)
    assert jpg in [_glb_image(out, doc, i) for i in range(len(doc["images"]))]
