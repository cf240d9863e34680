"""The dithered LOD cross-fade in the GLSL and HLSL exports (#21 item 4): generated from
shaders/source/lod_fade.vsl like the viewer's WGSL, compiled by glslangValidator, and handing
over the same pixels as the viewer (docs/lod.md "Transitions")."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gpu_util import requires_glslang, requires_gpu
from test_hlsl import unity_kernel
from vegbake import shaders

#: The 4 x 4 Bayer matrix the viewer and three.js use (js/three/vegbake-crossfade.js).
BAYER = np.array([[0, 8, 2, 10], [12, 4, 14, 6], [3, 11, 1, 9], [15, 7, 13, 5]], np.float64)

FADE_KERNEL = unity_kernel("(pixel x, pixel y, 0, 0), fade", """
    float4 p = u_cases[i * 2u], fade = u_cases[i * 2u + 1u];
    float unity;
    VegbakeLodFade_float(fade, p.xy, unity);
    u_out[i] = float4(vegbake_lod_fade(fade, p.xy), unity, lod_bayer(p.xy), 0.0);
""")


def _keep(x, y, fade):
    t = (BAYER[y.astype(int) % 4, x.astype(int) % 4] + 0.5) / 16.0
    return np.where(fade[:, 2] < 0.5, True, (t < fade[:, 0]) == (fade[:, 1] > 0.5))


def test_the_fade_is_one_source_in_every_language():
    from vegbake.shaders.vsl import SOURCES, generate

    assert SOURCES["lod_fade"] == ("wgsl", "glsl", "hlsl")
    for lang, name in (("wgsl", "bark.frag.wgsl"), ("wgsl", "leaves.frag.wgsl"),
                       ("glsl", "bark.frag"), ("glsl", "leaves.frag"),
                       ("glsl", "leaves_depth.frag"), ("hlsl", "vegbake.hlsl")):
        text = shaders.load(name, lang)
        assert generate("lod_fade", lang).split("\n", 12)[-1] in text, (lang, name)
        assert "lod_fade_keep(" in text.split(generate("lod_fade", lang))[-1], (lang, name)


@requires_gpu()
@requires_glslang()
def test_hlsl_fade_hands_over_the_viewers_pixels(tmp_path):
    """vegbake_lod_fade and the Unity node, compiled by glslangValidator's HLSL front end and
    run on the GPU, against the Bayer rule for every pixel of an 8 x 8 block, shares 0..1 in
    17 steps, both sides, and no fade."""
    from test_hlsl import run_hlsl_kernel

    y, x, s, side = np.meshgrid(np.arange(8), np.arange(8), np.arange(17), np.arange(3),
                                indexing="ij")
    x, y, s, side = (a.reshape(-1).astype(np.float64) for a in (x, y, s, side))
    fade = np.stack([s / 16.0, (side == 1).astype(float), (side < 2).astype(float),
                     np.zeros_like(s)], axis=1)
    n = len(x)
    rec = np.zeros((n, 2, 4), np.float32)
    rec[:, 0, 0], rec[:, 0, 1] = x + 0.5, y + 0.5          # window positions: pixel centres
    rec[:, 1] = fade
    got = run_hlsl_kernel(FADE_KERNEL, rec, tmp_path)
    np.testing.assert_array_equal(got[:, 2], (BAYER[y.astype(int) % 4, x.astype(int) % 4]
                                              + 0.5) / 16.0)
    want = _keep(x, y, fade).astype(np.float32)
    np.testing.assert_array_equal(got[:, 0], want)
    np.testing.assert_array_equal(got[:, 1], want)
    # the two sides of one fade are complementary: every pixel drawn exactly once
    fading = side < 2
    fine, coarse = want[fading & (side == 0)], want[fading & (side == 1)]
    assert np.all(fine + coarse == 1.0)


@pytest.fixture(scope="module")
def two_levels(tmp_path_factory):
    """A small tree and its 30 % level (lod/targets.py) in one chain file's scene."""
    from vegbake.examples import write_example
    from vegbake.io.gltf_write import write_glb_bytes
    from vegbake.lod.chain import share_levels
    from vegbake.lod.measured import _scene
    from vegbake.pipeline import Context
    from vegbake.run import build_tree

    obj = tmp_path_factory.mktemp("fade") / "small.obj"
    write_example(obj, preset="small", seed=0)
    tree = build_tree(obj, ctx=Context(verbosity=0))
    lv = share_levels(tree, (0.30,), Context(verbosity=0))
    placed = tuple(dataclasses.replace(v, switch_height=64.0 / 2 ** v.index) for v in lv)
    return _scene(write_glb_bytes(tree.replace(lods=placed)))


@requires_gpu()
@requires_glslang()
def test_glsl_stages_fade_like_the_viewer(two_levels):
    """The GLSL bark, leaf and leaf-depth stages (SPIR-V from glslangValidator) inside a band:
    the pixels whose Bayer threshold is under the share show the coarser level, the others the
    finer, as the WGSL stages draw them."""
    from vegbake.lod.measure import level_camera
    from vegbake.viewer.crossfade import fade_scene
    from vegbake.viewer.render import Renderer, RenderOptions

    scene = two_levels
    cam, side = level_camera(scene, 200.0)
    opts = RenderOptions(width=side, height=side, ground=False, shadow_size=1024, time=1.0)
    yy, xx = np.mgrid[:side, :side]
    to_coarse = BAYER[yy % 4, xx % 4] + 0.5 < 0.5 * 16.0
    ids = {}
    for lang in ("wgsl", "glsl"):
        alone = {}
        for k in (0, 1):
            r = Renderer(scene.level(k), opts, shader_language=lang)
            r.render(camera=cam)
            alone[k] = r.ids()
        r = Renderer(fade_scene(scene, 0, 1), opts, shader_language=lang)
        r.set_lod_fade(0.5)
        r.render(camera=cam)
        got = r.ids()
        want = np.where(to_coarse, alone[1], alone[0])
        # where the levels show different things (sky, bark, leaves), the dither decides
        differ = alone[0] != alone[1]
        assert differ.sum() > 100
        assert (got[differ] == want[differ]).mean() > 0.995, lang
        ids[lang] = got
    assert (ids["glsl"] == ids["wgsl"]).mean() > 0.999
