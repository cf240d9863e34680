"""Issue #22: photometric sky light on the leaves, the automatic exposure and the light shafts.

Rendered on lavapipe at 256x192 (the set-up of tests/test_look.py: the paper preset, the camera
at 1.6 m eye height, the sun 20 degrees up); leaf and sky pixels come from the id target."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpu_util import build_example, requires_gpu

W, H = 256, 192
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
CAMERA_AZIMUTH = 20.0
BACKLIT, FRONT_LIT = CAMERA_AZIMUTH + 180.0, CAMERA_AZIMUTH


def test_auto_key_follows_krawczyk():
    from vegbake.viewer.exposure import auto_key, ev100, exposure_scale

    # a(L) = 1.03 - 2 / (2 + log10(L + 1)), L in cd/m^2; the frame is in kcd/m^2
    assert auto_key(5.0) == pytest.approx(1.03 - 2 / (2 + math.log10(5001)), abs=1e-12)
    assert 0.67 < auto_key(5.0) < 0.69 and 0.59 < auto_key(0.5) < 0.61
    assert np.all(np.diff(auto_key([0.05, 0.5, 5.0, 50.0])) > 0)      # brighter scene, higher key
    assert exposure_scale(4.0, key=0.18) == pytest.approx(0.045)
    assert ev100(0.125) == pytest.approx(math.log2(125 * 8))


def test_sky_irradiance_fit_matches_the_quadrature():
    from vegbake.viewer import sky

    sun = sky.sun_direction(20.0, BACKLIT)
    e = sky.sky_irradiance_fit(sun, 3.0)
    flat = sun * np.array([1.0, 0.0, 1.0])
    flat /= np.linalg.norm(flat)
    normals = np.array([flat, -flat, [0.0, 1.0, 0.0]])
    exact = sky.sky_irradiance(normals, sun, 3.0)
    # the sky is brighter towards the sun: a vertical leaf facing it gets about 2.5x the light
    # of one facing away; an upward one gets pi x the mean radiance (ambient_color)
    assert exact[0] > 2.0 * exact[1]
    up = np.pi * sky.ambient_color(sun, 3.0) @ LUMINANCE
    assert exact[2] == pytest.approx(up, rel=0.02)
    fit = e[0] + normals @ e[1:4] + e[4] * ((normals @ sun) ** 2 - 1.0 / 3.0)
    assert np.all(np.abs(fit - exact) < 0.05 * exact[2]), (fit, exact)
    # the vertical leaf facing away from the sun: the linear fit alone is 29 % low
    assert fit[1] == pytest.approx(exact[1], rel=0.06)
    assert (e[0] + normals[1] @ e[1:4]) < 0.75 * exact[1]


def test_ground_light_is_the_open_planes():
    """The ground's reflected light joins the fit exactly: pi L_g (1 - n_y) / 2 for a surface
    facing n under an open Lambertian plane of luminance L_g (sun and whole sky on it)."""
    from vegbake.viewer import sky

    sun = sky.sun_direction(20.0, BACKLIT)
    lum = sky.ground_luminance(sun, 3.0, 0.1)
    e_sun = (sky.sun_color(sun, 3.0) @ LUMINANCE) * sun[1]
    e_up = sky.sky_irradiance(np.array([[0.0, 1.0, 0.0]]), sun, 3.0)[0]
    assert lum == pytest.approx(0.1 * (e_sun + e_up) / math.pi)
    d = sky.sky_irradiance_fit(sun, 3.0, ground_albedo=0.1) - sky.sky_irradiance_fit(sun, 3.0)
    for n, share in (([0, 1, 0], 0.0), ([0, -1, 0], 1.0), ([1, 0, 0], 0.5), ([0, 0, -1], 0.5)):
        assert d[0] + np.dot(d[1:4], n) == pytest.approx(share * math.pi * lum, abs=1e-12)
    assert d[4] == 0.0


@pytest.fixture(scope="module")
def renderer(tmp_path_factory):
    from vegbake.viewer.gltf import load_scene
    from vegbake.viewer.render import Renderer, RenderOptions

    ok = requires_gpu()
    if ok.args[0]:
        pytest.skip(ok.kwargs["reason"])
    glb = build_example(tmp_path_factory.getbasetemp(), preset="paper",
                        extra=("--ao-rays", "8"))
    r = Renderer(load_scene(glb), RenderOptions(width=W, height=H, shadow_size=1024,
                                                layer_size=512, sun_elevation=20.0, time=1.0))
    cam = r.camera
    cam.azimuth = CAMERA_AZIMUTH
    cam.elevation = math.degrees(math.asin((1.6 - cam.target[1]) / cam.distance))
    return r


def frame(r, **options):
    base = {"translucency": True, "shadows": True, "bloom": 0.12, "light_shafts": True,
            "key": None, "sky_light": True, "sky_transmission": True, "sun_azimuth": BACKLIT,
            "bounce": True}
    r.set_options(**{**base, **options})
    hdr = r.render(hdr=True)
    return hdr, r.ids(), r.render()


@requires_gpu()
def test_exposure_is_finite_backlit_without_translucency(renderer):
    """A few negative leaf pixels in the rest pose made log(delta + L) NaN and the whole frame
    white (the exposure pass now clamps L at 0)."""
    for trans in (True, False):
        frame(renderer, translucency=trans)
        lbar, lmax = renderer.stats()
        assert math.isfinite(lbar) and 0.5 < lbar < 50.0, (trans, lbar)   # kcd/m^2, daylight


@requires_gpu()
def test_auto_key_is_the_formula_on_the_gpu(renderer):
    from vegbake.viewer.exposure import auto_key

    _, _, auto = frame(renderer)
    lbar, _ = renderer.stats()
    _, _, fixed = frame(renderer, key=float(auto_key(lbar)))
    assert np.abs(auto.astype(int) - fixed.astype(int)).max() <= 1


@requires_gpu()
def test_backlit_leaves_glow_against_the_sky(renderer):
    """The issue's table, as far as this tree meets it (figures: docs/translucency.md §10)."""
    from vegbake.viewer.render import IDS

    hdr, ids, _ = frame(renderer)
    off, _, _ = frame(renderer, translucency=False)
    leaf, sky = ids == IDS["leaves"], ids == IDS["sky"]
    y, y_off = hdr[..., :3] @ LUMINANCE, off[..., :3] @ LUMINANCE
    assert y[leaf].mean() >= 2.0 * y_off[leaf].mean()
    lift = hdr[leaf, :3].mean(axis=0) - off[leaf, :3].mean(axis=0)
    assert lift[1] > lift[0] > lift[2], lift
    top = np.sort(y[leaf])[int(0.9 * leaf.sum()):].mean()
    # measured 0.248 with the mean sky radiance, 0.228 with the irradiance facing each leaf,
    # 0.199 with the GGX lobe (the Beckmann lobe's grazing glints had lifted the top decile,
    # docs/translucency.md §15; Cycles' on this crown: 0.211, §11) (the issue asks 0.5: §10
    # says why Preetham's sky does not allow it)
    assert top / np.median(y[sky]) > 0.18
    # front-lit, the sun's light through the leaves changes them by less than 10 % (the issue's
    # target); the sky's light through them (on by default) adds what Cycles finds, 1.33x
    # against Cycles' 1.40x on this tree (tests/test_glow_cycles.py, docs/translucency.md §11)
    # (the light scattered between leaves, bounce, off in both: through the leaves it is
    # the other leaves' light, not the sun's; on, paper's change is +14 %)
    fh, fids, _ = frame(renderer, sun_azimuth=FRONT_LIT, sky_transmission=False, bounce=False)
    fo, _, _ = frame(renderer, sun_azimuth=FRONT_LIT, translucency=False, bounce=False)
    fl = fids == IDS["leaves"]
    ratio = (fh[..., :3] @ LUMINANCE)[fl].mean() / (fo[..., :3] @ LUMINANCE)[fl].mean()
    assert abs(ratio - 1.0) < 0.10, ratio


@requires_gpu()
def test_sky_light_faces_the_sun_side_of_the_sky(renderer):
    """Backlit, the viewed sides face away from the sun, where the sky is darker: with the
    irradiance facing each leaf they reflect less than under the mean sky radiance; the
    skylight through the leaf (sky_transmission) only adds light."""
    from vegbake.viewer.render import IDS

    flat, ids, _ = frame(renderer, translucency=False, sky_light=False)
    facing, _, _ = frame(renderer, translucency=False, sky_light=True)
    leaf = ids == IDS["leaves"]
    assert (facing[..., :3] @ LUMINANCE)[leaf].mean() < 0.8 * (flat[..., :3] @ LUMINANCE)[leaf].mean()
    without, _, _ = frame(renderer, sky_transmission=False)
    with_sky, _, _ = frame(renderer, sky_transmission=True)
    d = (with_sky[..., :3] - without[..., :3]) @ LUMINANCE
    assert d[leaf].min() >= -1e-3 and d[leaf].mean() > 0.05


@requires_gpu()
def test_light_shafts_glow_around_the_sun_only(renderer):
    from vegbake.viewer.render import IDS

    on, ids, ldr_on = frame(renderer)
    _, _, ldr_off = frame(renderer, light_shafts=False)
    d = (ldr_on[..., :3].astype(float) - ldr_off[..., :3]).mean(axis=-1)
    u, v = renderer.sun_screen()[:2]
    yy, xx = np.mgrid[0:H, 0:W]
    dist = np.hypot((xx + 0.5) / W - u, (yy + 0.5) / H - v)
    assert d.min() >= -1.0                                       # shafts only add light
    near, far = d[dist < 0.1].mean(), d[dist > 0.6].mean()
    assert near > 4.0 and near > 5.0 * max(far, 0.1), (near, far)
    # occluded rays get less: leaf pixels near the sun gain less than sky pixels near it
    # (read before tone mapping, in the half-resolution shafts target)
    frame(renderer)
    shafts = renderer._read_texture(renderer.shaft_b, 8, np.float16).astype(np.float32)
    s = shafts[..., :3] @ LUMINANCE
    ring = ((dist > 0.05) & (dist < 0.2))[::2, ::2]
    half_ids = ids[::2, ::2]
    assert s[ring & (half_ids == IDS["sky"])].mean() > 1.2 * s[ring & (half_ids == IDS["leaves"])].mean()
    # the sun behind the camera: no shafts, the frame is unchanged
    _, _, f_on = frame(renderer, sun_azimuth=FRONT_LIT)
    _, _, f_off = frame(renderer, sun_azimuth=FRONT_LIT, light_shafts=False)
    assert np.array_equal(f_on, f_off)


def test_cli_has_no_light_shafts_flag(tmp_path):
    from click.testing import CliRunner

    from vegbake.cli.view import view

    res = CliRunner().invoke(view, ["--help"])
    assert "--no-light-shafts" in res.output and "automatic" in res.output


@pytest.fixture(scope="module")
def oak(tmp_path_factory):
    """ez-tree's Oak Small (seed 1) with its own textures, a tree we did not generate."""
    import shutil

    from clirun import run_cli
    from corpus import generate
    from vegbake.viewer.gltf import load_scene
    from vegbake.viewer.render import Renderer, RenderOptions

    ok = requires_gpu()
    if ok.args[0]:
        pytest.skip(ok.kwargs["reason"])
    if shutil.which("node") is None:
        pytest.skip("node is not on PATH (ez-tree runs in Node)")
    d = tmp_path_factory.mktemp("glow_oak")
    t = generate(d, presets=["Oak Small"], seeds=[1], textures=True)[0]
    glb = d / "oak.glb"
    code, _, err = run_cli(["build", str(t.obj), "-o", str(glb), "--leaf-size", "64",
                            "--ao-rays", "8", "--noise-size", "32", "-q"])
    assert code == 0, err
    r = Renderer(load_scene(glb), RenderOptions(width=W, height=H, shadow_size=1024,
                                                layer_size=512, sun_elevation=20.0, time=1.0))
    cam = r.camera
    cam.azimuth = CAMERA_AZIMUTH
    cam.elevation = math.degrees(math.asin((1.6 - cam.target[1]) / cam.distance))
    return r


@requires_gpu()
def test_ez_tree_oak_glows_green_backlit(oak):
    """The same figures on ez-tree's oak.  With ez-tree's own leaf normals (half of its crossed
    quads' normals lie in their card's plane) the ratio was 1.35 and front-lit 1.080; with the
    cards' own normals (vegbake/geometry/cards.py) and no shadow from the leaves of a leaf's
    own depth slice, 2.08 and the sun's part front-lit 1.013 (docs/translucency.md §10, §11);
    with §14's leaf-layer slices and mips over the leaf the figures of §10's table."""
    from vegbake.viewer.render import IDS

    hdr, ids, _ = frame(oak)
    off, _, _ = frame(oak, translucency=False)
    leaf, sky = ids == IDS["leaves"], ids == IDS["sky"]
    assert leaf.sum() > 500
    y, y_off = hdr[..., :3] @ LUMINANCE, off[..., :3] @ LUMINANCE
    assert y[leaf].mean() >= 1.6 * y_off[leaf].mean()
    lift = hdr[leaf, :3].mean(axis=0) - off[leaf, :3].mean(axis=0)
    assert lift[1] > lift[0] > lift[2], lift
    # the top decile at rest, as Cycles renders it (0.214 on this crown, §11): under the wind
    # it swings with the frame, with the leaf layers per texel (§17) 0.181, 0.175, 0.266 at
    # t = 0, 1, 2 s (the crown-wide slices 0.224 at 1 s, 0.282 at 2 s); at rest 0.216 (0.219
    # before); 0.389 with the Beckmann lobe's grazing glints (§15)
    rest, rids, _ = frame(oak, wind=False)
    oak.set_options(wind=True)
    ry, rleaf = rest[..., :3] @ LUMINANCE, rids == IDS["leaves"]
    top = np.sort(ry[rleaf])[int(0.9 * rleaf.sum()):].mean()
    assert top / np.median(ry[rids == IDS["sky"]]) > 0.19
    # the sun's light through the leaves alone, front-lit (bench_glow's "sun alone": the sky's
    # light through them and the bounce off in both frames; the issue's < 10 %): 1.013 while
    # the 64 px HL2 and translucency maps' mips were plain box filters under the 1024 px
    # albedo, 1.050 with them averaged over the leaf (docs/translucency.md §14)
    fh, fids, _ = frame(oak, sun_azimuth=FRONT_LIT, sky_transmission=False, bounce=False)
    fo, _, _ = frame(oak, sun_azimuth=FRONT_LIT, translucency=False, bounce=False)
    fl = fids == IDS["leaves"]
    ratio = (fh[..., :3] @ LUMINANCE)[fl].mean() / (fo[..., :3] @ LUMINANCE)[fl].mean()
    assert 1.0 <= ratio < 1.10, ratio
