"""Leaf texture sets: procedural make, user bake, files, the AO hooks, the `leaf` CLI."""

import json

import numpy as np
import pytest

from vegbake.bake.hl2 import encode_normals, normals_from_height
from vegbake.bake.leafset import (IMAGE_KEYS, LeafBake, LeafOptions, bake_leaf, leaf_color,
                                  leaf_transmittance, make_leaf_bake, procedural_leaf_maps,
                                  read_leaf_bake, write_leaf_bake)
from vegbake.bake.multipole import total_transmittance
from vegbake.cli import main
from vegbake.errors import BakeError, InputError, OptionsError
from vegbake.io.images import encode_png


@pytest.fixture(scope="module")
def bake64():
    return make_leaf_bake(64, 0)


def test_make_leaf_bake_contents(bake64):
    b = bake64
    assert isinstance(b, LeafBake) and b.size == 64
    assert set(IMAGE_KEYS) <= set(b.images)
    shapes = {"front_albedo": (64, 64, 4), "front_normal": (64, 64, 3), "front_translucency": (64, 64, 3),
              "front_hl2": (64, 64, 3), "thickness": (64, 64)}
    for k, s in shapes.items():
        assert b.images[k].shape == s and b.images[k].dtype == np.float32
        assert b.images[k.replace("front", "back")].shape == s
    for k in ("front_albedo", "back_albedo", "front_normal", "front_translucency"):
        assert b.images[k].min() >= 0 and b.images[k].max() <= 1
    alpha = b.images["front_albedo"][..., 3]
    assert 0.1 < (alpha > 0.5).mean() < 0.6                  # a leaf, not a square
    t = b.images["thickness"][alpha > 0.5]
    assert 0.1 < t.min() and t.max() < 1.0                  # millimetres
    p = b.params
    for key in ("sigma_a", "sigma_s", "eta", "thickness_range", "wavelength", "roughness",
                "specular_ior", "translucency_color_mean", "T_tot_mean", "texel_mm"):
        assert key in p
    assert p["T_tot_mean"] == pytest.approx(
        total_transmittance(p["sigma_a"], p["sigma_s"], p["thickness_mean"], p["eta"]))
    assert 0.3 <= p["roughness"] <= 0.4
    json.dumps(p)                                            # JSON-ready
    # encoding maps every HL2 value into [0, 1]
    for side in ("front", "back"):
        code = b.images[f"{side}_hl2"] * b.hl2_scale + b.hl2_bias
        assert code.min() >= -1e-6 and code.max() <= 1 + 1e-6


def test_seeded_and_deterministic(bake64):
    again = make_leaf_bake(64, 0)
    other = make_leaf_bake(64, 1)
    for k in IMAGE_KEYS:
        assert again.images[k].tobytes() == bake64.images[k].tobytes()
    assert other.images["thickness"].tobytes() != bake64.images["thickness"].tobytes()


def test_write_read_round_trip(bake64, tmp_path):
    m = write_leaf_bake(bake64, tmp_path / "a")
    write_leaf_bake(bake64, tmp_path / "b")
    for f in sorted((tmp_path / "a").iterdir()):
        assert f.read_bytes() == (tmp_path / "b" / f.name).read_bytes(), f.name
    assert not list((tmp_path / "a").glob(".*tmp"))
    back = read_leaf_bake(tmp_path / "a")
    assert back.size == 64 and back.params == json.loads(json.dumps(bake64.params))
    for k in IMAGE_KEYS:
        if "hl2" in k or k == "thickness":
            assert back.images[k].tobytes() == bake64.images[k].tobytes()        # exact floats
        else:
            np.testing.assert_allclose(back.images[k], bake64.images[k], atol=0.5 / 255 + 1e-6)
    np.testing.assert_allclose(back.hl2_scale, bake64.hl2_scale)
    assert m["files"]["front_hl2"]["bits"] == 16


def test_hl2_png_decodes_with_scale_and_bias(bake64, tmp_path):
    from vegbake.io.images import read_image

    write_leaf_bake(bake64, tmp_path)
    code = read_image(tmp_path / "front_hl2.png")
    c = (code - bake64.hl2_bias) / bake64.hl2_scale
    step = 1.0 / 65535 / bake64.hl2_scale
    assert np.all(np.abs(c - bake64.images["front_hl2"]) <= 0.51 * step + 1e-9)


def test_read_errors(tmp_path):
    with pytest.raises(InputError) as exc:
        read_leaf_bake(tmp_path)
    assert "leaf.json" in str(exc.value) and "\n" not in str(exc.value)
    (tmp_path / "leaf.json").write_text("{not json")
    with pytest.raises(InputError):
        read_leaf_bake(tmp_path)


def test_ao_hooks(bake64):
    tau, col = leaf_transmittance(bake64), leaf_color(bake64)
    assert 0.02 < tau < 0.5
    assert col.shape == (3,) and col.max() == pytest.approx(1.0) and np.argmax(col) == 1
    np.testing.assert_allclose(tau * col, np.clip(bake64.params["translucency_color_mean"], 0, None))


def test_bake_leaf_reproduces_procedural():
    maps = procedural_leaf_maps(64, 0)
    tex = maps["texel_mm"]
    ref = make_leaf_bake(64, 0)
    fn = normals_from_height(maps["front_height"], tex)
    bn = normals_from_height(maps["back_height"], tex)
    b = bake_leaf(maps["thickness"], encode_normals(fn), encode_normals(bn),
                  front_albedo=ref.images["front_albedo"], front_height=maps["front_height"],
                  back_height=maps["back_height"], options=LeafOptions(extent_mm=64 * tex))
    for side in ("front", "back"):
        a, r = b.images[f"{side}_hl2"], ref.images[f"{side}_hl2"]
        assert np.abs(a - r).max() < 1e-3 * np.abs(r).max()


def test_bake_leaf_defaults_and_errors():
    t = np.zeros((32, 32), np.float32)
    t[8:24, 8:24] = 0.2
    n = np.zeros((32, 32, 3), np.float32)
    n[...] = (0.5, 0.5, 1.0)
    b = bake_leaf(t, n)
    assert (b.images["front_albedo"][..., 3] > 0).sum() == 16 * 16
    np.testing.assert_allclose(b.images["back_normal"], b.images["front_normal"], atol=1e-6)
    with pytest.raises(BakeError):
        bake_leaf(np.zeros((32, 32)), n)                     # no leaf at all
    with pytest.raises(BakeError):
        bake_leaf(t, n[:16])                                  # sizes differ
    with pytest.raises(OptionsError):
        LeafOptions(extent_mm=-1)


def test_rgb_mode():
    b = make_leaf_bake(32, 0, LeafOptions(rgb=True))
    assert {"front_hl2_r", "front_hl2_g", "front_hl2_b"} <= set(b.images)
    assert b.images["front_hl2"].tobytes() == b.images["front_hl2_g"].tobytes()
    assert len(b.params["translucency_gain"]) == 3 and b.params["wavelength"] == 550.0


# --------------------------------------------------------------------------- CLI

def run(args, capsys):
    with pytest.raises(SystemExit) as exc:
        main(args)
    out = capsys.readouterr()
    return exc.value.code, out.out, out.err


def test_cli_make_json(tmp_path, capsys):
    code, so, se = run(["leaf", "make", str(tmp_path / "l"), "--size", "48", "--seed", "2", "--json"], capsys)
    assert code == 0, se
    rep = json.loads(so)
    assert rep["size"] == 48 and rep["seed"] == 2 and "total_s" in rep["times"]
    assert (tmp_path / "l" / "leaf.json").is_file() and (tmp_path / "l" / "front_hl2.png").is_file()
    assert read_leaf_bake(tmp_path / "l").size == 48


def test_cli_make_progress_and_quiet(tmp_path, capsys):
    code, so, se = run(["leaf", "make", str(tmp_path / "l"), "--size", "32"], capsys)
    assert code == 0 and "leaf:" in se
    code, so, se = run(["leaf", "make", str(tmp_path / "m"), "--size", "32", "-q"], capsys)
    assert code == 0 and se == "" and so == ""


def test_cli_bake_user_maps(tmp_path, capsys):
    b = make_leaf_bake(48, 0)
    thick = tmp_path / "thick.png"
    thick.write_bytes(encode_png(b.images["thickness"] / 1.0, 16))        # code 1 = 1 mm
    normal = tmp_path / "n.png"
    normal.write_bytes(encode_png(b.images["front_normal"], 8))
    albedo = tmp_path / "a.png"
    albedo.write_bytes(encode_png(b.images["front_albedo"], 8))
    code, so, se = run(["leaf", "bake", "--thickness", str(thick), "--normal", str(normal),
                        "--albedo", str(albedo), "--extent-mm", str(b.params["texel_mm"] * 48),
                        "--json", str(tmp_path / "out")], capsys)
    assert code == 0, se
    out = read_leaf_bake(tmp_path / "out")
    inside = out.images["front_albedo"][..., 3] > 0.5
    np.testing.assert_allclose(out.images["thickness"][inside], b.images["thickness"][inside], atol=2e-5)
    assert json.loads(so)["params"]["procedural"] is False


def test_cli_bad_input_is_one_line(tmp_path, capsys):
    code, so, se = run(["leaf", "bake", "--thickness", str(tmp_path / "nope.png"), "--normal",
                        str(tmp_path / "nope.png"), str(tmp_path / "out")], capsys)
    assert code == 2 and so == ""
    assert se.count("\n") == 1 and "nope.png" in se and "leaf:" in se
    assert not (tmp_path / "out").exists()
    code, so, se = run(["leaf", "make", str(tmp_path / "x"), "--size", "4"], capsys)
    assert code == 2 and se.count("\n") == 1
    code, so, se = run(["leaf", "make", str(tmp_path / "x"), "--cab", "-3"], capsys)
    assert code == 2 and "cab" in se
