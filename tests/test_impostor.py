"""The octahedral impostor (#21): the view map, the glTF extension and its draw in vegbake's
viewer (offscreen, lavapipe); the atlas bake and its gains are in test_impostor_atlas.py.  The
built trees are conftest's session fixtures ``impostor_demo`` and ``impostor_small``."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gpu_util import requires_gpu
from impostor_frames import frames as _frames, phase_times as _phase_times
from validator import problems, validate
from vegbake.lod import octahedral
from vegbake.viewer.gltf import load_scene
from vegbake.wind.animate import animate_leaves, branch_displacement, decode_noise
from vegbake.wind.params import WindParams


def test_octahedral_map_round_trip_and_the_three_views():
    rng = np.random.default_rng(3)
    d = rng.normal(size=(2000, 3))
    d[:, 1] = np.abs(d[:, 1])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    q = octahedral.encode(d)
    assert np.abs(q).max() <= 1 + 1e-12
    np.testing.assert_allclose(octahedral.decode(q), d, atol=1e-12)
    # the border of the square is the horizon, its centre straight up
    np.testing.assert_allclose(octahedral.decode(np.array([[1.0, 0.3], [-0.2, -1.0]]))[:, 1], 0,
                               atol=1e-12)
    np.testing.assert_allclose(octahedral.decode(np.zeros(2)), [0, 1, 0], atol=1e-12)
    n = 12
    views = octahedral.view_directions(n)
    for j, i in [(0, 0), (5, 7), (11, 3), (11, 11)]:
        cells, w = octahedral.nearest3(views[j, i], n)
        # at a view's own direction that view takes all the weight
        assert np.isclose(w.max(), 1.0) and tuple(cells[np.argmax(w)]) == (i, j)
    for x in d[:200]:
        cells, w = octahedral.nearest3(x, n)
        assert np.isclose(w.sum(), 1.0) and (w >= -1e-12).all()
        assert (cells >= 0).all() and (cells <= n - 1).all()
        # the blended views lie within one grid step of the direction
        g = octahedral.grid_position(x, n)
        assert np.abs(cells - g[None, :]).max() <= 1.0 + 1e-9
    # the basis the renderer's look_at uses: right-handed, orthonormal, up for a side view
    s, u = octahedral.view_basis(views.reshape(-1, 3))
    np.testing.assert_allclose(np.einsum("ij,ij->i", s, u), 0, atol=1e-12)
    np.testing.assert_allclose(np.cross(s, u), views.reshape(-1, 3), atol=1e-12)


@pytest.fixture(scope="module")
def demo(impostor_demo):
    return impostor_demo


@pytest.fixture(scope="module")
def small(impostor_small):
    return impostor_small


@requires_gpu()
def test_a_static_impostor_has_no_wind(demo):
    tree, glb = demo
    imp = tree.meta["impostor"]
    assert imp.switch_height == 30.0 and imp.sway_px < 0.5 and not imp.sways
    (card,) = load_scene(glb).lods[-1]
    assert card.weights is None and card.rows is None and card.pivots is None


@requires_gpu()
def test_impostor_file_validates_and_reads_back(small):
    tree, glb = small
    report = validate(glb)[0]
    assert report["issues"]["numErrors"] == 0 and not problems(report), problems(report)
    imp = tree.meta["impostor"]
    scene = load_scene(glb)
    (card,) = scene.lods[-1]
    data = card.impostor
    assert data is not None and data.views == imp.views and data.tile == imp.tile
    assert data.color.shape == (imp.views * imp.tile, imp.views * imp.tile, 4)
    np.testing.assert_allclose(data.center, imp.center, rtol=1e-6)
    # the fallback: two crossed cards of ROWS bands, alpha MASK
    assert len(card.indices) // 3 == 24 and card.material.alpha_mode == "MASK"
    cover = data.color[..., 3]
    assert 0.05 < (cover > 0).mean() < 0.8           # the tree, not the whole tile
    # the normals are unit vectors where the tree is, the depth within the quad
    n = data.normal_depth[..., :3][cover > 0.5] * 2 - 1
    assert np.abs(np.linalg.norm(n, axis=1) - 1).max() < 0.05
    # sways unless its sway at its switch height is under half a pixel
    assert imp.sways == (imp.sway_px >= 0.5) and imp.sways == (card.weights is not None)
    assert imp.sways, imp.sway_px                  # at 500 px the small tree sways
    # the fallback cards sway with the LOD-0 stem vertex at their height, no flutter
    wd = tree.wind
    noise = decode_noise(wd.noise)
    params = dataclasses.replace(WindParams.from_extension(wd.params), strength=2.0)
    curve = None if card.curve is None else card.curve.transpose(0, 2, 1)
    moved, _ = animate_leaves(card.positions, card.normals, card.weights, card.rows, card.pivots,
                              wd.packed, noise, params, 3.0, wd.levels, curve)
    stem = branch_displacement(wd.weights[imp.source], wd.rows[imp.source], wd.packed, noise,
                               params, 3.0, wd.levels, wd.curve[imp.source])
    np.testing.assert_allclose(moved - card.positions, stem, atol=1e-4 * tree.height)
    # every vertex of a row has the same motion (the quad's row moves as one)
    rows = np.asarray(card.positions[:, 1])
    for y in np.unique(np.round(rows, 5)):
        sel = np.isclose(rows, y, atol=1e-5)
        assert np.ptp(stem[sel], axis=0).max() < 1e-9


@requires_gpu()
def test_viewer_draws_the_impostor_where_lod0_is(demo):
    """From a view's own direction (far, nearly orthographic) the drawn quad covers what LOD 0
    covers under the wind (the mean over the bake's wind phases), pixel for pixel within the
    tile's resolution, in LOD 0's colour; between views (blend of three) the coverage stays
    within 5 %."""
    from vegbake.viewer.render import Camera

    tree, glb = demo
    scene = load_scene(glb)
    data = scene.lods[-1][0].impostor
    k = len(scene.lods) - 1
    r = data.radius
    dist = 100 * r
    fov = math.degrees(2 * math.atan(r / dist))
    n = data.views
    d = octahedral.view_directions(n)[n - 1, n - 1]           # +X, on the horizon
    cam = Camera(target=data.center.astype(np.float64), azimuth=0.0, elevation=0.0,
                 distance=dist, fov=fov)
    assert np.allclose((cam.eye - cam.target) / dist, d, atol=1e-9)
    f0, f1 = _frames(scene, k, cam, data.tile, times=_phase_times())
    a0, a1 = f0.alpha.sum(), f1.alpha.sum()
    print("exact view: coverage", a0, a1)
    assert a0 > 50 and abs(a1 / a0 - 1) < 0.03, (a0, a1)
    # the same shape in the same place: the coverage blurred over one texel correlates, and
    # far better than with the image mirrored (the tree is not symmetric)
    from scipy.ndimage import gaussian_filter

    ga, gb = (gaussian_filter(x, 1.0) for x in (f0.alpha, f1.alpha))
    corr = np.corrcoef(ga.ravel(), gb.ravel())[0, 1]
    mirrored = np.corrcoef(ga.ravel(), gb[:, ::-1].ravel())[0, 1]
    print("exact view: correlation", corr, "mirrored", mirrored)
    assert corr > 0.95 and mirrored < corr - 0.1, (corr, mirrored)
    from vegbake.lod.measure import _delta_e

    de = _delta_e(f0.surface, f1.surface)
    print("exact view: surface colour dE00", de)
    assert de < 1.5, (f0.surface, f1.surface)
    cam2 = Camera(target=data.center.astype(np.float64), azimuth=23.0, elevation=11.0,
                  distance=dist, fov=fov)
    f0, f1 = _frames(scene, k, cam2, data.tile, times=_phase_times())
    print("between views: coverage", f0.alpha.sum(), f1.alpha.sum())
    assert abs(f1.alpha.sum() / f0.alpha.sum() - 1) < 0.05, (f0.alpha.sum(), f1.alpha.sum())


@requires_gpu()
def test_the_drawn_impostor_sways(small):
    """The quad's rows move as the GPU animates the fallback cards' row vertices, which is
    the oracle's displacement of the chosen LOD-0 bark vertices; with the wind on the drawn
    frame changes over time, without it nothing moves."""
    from vegbake.viewer.gpu import pack_rest_vertices
    from vegbake.viewer.render import Camera, Renderer, RenderOptions

    tree, glb = small
    scene = load_scene(glb)
    k = len(scene.lods) - 1
    (card,) = scene.lods[k]
    data = card.impostor
    w = scene.wind
    strength = 4.0
    params = WindParams.from_extension(w.params)
    params = dataclasses.replace(params, strength=params.strength * strength)
    packed = w.branch_table.reshape(-1, 16)[: w.rows, :4]
    cam = Camera(target=data.center.astype(np.float64), azimuth=60.0, elevation=5.0,
                 distance=6 * data.radius, fov=25.0)
    opts = RenderOptions(width=128, height=128, ground=False, shadow_size=256,
                         strength_scale=strength)
    r = Renderer(scene.level(k), opts)
    rest = pack_rest_vertices(card.positions, card.normals, card.weights, card.rows, None,
                              card.pivots, card.curve)
    frames = []
    for t in (0.0, 1.3, 2.6):
        r.wind.update(r.device, time=t, params=r.params, strength_scale=strength)
        got = r.animators[True].run(r.wind, rest)[:, 0, :3] - card.positions
        want = branch_displacement(card.weights, card.rows, packed, w.noise, params, t,
                                   w.levels, card.curve.transpose(0, 2, 1))
        np.testing.assert_allclose(got, want, atol=1e-4 * scene.height)
        r.render(camera=cam, time=t)
        frames.append(r.ids() > 1)
    assert np.abs(want).max() > 2e-3 * scene.height          # it does move
    assert all((frames[0] ^ f).sum() > 0 for f in frames[1:])
    still = Renderer(scene.level(k), dataclasses.replace(opts, wind=False))
    a = still.render(camera=cam, time=0.0)
    np.testing.assert_array_equal(a, still.render(camera=cam, time=2.6))


_BAYER = (np.array([[0, 8, 2, 10], [12, 4, 14, 6], [3, 11, 1, 9], [15, 7, 13, 5]]) + 0.5) / 16


@requires_gpu()
def test_dithered_cross_fade_hands_pixels_over(demo):
    """Over the band about a switch height both levels are drawn and each pixel shows one of
    them: at share 0 the frame is the finer level's (ids exactly, colour within one 8-bit
    step), at 1 the coarser one's,
    and in between the pixels whose 4 x 4 Bayer threshold is under the share show the coarser
    level exactly (ids), the others the finer; mesh -> mesh and mesh -> impostor."""
    from vegbake.lod.measure import level_camera
    from vegbake.viewer.crossfade import BAND, fade_scene, fade_state
    from vegbake.viewer.render import Renderer, RenderOptions

    tree, glb = demo
    scene = load_scene(glb)
    assert len(scene.lods) == 3
    for fine, coarse in ((0, 1), (1, 2)):
        h = scene.lod_heights[coarse]
        # the share grows across the band, 0 at its top, 1 at its bottom
        shares = [fade_state(scene, x)[2] for x in np.linspace((1 + BAND) * h * 0.999,
                                                                (1 - BAND) * h * 1.001, 6)]
        assert shares[0] < 0.01 and shares[-1] > 0.99 and np.all(np.diff(shares) > 0)
        assert fade_state(scene, (1 + BAND) * h * 1.01) is None
        assert fade_state(scene, h)[:2] == (fine, coarse)
        cam, side = level_camera(scene, h)
        opts = RenderOptions(width=side, height=side, ground=False, shadow_size=1024, time=1.0)
        frames = {}
        for k in (fine, coarse):
            r = Renderer(scene.level(k), opts)
            frames[k] = (r.render(camera=cam), r.ids())
        r = Renderer(fade_scene(scene, fine, coarse), opts)
        y, x = np.mgrid[:side, :side]
        threshold = _BAYER[y % 4, x % 4]
        for share in (0.0, 0.3, 0.7, 1.0):
            r.set_lod_fade(share)
            r.invalidate_exposure()
            img, ids = r.render(camera=cam), r.ids()
            if share in (0.0, 1.0):
                want = frames[fine if share == 0.0 else coarse]
                np.testing.assert_array_equal(ids, want[1])
                # the same surfaces; the shadow map is fitted to both levels' bounds (and the
                # exposure follows): one 8-bit step at most
                assert np.abs(img.astype(int) - want[0]).max() <= 1
                continue
            to_coarse = threshold < share
            np.testing.assert_array_equal(ids[to_coarse], frames[coarse][1][to_coarse])
            np.testing.assert_array_equal(ids[~to_coarse], frames[fine][1][~to_coarse])
            assert ((ids > 1) & to_coarse).any() and ((ids > 1) & ~to_coarse).any()


@requires_gpu()
@pytest.mark.parametrize("command,extra", [("prune", ()), ("quantize", ()),
                                           ("optimize", ("--simplify", "false")),
                                           ("optimize", ())])
def test_the_impostor_survives_gltf_transform(small, tmp_path, command, extra):
    """glTF-Transform with vegbake's module keeps ``VEGBAKE_impostor`` and both atlases (it
    dropped the extension as unknown and pruned the normal+depth atlas, so the viewer drew the
    colour atlas as a plain cut-out); the normal+depth atlas is data: never resized or
    re-encoded. `optimize`'s simplify re-meshes the fallback cards (24 -> 5 triangles on
    ``small``): the viewer then draws the cards, never a quad from vertices that are gone."""
    import json
    import struct
    import subprocess

    from consumers import ROOT, has_node_module, node

    if not (node() and has_node_module("@gltf-transform/cli")):
        pytest.skip("node and @gltf-transform/cli are needed (npm ci)")
    _, glb = small
    dst = tmp_path / f"{command}{len(extra)}.glb"
    proc = subprocess.run([node(), str(ROOT / "node_modules/@gltf-transform/cli/bin/cli.js"),
                           command, str(glb), str(dst), *extra, "--config",
                           str(ROOT / "js/gltf-transform/gltf-transform.config.mjs")],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "VEGBAKE_impostor" not in proc.stdout + proc.stderr
    report = validate(dst)[0]
    assert report["issues"]["numErrors"] == 0 and not problems(report), problems(report)

    def doc(p):
        data = p.read_bytes()
        n = struct.unpack_from("<I", data, 12)[0]
        return json.loads(data[20:20 + n])

    def ext(d):
        return [p["extensions"]["VEGBAKE_impostor"] for m in d["meshes"] for p in m["primitives"]
                if "VEGBAKE_impostor" in p.get("extensions", {})]

    before, after = ext(doc(glb)), ext(doc(dst))
    assert len(after) == len(before) == 1
    strip = lambda e: {k: v for k, v in e.items() if not k.endswith("Texture")}  # noqa: E731
    assert strip(after[0]) == strip(before[0])
    a, card = load_scene(glb).lods[-1][0].impostor, load_scene(dst).lods[-1][0]
    if command == "optimize" and not extra:
        assert card.impostor is None and len(card.indices) < 24 * 3   # the cards, simplified
        return
    b = card.impostor
    assert b is not None
    np.testing.assert_array_equal(b.normal_depth, a.normal_depth)   # data: untouched
    assert b.color.shape == a.color.shape


@requires_gpu()
def test_the_noise_shift_of_the_bench_moves_only_which_subsamples_the_impostor_keeps(demo):
    """bench_impostor_criteria.py ``--dither-shifts`` (docs/lod.md "The impostor's coverage
    noise"): shifted by (0, 0) the impostor's frame is the shipped shader's bit for bit;
    shifted by one pixel the same quad keeps other subsamples (the ids differ) while its
    coverage summed over the tree stays within 3 %."""
    import sys

    from consumers import ROOT

    sys.path.insert(0, str(ROOT / "bench"))
    from bench_impostor_criteria import shifted_noise
    from vegbake.lod.measure import level_camera, render_frame
    from vegbake.viewer.render import Renderer, RenderOptions

    _, glb = demo
    scene = load_scene(glb)
    k = len(scene.lods) - 1
    assert scene.lods[k][0].impostor is not None
    cam, side = level_camera(scene, 30.0, viewport=1080.0)
    opts = RenderOptions(width=side * 4, height=side * 4, ground=False, shadow_size=1024, time=1.0)

    def frame():
        r = Renderer(scene.level(k), opts)
        f = render_frame(r, cam, 1.0, 4)
        return f, r.ids()

    shipped, ids0 = frame()
    with shifted_noise(0, 0):
        same, ids_same = frame()
    with shifted_noise(1, 0):
        moved, ids_moved = frame()
    again, _ = frame()                       # the shader as shipped once the shift is closed
    np.testing.assert_array_equal(ids_same, ids0)
    np.testing.assert_array_equal(same.alpha, shipped.alpha)
    np.testing.assert_array_equal(again.alpha, shipped.alpha)
    changed = (ids_moved != ids0).mean()
    print("subsamples changed", changed, "coverage", shipped.alpha.sum(), moved.alpha.sum())
    assert changed > 0.002
    assert abs(moved.alpha.sum() / shipped.alpha.sum() - 1) < 0.03
    assert np.abs(moved.alpha - shipped.alpha).max() > 0


@requires_gpu()
def test_alpha_to_coverage_over_the_resolve_block_gives_each_pixel_its_mean_coverage(demo):
    """``RenderOptions.resolve`` (docs/lod.md "Alpha to coverage"): in a frame box filtered by
    4 x 4 (the criteria's supersampling) the impostor keeps, in each block, the round(sum) of
    its subsamples' coverage, so every output pixel's coverage is its expected coverage within
    1/16 (the mean over 16 constant thresholds of the alpha test, (k + 0.5) / 16, each
    subsample within 1/32 of its coverage), not the noise test's count (which strays from
    it by more), and no longer depends on where the noise falls."""
    import sys
    import types

    from consumers import ROOT

    sys.path.insert(0, str(ROOT / "bench"))
    from bench_impostor_criteria import IGN_CALL, shifted_noise
    from vegbake import shaders
    from vegbake.lod.measure import level_camera, render_frame
    from vegbake.viewer import impostor as draw
    from vegbake.viewer.options import OptionsError
    from vegbake.viewer.render import Renderer, RenderOptions

    with pytest.raises(OptionsError):
        RenderOptions(resolve=0)
    _, glb = demo
    scene = load_scene(glb)
    k = len(scene.lods) - 1
    cam, side = level_camera(scene, 8.0, viewport=1080.0)
    opts = RenderOptions(width=side * 4, height=side * 4, ground=False, shadow_size=1024, time=1.0)

    def alpha(**kw):
        return render_frame(Renderer(scene.level(k), dataclasses.replace(opts, **kw)), cam, 1.0,
                            4).alpha

    def load(threshold):
        def f(name, *a, **kw):
            text = shaders.load(name, *a, **kw)
            return text.replace(IGN_CALL, f"{threshold:.6f}") if name == "impostor.wgsl" else text
        return f

    expected = []
    try:
        for t in range(16):
            draw.shaders = types.SimpleNamespace(load=load((t + 0.5) / 16))
            expected.append(alpha())
    finally:
        draw.shaders = shaders
    expected = np.mean(expected, axis=0)
    noise, a2c = alpha(), alpha(resolve=4)
    with shifted_noise(1, 0):
        a2c_moved = alpha(resolve=4)
    err_noise = np.abs(noise - expected).max()
    err_a2c = np.abs(a2c - expected).max()
    print("coverage", expected.sum(), noise.sum(), a2c.sum(), "largest pixel error noise",
          err_noise, "alpha to coverage", err_a2c)
    assert expected.sum() > 10
    assert err_a2c <= 1 / 16 + 1e-9 < err_noise
    assert abs(a2c.sum() / expected.sum() - 1) < 0.01
    np.testing.assert_array_equal(a2c_moved, a2c)
