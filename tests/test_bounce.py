"""The inter-leaf bounce bake (vegbake/bake/bounce.py) against view factors we can write down,
and the viewer's use of it (docs/translucency.md §12); the viewer's hashed alpha test of distant
leaves (§13), on the same paper crown."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from vegbake.bake.bounce import bake_bounce
from vegbake.tree import Mesh


def _disc(radius, height, n=96, centre=(0.0, 0.0)):
    """A horizontal disc (triangle fan) at y = height, normal +y: (positions, faces)."""
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ring = np.stack([centre[0] + radius * np.cos(a), np.full(n, height), centre[1] + radius * np.sin(a)], 1)
    pos = np.concatenate([[[centre[0], height, centre[1]]], ring])
    faces = np.stack([np.zeros(n, int), 1 + np.arange(n), 1 + (np.arange(n) + 1) % n], 1)
    return pos, faces


def _card(half=0.01, height=0.0, m=6):
    """A small grid of leaf vertices at y = height facing +y: (positions, faces)."""
    g = np.linspace(-half, half, m)
    x, z = np.meshgrid(g, g)
    pos = np.stack([x.ravel(), np.full(x.size, height), z.ravel()], 1)
    i = np.arange(m - 1)
    a = (i[:, None] * m + i[None, :]).ravel()
    faces = np.concatenate([np.stack([a, a + m, a + 1], 1), np.stack([a + 1, a + m, a + m + 1], 1)])
    return pos, faces


def _leaves(*parts):
    pos, faces, off = [], [], 0
    for p, f in parts:
        pos.append(p)
        faces.append(f + off)
        off += len(p)
    p = np.concatenate(pos).astype(np.float32)
    return _mesh(p, np.concatenate(faces), (0, 1, 0))


def _mesh(pos, faces, normal):
    pos = np.asarray(pos, np.float64)
    return Mesh(positions=pos, normals=np.tile(np.float64(normal), (len(pos), 1)),
                uvs=np.zeros((len(pos), 2)), faces=np.asarray(faces, np.int64).reshape(-1, 3))


def _empty():
    return _mesh(np.zeros((0, 3)), np.zeros((0, 3)), (0, 1, 0))


def _bake(trunk, leaves, light=0.6, rays=256, seed=0):
    n = leaves.n_vertices
    ao = np.full((n, 3), light)
    return bake_bounce(trunk, leaves, ao, ao, max_distance=100.0, bias=1e-5,
                       rng=np.random.default_rng(seed), rays=rays)


@pytest.mark.parametrize("radius,height", [(1.0, 1.0), (0.5, 1.0), (2.0, 0.5)])
def test_a_disc_above_covers_its_view_factor(radius, height):
    """A point under a coaxial disc of radius R at height h sees it over the cosine-weighted
    fraction R^2 / (R^2 + h^2) of its hemisphere (the differential-to-disc view factor); the
    factor is that times the disc's light, on the side facing it, and 0 on the other."""
    card = _card()
    leaves = _leaves(card, _disc(radius, height))
    b = _bake(_empty(), leaves, light=0.6)
    k = len(card[0])
    expected = 0.6 * radius ** 2 / (radius ** 2 + height ** 2)
    assert b[:k, 0].mean() == pytest.approx(expected, rel=0.02), (b[:k, 0].mean(), expected)
    assert b[:k, 1].max() == 0.0                       # nothing below the card
    # the disc's own vertices see nothing above them and the card's tiny area below
    assert b[k:, 0].max() == 0.0 and b[k:, 1].mean() < 0.01


def test_bark_gathers_nothing_and_the_covering_leaves_light_weights_it():
    """Bark between the card and the leaves blocks the bounce; a covering leaf that receives
    less light (its AO) gives proportionally less."""
    card = _card()
    k = len(card[0])
    leaves = _leaves(card, _disc(1.0, 1.0))
    bp, bf = _disc(3.0, 0.5)
    bark = _mesh(bp, bf, (0, -1, 0))
    assert _bake(bark, leaves)[:k, 0].max() == 0.0
    n = leaves.n_vertices
    ao = np.full((n, 3), 0.8)
    ao[k:] = 0.2                                       # the disc is in shade
    dim = bake_bounce(_empty(), leaves, ao, ao, max_distance=100.0, bias=1e-5,
                      rng=np.random.default_rng(0), rays=256)
    assert dim[:k, 0].mean() == pytest.approx(0.2 * 0.5, rel=0.02)


def test_same_seed_same_factors_and_max_distance_limits():
    leaves = _leaves(_card(), _disc(1.0, 1.0))
    a, b = _bake(_empty(), leaves, seed=3, rays=32), _bake(_empty(), leaves, seed=3, rays=32)
    assert a.tobytes() == b.tobytes() and a.dtype == np.float32
    ao = np.full((leaves.n_vertices, 3), 0.6)
    short = bake_bounce(_empty(), leaves, ao, ao, max_distance=0.5, bias=1e-5,
                        rng=np.random.default_rng(0), rays=32)
    assert short[:36, 0].max() == 0.0                  # the disc is 1 m away: out of reach


@pytest.fixture(scope="module")
def paper_view(tmp_path_factory):
    import math

    from gpu_util import build_example, requires_gpu
    from vegbake.viewer.gltf import load_scene
    from vegbake.viewer.render import Renderer, RenderOptions

    ok = requires_gpu()
    if ok.args[0]:
        pytest.skip(ok.kwargs["reason"])
    glb = build_example(tmp_path_factory.getbasetemp(), preset="paper", extra=("--ao-rays", "8"))
    scene = load_scene(glb)
    r = Renderer(scene, RenderOptions(width=128, height=96, shadow_size=512, layer_size=256,
                                      sun_elevation=20.0, time=0.0, wind=False, bloom=0.0,
                                      light_shafts=False, haze=0.0, sun_disc=False))
    cam = r.camera
    cam.azimuth = 20.0
    cam.elevation = math.degrees(math.asin((1.6 - cam.target[1]) / cam.distance))
    return scene, r


def test_the_viewer_adds_the_bounce_to_leaves_only(paper_view):
    """The paper crown's leaves carry the factor (front and back sides differ: the crown's
    outer sides see sky); turning the bounce on brightens leaf pixels by 5-25 % front-lit
    (measured +12 %; Cycles' 8 bounces add +19 %, docs/translucency.md §12) and leaves bark, sky
    and ground pixels bit for bit."""
    from vegbake.viewer.render import IDS

    scene, r = paper_view
    leaves = [p for p in scene.primitives if p.is_leaves]
    assert leaves and all(p.bounce is not None and p.bounce.shape == (len(p.positions), 2) for p in leaves)
    b = np.concatenate([p.bounce for p in leaves])
    assert 0.05 < b.mean() < 0.5 and b.max() <= 1.0 and np.mean(np.abs(b[:, 0] - b[:, 1]) > 0.05) > 0.2
    frames = {}
    for on in (False, True):
        r.set_options(sun_azimuth=20.0, bounce=on)
        frames[on] = r.render(hdr=True)[..., :3].astype(np.float64)
    ids = r.ids()
    leaf = ids == IDS["leaves"]
    assert leaf.sum() > 300
    lum = lambda x: x @ np.array([0.2126, 0.7152, 0.0722])  # noqa: E731
    gain = lum(frames[True][leaf]).mean() / lum(frames[False][leaf]).mean()
    assert 1.05 < gain < 1.25, gain
    assert np.array_equal(frames[True][~leaf], frames[False][~leaf])


def test_hashed_alpha_mips_hold_level_zeros_coverage():
    """RenderOptions.hashed_alpha: mips 1+ hold the share of level 0's texels passing the test,
    so every level's mean alpha is level 0's coverage exactly (the Castano-scaled chain rounds
    it up to at least one texel on the 1x1 and 2x2 levels)."""
    from vegbake.viewer.resources import _mips

    rng = np.random.default_rng(0)
    img = np.ones((64, 64, 4), np.float32)
    img[..., 3] = rng.random((64, 64)) ** 3                       # ~37 % over 0.5
    cov = float(np.mean(img[..., 3] >= 0.5))
    hashed = _mips(img, 0.5, hashed=True)
    assert [lv.shape[0] for lv in hashed] == [64, 32, 16, 8, 4, 2, 1]
    for lv in hashed[1:]:
        assert float(lv[..., 3].mean()) == pytest.approx(cov, abs=1e-6)
    castano = _mips(img, 0.5)
    assert float(np.mean(castano[-1][..., 3] >= 0.5)) == 1.0     # the 1x1 level: all or nothing


def test_hashed_alpha_draws_distant_leaves_at_their_coverage(paper_view):
    """The paper crown's 1-2 pixel leaves at 128x96: the coverage-preserving chain draws them as
    squares (rounded up); the hashed test keeps each with its coverage, about 0.45x the pixels
    (at 256x192: 2614 -> 1184 leaf pixels, Cycles 1202; docs/translucency.md §13)."""
    from vegbake.viewer.render import IDS, Renderer

    scene, r = paper_view
    r.set_options(sun_azimuth=20.0, bounce=True)
    r.render(hdr=True)
    castano = int((r.ids() == IDS["leaves"]).sum())
    h = Renderer(scene, dataclasses.replace(r.options, hashed_alpha=True))
    h.camera = r.camera
    h.render(hdr=True)
    hashed = int((h.ids() == IDS["leaves"]).sum())
    assert 0.3 * castano < hashed < 0.7 * castano, (hashed, castano)


def _leaf_and_bark(src):
    """The first leaf primitive and the first bark primitive of a viewer scene."""
    leaf = next(p for p in src.primitives if p.is_leaves)
    bark = next(p for p in src.primitives if not p.is_leaves)
    return leaf, bark


def _leaf_luminance(scene, opts, height):
    """(n,) luminance of the leaf pixels of ``scene`` seen level from 3 m at azimuth 45,
    fov 15 degrees, aimed at ``height`` m on the axis (the shadow tests' cards)."""
    from vegbake.viewer.render import IDS, Renderer

    r = Renderer(scene, opts)
    cam = r.camera
    cam.target, cam.azimuth, cam.elevation, cam.distance = np.array([0.0, height, 0.0]), 45.0, 0.0, 3.0
    cam.fov = 15.0
    hdr = r.render(hdr=True)[..., :3].astype(np.float64)
    leaf_px = r.ids() == IDS["leaves"]
    assert leaf_px.sum() > 300
    return hdr[leaf_px] @ np.array([0.2126, 0.7152, 0.0722])


def _two_cards_and_a_tall_trunk(leaf, bark, *, gap=1.5, height=30.0, trunk=40.0, azimuth=0.0,
                                cards=2):
    """Two vertical 1 m leaf cards facing +X (the sun's side), the second ``gap`` metres behind
    the first (horizontally) along the sun's 20-degree ray at ``azimuth`` so the first's
    shadow falls on it, near the top of a ``trunk``-metre bark sliver: a narrow crown on a tall
    tree.  ``cards`` 1: the second card alone."""
    placements = [(gap, 0.0), (0.0, 0.0)][2 - cards:]
    return _cards_along_the_sun(leaf, bark, placements, height=height, trunk=trunk, azimuth=azimuth)


def test_a_leaf_shadows_the_leaf_behind_it_on_a_tall_tree(paper_view):
    """The leaf-layer map's 8 light-depth slices span the leaves' own depth (Renderer.
    layer_depth), not the tree's bounding sphere: with the sphere's, a card 1.5 m behind
    another on a 40 m tree sat in the same 5 m slice, where leaves never shadow each other, and
    got the whole sun (sun-lit / unshadowed 1.00; Aspen Small's backlit crown with direct light
    only was 1.36x Cycles' for the same reason, docs/translucency.md §14).  The camera sees the
    second card only."""
    src, r0 = paper_view
    leaf, bark = _leaf_and_bark(src)
    scene = _two_cards_and_a_tall_trunk(leaf, bark)
    # the camera sees the sun-lit side: translucency adds nothing there, but it lets the sun
    # through the card in front
    opts = dataclasses.replace(r0.options, width=96, height=96, sun_azimuth=0.0, translucency=True,
                               specular=False, sky_light=False, bounce=False, ground=False)
    lum = {}
    for shadows in (True, False, "opaque", "no translucency"):
        lum[shadows] = float(_leaf_luminance(scene, dataclasses.replace(
            opts, shadows=bool(shadows), layer_transmission=shadows != "opaque",
            translucency=shadows != "no translucency"), 30.0).mean())
    # the front card's cut-out leaf covers part of the one behind; under it the sun is the
    # leaf layer's transmittance (paper: 0.10-0.17), so the lit side loses a good share
    assert 0.2 < lum[True] / lum[False] < 0.85, lum
    # layer_transmission off (a path tracer's direct light: no sun through a leaf): darker still
    assert lum["opaque"] < 0.97 * lum[True], lum
    # translucency off, the leaves are opaque to the sun as well (as Cycles' without their
    # translucent BSDF): the layer blocks it (before, the sun still came through at the
    # layer's transmittance: 3-7 % of ez-tree crowns' front-lit reflected sun, docs/translucency.md
    # s21)
    assert lum["no translucency"] == pytest.approx(lum["opaque"], rel=1e-4), lum


def test_a_leaf_the_sun_grazes_does_not_shadow_itself(paper_view):
    """A leaf card the sun grazes (N.L 0.24, azimuth 75.1): its light depth changes by several
    of the leaf-layer map's slices across one texel, and a receiver's filtered lookup mixes
    texels of the same leaf nearer the sun, which counted as leaves in front: the card lit in
    stripes (mean 0.94 of the unshadowed card here before, darkest pixel 0.63; 0.73 and 0.19
    on test_glow_cycles' one-card scene with its 64-texel map).  Each count now
    goes into the slice of the leaf's far depth over its texel (lighting.vsl leaf_layer_slice);
    a second card 1.5 m nearer the sun along the ray still shadows it (0.68 of unshadowed)."""
    src, r0 = paper_view
    leaf, bark = _leaf_and_bark(src)
    opts = dataclasses.replace(r0.options, width=96, height=96, sun_azimuth=75.1, translucency=False,
                               specular=False, sky_light=False, bounce=False, ground=False)
    lum = {}
    for cards in (1, 2):
        scene = _two_cards_and_a_tall_trunk(leaf, bark, azimuth=75.1, cards=cards, height=6.0,
                                            trunk=8.0)
        for shadows in (True, False):
            lum[cards, shadows] = _leaf_luminance(scene, dataclasses.replace(opts, shadows=shadows), 6.0)
    alone = lum[1, True] / np.maximum(lum[1, False], 1e-9)
    assert alone.mean() > 0.99 and alone.min() > 0.97, (alone.mean(), alone.min())
    behind = lum[2, True].mean() / lum[2, False].mean()
    assert 0.2 < behind < 0.85, behind


def _cards_along_the_sun(leaf, bark, placements, *, height=30.0, trunk=40.0, azimuth=0.0):
    """Vertical 1 m leaf cards facing +X (the sun's side) on a ``trunk``-metre bark sliver:
    ``placements`` (gap, side) put a card ``gap`` metres (horizontally) nearer the sun along its
    20-degree ray at ``azimuth`` from the card at (0, ``height``, 0) and ``side`` metres across
    it (along Z)."""
    from vegbake.viewer.gltf import Primitive, Scene
    from vegbake.viewer.sky import sun_direction

    sun = sun_direction(20.0, azimuth)
    unit = sun / math.hypot(sun[0], sun[2])
    quads = []
    for gap, side in placements:
        c = np.array([0.0, height, side]) + gap * unit
        t, b = np.array([0.0, 0.0, -0.5]), np.array([0.0, 0.5, 0.0])
        quads.append([c - t - b, c + t - b, c + t + b, c - t + b])
    n = len(quads)
    pos = np.array(quads, np.float32).reshape(-1, 3)
    quad = np.array([0, 1, 2, 0, 2, 3], np.uint32)
    leaves = Primitive(name="leaves", positions=pos, normals=np.tile(np.float32([1, 0, 0]), (len(pos), 1)),
                       uvs=np.tile(np.float32([[0, 1], [1, 1], [1, 0], [0, 0]]), (n, 1)),
                       indices=np.concatenate([quad + 4 * k for k in range(n)]),
                       material=leaf.material)
    leaves.pivots = np.concatenate([pos, np.zeros((len(pos), 1), np.float32)], axis=1)
    stick = Primitive(name="bark", positions=np.float32([[0, 0, 3], [0.1, 0, 3], [0, trunk, 3]]),
                      normals=np.tile(np.float32([0, 0, 1]), (3, 1)), uvs=np.zeros((3, 2), np.float32),
                      indices=np.array([0, 1, 2], np.uint32), material=bark.material)
    return Scene(primitives=[leaves, stick])

def _sun_shadow_ratio(scene, r0, **variant):
    """The seen leaves' mean luminance in the sun alone (96 px, no translucency, specular, sky,
    bounce or ground) with shadows over without, at the viewer options ``variant``."""
    opts = dataclasses.replace(r0.options, width=96, height=96, sun_azimuth=0.0, translucency=False,
                               specular=False, sky_light=False, bounce=False, ground=False,
                               **variant)
    lum = {shadows: float(_leaf_luminance(scene, dataclasses.replace(opts, shadows=shadows),
                                          30.0).mean()) for shadows in (True, False)}
    return lum[True] / lum[False]



def test_a_clump_shadows_its_own_rear_leaves(paper_view):
    """Two cards 1.2 m apart along the sun's ray (a clump) at the far end of a crown whose
    nearest leaf, 15 m nearer the sun and 4 m aside, sets the leaf-layer slices' range: with
    slices spanning the crown evenly (``deep_layers`` off, as before) both cards fall in one
    1.9 m slice, where leaves never shadow each other, and the rear card got the whole sun
    (1.00 of its unshadowed self; Aspen Small's sparse clumps backlit 1.40x Cycles',
    docs/translucency.md §16).  The slices now start at each texel's first leaf (deep opacity
    maps): the front card is slice 0 there, the rear one slice 2, shadowed."""
    src, r0 = paper_view
    leaf, bark = _leaf_and_bark(src)
    scene = _cards_along_the_sun(leaf, bark, [(0.0, 0.0), (1.2, 0.0), (14.0, 4.0)])
    ratio = {deep: _sun_shadow_ratio(scene, r0, deep_layers=deep) for deep in (False, True)}
    assert ratio[False] > 0.97, ratio            # the crown-wide slices: one slice, unshadowed
    assert 0.2 < ratio[True] < 0.85, ratio


def test_maps_smaller_than_the_albedo_mip_over_the_leaf_only():
    """A 64 px HL2 or translucency map under a 1024 px albedo (ez-tree's leaves): its mips
    average over the texels inside the leaf's cutout, as a map of the albedo's size does, so a
    distant leaf transmits what the leaf does.  Before, the cutout weight was dropped for a map
    of another size and the 1x1 level held the leaf's value times its coverage (0.2 here:
    ez-tree's distant leaves were 0.56-0.59 of Cycles' backlit with the hashed alpha test,
    docs/translucency.md §14)."""
    from vegbake.viewer.resources import _mips, _resample_weight

    yy, xx = np.mgrid[0:1024, 0:1024] / 1024.0
    cut = (((xx - 0.5) ** 2 + (yy - 0.5) ** 2) < 0.25 ** 2).astype(np.float32)   # 20 % cover
    small = np.zeros((64, 64, 4), np.float32)
    inside = _resample_weight(cut, (64, 64)) > 0
    small[inside, :3] = (0.45, 0.22, 0.01)            # a transmittance inside, 0 outside
    small[..., 3] = 1.0
    top = _mips(small, weight=cut)[-1][0, 0, :3]
    np.testing.assert_allclose(top, (0.45, 0.22, 0.01), rtol=1e-5)
    plain = _mips(small)[-1][0, 0, :3]
    assert plain[0] < 0.3 * 0.45                      # the box filter alone: diluted
    # sizes that do not divide: the nearest weight texel
    assert _resample_weight(cut, (100, 60)).shape == (100, 60)
    np.testing.assert_array_equal(_resample_weight(cut, (1024, 1024)), cut)




def _screen_of_small_leaves(leaf, bark, *, size, rows, receiver=0.0, height=6.0, trunk=8.0,
                            gap=1.0):
    """A screen of ``rows`` x ``rows`` square leaf cards ``size`` metres wide, edge to edge and
    facing the sun (20 degrees up, azimuth 0), each with the whole leaf texture, and with
    ``receiver`` > 0 an uncut card that wide ``gap`` metres behind the screen's centre along
    the sun's ray: a dense crown's small leaves in front of a leaf.  Returns (scene, the
    screen's area in m^2)."""
    from vegbake.viewer.gltf import Primitive, Scene
    from vegbake.viewer.sky import sun_direction

    sun = sun_direction(20.0, 0.0)
    t0 = np.cross(sun, [0.0, 1.0, 0.0])
    t0 /= np.linalg.norm(t0)
    b0 = np.cross(t0, sun)
    # the grid turned 17 degrees about the ray, so the map's texel centres fall on every part
    # of the leaf texture (aligned, they would sample the same few texels of every card)
    a = math.radians(17.0)
    t, b = math.cos(a) * t0 + math.sin(a) * b0, -math.sin(a) * t0 + math.cos(a) * b0
    centre = np.array([0.0, height, 0.0])
    quad = np.array([0, 1, 2, 0, 2, 3], np.uint32)

    def cards(centres, w, material):
        pos = np.array([[c - w / 2 * (t + b), c - w / 2 * (t - b), c + w / 2 * (t + b),
                         c + w / 2 * (t - b)] for c in centres], np.float32).reshape(-1, 3)
        n = len(centres)
        p = Primitive(name="leaves", positions=pos,
                      normals=np.tile(sun.astype(np.float32), (len(pos), 1)),
                      uvs=np.tile(np.float32([[0, 1], [1, 1], [1, 0], [0, 0]]), (n, 1)),
                      indices=np.concatenate([quad + 4 * q for q in range(n)]), material=material)
        p.pivots = np.concatenate([pos, np.zeros((len(pos), 1), np.float32)], axis=1)
        return p

    k = (np.arange(rows) - (rows - 1) / 2) * size
    prims = [cards([centre + sun * gap + i * t + j * b for i in k for j in k], size, leaf.material)]
    if receiver:
        m = leaf.material
        solid = m.albedo.copy()
        solid[..., 3] = 1.0
        prims.append(cards([centre], receiver, dataclasses.replace(m, albedo=solid)))
    prims.append(Primitive(name="bark", positions=np.float32([[0, 0, 3], [0.1, 0, 3], [0, trunk, 3]]),
                           normals=np.tile(np.float32([0, 0, 1]), (3, 1)),
                           uvs=np.zeros((3, 2), np.float32), indices=np.array([0, 1, 2], np.uint32),
                           material=bark.material))
    return Scene(primitives=prims), (rows * size) ** 2


def test_small_leaves_keep_their_area_in_the_leaf_layer_map(paper_view):
    """The sun's passes test a leaf's alpha at the albedo's full resolution: each texel of the
    leaf-layer map is one ray from the sun, which the leaf's own shape stops or not (as a path
    tracer's ray).  A screen of 6 cm paper leaves (two texels of the 256-texel map here, as
    Sapling's japanese_maple's 10 cm leaves in a 512 map) holds their projected area, the
    cards' area times the share of the texture's texels that pass the alpha test (numpy),
    within 5 % (measured 0.985).  An uncut card behind the screen, seen from behind, transmits
    the sun that the screen lets through: a path tracer's 1 - c (1 - tau) in green (c the
    cover, tau the leaf layer's transmittance; 0.788) is an upper bound, as the map's filtered
    counts are a little darker (tau^n of a bilinear blend of n, not the blend of tau^n: 0.747).
    With the implicit mip level (``layer_full_alpha`` off, and the first-leaf map of the
    layer map's size without its test, ``leaf_cover``: as before §18) the whole leaf's
    averaged alpha failed the cutoff: the map held 1.3 % of the screen's leaf area and the card
    behind got 0.974 of the whole sun (Sapling's japanese_maple's 512 map held 19.6 of its
    41 m^2; backlit 1.27x Cycles', docs/translucency.md s18)."""
    from vegbake.viewer.render import IDS, Renderer

    src, r0 = paper_view
    leaf, bark = _leaf_and_bark(src)
    m = leaf.material
    cover = float(np.mean(m.albedo[..., 3] * m.base_color[3] >= m.alpha_cutoff))
    assert 0.1 < cover < 0.6, cover
    tau = m.layer_transmittance[1]
    opts = dataclasses.replace(r0.options, width=64, height=64, sun_azimuth=0.0, specular=False,
                               sky_light=False, bounce=False, ground=False)
    screen, area = _screen_of_small_leaves(leaf, bark, size=0.06, rows=20)
    scene, _ = _screen_of_small_leaves(leaf, bark, size=0.06, rows=20, receiver=1.6)
    held, lit = {}, {}
    for full in (False, True):
        r = Renderer(screen, dataclasses.replace(opts, layer_full_alpha=full))
        r.render(hdr=True)
        lo, hi = r.bounds
        texel = (float(np.linalg.norm(hi - lo)) + 2 * r._wind_margin()) / r.layer_size
        held[full] = float(r.leaf_layer_counts().sum()) * texel ** 2 / (area * cover)
        green = {}
        for shadows, trans in ((True, True), (False, True), (True, False)):
            r = Renderer(scene, dataclasses.replace(opts, layer_full_alpha=full, shadows=shadows,
                                                    translucency=trans, leaf_cover=full,
                                                    leaf_front_size=2048 if full else 0))
            cam = r.camera
            # from behind the uncut card, along the sun's ray: the card fills the frame, the
            # screen's shadow on its middle (the sun's light through the card, less what is
            # there without it)
            cam.target, cam.azimuth, cam.elevation, cam.distance = (np.array([0.0, 6.0, 0.0]),
                                                                   180.0, -20.0, 3.0)
            cam.fov = 8.0
            hdr = r.render(hdr=True)[..., :3].astype(np.float64)
            assert (r.ids() == IDS["leaves"]).all()
            green[shadows, trans] = hdr[16:48, 16:48, 1].mean()
        lit[full] = ((green[True, True] - green[True, False])
                     / (green[False, True] - green[True, False]))
    assert held[True] == pytest.approx(1.0, abs=0.05), held
    assert held[False] < 0.2, held                      # before: the small leaves vanished
    assert lit[False] > 0.95, lit
    assert 0.5 < lit[True] < 1 - cover * (1 - tau), (lit, 1 - cover * (1 - tau))


def test_a_leaf_just_behind_another_is_in_its_shadow(paper_view):
    """A card 1.5 m behind another along the sun's ray (out of the camera's view), with a third
    16 m further back at the same texels: the texel's leaves span 17.5 m, so the slices are
    2.2 m deep and the seen card lies in the front card's slice, where the layer counts never
    count a leaf (lighting.vsl
    ``leaf_layers``).  It got the whole sun (1.00 of its unshadowed self with ``leaf_cover``
    off, as before); Oak Small's backlit leaves with one leaf in front took 0.52 of the sun
    where a ray cast gives 0.05 (docs/translucency.md s22).  The first-leaf map's test
    (``leaf_cover``) now puts it in the front card's shadow."""
    src, r0 = paper_view
    leaf, bark = _leaf_and_bark(src)
    scene = _cards_along_the_sun(leaf, bark, [(0.0, 0.0), (1.5, 0.0), (-16.0, 0.0)])
    ratio = {cover: _sun_shadow_ratio(scene, r0, leaf_cover=cover) for cover in (False, True)}
    assert ratio[False] > 0.95, ratio            # in the front card's slice: unshadowed
    assert ratio[True] < 0.45, ratio
