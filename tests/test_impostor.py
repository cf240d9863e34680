"""The octahedral impostor (#21): the view map, the bake, the glTF extension and its draw
in vegbake's viewer (offscreen, lavapipe)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gpu_util import requires_gpu
from validator import problems, validate
from vegbake.bake.stages import BakeOptions
from vegbake.cli.build import build_tree, export_tree
from vegbake.examples import write_example
from vegbake.lod import LodOptions, octahedral
from vegbake.pipeline import Context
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


def _build(tmp, preset, screen_height):
    obj = tmp / f"{preset}.obj"
    write_example(obj, preset=preset, seed=0)
    tree = build_tree(obj, bake=BakeOptions(ao=False, leaf_size=32, bark_size=32),
                      lod=LodOptions(levels=2, impostor=True, screen_height=screen_height,
                                     method="halving"),
                      ctx=Context(verbosity=0))
    glb = tmp / f"{preset}.glb"
    export_tree(tree, glb, "glb", Context(verbosity=0))
    return tree, glb


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    # the impostor drawn up to 30 px: the demo tree's sway there is under half a pixel (0.37 px;
    # 0.62 px at 50 px since the wind turns cross-sections and children with their parents)
    return _build(tmp_path_factory.mktemp("impostor_demo"), "demo", 120.0)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    # drawn up to 500 px: it sways
    return _build(tmp_path_factory.mktemp("impostor_small"), "small", 2000.0)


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


def _frames(scene, level, cam, size, ss=4, times=(0.0,), **kw):
    """LOD 0 and ``level`` at the same exposure, ``ss`` x supersampled (lod/measure.py Frame):
    the coverage of a pixel is the share of its subsamples that show the tree (a 1x frame
    over-covers: alpha-tested leaves at coarse mips, +35 % on demo at 32 px).  LOD 0's frame
    is the mean of its frames at ``times``; the level's is at the first."""
    from vegbake.lod.measure import Frame, render_frame, share_exposure
    from vegbake.viewer.render import Renderer, RenderOptions

    opts = RenderOptions(width=size * ss, height=size * ss, ground=False, shadow_size=1024, **kw)
    r0 = Renderer(scene.level(0), opts)
    r0.render(camera=cam)
    fs = [render_frame(r0, cam, t, ss) for t in times]
    f0 = Frame(srgb=np.mean([f.srgb for f in fs], axis=0),
               alpha=np.mean([f.alpha for f in fs], axis=0),
               surface=np.mean([f.surface for f in fs], axis=0))
    r1 = Renderer(scene.level(level), opts)
    share_exposure(r0, r1)
    return f0, render_frame(r1, cam, times[0], ss)


def _phase_times():
    """The wind times the impostor's colour and coverage are the mean of."""
    from vegbake.lod.impostor import WIND_PERIOD, WIND_PHASES

    return tuple((k + 0.5) * WIND_PERIOD / WIND_PHASES for k in range(WIND_PHASES))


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


def _five_views(demo):
    """The demo's LOD 0 and five nearly orthographic cameras around it (azimuths and
    elevations spread over the hemisphere)."""
    from vegbake.viewer.render import Camera

    _, glb = demo
    scene = load_scene(glb).level(0)
    lo, hi = scene.bounds
    c = (lo + hi) / 2
    r = float(np.linalg.norm(hi - lo)) / 2
    return scene, [Camera(target=c.astype(np.float64), azimuth=az, elevation=el,
                          distance=100 * r, fov=math.degrees(2 * math.atan(0.01)))
                   for az, el in ((0.0, 0.0), (75.0, 20.0), (200.0, 45.0), (310.0, 85.0),
                                  (130.0, 5.0))]


@requires_gpu()
def test_all_views_in_one_pass_are_the_single_frames(demo):
    """The bake draws every view into its own viewport of one atlas in one submission (shadow
    and leaf-layer maps once): each view is the frame the renderer draws alone from that
    camera (what each pixel shows, its radiance and depth, the exposure statistics), and the
    same views again give the same bits."""
    from vegbake.lod.impostor_views import render_views
    from vegbake.viewer.render import Renderer, RenderOptions

    scene, cams = _five_views(demo)
    big = 48
    st = render_views(scene, cams, big, shadow_size=512)
    again = render_views(scene, cams, big, shadow_size=512)
    for k in ("hdr", "ids", "ndc_depth"):
        assert np.array_equal(getattr(st, k), getattr(again, k)), k
    assert st.hdr.shape == (5, big, big, 3) and st.ids.shape == (5, big, big)
    one = Renderer(scene, RenderOptions(width=big, height=big, ground=False, wind=False,
                                        shadow_size=512))
    for v, cam in enumerate(cams):
        one.invalidate_exposure()
        hdr = one.render(camera=cam, hdr=True)[..., :3]
        ids = one.ids()
        tree = ids > 1
        assert tree.sum() > 100                       # the tree is in every view
        # the rasteriser snaps edges a little differently at another viewport offset
        assert (ids != st.ids[v]).mean() < 0.002
        same = ids == st.ids[v]
        rel = np.abs(hdr - st.hdr[v])[same].max(axis=-1) / np.maximum(hdr[same].max(axis=-1), 1e-3)
        assert np.median(rel) < 1e-3 and np.mean(rel < 0.01) > 0.99, np.percentile(rel, [50, 99])
        la, ml = one.stats()
        assert abs(st.log_average[v] / la - 1) < 2e-3 and abs(st.max_luminance[v] / ml - 1) < 2e-2


@requires_gpu()
def test_views_in_chunks_of_submissions_are_the_same_bits(demo, monkeypatch):
    """The atlas is drawn a few views per submission (a software rasteriser bins a whole
    submission's triangles first: 144 views of paper in one held ~1 GB, the conifer's default
    build peaked at 3.7 GiB); the views do not overlap, so every chunking gives the same bits
    as one submission, at rest and under the wind."""
    from vegbake.lod import impostor_views

    scene, cams = _five_views(demo)
    got = {}
    for per in (1000, 2, 1):
        monkeypatch.setattr(impostor_views, "VIEWS_PER_SUBMISSION", per)
        vr = impostor_views.ViewRenderer(scene, cams, 40, shadow_size=512)
        got[per] = (vr.render(), vr.render(1.3, views=[3, 0, 4]))
    for per in (2, 1):
        for a, b in zip(got[1000], got[per]):
            for k in ("hdr", "ids", "ndc_depth"):
                assert np.array_equal(getattr(a, k), getattr(b, k)), (per, k)
    assert got[1][0].ids.shape == (5, 40, 40) and got[1][1].ids.shape == (3, 40, 40)


@requires_gpu()
def test_level_gains_keep_lod0s_coverage_when_drawn_small(demo):
    """LOD 0 covers more of a view as it is drawn smaller (alpha-tested leaves at coarse
    mips): drawn with a quarter of the bake's resolution, the atlas's own coverage misses
    that; the per-level coverage gains in the file bring it back to LOD 0's."""
    from vegbake.viewer.render import Camera

    _, glb = demo
    scene = load_scene(glb)
    (card,) = scene.lods[-1]
    data = card.impostor
    k = len(scene.lods) - 1
    gain = np.asarray(data.level_gain)
    assert gain.shape == (min(int(np.log2(data.tile)), 3) + 3, 4) and data.gain_first_lod == -2
    assert gain[0, 3] == 1.0 and gain[1:4, 3].min() > 1.1     # LOD 0 grows when drawn small
    r = data.radius
    dist = 100 * r
    fov = math.degrees(2 * math.atan(r / dist))
    cam = Camera(target=data.center.astype(np.float64), azimuth=0.0, elevation=0.0,
                 distance=dist, fov=fov)
    size = data.tile // 4                      # drawn at mip level 0 (4 x 8 subsamples)
    f0, f1 = _frames(scene, k, cam, size, times=_phase_times())
    with_gain = f1.alpha.sum() / f0.alpha.sum()              # the per-view gains
    vg, data.view_gain = data.view_gain, None
    f0, f1 = _frames(scene, k, cam, size, times=_phase_times())
    pooled = f1.alpha.sum() / f0.alpha.sum()                 # levelGain alone
    data.level_gain = np.ones_like(gain)
    f0, f1 = _frames(scene, k, cam, size, times=_phase_times())
    without = f1.alpha.sum() / f0.alpha.sum()
    data.view_gain, data.level_gain = vg, gain
    print("coverage over LOD 0's at", size, "px:", with_gain, "pooled gains", pooled,
          "without the gains", without)
    assert abs(with_gain - 1) < 0.08 and abs(pooled - 1) < 0.08 and without < 0.85, (
        with_gain, pooled, without)


def test_view_gains_are_each_views_own_and_blend_with_the_views():
    """``level_gains`` with the view directions: each measured view keeps its own gains and
    the others take the inverse-squared-distance mean of the 4 nearest; the coverage gain of a
    view solves its own ``sum min(g a, 1) = t sum a``; the viewer blends the gains of the
    three views it draws with their weights (1 at a view's own direction)."""
    from vegbake.lod.impostor_tiles import _solve_gain, _spread
    from vegbake.viewer.impostor import ImpostorData, blended_gain

    a = np.zeros((2, 4, 4))
    a[0, :2] = 0.5                              # 8 texels half covered
    a[1, :, :2] = 1.0                           # 8 texels covered: no gain can add coverage
    g = _solve_gain(a, np.array([1.5, 0.8]))
    assert g[0] == pytest.approx(1.5, rel=1e-6) and g[1] == pytest.approx(0.8)
    a[0, :1] = 0.9                              # 4 texels 0.9, 4 at 0.5: the 0.9 ones clip at 1
    g = _solve_gain(a[:1], np.array([1.3]))     # 4 + 4 x 0.5 g = 1.3 x 5.6
    assert g[0] == pytest.approx(1.64, abs=1e-6)
    assert np.minimum(a[0] * g[0], 1).sum() == pytest.approx(1.3 * 5.6, abs=1e-5)
    n = 6
    dirs = octahedral.view_directions(n).reshape(-1, 3)
    sub = np.array([0, 7, 20, 35])
    vals = np.arange(4 * 2 * 4, dtype=np.float64).reshape(4, 2, 4)
    out = _spread(dirs, sub, vals)
    assert out.shape == (n * n, 2, 4)
    assert np.allclose(out[sub], vals, atol=1e-6)          # a measured view keeps its own
    assert (out.min(axis=0) >= vals.min(axis=0) - 1e-9).all()
    assert (out.max(axis=0) <= vals.max(axis=0) + 1e-9).all()
    vg = np.random.default_rng(1).uniform(0.5, 2.0, (n * n, 3, 4)).astype(np.float32)
    data = ImpostorData(color=np.zeros((1, 1, 4)), normal_depth=np.zeros((1, 1, 4)), views=n,
                        tile=8, rows=2, center=np.array([0.0, 1.0, 0.0], np.float32),
                        radius=1.0, radiance_scale=1.0, sun=np.array([0, 1, 0], np.float32),
                        level_gain=np.ones((3, 4), np.float32), view_gain=vg)
    v = 2 * n + 3                                           # row 2, column 3
    eye = data.center + 50 * octahedral.view_directions(n)[2, 3]
    assert np.allclose(blended_gain(data, eye), vg[v], atol=1e-5)
    d = np.array([0.3, 0.2, 0.9])
    d /= np.linalg.norm(d)
    cells, w = octahedral.nearest3(d, n)
    want = sum(wk * vg[c[1] * n + c[0]] for c, wk in zip(cells, w))
    assert np.allclose(blended_gain(data, data.center + 50 * d), want, atol=1e-5)
    data.view_gain = None                                   # a file without: levelGain
    assert np.array_equal(blended_gain(data, eye), data.level_gain)


@requires_gpu()
def test_view_gains_give_lod0s_colour_and_coverage_drawn_small(demo):
    """Drawn at a quarter of the bake's resolution from a measured view's direction, the
    impostor with its per-view gains (``viewLevelGain``) has LOD 0's surface colour and
    coverage there closer than with the pooled gains alone (``levelGain``: the same factor
    from every direction, while LOD 0's colour moves with its resolution by the view)."""
    from vegbake.lod.impostor_tiles import GAIN_VIEWS
    from vegbake.lod.measure import _delta_e
    from vegbake.viewer.render import Camera

    _, glb = demo
    scene = load_scene(glb)
    (card,) = scene.lods[-1]
    data = card.impostor
    k = len(scene.lods) - 1
    n = data.views
    vg = data.view_gain
    assert vg.shape == (n * n, len(data.level_gain), 4)
    sub = np.unique(np.round(np.linspace(0, n * n - 1, GAIN_VIEWS)).astype(np.int64))
    r = data.radius
    dist = 100 * r
    fov = math.degrees(2 * math.atan(r / dist))
    size = data.tile // 4
    rows = []
    for v in sub[[4, 9]]:
        d = octahedral.view_directions(n).reshape(-1, 3)[v]
        cam = Camera(target=data.center.astype(np.float64),
                     azimuth=math.degrees(math.atan2(-d[2], d[0])),
                     elevation=math.degrees(math.asin(min(1.0, d[1]))), distance=dist, fov=fov)
        res = []
        for view_gain in (vg, None):
            data.view_gain = view_gain
            f0, f1 = _frames(scene, k, cam, size, times=_phase_times())
            res.append((_delta_e(f0.surface, f1.surface),
                        abs(f1.alpha.sum() / f0.alpha.sum() - 1)))
        data.view_gain = vg
        rows.append(res)
    print("per view (dE00, coverage error) vs pooled:", rows)
    for (de_v, c_v), (de_p, c_p) in rows:
        assert de_v < 0.8 * de_p and c_v < 0.06, rows


def test_three_blends_the_view_gains_as_the_viewer():
    """js/three/vegbake-impostor.js ``blendedGain`` (run by Node) gives the gains
    viewer/impostor.py ``blended_gain`` gives, for eyes all round the tree."""
    import json
    import shutil
    import subprocess
    from pathlib import Path

    from vegbake.viewer.impostor import ImpostorData, blended_gain

    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not on PATH")
    n = 6
    vg = np.random.default_rng(2).uniform(0.5, 2.0, (n * n, 3, 4)).astype(np.float32)
    center = [0.1, 1.0, -0.2]
    data = ImpostorData(color=np.zeros((1, 1, 4)), normal_depth=np.zeros((1, 1, 4)), views=n,
                        tile=8, rows=2, center=np.array(center, np.float32), radius=1.0,
                        radiance_scale=1.0, sun=np.array([0, 1, 0], np.float32),
                        level_gain=np.ones((3, 4), np.float32), view_gain=vg)
    eyes = [[30, 5, 2], [-3, 40, 7], [2, 1.2, -50], [-20, -3, -20], [0.1, 60, -0.2]]
    want = np.array([blended_gain(data, e).reshape(-1) for e in eyes])
    src = (Path(__file__).resolve().parent.parent / "js/three/vegbake-impostor.js").read_text()
    fn = src[src.index("function blendedGain"):src.index("export async function installImpostors")]
    js = (fn + f"\nconst vg = {json.dumps(vg.reshape(n * n, -1).tolist())};\n"
          f"const eyes = {json.dumps(eyes)};\nconsole.log(JSON.stringify(eyes.map((e) => "
          f"blendedGain(vg, {n}, {json.dumps(center)}, {{x: e[0], y: e[1], z: e[2]}}, 3))));")
    got = np.array(json.loads(subprocess.run([node, "-e", js], capture_output=True, text=True,
                                             check=True).stdout))
    assert np.abs(got - want).max() < 1e-5


def test_subgrid_views_spread_over_the_rows_and_columns():
    """``subgrid_views``: an evenly spaced sub-grid of the view grid (on a 16 x 16 grid, 16
    views evenly along the flat index all lie on its diagonal)."""
    from vegbake.lod.impostor import subgrid_views

    v = subgrid_views(12, 16)
    assert sorted(set(v // 12)) == sorted(set(v % 12)) == [0, 4, 7, 11] and len(v) == 16
    spread = np.unique(np.round(np.linspace(0, 255, 16)).astype(np.int64))
    assert (spread // 16 == spread % 16).all()                  # the diagonal
    v = subgrid_views(16, 16)
    assert len(set(v // 16)) == len(set(v % 16)) == 4
