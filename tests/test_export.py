"""glTF export: validator-clean on every preset, byte-identical, readable as specified."""

import json
import struct

import numpy as np
import pytest

from validator import problems, validate
from vegbake.bake.stages import BakeOptions
from vegbake.cli.build import build_tree, export_tree
from vegbake.examples import PRESETS, write_example
from vegbake.io.gltf_write import branch_texture, write_glb_bytes
from vegbake.pipeline import Context
from vegbake.wind.stage import WindOptions


def read_glb(data: bytes):
    magic, version, total = struct.unpack_from("<4sII", data)
    assert magic == b"glTF" and version == 2 and total == len(data)
    jlen, jtype = struct.unpack_from("<I4s", data, 12)
    doc = json.loads(data[20:20 + jlen])
    blen, btype = struct.unpack_from("<I4s", data, 20 + jlen)
    assert jtype == b"JSON" and btype == b"BIN\x00"
    return doc, data[28 + jlen:28 + jlen + blen]


def accessor(doc, blob, i):
    a = doc["accessors"][i]
    v = doc["bufferViews"][a["bufferView"]]
    dt = {5126: np.float32, 5121: np.uint8, 5122: np.int16, 5123: np.uint16,
          5125: np.uint32}[a["componentType"]]
    n = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[a["type"]]
    arr = np.frombuffer(blob, dt, a["count"] * n, v["byteOffset"] + a.get("byteOffset", 0))
    if a.get("normalized"):
        arr = (arr / float(np.iinfo(dt).max)).astype(np.float32)
    return arr.reshape(a["count"], n) if n > 1 else arr


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Every preset built (bakes on for the small ones, off for paper to keep CI short)."""
    d = tmp_path_factory.mktemp("presets")
    out = {}
    for name in sorted(PRESETS):
        obj, _ = write_example(d / f"{name}.obj", name, 0)
        bakes = BakeOptions(ao=name != "paper", hl2=True, leaf_size=128, ao_rays=16)
        ctx = Context(verbosity=0)
        tree = build_tree(obj, wind_opts=WindOptions(noise_size=64), bake=bakes, ctx=ctx)
        glb = d / f"{name}.glb"
        export_tree(tree, glb, "glb", ctx)
        out[name] = (tree, glb)
    return out


def test_validator_reports_no_errors_or_warnings_on_every_preset(built):
    reports = validate(*[glb for _, glb in built.values()])
    assert len(reports) == len(PRESETS)
    for rep in reports:
        assert rep["issues"]["numErrors"] == 0, problems(rep)
        assert rep["issues"]["numWarnings"] == 0, problems(rep)
        # power-of-two branch texture and table: no NPOT info (it was 560x1 on the oak)
        npot = [m for m in rep["issues"]["messages"] if m["code"] == "IMAGE_NPOT_DIMENSIONS"]
        assert npot == [], npot


def test_gltf_with_bin_validates_too(built, tmp_path):
    tree, _ = built["small"]
    ctx = Context(verbosity=0)
    written = export_tree(tree, tmp_path / "small.gltf", "gltf", ctx)
    assert sorted(p[-4:] for p in written) == [".bin", "gltf"]
    rep = validate(tmp_path / "small.gltf")[0]
    assert rep["issues"]["numErrors"] == 0 and rep["issues"]["numWarnings"] == 0, problems(rep)


def test_file_holds_exactly_the_tree(built):
    tree, glb = built["demo"]
    doc, blob = read_glb(glb.read_bytes())
    ext = doc["extensions"]["VEGBAKE_wind"]
    assert ext["version"] == 1 and ext["levels"] == tree.wind.levels
    assert ext["rows"] == len(tree.wind.table)
    bark, leaves = doc["meshes"][0]["primitives"]
    w = accessor(doc, blob, bark["attributes"]["_VEGBAKE_WIND_WEIGHTS"])
    np.testing.assert_array_equal(w, tree.wind.weights)
    rows = accessor(doc, blob, bark["attributes"]["_VEGBAKE_WIND_ROWS"])
    assert rows.dtype == np.float32  # the default survives DCC importers; -1 is "none"
    np.testing.assert_array_equal(rows, tree.wind.rows)
    uv = accessor(doc, blob, bark["attributes"]["TEXCOORD_0"])
    np.testing.assert_allclose(uv, tree.trunk.uvs, atol=0.5 / 65535)
    ao = accessor(doc, blob, bark["attributes"]["COLOR_0"])
    np.testing.assert_allclose(ao[:, :3], tree.ao.trunk, atol=0.5 / 255 + 1e-7)
    pos = accessor(doc, blob, bark["attributes"]["POSITION"])
    np.testing.assert_allclose(pos, tree.trunk.positions, atol=1e-6)
    idx = accessor(doc, blob, bark["indices"]).reshape(-1, 3)
    np.testing.assert_array_equal(idx, tree.trunk.faces)
    piv = accessor(doc, blob, leaves["attributes"]["_VEGBAKE_LEAF_PIVOT"])
    np.testing.assert_array_equal(piv, tree.wind.leaf_pivot)
    lay = ext["branchTableLayout"]
    table = accessor(doc, blob, ext["branchTable"])
    assert table.shape == (lay["width"] * lay["height"], 4) and lay["width"] <= 2048
    for n in (lay["width"], lay["height"]):
        assert n & (n - 1) == 0  # powers of two: no NPOT texture anywhere
    table = table.reshape(-1, 16)
    np.testing.assert_array_equal(table[:ext["rows"]], tree.wind.table)
    assert not table[ext["rows"]:].any()
    # record r, texel j at (4 (r % recordsPerRow) + j, r // recordsPerRow) of the 2D layout
    img = table.reshape(lay["height"], lay["width"], 4)
    r = ext["rows"] - 1
    np.testing.assert_array_equal(img[r // lay["recordsPerRow"],
                                      4 * (r % lay["recordsPerRow"]) + 2], tree.wind.table[r, 8:12])
    noise = accessor(doc, blob, ext["noiseTexture"]["values"])
    s = ext["noiseTexture"]["size"]
    np.testing.assert_allclose(noise.reshape(s, s, 4)[..., :3],
                               tree.wind.noise / 65535.0 * 2 - 1, atol=1e-7)
    # every custom attribute is VEC4 (one width for Blender), named with a vendor prefix, and
    # never UNSIGNED_INT (forbidden for custom attributes)
    for prim in (bark, leaves):
        for name, i in prim["attributes"].items():
            if name.startswith("_"):
                assert name.startswith("_VEGBAKE_")
                a = doc["accessors"][i]
                assert a["type"] == "VEC4" and a["componentType"] in (5126, 5123, 5121)
    assert "COLOR_0" in bark["attributes"] and "COLOR_0" in leaves["attributes"]
    mat = doc["materials"][leaves["material"]]
    assert mat["alphaMode"] == "MASK" and mat["doubleSided"] is True
    assert "KHR_materials_diffuse_transmission" in mat["extensions"]
    assert "VEGBAKE_leaf" in mat["extensions"]
    assert set(doc["extensionsUsed"]) >= {"VEGBAKE_wind", "VEGBAKE_leaf",
                                          "KHR_materials_diffuse_transmission"}


def test_compact_encoding_holds_the_same_wind(built):
    tree, _ = built["demo"]
    doc, blob = read_glb(write_glb_bytes(tree, compact=True))
    default_doc, default_blob = read_glb(write_glb_bytes(tree))
    assert len(blob) < len(default_blob)
    for prim, ref in zip(doc["meshes"][0]["primitives"], (tree.wind.rows, tree.wind.leaf_rows)):
        rows = accessor(doc, blob, prim["attributes"]["_VEGBAKE_WIND_ROWS"])
        assert rows.dtype == np.uint16  # 8 bytes per vertex; 65535 codes "none"
        np.testing.assert_array_equal(np.where(rows == 65535, -1, rows.astype(np.int64)), ref)
        w = doc["accessors"][prim["attributes"]["_VEGBAKE_WIND_WEIGHTS"]]
        assert w["componentType"] == 5123 and w["normalized"]
    w = accessor(doc, blob, doc["meshes"][0]["primitives"][0]["attributes"]["_VEGBAKE_WIND_WEIGHTS"])
    np.testing.assert_array_equal(w, tree.wind.weights)
    assert "values" not in doc["extensions"]["VEGBAKE_wind"]["noiseTexture"]
    # curve offsets: normalised SHORT x curveScale, the FLOAT file's values to half a step
    scale = np.asarray(doc["extensions"]["VEGBAKE_wind"]["curveScale"])
    step = scale / 32767
    assert scale.shape == (4,) and (scale > 0).all()
    for k, (prim, ref) in enumerate(zip(doc["meshes"][0]["primitives"],
                                        (tree.wind.curve, tree.wind.leaf_curve))):
        dprim = default_doc["meshes"][0]["primitives"][k]
        for j, c in enumerate("XYZ"):
            name = f"_VEGBAKE_WIND_CURVE_{c}"
            acc = doc["accessors"][prim["attributes"][name]]
            assert acc["componentType"] == 5122 and acc["normalized"]
            got = np.maximum(accessor(doc, blob, prim["attributes"][name]), -1.0) * scale
            err = np.abs(got - ref[:, :, j]) / step
            assert err.max() <= 0.5 + 1e-3, (k, c, err.max(), np.unravel_index(err.argmax(), err.shape))
            np.testing.assert_array_equal(accessor(default_doc, default_blob,
                                                   dprim["attributes"][name]), ref[:, :, j])
    assert np.abs(tree.wind.curve).max() > 1e-3 * tree.height     # demo's branches curve


@pytest.mark.parametrize("rows, shape", [(1, (1, 4)), (140, (1, 1024)), (600, (4, 1024)),
                                         (2001, (8, 1024))])
def test_branch_texture_is_power_of_two(rows, shape):
    img, _, _ = branch_texture(np.ones((rows, 16), np.float32))
    assert img.shape[:2] == shape


def test_branch_texture_decodes_to_the_table():
    table = np.random.default_rng(0).normal(size=(600, 16)).astype(np.float32)
    img, scale, offset = branch_texture(table)
    assert img.dtype == np.uint16 and img.shape == (4, 1024, 4)
    rec = img.reshape(-1, 16)[:600]
    dec = rec / 65535.0 * scale + offset
    np.testing.assert_allclose(dec, table, atol=np.max(scale) / 65535)


def test_same_input_same_bytes(built, tmp_path):
    obj, _ = write_example(tmp_path / "a.obj", "small", 0)
    blobs = []
    for _ in range(2):
        tree = build_tree(obj, wind_opts=WindOptions(noise_size=32),
                          bake=BakeOptions(ao=True, leaf_size=64, ao_rays=8),
                          ctx=Context(verbosity=0, seed=3))
        blobs.append(write_glb_bytes(tree))
    assert blobs[0] == blobs[1]
    tree = build_tree(obj, wind_opts=WindOptions(noise_size=32),
                      bake=BakeOptions(ao=True, leaf_size=64, ao_rays=8),
                      ctx=Context(verbosity=0, seed=4))
    assert write_glb_bytes(tree) != blobs[0]


def test_extensions_match_their_json_schemas(built):
    import jsonschema
    from pathlib import Path

    docs = Path(__file__).resolve().parents[1] / "docs" / "schema"
    wind_schema = json.loads((docs / "VEGBAKE_wind.schema.json").read_text())
    leaf_schema = json.loads((docs / "VEGBAKE_leaf.schema.json").read_text())
    for name, (_, glb) in built.items():
        doc, _ = read_glb(glb.read_bytes())
        jsonschema.validate(doc["extensions"]["VEGBAKE_wind"], wind_schema)
        leaf = [m["extensions"]["VEGBAKE_leaf"] for m in doc["materials"]
                if "VEGBAKE_leaf" in m.get("extensions", {})]
        assert len(leaf) == 1, name
        jsonschema.validate(leaf[0], leaf_schema)


def test_curve_offsets_written_where_needed_and_off_on_request(built, tmp_path):
    """--curve-offsets: auto (the default) keeps demo's offsets, since without them its
    branches' pieces would stretch by more than the target (the extension's ``stretch`` says
    by how much); on keeps them unmeasured; off drops them from both primitives, the extension's attributes and
    curveScale, and the file stays valid (schema, validator) and smaller by 48 (FLOAT) / 24
    (--compact) bytes a vertex."""
    import jsonschema
    from pathlib import Path

    from vegbake.wind.stage import wind

    schema = json.loads((Path(__file__).resolve().parents[1] / "docs" / "schema"
                         / "VEGBAKE_wind.schema.json").read_text())
    tree, glb = built["demo"]
    doc, _ = read_glb(glb.read_bytes())
    ext = doc["extensions"]["VEGBAKE_wind"]
    st = ext["stretch"]
    assert st["curveOffsets"] is True and "curve" in ext["attributes"]
    assert st["withoutCurve"] > st["target"] == pytest.approx(0.008)
    on = wind(tree, WindOptions(noise_size=64, curve_offsets="on"), Context(verbosity=0))
    np.testing.assert_array_equal(on.wind.curve, tree.wind.curve)
    assert on.wind.stretch == {"strength": 3.0, "target": 0.008, "curveOffsets": True}
    ctx = Context(verbosity=0)
    off = wind(tree, WindOptions(noise_size=64, curve_offsets="off"), ctx)
    assert off.wind.curve is None and off.wind.leaf_curve is None
    assert ctx.counts["curve_offsets"] is False
    assert "stretch_without_curve" not in ctx.counts          # nothing to measure
    n = tree.trunk.n_vertices + tree.leaves.n_vertices
    for compact, per_vertex in ((False, 48), (True, 24)):
        full = write_glb_bytes(tree, compact=compact)
        small = write_glb_bytes(off, compact=compact)
        doc, blob = read_glb(small)
        ext = doc["extensions"]["VEGBAKE_wind"]
        assert "curve" not in ext["attributes"] and "curveScale" not in ext
        assert ext["stretch"]["curveOffsets"] is False and "withoutCurve" not in ext["stretch"]
        jsonschema.validate(ext, schema)
        for prim in doc["meshes"][0]["primitives"]:
            assert not any(a.startswith("_VEGBAKE_WIND_CURVE") for a in prim["attributes"])
        assert len(read_glb(full)[1]) - len(blob) == pytest.approx(per_vertex * n, abs=64)
    out = tmp_path / "demo_off.glb"
    out.write_bytes(write_glb_bytes(off))
    rep = validate(out)[0]
    assert rep["issues"]["numErrors"] == 0 and rep["issues"]["numWarnings"] == 0, problems(rep)


def test_rgb_leaf_set_reaches_the_file(tmp_path):
    import jsonschema

    from pathlib import Path

    from vegbake.bake.leafset import LeafOptions, make_leaf_bake, write_leaf_bake

    leafdir = tmp_path / "rgbleaf"
    write_leaf_bake(make_leaf_bake(size=32, seed=0, options=LeafOptions(rgb=True)), leafdir)
    obj, _ = write_example(tmp_path / "t.obj", "small", 0)
    tree = build_tree(obj, wind_opts=WindOptions(noise_size=16),
                      bake=BakeOptions(ao=False, leaf_dir=str(leafdir)), ctx=Context(verbosity=0))
    glb = tmp_path / "t.glb"
    export_tree(tree, glb, "glb", Context(verbosity=0))
    doc, _ = read_glb(glb.read_bytes())
    ext = doc["materials"][1]["extensions"]["VEGBAKE_leaf"]
    assert len(ext["hl2TexturesRGB"]) == 3 and len(ext["back"]["hl2TexturesRGB"]) == 3
    schema = json.loads((Path(__file__).resolve().parents[1] / "docs" / "schema"
                         / "VEGBAKE_leaf.schema.json").read_text())
    jsonschema.validate(ext, schema)
    rep = validate(glb)[0]
    assert rep["issues"]["numErrors"] == 0 and rep["issues"]["numWarnings"] == 0, problems(rep)


def test_cli_compact_flag(tmp_path):
    from vegbake.cli import main

    obj, _ = write_example(tmp_path / "small.obj", "small", 0)
    sizes = {}
    for flag in ([], ["--compact"]):
        out = tmp_path / f"small{''.join(flag)}.glb"
        with pytest.raises(SystemExit) as e:
            main(["build", str(obj), "-o", str(out), "--no-ao", "--no-translucency", "-q", *flag])
        assert e.value.code == 0
        doc, blob = read_glb(out.read_bytes())
        rows = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["_VEGBAKE_WIND_ROWS"]]
        assert rows["componentType"] == (5123 if flag else 5126)
        sizes[bool(flag)] = out.stat().st_size
    assert sizes[True] < sizes[False]
