"""three.js loads every level of a ``--lods`` file: headless Chromium (as tests/test_three.py)
opens examples/web/lod.html, which puts the MSFT_lod levels in a THREE.LOD with vegbake's wind
on each.  Checks that the distance selects each level, that each level draws the tree, and
that each level's wind read back from the GPU equals the numpy oracle."""

from __future__ import annotations

import base64

import numpy as np
import pytest

from consumers import BROWSER_WHY, TOLERANCE, browser_ok, chromium, open_page, requires, serve
from gpu_util import build_example, requires_gpu
from vegbake.viewer.gltf import decode_image, load_scene
from vegbake.wind import animate
from vegbake.wind.params import WindParams

pytestmark = requires(browser_ok(), BROWSER_WHY)


def _lod_page(glb, root):
    """Serve ``root``, open examples/web/lod.html on ``glb`` in headless Chromium and yield
    {driver, glb, info} (a fixture's body: the browser and the server stop after it)."""
    server, base = serve(root)
    driver = chromium("320,320")
    try:
        info = open_page(driver, f"{base}/examples/web/lod.html?still&noaa&glb=/__tree__/{glb.name}",
                         ready="vegbakeLod")
        assert "error" not in info, info
        yield {"driver": driver, "glb": glb, "info": info}
    finally:
        driver.quit()
        server.shutdown()


@pytest.fixture(scope="module")
def page(tmp_path_factory):
    d = tmp_path_factory.mktemp("three_lod")
    glb = build_example(d, preset="demo", leaf_size=64,
                        extra=("--no-ao", "--lods", "3", "--lod-chain", "halving", "--screen-height", "300",
                               "--lod-error", "0.5", "--lod-cell", "1", "--impostor"))
    yield from _lod_page(glb, d)


def test_every_level_loads_and_the_distance_selects_it(page):
    info = page["info"]
    # bark + leaves per level, then the impostor's cards when they sway (a level is static
    # when its sway at its switch height is under half a pixel)
    sways = load_scene(page["glb"]).lods[3][0].weights is not None
    assert info["levels"] == 4 and info["meshes"] == 6 + int(sways)
    d = info["distances"]
    assert d[0] == 0 and d[1] < d[2] < d[3]
    drawn = []
    for k, dist in enumerate([0.5 * d[1], 0.5 * (d[1] + d[2]), 0.5 * (d[2] + d[3]), 1.5 * d[3]]):
        r = page["driver"].execute_script("return window.vegbakeLod.renderAt(arguments[0], 1.0);",
                                          dist)
        img = decode_image(base64.b64decode(r["image"].split(",", 1)[1]))[..., :3]
        sky = np.median(img.reshape(-1, 3), axis=0)
        tree = (np.abs(img - sky).max(axis=2) > 8 / 255).sum()
        # measured on demo: 7198, 1011, 268, 77 pixels (21 at the impostor before demo's
        # retune, over 20): the bound keeps about that margin
        assert tree > 70, (k, tree)
        drawn.append(r["level"])
    assert drawn == [0, 1, 2, 3]


def test_every_level_sways_like_the_oracle(page):
    scene = load_scene(page["glb"])
    w = scene.wind
    params = WindParams.from_extension(w.params)
    packed = w.branch_table.reshape(-1, 16)[: w.rows, :4]
    t = 1.7
    got = page["driver"].execute_script("return window.vegbakeLod.windPositions(arguments[0]);", t)
    sways = scene.lods[3][0].weights is not None
    assert sorted((g["level"], g["leaves"]) for g in got) == [(k, b) for k in range(3)
                                                             for b in (False, True)] \
        + ([(3, True)] if sways else [])
    for g in got:
        prim = [p for p in scene.lods[g["level"]] if (p.pivots is not None) == g["leaves"]][0]
        curve = None if prim.curve is None else prim.curve.transpose(0, 2, 1)
        if g["leaves"]:
            want, _ = animate.animate_leaves(prim.positions, prim.normals, prim.weights, prim.rows,
                                             prim.pivots, packed, w.noise, params, t, w.levels,
                                             curve)
        else:
            want = animate.animate_bark(prim.positions, prim.weights, prim.rows, packed, w.noise,
                                        params, t, w.levels, curve)
        pos = np.asarray(g["positions"], np.float64).reshape(-1, 3)
        assert pos.shape == want.shape
        err = np.linalg.norm(pos - want, axis=1).max() / scene.height
        assert err <= TOLERANCE, (g["level"], g["leaves"], err)


_BAYER = (np.array([[0, 8, 2, 10], [12, 4, 14, 6], [3, 11, 1, 9], [15, 7, 13, 5]]) + 0.5) / 16


def _image(r):
    return decode_image(base64.b64decode(r["image"].split(",", 1)[1]))[..., :3]


def test_dithered_cross_fade_in_three(page):
    """js/three/vegbake-crossfade.js: in the band about a switch height both levels are
    drawn and each pixel shows one of them (4 x 4 Bayer, gl_FragCoord from the bottom): at
    share 1 the frame is the coarser level's alone, at 0 the finer one's, in between the
    pixels under the share show the coarser level exactly, the others the finer."""
    drv = page["driver"]
    info = page["info"]
    for k, h in enumerate(info["heights"], start=1):
        # the distance at which the page sees the tree h pixels tall (its own viewport)
        d0 = info["height"] * 4.0
        d = d0 * drv.execute_script("return window.vegbakeLod.pixelsAt(arguments[0]);", d0) / h
        run = lambda **kw: drv.execute_script(                        # noqa: E731
            "return window.vegbakeLod.renderAt(arguments[0], 1.0, arguments[1]);", d, kw)
        auto = run()
        s = auto["fade"]
        assert s is not None and 0 < s["share"] < 1, s     # inside a band: two levels drawn
        f, c = s["finer"], s["coarser"]
        assert c == f + 1 and k in (f, c) and auto["visible"][f] and auto["visible"][c]
        fine, coarse = _image(run(only=f)), _image(run(only=c))
        assert (fine != coarse).any(), (f, c)                # two different levels
        np.testing.assert_array_equal(_image(run(share=0.0)), fine)
        np.testing.assert_array_equal(_image(run(share=1.0)), coarse)
        half = _image(run(share=0.5))
        rows = half.shape[0]
        y, x = np.mgrid[:rows, : half.shape[1]]
        to_coarse = _BAYER[(rows - 1 - y) % 4, x % 4] < 0.5
        np.testing.assert_array_equal(half[to_coarse], coarse[to_coarse])
        np.testing.assert_array_equal(half[~to_coarse], fine[~to_coarse])


def _tree_mask(img):
    sky = np.median(img.reshape(-1, 3), axis=0)
    return np.abs(img - sky).max(axis=2) > 8 / 255


def test_three_draws_the_octahedral_impostor(page):
    """js/three/vegbake-impostor.js: three.js draws the impostor level as the octahedral quad
    (the three nearest views, parallax, coverage gains), not the crossed fallback cards: from
    between the cards' planes (45 degrees) its silhouette overlaps LOD 0's far more than the
    cards' does, and from a card's own direction about as well; it covers what LOD 0 covers."""
    drv = page["driver"]
    info = page["info"]
    assert info["impostors"] == 1
    dist = 0.5 * info["distances"][1]                       # close: the tree ~ 200 px tall
    k = info["levels"] - 1

    def mask(**kw):
        r = drv.execute_script("return window.vegbakeLod.renderAt(arguments[0], 1.0, arguments[1]);",
                               dist, {"fadeOn": False, **kw})
        return _tree_mask(_image(r))

    def iou(a, b):
        return (a & b).sum() / max((a | b).sum(), 1)

    got = {}
    for az in (0.0, 45.0, 150.0):
        m0 = mask(only=0, azimuth=az)
        quad, cards = mask(only=k, azimuth=az), mask(only=k, azimuth=az, cards=True)
        got[az] = (iou(quad, m0), iou(cards, m0), quad.sum() / m0.sum())
    print("IoU quad, IoU cards, coverage quad / LOD 0:", got)
    for az, (q, c, cover) in got.items():
        assert 0.75 < cover < 1.3, (az, got)
        assert q > 0.45, (az, got)
    assert got[45.0][0] > got[45.0][1] + 0.15, got           # between the cards' planes


@pytest.fixture(scope="module")
def measured_page(measured_chain):
    """examples/web/lod.html on the measured (default) chain's file (conftest.py: LOD 0, the
    55 % level, the octahedral impostor; switch heights from the measurement)."""
    glb = measured_chain["glb"]
    yield from _lod_page(glb, glb.parent)


@requires_gpu()
def test_three_picks_the_measured_chains_level_for_the_distance(measured_page):
    """#21 "Done when" on the default chain: three.js (THREE.LOD from MSFT_lod, the switch
    heights from the file) draws, at each distance, the level vegbake's viewer selects for
    the tree's height on screen there (Scene.select_level), outside the cross-fade bands:
    LOD 0 above the first switch height, each coarser level below its own, the impostor last."""
    drv, info = measured_page["driver"], measured_page["info"]
    scene = load_scene(measured_page["glb"])
    n = len(scene.lods)
    assert info["levels"] == n >= 3 and info["impostors"] == 1
    assert info["heights"] == pytest.approx(scene.lod_heights[1:])
    d0 = info["height"] * 4.0
    px0 = drv.execute_script("return window.vegbakeLod.pixelsAt(arguments[0]);", d0)
    for k, dist in enumerate(info["distances"][1:], start=1):   # the page's own switch distances
        px = drv.execute_script("return window.vegbakeLod.pixelsAt(arguments[0]);", dist)
        assert px == pytest.approx(scene.lod_heights[k], rel=1e-6), (k, px)
    # one height inside each level's range, 25 % clear of the +-15 % bands
    tops = [1.6 * scene.lod_heights[1]] + scene.lod_heights[1:]
    wants = [t / 1.25 if k else t for k, t in enumerate(tops)]
    wants = [w for w in wants if w > 2.0]
    got = []
    for px in wants:
        r = drv.execute_script("return window.vegbakeLod.renderAt(arguments[0], 1.0);",
                               d0 * px0 / px)
        assert r["fade"] is None or r["fade"].get("share") in (None, 0, 1), (px, r["fade"])
        assert sum(r["visible"]) == 1, (px, r["visible"])
        got.append((r["level"], scene.select_level(px)))
    assert [g for g, _ in got] == [w for _, w in got] == list(range(n)), (wants, got)
