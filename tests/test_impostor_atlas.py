"""The octahedral impostor's atlas (#21): all views in one pass and in chunks of submissions,
the per-level and per-view gains, the sub-grid of measured views (offscreen, lavapipe).  The
demo tree is conftest's session fixture ``impostor_demo`` (shared with test_impostor.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpu_util import requires_gpu
from impostor_frames import frames as _frames, phase_times as _phase_times
from vegbake.lod import octahedral
from vegbake.viewer.gltf import load_scene


@pytest.fixture(scope="module")
def demo(impostor_demo):
    return impostor_demo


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
    from vegbake.lod.impostor import SUBSET, subgrid_views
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
    # the views the gains were measured from (lod/impostor.py SUBSET)
    sub = (subgrid_views(n, GAIN_VIEWS) if SUBSET == "subgrid" else
           np.unique(np.round(np.linspace(0, n * n - 1, GAIN_VIEWS)).astype(np.int64)))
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


def test_view_colour_gains_are_ratios_of_radiance():
    """The shader multiplies the atlas's radiance by a view's colour gain, and the tone curve
    bends: a gain that is a ratio of tone-mapped surface colours under-corrects (LOD 0 twice
    as bright drawn small reads as less than twice through the curve).  The surfaces the
    gains divide are the radiance whose tone-mapped value is each view's mean (the curve
    inverted under that view's exposure), so a view whose LOD 0 is twice as bright gets a
    gain of 2, and the tone-mapped gained colour is LOD 0's."""
    from types import SimpleNamespace

    from vegbake.lod.impostor_tiles import _display, _undisplay, _view_surfaces
    from vegbake.viewer.render import IDS

    rng = np.random.default_rng(3)
    hdr = rng.uniform(0.005, 0.04, (3, 8, 8, 1)) * rng.uniform(0.7, 1.3, (3, 8, 8, 3))
    ids = np.full((3, 8, 8), IDS["leaves"], np.uint8)
    ids[:, :2] = 0                                          # sky
    exposure = (np.array([0.05, 0.1, 0.2]), np.array([1.0, 2.0, 0.8]))
    disp, k, white2 = _display(hdr, *exposure)
    assert disp.max() < 1.0                                # nothing clipped
    assert np.allclose(_undisplay(disp[:, 4, 4], k[:, 0, 0], white2[:, 0, 0]), hdr[:, 4, 4],
                       rtol=1e-6)                          # the curve inverted
    flat = np.broadcast_to(hdr[:, 4:5, 4:5], hdr.shape).copy()            # one colour per view
    big = SimpleNamespace(hdr=flat, ids=ids)
    small = SimpleNamespace(hdr=2.0 * flat, ids=ids)
    rad = _view_surfaces(small, exposure, True) / _view_surfaces(big, exposure, True)
    assert np.allclose(rad, 2.0, rtol=1e-6)
    shown = _view_surfaces(small, exposure) / _view_surfaces(big, exposure)
    assert (shown < 1.9).all()                             # the tone-mapped ratio under-corrects
    gained = SimpleNamespace(hdr=flat * rad[:, None, None, :], ids=ids)
    assert np.allclose(_view_surfaces(gained, exposure), _view_surfaces(small, exposure),
                       rtol=1e-6)
