"""What a user sees: backlit leaves glow, front-lit ones barely change, and the backlit crown
has no white glints (issue #8).  Rendered on lavapipe at a small size; the viewer's id target
picks the leaf pixels.  The tree is the paper preset; the camera stands on the ground at eye
height (1.6 m) at the fitted distance, looking at the crown; the sun is 20 degrees up."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gpu_util import build_example, requires_gpu

W, H = 256, 192
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])      # linear sRGB -> Y
EYE_HEIGHT = 1.6
SUN_ELEVATION = 20.0
CAMERA_AZIMUTH = 20.0
BACKLIT = CAMERA_AZIMUTH + 180.0                    # the sun behind the tree
FRONT_LIT = CAMERA_AZIMUTH                          # the sun behind the camera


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
                                                layer_size=512, sun_elevation=SUN_ELEVATION,
                                                time=1.0))
    cam = r.camera
    cam.azimuth = CAMERA_AZIMUTH
    cam.elevation = math.degrees(math.asin((EYE_HEIGHT - cam.target[1]) / cam.distance))
    return r


def leaf_stats(r, **options):
    """(mean linear luminance, mean linear rgb, leaf mask, 8-bit frame) of the leaf pixels."""
    r.set_options(**{"translucency": True, "shadows": True, "bloom": 0.12, "bounce": True,
                     "sky_transmission": True, **options})
    hdr = r.render(hdr=True)
    mask = r.leaf_mask()
    ldr = r.render()
    assert mask.sum() > 500, "the crown covers too few pixels to judge"
    return float((hdr[..., :3] @ LUMINANCE)[mask].mean()), hdr[mask, :3].mean(axis=0), mask, ldr


@requires_gpu()
def test_leaf_mask_is_the_leaves(renderer):
    from vegbake.viewer.render import IDS

    renderer.set_options(sun_azimuth=BACKLIT)
    hdr = renderer.render(hdr=True)
    ids = renderer.ids()
    assert set(np.unique(ids)) <= set(IDS.values())
    assert (ids == IDS["leaves"]).sum() > 500 and (ids == IDS["bark"]).sum() > 100
    assert (ids == IDS["sky"]).sum() > 1000 and (ids == IDS["ground"]).sum() > 1000
    assert np.all(hdr[ids == IDS["sky"], 3] == 0)            # sky: alpha 0
    assert np.all(hdr[ids >= IDS["bark"], 3] == 1)            # tree: alpha 1


@requires_gpu()
def test_backlit_leaves_glow_green(renderer):
    on, rgb, _, _ = leaf_stats(renderer, sun_azimuth=BACKLIT)
    off, _, _, _ = leaf_stats(renderer, sun_azimuth=BACKLIT, translucency=False)
    assert on >= 2.0 * off, f"backlit leaves: {on:.3f} with translucency, {off:.3f} without"
    assert rgb[1] > rgb[0] > rgb[2], f"backlit leaves are not green: mean rgb {rgb}"


@requires_gpu()
def test_front_lit_translucency_changes_little(renderer):
    """The sun's light through the leaves changes front-lit leaves by less than 10 %.  The sky's
    light through them (on by default, issue #22) adds more: Blender Cycles finds +40 % for this
    crown with all of it (docs/translucency.md §11), so the total is only bounded."""
    sun_only, _, _, _ = leaf_stats(renderer, sun_azimuth=FRONT_LIT, sky_transmission=False,
                                   bounce=False)
    direct, _, _, _ = leaf_stats(renderer, sun_azimuth=FRONT_LIT, translucency=False, bounce=False)
    off, _, _, _ = leaf_stats(renderer, sun_azimuth=FRONT_LIT, translucency=False, bounce=True)
    on, _, _, _ = leaf_stats(renderer, sun_azimuth=FRONT_LIT, sky_transmission=True, bounce=True)
    assert abs(sun_only / direct - 1.0) < 0.10, \
        f"front-lit: {sun_only:.3f} with the sun through the leaves, {direct:.3f} without"
    assert 1.0 < on / off < 1.5, f"front-lit: {on:.3f} with translucency, {off:.3f} without"


@requires_gpu()
def test_backlit_crown_has_few_white_highlights(renderer):
    """Near-white: every channel >= 230 of 255 in the tone-mapped frame, bloom off (the sun's
    bloom over the crown is glare, not a leaf highlight)."""
    _, _, mask, ldr = leaf_stats(renderer, sun_azimuth=BACKLIT, bloom=0.0)
    white = (ldr[..., :3].min(axis=-1) >= 230) & mask
    assert white.sum() / mask.sum() < 0.01


@requires_gpu()
def test_leaves_behind_leaves_are_dimmed_not_black(renderer):
    """The translucent shadow: with the sun behind the crown the leaves on the camera's side
    lie behind other leaves; they get less sun than with shadows off but not none."""
    glow = {}
    for shadows in (True, False):
        on, _, _, _ = leaf_stats(renderer, sun_azimuth=BACKLIT, shadows=shadows)
        off, _, _, _ = leaf_stats(renderer, sun_azimuth=BACKLIT, shadows=shadows,
                                  translucency=False)
        glow[shadows] = on - off
    # shadowed by the leaves in front, but more than a quarter of the glow gets through
    assert 0.25 * glow[False] < glow[True] < glow[False], glow
