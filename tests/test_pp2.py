"""Unreal Pivot Painter 2 (``vegbake build --pp2``): a numpy port of Unreal's PP2 material
functions reads the two EXR textures and the TEXCOORD_1 element back to the pivots, axes,
extents and parents of the file's own branch table, within 16-bit float rounding, and its
four-level parent walk (PivotPainter2FoliageShader) gives every vertex the file's rows.

The port follows Epic's documentation of the functions (docs/engines.md, "Unreal"):
``ms_PivotPainter2_CalculateMeshElementIndex`` (UV -> element), ``..._UnpackIntegerAsFloat``
(half bits - 1024), ``..._ReturnParentTextureInfo`` (parent texel, "is child"),
``..._Decode8BitAlphaAxisExtent`` (A * 2048 cm) and the position/axis decodes (RGB in
Unreal's local frame, cm; RGB * 2 - 1)."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from clirun import run_cli
from consumers import ROOT, example_tree, has_node_module, node

OpenImageIO = pytest.importorskip("OpenImageIO")


# ------------------------------------------------------------------ the port of Unreal's decode
def read_texture(path):
    """An EXR as Unreal samples it: (h, w, 4) float32 (half -> float is exact)."""
    inp = OpenImageIO.ImageInput.open(str(path))
    assert inp is not None, OpenImageIO.geterror()
    spec = inp.spec()
    assert spec.format == OpenImageIO.HALF and spec.nchannels == 4
    px = inp.read_image(OpenImageIO.FLOAT)
    inp.close()
    return np.asarray(px, np.float32).reshape(spec.height, spec.width, 4)


def calculate_mesh_element_index(uv, w, h):
    """ms_PivotPainter2_CalculateMeshElementIndex: the element of a UV (texel row-major)."""
    uv = np.asarray(uv, np.float64)
    return (np.floor(uv[:, 0] * w) + np.floor(uv[:, 1] * h) * w).astype(np.int64)


def unpack_integer_as_float(a):
    """ms_PivotPainter2_UnpackIntegerAsFloat: float32 sample -> its half bits - 1024."""
    bits = np.asarray(a, np.float32).view(np.uint32).astype(np.int64)
    sign = (bits >> 16) & 0x8000
    exp = (((bits >> 23) & 0xFF) - 127 + 15) << 10
    mant = (bits >> 13) & 0x3FF
    return (sign | exp | mant) - 1024


def return_parent_texture_info(parent, index, w, h):
    """ms_PivotPainter2_ReturnParentTextureInfo: the parent's texel centre, and 'is child'."""
    uv = np.stack([(parent % w + 0.5) / w, (parent // w + 0.5) / h], axis=1)
    return uv, parent != index


def sample(tex, uv):
    """A nearest-filtered texture fetch at ``uv`` (PP2 textures are point sampled)."""
    h, w = tex.shape[:2]
    x = np.clip(np.floor(uv[:, 0] * w).astype(np.int64), 0, w - 1)
    y = np.clip(np.floor(uv[:, 1] * h).astype(np.int64), 0, h - 1)
    return tex[y, x]


def decode_8bit_alpha_axis_extent(a):
    """ms_PivotPainter2_Decode8BitAlphaAxisExtent: alpha -> extent, cm (8..2048)."""
    return np.asarray(a, np.float64) * 2048.0


def foliage_hierarchy(tex1, uv, levels=4):
    """The PivotPainter2FoliageShader's walk: from a vertex's element up its parents, at most
    four levels; returns (n, 4) elements root first (-1 past the vertex's depth)."""
    h, w = tex1.shape[:2]
    index = calculate_mesh_element_index(uv, w, h)
    chain = [index]
    alive = np.ones(len(index), bool)
    for _ in range(levels - 1):
        parent = unpack_integer_as_float(sample(tex1, element_uv(chain[-1], w, h))[:, 3])
        _, child = return_parent_texture_info(parent, chain[-1], w, h)
        alive &= child
        chain.append(np.where(alive, parent, -1))
    chain = np.stack(chain, axis=1)
    depth = (chain >= 0).sum(axis=1)
    out = np.full_like(chain, -1)
    for d in range(1, levels + 1):  # reverse each chain of length d: root first
        m = depth == d
        out[m, :d] = chain[m, :d][:, ::-1]
    return out


def element_uv(e, w, h):
    return np.stack([(e % w + 0.5) / w, (e // w + 0.5) / h], axis=1)


def to_unreal(v, scale=1.0):
    return np.asarray(v, np.float64)[..., [0, 2, 1]] * scale


# ------------------------------------------------------------------ the file's own data
@pytest.fixture(scope="module")
def built(tmp_path_factory):
    from vegbake.io.gltf_data import GltfData

    d = tmp_path_factory.mktemp("pp2")
    glb = example_tree(d, extra=("--pp2",))
    g = GltfData.open(glb)
    ext = g.json["extensions"]["VEGBAKE_wind"]
    table = g.accessor(ext["branchTable"], as_float=True).reshape(-1, 16)[:ext["rows"]]
    prims = {}
    for name, (mi, pi) in ext["primitives"].items():
        attrs = g.json["meshes"][mi]["primitives"][pi]["attributes"]
        prims[name] = {"uv": g.accessor(attrs["TEXCOORD_1"], as_float=True),
                       "rows": np.rint(g.accessor(attrs["_VEGBAKE_WIND_ROWS"],
                                                  as_float=True)).astype(np.int64)}
    return {"glb": glb, "dir": d, "table": table.astype(np.float64), "prims": prims,
            "height": float(ext["height"]), "levels": int(ext["levels"]),
            "tex1": read_texture(d / "small_pp2_pivot_index.exr"),
            "tex2": read_texture(d / "small_pp2_xvector_extent.exr")}


def _half(x):
    return np.asarray(x, np.float64).astype(np.float16).astype(np.float64)


def test_textures_are_pp2_sized_and_cover_every_row(built):
    from vegbake.io.pp2 import texture_size

    r = len(built["table"])
    h, w = built["tex1"].shape[:2]
    assert built["tex2"].shape == built["tex1"].shape
    assert (w, h) == texture_size(r) and w * h >= r
    assert texture_size(12) == (6, 2) and texture_size(7) == (4, 2)   # the MAXScript's search
    assert texture_size(1009) == (33, 31)                             # a prime: sqrt layout


def test_decode_gives_the_branch_tables_pivots_axes_and_extents(built):
    t, tex1, tex2 = built["table"], built["tex1"], built["tex2"]
    r = len(t)
    h, w = tex1.shape[:2]
    at = element_uv(np.arange(r), w, h)
    base, length, up, right = t[:, 4:7], t[:, 7], t[:, 8:11], t[:, 12:15]
    axis = np.cross(right, up)
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    # pivot: Unreal local cm; exactly the half float of 100 (x, z, y)
    pivot = sample(tex1, at)[:, :3].astype(np.float64)
    np.testing.assert_array_equal(pivot, _half(to_unreal(base, 100.0)))
    back = pivot[:, [0, 2, 1]] / 100.0  # to glTF metres
    err = np.abs(back - base).max()
    assert err <= 2.0 ** -11 * max(np.abs(base).max(), 1.0), err   # 16-bit float rounding
    # X vector: RGB * 2 - 1
    xv = sample(tex2, at)[:, :3].astype(np.float64) * 2.0 - 1.0
    np.testing.assert_array_equal(xv, _half((to_unreal(axis) + 1.0) / 2.0) * 2.0 - 1.0)
    assert np.abs(xv - to_unreal(axis)).max() <= 2.0 ** -11
    # X extent (8-bit layout in a half texture): A * 2048 cm, clipped to 8..2048 cm
    ext = decode_8bit_alpha_axis_extent(sample(tex2, at)[:, 3])
    want = np.clip(length * 100.0, 8.0, 2048.0)
    assert np.abs(ext - want).max() <= 2.0 ** -11 * want.max()
    inside = (length * 100.0 >= 8.0) & (length * 100.0 <= 2048.0)
    assert inside.mean() > 0.9   # the small preset's branches lie in PP2's extent range
    assert np.abs(ext[inside] / 100.0 - length[inside]).max() <= 2.0 ** -11 * length.max()


def test_parent_walk_gives_every_vertex_its_rows(built):
    """Unreal's four-level walk from TEXCOORD_1 reaches, root first, the rows of
    _VEGBAKE_WIND_ROWS at every bark and leaf vertex."""
    deepest = built["levels"] - 1
    assert deepest >= 2
    for name, p in built["prims"].items():
        walk = foliage_hierarchy(built["tex1"], p["uv"])
        rows = p["rows"]
        np.testing.assert_array_equal(walk, np.where(rows >= 0, rows, -1), err_msg=name)
        assert (walk[:, deepest] >= 0).any()   # every level with data occurs


def test_uvs_are_texel_centres(built):
    h, w = built["tex1"].shape[:2]
    for p in built["prims"].values():
        uv = p["uv"].astype(np.float64)
        e = calculate_mesh_element_index(uv, w, h)
        np.testing.assert_array_equal(uv, element_uv(e, w, h).astype(np.float32))


def test_validator_and_gltf_transform_accept_texcoord_1(built, tmp_path):
    from validator import problems, validate

    rep = validate(built["glb"])[0]
    assert problems(rep) == []
    if not (node() and has_node_module("@gltf-transform/cli")):
        pytest.skip("node and @gltf-transform/cli are needed (npm ci)")
    out = tmp_path / "copy.glb"
    cli = ROOT / "node_modules/@gltf-transform/cli/bin/cli.js"
    proc = subprocess.run([node(), str(cli), "copy", str(built["glb"]), str(out), "--config",
                           str(ROOT / "js/gltf-transform/gltf-transform.config.mjs")],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    from vegbake.io.gltf_data import GltfData

    g = GltfData.open(out)
    ext = g.json["extensions"]["VEGBAKE_wind"]
    for name, (mi, pi) in ext["primitives"].items():
        attrs = g.json["meshes"][mi]["primitives"][pi]["attributes"]
        np.testing.assert_array_equal(g.accessor(attrs["TEXCOORD_1"], as_float=True),
                                      built["prims"][name]["uv"])
    assert problems(validate(out)[0]) == []


def test_exr_bytes_are_deterministic(built):
    from vegbake.io.pp2 import encode_exr

    a = (built["tex1"]).astype(np.float16)
    assert encode_exr(a) == encode_exr(a) == (built["dir"] / "small_pp2_pivot_index.exr").read_bytes()


def test_pp2_with_lods_is_refused_in_one_line(tmp_path):
    obj = tmp_path / "t.obj"
    code, _, _ = run_cli(["example", str(obj), "--preset", "bush", "-q"])
    assert code == 0
    code, out, err = run_cli(["build", str(obj), "-o", str(tmp_path / "t.glb"), "--pp2",
                              "--lods", "2"])
    assert code == 2 and "--pp2" in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "t.glb").exists() and not list(tmp_path.glob("*.exr"))
    json.dumps(out)


def test_rebuild_overwrites_its_own_textures_but_not_foreign_ones(built, tmp_path):
    """The EXRs say Software = "vegbake --pp2", so a rebuild replaces them (it was refused:
    "the derived file exists and was not written by vegbake"); another file there is kept."""
    from vegbake.io.outputs import written_by_vegbake

    for suffix in ("_pp2_pivot_index.exr", "_pp2_xvector_extent.exr"):
        assert written_by_vegbake(built["dir"] / f"small{suffix}")
    src = built["dir"] / "small.obj"
    foreign = tmp_path / "t_pp2_xvector_extent.exr"
    foreign.write_bytes(b"v/1\x01not ours")
    code, _, err = run_cli(["build", str(src), "-o", str(tmp_path / "t.glb"), "--pp2", "-q"])
    assert code == 2 and "t_pp2_xvector_extent.exr" in err and "--force" in err, err
    assert len(err.strip().splitlines()) == 1
    assert foreign.read_bytes() == b"v/1\x01not ours" and not (tmp_path / "t.glb").exists()


def test_element_uvs_survive_gltf_transform_optimize(built, tmp_path):
    """optimize --prune-attributes false (plain optimize drops TEXCOORD_1, which no glTF
    material samples: docs/engines.md) quantises TEXCOORD_1 (16-bit normalised) and simplifies
    the bark: every vertex it keeps still walks, in Unreal's decode, to its own rows (texel
    centres are far from the texel edges the quantisation would have to cross)."""
    if not (node() and has_node_module("@gltf-transform/cli")):
        pytest.skip("node and @gltf-transform/cli are needed (npm ci)")
    from vegbake.io.gltf_data import GltfData

    out = tmp_path / "opt.glb"
    cli = ROOT / "node_modules/@gltf-transform/cli/bin/cli.js"
    proc = subprocess.run([node(), str(cli), "optimize", str(built["glb"]), str(out),
                           "--prune-attributes", "false", "--config",
                           str(ROOT / "js/gltf-transform/gltf-transform.config.mjs")],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    g = GltfData.open(out)
    ext = g.json["extensions"]["VEGBAKE_wind"]
    n = 0
    for name, (mi, pi) in ext["primitives"].items():
        attrs = g.json["meshes"][mi]["primitives"][pi]["attributes"]
        uv = g.accessor(attrs["TEXCOORD_1"], as_float=True)
        rows = np.rint(g.accessor(attrs["_VEGBAKE_WIND_ROWS"], as_float=True)).astype(np.int64)
        walk = foliage_hierarchy(built["tex1"], uv)
        np.testing.assert_array_equal(walk, np.where(rows >= 0, rows, -1), err_msg=name)
        n += len(uv)
    assert n > 1000


def test_stale_and_depfile_know_the_textures(built, tmp_path):
    """``vegbake stale`` says a --pp2 output is stale when a texture is missing; a depfile
    names both textures as targets."""
    from vegbake.stamp import stale_reasons

    glb = built["glb"]
    assert stale_reasons(glb) == []
    tex = built["dir"] / "small_pp2_xvector_extent.exr"
    moved = tmp_path / tex.name
    tex.rename(moved)
    try:
        assert stale_reasons(glb) == ["its Pivot Painter 2 texture small_pp2_xvector_extent.exr "
                                      "is missing"]
    finally:
        moved.rename(tex)
    src = built["dir"] / "small.obj"
    out = tmp_path / "d.glb"
    code, _, err = run_cli(["build", str(src), "-o", str(out), "--pp2", "--no-ao",
                            "--leaf-size", "64", "--depfile", "-q"])
    assert code == 0, err
    first = (tmp_path / "d.glb.d").read_text().split(":", 1)[0]
    assert "d_pp2_pivot_index.exr" in first and "d_pp2_xvector_extent.exr" in first, first
