"""The viewer: reading the exported glTF, offscreen renders of the example tree, the window
code path (on rendercanvas's offscreen canvas), the CLI, and the Preetham sky in numpy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpu_util import build_example, requires_glslang, requires_gpu

W, H = 256, 192
SHADOW = 1024


@pytest.fixture(scope="module")
def example_glb(tmp_path_factory):
    return build_example(tmp_path_factory.getbasetemp(), extra=("--ao-rays", "8"))


@pytest.fixture(scope="module")
def scene(example_glb):
    from vegbake.viewer.gltf import load_scene

    return load_scene(example_glb)


@pytest.fixture(scope="module")
def renderer(scene):
    from vegbake.viewer.render import Renderer, RenderOptions

    ok = requires_gpu()
    if ok.args[0]:
        pytest.skip(ok.kwargs["reason"])
    # the sun behind the crown, low: the configuration of the translucency test
    return Renderer(scene, RenderOptions(width=W, height=H, shadow_size=SHADOW,
                                         sun_elevation=20.0, sun_azimuth=200.0))


@pytest.fixture
def r(renderer):
    from vegbake.viewer.render import RenderOptions

    base = RenderOptions(width=W, height=H, shadow_size=SHADOW, sun_elevation=20.0,
                         sun_azimuth=200.0)
    renderer.set_options(**{k: getattr(base, k) for k in base.__dataclass_fields__})
    yield renderer


def tree_mask(hdr):
    """Pixels of the tree or its shadow (the HDR alpha: 1 tree, 1 - lit on the ground, 0 sky)."""
    return hdr[..., 3] > 1e-3


# ------------------------------------------------------------------ reading
def test_reader_finds_everything_export_wrote(scene):
    names = [p.name for p in scene.primitives]
    assert names == ["bark", "leaves"]
    bark, leaves = scene.primitives
    assert leaves.is_leaves and not bark.is_leaves
    for p in scene.primitives:
        assert p.weights.shape == (len(p.positions), 4) and p.rows.shape == p.weights.shape
        assert p.colors is not None                       # AO was baked
        assert p.indices.max() < len(p.positions)
    assert leaves.pivots is not None and leaves.tangents is not None
    m = leaves.material
    assert m.albedo is not None and m.hl2 is not None and m.back_albedo is not None
    assert m.alpha_mode == "MASK"
    w = scene.wind
    assert w.levels >= 1 and w.branch_table.shape == (w.rows * 4, 4)
    assert w.noise.shape[2] == 3 and -1.0 <= w.noise.min() and w.noise.max() <= 1.0
    assert w.height > 0


def test_reader_tolerates_missing_ao_and_leaf_extension(example_glb, tmp_path):
    import pygltflib

    from vegbake.viewer.gltf import load_scene

    g = pygltflib.GLTF2().load_binary(str(example_glb))
    for mesh in g.meshes:
        for p in mesh.primitives:
            p.attributes.COLOR_0 = None
    for m in g.materials:
        if m.extensions:
            m.extensions.pop("VEGBAKE_leaf", None)
    out = tmp_path / "plain.glb"
    g.save_binary(str(out))
    s = load_scene(out)
    assert all(p.colors is None for p in s.primitives)
    assert s.primitives[1].material.hl2 is None


def test_reader_rejects_garbage(tmp_path):
    from vegbake.errors import InputError
    from vegbake.viewer.gltf import load_scene

    bad = tmp_path / "bad.glb"
    bad.write_bytes(b"not a gltf")
    with pytest.raises(InputError, match="bad.glb"):
        load_scene(bad)


# ------------------------------------------------------------------ renders
@requires_gpu()
def test_render_is_not_blank(r):
    img = r.render(time=1.0)
    assert img.shape == (H, W, 4) and img.dtype == np.uint8
    assert img[..., :3].std() > 5
    hdr = r.render(time=1.0, hdr=True)
    assert np.isfinite(hdr).all()
    assert (hdr[..., 3] > 0.99).sum() > 200        # the tree covers pixels


@requires_gpu()
def test_same_time_renders_are_identical(r):
    a = r.render(time=2.5)
    b = r.render(time=2.5)
    assert np.array_equal(a, b)


@requires_gpu()
@pytest.mark.parametrize("path", ["compute", "vertex"])
def test_zero_wind_equals_static(r, path):
    r.set_options(wind=False)
    static = r.render(time=3.0)
    r.set_options(wind=True, wind_path=path, strength_scale=0.0)
    calm = r.render(time=3.0)
    assert np.array_equal(static, calm)


@requires_gpu()
def test_compute_and_vertex_wind_paths_agree(r):
    r.set_options(wind_path="compute")
    a = r.render(time=1.7)
    r.set_options(wind_path="vertex")
    b = r.render(time=1.7)
    differ = np.any(a != b, axis=-1).mean()
    assert differ < 0.002


@requires_gpu()
def test_frames_at_two_times_differ_only_where_the_tree_is(r):
    # the light shafts carry a moving occluder along the rays to the sun (on purpose, see
    # tests/test_glow.py); this test is about the bloom's reach
    r.set_options(light_shafts=False)
    a = r.render(time=0.5)
    ha = r.render(time=0.5, hdr=True)
    b = r.render(time=4.0)
    hb = r.render(time=4.0, hdr=True)
    changed = np.any(a != b, axis=-1)
    assert changed.sum() > 20                              # the wind moved the tree
    where = tree_mask(ha) | tree_mask(hb)
    # the bloom spreads a change by its radius: 2x2 downsample, 4 half-resolution texels each
    # way, bilinear upsample: 12 pixels along each axis. The blur is separable (horizontal then
    # vertical), so its support is a square: dilate with the 3x3 square (chessboard distance),
    # not the default cross, whose diamond misses the square's corners (a pixel 7 px from the
    # tree on both axes, 13 px in taxicab distance, changed by 1/255)
    from scipy.ndimage import binary_dilation

    near = binary_dilation(where, structure=np.ones((3, 3), bool), iterations=12)
    assert not (changed & ~near).any()


@requires_gpu()
def test_translucency_brightens_backlit_leaves(r):
    r.set_options(translucency=True)
    on = r.render(time=1.0, hdr=True)
    r.set_options(translucency=False)
    off = r.render(time=1.0, hdr=True)
    lum = lambda x: x[..., :3] @ np.array([0.2126, 0.7152, 0.0722])  # noqa: E731
    d = lum(on) - lum(off)
    leaves = on[..., 3] > 0.99
    assert (d >= -1e-3).all()                              # translucency only adds light
    assert (d[leaves] > 1e-3).sum() > 10
    assert lum(on)[leaves].mean() > lum(off)[leaves].mean()


@requires_gpu()
def test_shadows_darken_the_region_in_the_trees_shadow(r):
    r.set_options(sun_elevation=45.0, sun_azimuth=110.0)   # shadow falls beside the tree
    r.set_options(shadows=True)
    on = r.render(time=1.0, hdr=True)
    r.set_options(shadows=False)
    off = r.render(time=1.0, hdr=True)
    shadow = (on[..., 3] > 0.2) & (on[..., 3] < 0.99)       # ground in the tree's shadow
    assert shadow.sum() > 20
    assert on[shadow, :3].sum(axis=-1).mean() < 0.8 * off[shadow, :3].sum(axis=-1).mean()


@requires_gpu()
@requires_glslang()
def test_glsl_shaders_render_the_same_frame(scene, r):
    """The GLSL vertex and fragment stages (SPIR-V from glslangValidator) against the WGSL ones."""
    from vegbake.viewer.render import Renderer

    wgsl = r.render(time=1.0, hdr=True)
    glsl = Renderer(scene, r.options, device=r.device, shader_language="glsl").render(
        time=1.0, hdr=True)
    diff = np.abs(wgsl[..., :3] - glsl[..., :3]).max(axis=-1)
    assert (diff > 1e-2 * (1 + np.abs(wgsl[..., :3]).max(axis=-1))).mean() < 0.001


@requires_gpu()
def test_options_are_validated():
    from vegbake.errors import OptionsError
    from vegbake.viewer.render import RenderOptions

    with pytest.raises(OptionsError, match="wind path"):
        RenderOptions(wind_path="geometry")
    with pytest.raises(OptionsError, match="size"):
        RenderOptions(width=2)


# ------------------------------------------------------------------ window + keys
def test_keys_change_parameters_and_save_toml(tmp_path):
    from vegbake.viewer.app import ViewerState, apply_key, save_params
    from vegbake.wind.params import WindParams, read_config

    p = WindParams().resolved(5.0)
    s = ViewerState(params=p, original=p)
    for k in ["+", "]", "]", "3", "ArrowUp", "G", "f", "t", "c"]:
        apply_key(s, k)
    assert math.isclose(s.params.strength, 1.1)
    assert math.isclose(s.params.direction, 30.0)
    assert math.isclose(s.params.amplitude[2], p.amplitude[2] * 1.25)
    assert s.params.amplitude[0] == p.amplitude[0]
    assert not s.translucency and s.wind_path == "vertex"
    out = save_params(s.params, tmp_path / "wind.toml")
    back = read_config(out)
    assert back == s.params
    apply_key(s, "r")
    assert s.params == p


@requires_gpu()
def test_window_code_path_on_offscreen_canvas(tmp_path):
    from rendercanvas.offscreen import RenderCanvas

    from vegbake.viewer.app import run_window
    from vegbake.viewer.demo import demo_scene
    from vegbake.viewer.render import RenderOptions
    from vegbake.wind.params import read_config

    msgs = []
    canvas, renderer, state = run_window(
        demo_scene(n_leaves=80), RenderOptions(width=96, height=64, shadow_size=256),
        title="test", config_out=tmp_path / "w.toml", canvas_class=RenderCanvas,
        echo=msgs.append)
    first = np.asarray(canvas.draw())
    assert first.shape[:2] == (64, 96) and first[..., :3].std() > 1
    for key in ["+", "s"]:
        canvas.submit_event({"event_type": "key_down", "key": key, "modifiers": ()})
    canvas.submit_event({"event_type": "pointer_down", "x": 10, "y": 10, "button": 1,
                         "modifiers": ()})
    canvas.submit_event({"event_type": "pointer_move", "x": 40, "y": 12, "button": 1,
                         "buttons": (1,), "modifiers": ()})
    az = renderer.camera.azimuth
    canvas._process_events()
    assert renderer.camera.azimuth != az
    assert read_config(tmp_path / "w.toml").strength == pytest.approx(state.params.strength)
    assert any("strength" in m for m in msgs)


# ------------------------------------------------------------------ CLI
@requires_gpu()
def test_cli_screenshot(example_glb, tmp_path):
    from click.testing import CliRunner

    from vegbake.cli.view import view
    from vegbake.io.images import read_image

    out = tmp_path / "shot.png"
    res = CliRunner().invoke(view, [str(example_glb), "--screenshot", str(out), "--size",
                                    "128x96", "--time", "1.5", "--shadow-size", "512", "-q"])
    assert res.exit_code == 0, res.output
    img = read_image(out) * 255.0  # written by OpenImageIO (no Pillow)
    assert img.shape == (96, 128, 3) and img.std() > 5


def test_cli_help_lists_the_keys():
    from click.testing import CliRunner

    from vegbake.cli.view import view

    res = CliRunner().invoke(view, ["--help"])
    assert res.exit_code == 0
    for word in ("--screenshot", "--no-translucency", "--wind-path", "save the parameters"):
        assert word in res.output


def test_cli_bad_size(example_glb):
    from click.testing import CliRunner

    from vegbake.cli.view import view
    from vegbake.errors import OptionsError

    res = CliRunner().invoke(view, [str(example_glb), "--screenshot", "x.png", "--size", "big"])
    assert isinstance(res.exception, OptionsError)


# ------------------------------------------------------------------ sky (numpy)
def test_sun_direction_convention():
    from vegbake.viewer.sky import sun_direction

    assert np.allclose(sun_direction(0, 0), [1, 0, 0])
    assert np.allclose(sun_direction(0, 90), [0, 0, -1])
    assert np.allclose(sun_direction(90, 33), [0, 1, 0])


def test_sky_is_blue_at_zenith_and_bright_near_the_sun():
    from vegbake.viewer.sky import sky_radiance, sun_direction

    sun = sun_direction(30, 0)
    zen = sky_radiance(np.array([[0.0, 1.0, 0.0]]), sun, 3.0)[0]
    assert zen[2] > zen[0]
    near = sky_radiance(sun_direction(32, 0)[None], sun, 3.0)[0]
    away = sky_radiance(sun_direction(32, 180)[None], sun, 3.0)[0]
    assert near.sum() > 2 * away.sum()


def test_sun_reddens_towards_the_horizon_and_with_turbidity():
    from vegbake.viewer.sky import sun_color, sun_direction

    high = sun_color(sun_direction(60, 0), 3.0)
    low = sun_color(sun_direction(5, 0), 3.0)
    hazy = sun_color(sun_direction(60, 0), 8.0)
    ratio = lambda c: c[2] / c[0]  # noqa: E731
    assert ratio(low) < ratio(high)
    assert ratio(hazy) < ratio(high)
    assert low.sum() < high.sum()


# ------------------------------------------------------------------ motion vectors
@requires_gpu()
def test_motion_view_shows_the_oracles_motion(scene):
    """`--show motion`: the per-pixel motion is the projected oracle motion between t - dt and
    t; without wind it is zero."""
    from vegbake.viewer.motion import MotionView
    from vegbake.viewer.render import Renderer, RenderOptions
    from vegbake.wind import animate
    from vegbake.wind.params import WindParams

    r = Renderer(scene, RenderOptions(width=W, height=H, shadow_size=SHADOW))
    mv = MotionView(r)
    t, dt = 3.0, 1.0 / 30.0
    img, px = mv.render(time=t, dt=dt)
    cam = r.camera
    vp = cam.view_proj(W / H, (max(cam.distance * 0.01, 0.01), cam.distance * 10 + 2000))
    w = scene.wind
    params = WindParams.from_extension(w.params)
    packed = w.branch_table.reshape(-1, 16)[: w.rows, :4].astype(np.float64)

    def project(p):
        c = np.c_[p, np.ones(len(p))] @ vp.T
        return c[:, :2] / c[:, 3:4] * 0.5 * np.array([W, -H])

    most = 0.0
    for prim in scene.primitives:
        pos = []
        for tt in (t, t - dt):
            if prim.pivots is not None:
                pos.append(animate.animate_leaves(prim.positions, prim.normals, prim.weights,
                                                  prim.rows, prim.pivots, packed, w.noise, params,
                                                  tt, w.levels, prim.curve.transpose(0, 2, 1))[0])
            else:
                pos.append(animate.animate_bark(prim.positions, prim.weights, prim.rows, packed,
                                                w.noise, params, tt, w.levels,
                                                prim.curve.transpose(0, 2, 1)))
        most = max(most, np.linalg.norm(project(pos[0]) - project(pos[1]), axis=1).max())
    shown = np.linalg.norm(px, axis=-1).max()
    assert most > 0.5                                     # the test means something
    assert 0.3 * most <= shown <= 1.02 * most + 0.01, (shown, most)
    drawn = np.linalg.norm(px, axis=-1) > 0.05
    assert np.abs(img[drawn, :2].astype(int) - img[~drawn, :2].astype(int).mean(0)).max() > 20
    r.set_options(strength_scale=0.0)
    _, still = mv.render(time=t, dt=dt)
    assert np.abs(still).max() == 0.0


@requires_gpu()
def test_window_and_cli_show_motion(tmp_path, example_glb):
    from click.testing import CliRunner
    from rendercanvas.offscreen import RenderCanvas

    from vegbake.cli.view import view
    from vegbake.viewer.app import run_window
    from vegbake.viewer.demo import demo_scene
    from vegbake.viewer.render import RenderOptions

    canvas, _, _ = run_window(demo_scene(n_leaves=80), RenderOptions(width=96, height=64,
                                                                     shadow_size=256),
                              title="test", config_out=tmp_path / "w.toml",
                              canvas_class=RenderCanvas, show="motion")
    frame = np.asarray(canvas.draw())
    assert frame.shape[:2] == (64, 96)
    out = tmp_path / "motion.png"
    res = CliRunner().invoke(view, [str(example_glb), "--screenshot", str(out),
                                    "--show", "motion", "--size", "128x96", "--time", "2"])
    assert res.exit_code == 0, res.output
    assert out.is_file() and "motion vectors up to" in res.output
