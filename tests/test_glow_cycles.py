"""Issue #22 against a path tracer: Blender Cycles (Debian's ``blender``) renders the viewer's
scene in the viewer's units (bench/glow_reference.py + bench/blender_glow.py; the comparison
bench is bench/bench_glow_cycles.py, figures in docs/translucency.md §11).

* the harness: Cycles' sun and sky in the viewer's units (a white card facing a sun of
  strength S is S / pi, one under a uniform sky L is L);
* one leaf card in the open, sun 20 degrees up behind and in front of it: the viewer's
  leaf luminance within 10 % of Cycles' (sun through the leaf, sun on it, the sky through
  it), the transmitted colour within CIEDE2000 2;
* the paper preset's crown, backlit and front-lit: mean leaf over median sky luminance within
  25 % of Cycles' (the issue's criterion), the translucency lift's colour within 5.

Skipped without Debian's ``blender`` or a wgpu adapter; about 40 s (two Cycles runs at
8-32 samples on 2 threads).
"""

from __future__ import annotations

import math
import shutil
import sys

import numpy as np
import pytest

from consumers import ROOT
from gpu_util import build_example, requires_gpu

sys.path.insert(0, str(ROOT / "bench"))
import bench_glow_cycles as cmp  # noqa: E402
import glow_reference as ref  # noqa: E402

needs_blender = pytest.mark.skipif(shutil.which("blender") is None,
                                   reason="Debian's blender is not installed")


def test_top_decile_of_a_noisy_frame_is_ranked_on_another():
    """Ranked on its own noise, the brightest 10 % of pixels of equal true luminance come out
    well above it; ranked on an independent frame of the same pixels they do not."""
    rng = np.random.default_rng(7)
    truth = np.repeat([1.0, 2.0], 5000)                    # the brightest 10 % are all 2.0
    a = truth * (1 + 0.3 * rng.standard_normal(truth.size))
    b = truth * (1 + 0.3 * rng.standard_normal(truth.size))
    exact = ref.top_decile(truth)
    assert exact == 2.0
    assert ref.top_decile(a) > 1.3 * exact                 # the own-noise bias
    assert ref.top_decile(a, rank_by=b) == pytest.approx(exact, rel=0.03)


@needs_blender
def test_a_supersampled_frame_is_measured_as_cycles_measures_its_own():
    """glow_reference.pixel_integral: each pixel its k x k samples' mean; its id the surface of
    most samples, and of at least 98 % of them (MIXED elsewhere), as cycles_ids(pure=True)."""
    k = 3
    ids = np.full((2 * k, 2 * k), ref.SKY, np.uint8)
    ids[:k, :k] = ref.LEAVES                            # pixel (0, 0): all leaf
    ids[:k, k:k + 2] = ref.LEAVES                       # pixel (0, 1): 6 of 9 leaf
    ids[k:, :k] = ref.BARK
    ids[-1, k - 1] = ref.LEAVES                         # pixel (1, 0): 8 of 9 bark
    hdr = np.zeros((2 * k, 2 * k, 3))
    hdr[ids == ref.LEAVES] = 1.0
    hdr[ids == ref.SKY] = 4.0
    mean, major, pure = ref.pixel_integral(hdr, ids, k)
    np.testing.assert_allclose(mean[..., 0], [[1.0, (6 + 3 * 4.0) / 9], [1 / 9, 4.0]])
    assert major.tolist() == [[ref.LEAVES, ref.LEAVES], [ref.BARK, ref.SKY]]
    assert pure.tolist() == [[ref.LEAVES, ref.MIXED], [ref.MIXED, ref.SKY]]


def test_both_renderers_are_measured_on_the_same_pixels():
    """bench_glow_cycles._common: leaf where vegbake's ids and Cycles' wholly-leaf ids agree,
    sky where both are sky; each renderer's figures over those pixels only."""
    veg_ids = np.array([[ref.LEAVES, ref.LEAVES, ref.SKY, ref.SKY]], np.uint8)
    cyc_ids = np.array([[ref.LEAVES, ref.MIXED, ref.SKY, ref.LEAVES]], np.uint8)
    veg = np.array([[[1.0] * 3, [9.0] * 3, [2.0] * 3, [2.0] * 3]])
    cyc = np.array([[[0.5] * 3, [7.0] * 3, [4.0] * 3, [3.0] * 3]])
    res = cmp._common(veg, veg_ids, cyc, cyc, cyc_ids)
    assert res["vegbake"]["leaf_pixels"] == res["cycles"]["leaf_pixels"] == 1
    assert res["vegbake"]["leaf_over_sky"] == pytest.approx(0.5)     # 1 / 2, not (1 + 9) / 2 / 2
    assert res["cycles"]["leaf_over_sky"] == pytest.approx(0.125)    # 0.5 / 4


def test_cycles_units_are_the_viewers(tmp_path):
    out = ref.run_blender(tmp_path, calibrate=True)
    assert out["cal_sun"] == pytest.approx(10.0 / math.pi, rel=1e-4)
    assert out["cal_sky"] == pytest.approx(2.0, rel=1e-4)


def test_sky_image_is_the_viewers_sky():
    """The equirectangular world holds sky_radiance at Blender's own mapping of each texel."""
    from vegbake.viewer import sky as skymodel

    sun = skymodel.sun_direction(20.0, 200.0)
    img = ref.sky_image(sun, 3.0, size=(64, 32))
    h, w = img.shape[:2]
    # texel (row, col) with row 0 the nadir: elevation (row + 0.5) / h * pi - pi / 2,
    # Blender azimuth atan2(y_b, x_b) = pi (1 - 2 (col + 0.5) / w), viewer (x_b, z_b, -y_b)
    row, col = 27, 45
    el = (row + 0.5) / h * math.pi - math.pi / 2
    phi = math.pi * (1 - 2 * (col + 0.5) / w)
    d = np.array([math.cos(el) * math.cos(phi), math.sin(el), -math.cos(el) * math.sin(phi)])
    np.testing.assert_allclose(img[row, col, :3], skymodel.sky_radiance(d[None], sun, 3.0)[0],
                               rtol=1e-6)
    assert np.all(img[: h // 2, :, :3] == 0)                 # below the horizon: the ground's


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    ok = requires_gpu()
    if ok.args[0]:
        pytest.skip(ok.kwargs["reason"])
    return build_example(tmp_path_factory.getbasetemp(), preset="paper",
                         extra=("--ao-rays", "8"))


def _card(paper, azimuth: float, elevation: float, bake=None, normal=None, **options):
    """``(scene, renderer)``: one of paper's leaf cards facing +X (ref.card_scene) on a 96 x 72
    frame, the sun 20 degrees up, the camera 6 m from the card's centre at ``azimuth`` /
    ``elevation``; ``bake`` (a LeafBake) replaces the leaf's maps, ``normal`` (h, w, 3) its
    normal maps (both sides, scale 1); ``options`` go to RenderOptions."""
    import dataclasses

    from vegbake.viewer.gltf import load_scene
    from vegbake.viewer.render import Renderer, RenderOptions

    src = load_scene(paper)
    leaf = next(p for p in src.primitives if p.is_leaves)
    bark = next(p for p in src.primitives if not p.is_leaves)
    if bake is not None:
        leaf = dataclasses.replace(leaf, material=ref.bake_material(bake, leaf.material))
    if normal is not None:
        leaf = dataclasses.replace(leaf, material=dataclasses.replace(
            leaf.material, normal=normal, back_normal=normal, normal_scale=1.0))
    scene = ref.card_scene(leaf, bark)
    r = Renderer(scene, RenderOptions(width=96, height=72, shadow_size=256, layer_size=64,
                                      sun_elevation=20.0, **options, **cmp.COMPARE_OPTIONS))
    cam = r.camera
    cam.target, cam.azimuth, cam.elevation, cam.distance = (np.array([0.0, 5.0, 0.0]), azimuth,
                                                           elevation, 6.0)
    return scene, r


@needs_blender
@requires_gpu()
def test_one_leaf_card_agrees_with_cycles(paper, tmp_path):
    res = cmp.compare(_card(paper, 0.0, 0.0, specular=False), tmp_path, samples=32,
                      views=(("backlit", 180.0), ("front_lit", 0.0)))
    for k in ("backlit_on", "backlit_off", "front_lit_on", "front_lit_off"):
        v, c = res[k]["vegbake"], res[k]["cycles"]
        assert v["leaf_pixels"] > 200 and abs(v["leaf_pixels"] - c["leaf_pixels"]) < 20, k
        assert v["sky_median"] == pytest.approx(c["sky_median"], rel=0.02)
        # backlit without translucency the leaf shows only the sky and ground light on its
        # unlit side, where the linear fit of the sky's irradiance was 29 % low (0.75 of
        # Cycles'); the fit's circumsolar term (sky.sky_irradiance_fit) brought it within 10 %
        assert v["leaf_mean"] == pytest.approx(c["leaf_mean"], rel=0.10), (k, v, c)
    assert res["backlit"]["lift_delta_e00"] < 2.0, res["backlit"]


@needs_blender
@requires_gpu()
def test_paper_crown_agrees_with_cycles(paper, tmp_path):
    """The issue's criterion on the paper preset, with light scattered between leaves
    (vegbake/bake/bounce.py) and Cycles' figures over its pixels wholly leaf (measured at 8
    samples: 1.01 backlit, 0.91 front-lit of Cycles' leaf / sky luminance with its 8 bounces)."""
    res = cmp.compare(paper, tmp_path, samples=8)
    for view in ("backlit", "front_lit"):
        row = res[view]
        assert 0.86 < row["leaf_over_sky_vs_cycles"] < 1.14, (view, row)
        assert row["lift_delta_e00"] < 5.0, (view, row)
        assert res[f"{view}_on"]["ids_agree"] > 0.9
    # Cycles' leaf figures are over pixels wholly leaf: its samples spread over a pixel, so
    # with a one-sample id render a leaf's edge pixels held part of the sky behind (paper,
    # backlit without translucency: the 99th percentile of leaf pixels 0.575 of the sky median,
    # where a shaded leaf cannot pass 0.25; vegbake's 0.20)
    f = res["_frames"]
    c = f["cycles"]["backlit_off"] @ ref.LUMINANCE
    ids = f["cycles_figure_ids"]
    assert np.percentile(c[ids == ref.LEAVES], 99) < 0.25 * np.median(c[ids == ref.SKY])
    assert (ids == ref.LEAVES).sum() < 0.95 * res["backlit_off"]["cycles"]["leaf_pixels"]
    # both see the leaves glow: the backlit lift is green in both
    for who in ("vegbake", "cycles"):
        r, g, b = res["backlit"][who]["lift_rgb"]
        assert g > r > b, (who, res["backlit"])


@needs_blender
@requires_gpu()
def test_grazing_leaf_glints_as_in_cycles(paper, tmp_path):
    """The sun's glint on a leaf seen nearly edge-on with the sun behind it (the glints of
    the ez-tree crowns' silhouettes, docs/translucency.md §15): one card facing +X, the sun
    20 degrees up at azimuth 75.1 and the eye mirrored about the card's normal (20 degrees
    down, azimuth -75.1), 152 degrees apart, so N = H and N.L = N.V = 0.24.  The viewer's
    Beckmann lobe masked such grazing directions less than Cycles' GGX of the same width
    (the card 1.73x Cycles' without translucency, shadows off; GGX 1.04x); the viewer's lobe is
    GGX now.  The sky is hidden from Cycles' glossy rays (the viewer's lobe reflects the sun
    alone; the sky adds 7 % here).  Shadows are on in both: at this grazing sun the viewer's
    card shadowed itself in stripes (its own texels in nearer leaf-layer slices: mean 14.5
    against 19.9 kcd/m^2 unshadowed, 0.76 of Cycles'), fixed by the slope-scaled allowance of
    lighting.vsl leaf_layer_slice."""
    res = cmp.compare(_card(paper, -75.1, -20.0), tmp_path, samples=32,
                      views=(("glint", 75.1),),
                      sky_specular=False)
    v, c = res["glint_off"]["vegbake"], res["glint_off"]["cycles"]
    assert v["leaf_pixels"] > 40 and abs(v["leaf_pixels"] - c["leaf_pixels"]) < 20
    # the glint is most of the card's light: without it the card is a fraction of this
    assert v["leaf_mean"] > 0.3 * v["sky_median"], v
    assert v["leaf_mean"] == pytest.approx(c["leaf_mean"], rel=0.12), (v, c)


@needs_blender
@requires_gpu()
def test_a_thin_pale_leaf_glows_half_as_bright_as_the_sky(paper, tmp_path):
    """Issue #22's "brightest 10 % / median sky >= 0.5" where the physics allows it
    (docs/translucency.md §16): bench_glow's THIN_LEAF (PROSPECT-D N 1.2, Cab 8: T 0.41 at
    550 nm) on one card facing the sun, 20 degrees up behind it.  The paper leaf's card (T 0.15)
    stays well below half the sky (top decile / sky 0.248 in vegbake, 0.247 in Cycles); the thin
    one passes it in both (0.585, 0.587; mean 10.26 against 10.14 kcd/m^2).  About 15 s: a
    64 px leaf bake and two Cycles runs of the card."""
    import bench_glow
    from vegbake.bake.leafset import make_leaf_bake
    from vegbake.bake.leaftypes import LeafOptions
    from vegbake.bake.optics import LeafBiochemistry

    args = dict(zip(bench_glow.THIN_LEAF[::2], bench_glow.THIN_LEAF[1::2]))
    bio = LeafBiochemistry(**{k[2:]: float(v) for k, v in args.items()})
    bake = make_leaf_bake(64, 0, LeafOptions(biochemistry=bio))
    res = {}
    for name, b in (("paper", None), ("thin", bake)):
        res[name] = cmp.compare(_card(paper, 0.0, 0.0, bake=b, specular=False), tmp_path / name,
                                samples=32, views=(("backlit", 180.0),))["backlit_on"]
    for who in ("vegbake", "cycles"):
        assert res["paper"][who]["top10_over_sky"] < 0.4, res["paper"][who]
        assert res["thin"][who]["top10_over_sky"] > 0.5, res["thin"][who]
    v, c = res["thin"]["vegbake"], res["thin"]["cycles"]
    assert v["leaf_mean"] == pytest.approx(c["leaf_mean"], rel=0.10), (v, c)




@needs_blender
@requires_gpu()
def test_cycles_leaf_takes_the_normal_map_in_the_viewers_frame(paper, tmp_path):
    """Cycles' leaves take the leaf's normal maps in the viewer's tangent frame (glow_reference,
    blender_glow.mapped_normal; docs/translucency.md §18): a card whose maps tilt its normal 60
    degrees along the bitangent (presumably towards the ground), front-lit, specular off, darkens in both
    renderers (Cycles' flat leaf of before, normal_maps=False, did not: 3.25 kcd/m^2 either way).
    How much differs at such tilts (vegbake 0.76, Cycles 1.48; along the tangent 1.83 / 2.32):
    the real maps tilt 0.3-5 degrees, so the comparison's figures move by under 2 %."""
    tilt = np.radians(60.0)
    texel = np.broadcast_to(np.float32(np.array([0.0, np.sin(tilt), np.cos(tilt)]) * 0.5 + 0.5),
                            (8, 8, 3)).copy()
    res = {name: cmp.compare(_card(paper, 0.0, 0.0, normal=texel, specular=False), tmp_path / name,
                             samples=32, views=(("front_lit", 0.0),), normal_maps=name == "bent")
           for name in ("bent", "flat")}
    v, c = res["bent"]["front_lit_off"]["vegbake"], res["bent"]["front_lit_off"]["cycles"]
    c0 = res["flat"]["front_lit_off"]["cycles"]
    assert v["leaf_pixels"] > 200 and abs(v["leaf_pixels"] - c["leaf_pixels"]) < 20
    assert c["leaf_mean"] < 0.6 * c0["leaf_mean"], (c, c0)     # the map bends Cycles' leaf
    assert v["leaf_mean"] < 0.6 * c0["leaf_mean"], (v, c0)     # as it bends the viewer's
