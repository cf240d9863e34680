"""The default chain as the default (#21 item 1): ``--lods`` defaults to 4 where wgpu exists,
falls back to one level with a warning where it does not, and its measurement is cheap:
LOD 0 rendered once per height and azimuth for every level, the ladder searched low, a rung
stopped at its first failing azimuth, and every rung kept in the build cache under the
chain's bytes (lod/measured.py)."""

from __future__ import annotations

import dataclasses

import pytest

from clirun import run_cli
from gpu_util import requires_gpu
from vegbake.lod.budget import DEFAULT_LEVELS, LODS_ENV, default_levels
from vegbake.lod.measured import (IMPOSTOR_FALLBACK_PX, IMPOSTOR_MAX_PX, IMPOSTOR_MIN_PX, LADDER,
                                   impostor_height, search_height)


def _counting(ok):
    calls = []

    def f(h):
        calls.append(h)
        return {"pass": h in ok}
    return f, calls


def test_search_spends_its_renders_low():
    # a level passing everywhere: the bottom rung, then the top: two measurements
    f, calls = _counting(set(LADDER))
    assert search_height(f, 256.0, 16.0)[0] == 256.0 and calls == [16.0, 256.0]
    # passing from 22.6 to 45.3 px: the top is tried once, then the walk stops at 64 px;
    # no rung between 64 px and the top is rendered (a bisection renders 90.5 and 128)
    f, calls = _counting({22.6, 32.0, 45.3})
    assert search_height(f, 256.0, 16.0)[0] == 45.3
    assert calls == [16.0, 22.6, 256.0, 32.0, 45.3, 64.0]
    f, calls = _counting({16.0, 22.6})
    assert search_height(f, 90.5, 16.0)[0] == 22.6 and max(calls) == 90.5
    assert sorted(calls) == [16.0, 22.6, 32.0, 90.5]


def test_the_impostor_is_tried_from_32_down_to_4_px():
    """The impostor's passes are not one range: it passes at 22.6-32 px and fails below
    (paper), or passes at 5.7 px under failing 8-32 px rungs (the ez-tree oak): its search
    tries the rungs from the tile's 32 px (whatever the finer level's height, oak: LOD 1 to
    256 px) down to 4 px and takes the first pass, where the mesh levels' search gives up
    after three failing rungs; a pass at 5.7 px under a failing 8 px rung is found, and one
    at 32 px is found with one measurement."""
    f, calls = _counting({22.6, 32.0})
    assert search_height(f, 32.0, IMPOSTOR_MIN_PX)[0] is None          # the mesh levels' scan
    f, calls = _counting({22.6, 32.0})
    assert impostor_height(f, 256.0)[0] == 32.0 == IMPOSTOR_MAX_PX and calls == [32.0]
    f, calls = _counting({5.7, 22.6})
    assert impostor_height(f, 256.0)[0] == 22.6 and calls == [32.0, 22.6]
    f, calls = _counting({5.7})
    assert impostor_height(f, 256.0)[0] == 5.7 == LADDER[-2]
    assert calls == [32.0, 22.6, 16.0, 11.3, 8.0, 5.7]
    f, calls = _counting({4.0, 11.3, 16.0, 22.6, 32.0})
    assert impostor_height(f, 22.6)[0] == 22.6 and max(calls) == 22.6   # below a finer level
    f, calls = _counting(set())
    assert impostor_height(f, 256.0)[0] is None and len(calls) == 7
    assert min(calls) == IMPOSTOR_MIN_PX == 4.0 and IMPOSTOR_FALLBACK_PX == 8.0


def test_each_level_passes_at_its_own_and_the_next_levels_height():
    """#21: a level passes "at its switch height h_k and at h_(k+1)".  ``pick_chain`` draws,
    from the impostor up, the coarsest level that passes at the next drawn level's height:
    pine_small (30 % and 55 % both passing from 256 px, the impostor from 5.7 px, where the
    30 % level fails C3): the 55 % level is drawn down to 5.7 px, the 30 % one left out (before,
    the 55 % level was dropped as covered and the 30 % one drawn down to where it fails).
    paper with the 16 x 16 impostor: the 30 % level and the impostor both from 32 px: the 30 %
    level is drawn over no heights and left out."""
    from vegbake.lod.measured import pick_chain

    asked = []

    def at(fails):
        def f(i, h):
            asked.append((i, h))
            return (i, h) not in fails
        return f

    # pine_small
    reasons, below = pick_chain([256.0, 256.0, 5.7], at({(1, 5.7)}), bottom=2)
    assert reasons == [None, "fails_below", None] and below == [5.7, 5.7, None]
    assert asked == [(1, 5.7), (0, 5.7)]
    # neither mesh level passes at the impostor's height: LOD 0 is drawn down to it
    assert pick_chain([256.0, 256.0, 5.7], at({(1, 5.7), (0, 5.7)}), bottom=2)[0] == \
        ["fails_below", "fails_below", None]
    # paper 16 x 16: the 30 % level drawn over no heights; the 55 % one asked at 32 px
    asked.clear()
    assert pick_chain([256.0, 32.0, 32.0], at(set()), bottom=2) == \
        ([None, "covered", None], [32.0, None, None]) and asked == [(0, 32.0)]
    # both drawn, each asked at the next one's height; a level failing everywhere stays out
    asked.clear()
    assert pick_chain([256.0, 32.0, 22.6], at(set()), bottom=2)[0] == [None, None, None]
    assert asked == [(1, 22.6), (0, 32.0)]
    assert pick_chain([256.0, None, 8.0], at(set()), bottom=2)[0] == [None, "fails", None]
    # equal heights further up: the finer of two levels passing from the same height goes
    assert pick_chain([128.0, 128.0, 8.0], at(set()), bottom=2)[0] == ["covered", None, None]
    # no impostor: the coarsest passing level is the bottom, asked nothing
    asked.clear()
    assert pick_chain([256.0, 64.0, None], at(set()))[0] == [None, None, "fails"]
    assert asked == [(0, 64.0)]


@requires_gpu()
def test_a_mesh_level_failing_at_the_next_levels_height_is_not_drawn_there(
        impostor_small, monkeypatch):
    """measure_chain measures each mesh level at the next drawn level's switch height, with
    the mesh levels' camera, and leaves out one that fails there (pine_small's 30 % level at
    its impostor's 5.7 px, C3 0.187): the finer 55 % level, which passes there, is drawn
    down to it.  Before, the chain measured a level only at its own height, so both mesh
    levels came back at 256 px and the 30 % level was drawn down to 5.7 px."""
    from vegbake.lod import measured

    tree, _ = impostor_small
    imp = tree.meta["impostor"]
    lods = tuple(tree.lods) + (dataclasses.replace(tree.lods[1], index=2),)
    calls = []

    class Fake:
        def __init__(self, glb, **kw):
            self.renders = self.hits = 0

        def release(self, keep=None):
            pass

        def criteria(self, k, h, viewport=None, *, full=False):
            calls.append((k, h, viewport))
            ok = (k == 3 and h == 5.7) or (k == 1) or (k == 2 and h > 5.7)
            return {"pass": ok, "pixels": h,
                    **{c: 0.0 for c in measured.ROW_KEYS if c not in ("pass", "pixels")}}

    monkeypatch.setattr(measured, "Bench", Fake)
    heights, results = measured.measure_chain(tree.replace(lods=()), lods, imp, top=2000.0)
    assert heights == [256.0, None, 5.7]
    assert results[1]["left_out"] == "fails_below" and not results[1]["next"]["pass"]
    assert results[0]["next"]["pass"] and results[0]["next"]["pixels"] == 5.7
    assert (2, 5.7, None) in calls and (1, 5.7, None) in calls   # the mesh levels' camera


def test_default_levels_follow_the_environment(monkeypatch):
    monkeypatch.delenv(LODS_ENV, raising=False)
    assert default_levels() == DEFAULT_LEVELS == 4
    monkeypatch.setenv(LODS_ENV, "2")
    assert default_levels() == 2
    from vegbake.errors import OptionsError

    for bad in ("0", "9", "four"):
        monkeypatch.setenv(LODS_ENV, bad)
        with pytest.raises(OptionsError, match=LODS_ENV):
            default_levels()


def test_cli_default_is_the_four_level_chain(monkeypatch, tmp_path):
    from vegbake.cli.buildopts import job_from_options

    monkeypatch.delenv(LODS_ENV, raising=False)
    common = dict(fmt="glb", trunk=None, leaves=None, up_axis="y", scale=1.0, config=None,
                  noise_size=128, no_ao=True, no_hl2=False, leaf_dir=None, leaf_size=None,
                  ao_rays=None, compact=False, seed=0)
    job = job_from_options(**common)
    assert job.lod.levels == 4 and "levels" not in job.lod.fixed
    assert job_from_options(**common, lods=1).lod.levels == 1
    # a bad value is one line naming the variable, exit 2, nothing written
    monkeypatch.setenv(LODS_ENV, "lots")
    out = tmp_path / "t.glb"
    code, _, err = run_cli(["example", str(tmp_path / "t.obj"), "--preset", "small", "-q"])
    assert code == 0, err
    code, _, err = run_cli(["build", str(tmp_path / "t.obj"), "-o", str(out), "--no-ao", "-q"])
    assert code == 2 and LODS_ENV in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


@pytest.fixture(scope="module")
def small_tree(tmp_path_factory):
    from vegbake.examples import write_example
    from vegbake.options import LoadOptions  # noqa: F401
    from vegbake.pipeline import Context
    from vegbake.run import build_tree

    obj = tmp_path_factory.mktemp("small") / "small.obj"
    write_example(obj, preset="small", seed=0)
    return build_tree(obj, ctx=Context(verbosity=0))


def test_default_chain_without_gpu_is_one_level_with_a_warning(small_tree, monkeypatch):
    from vegbake.lod import chain
    from vegbake.options import LodOptions
    from vegbake.pipeline import Context

    monkeypatch.setattr(chain, "_no_gpu", lambda: "no GPU adapter found")
    ctx = Context(verbosity=0)
    out = chain.lod_stage(small_tree, LodOptions(levels=4), ctx)
    assert out is small_tree and not out.lods
    (line,) = ctx.warning_lines()
    assert "no usable wgpu adapter" in line and "--lods 1" in line
    # asked for by name (--lods 4), the chain is not silently dropped: a one-line error
    from vegbake.errors import GPUUnavailableError

    with pytest.raises(GPUUnavailableError) as e:
        chain.lod_stage(small_tree, LodOptions(levels=4, fixed=("levels",)), Context(verbosity=0))
    assert "--lods 4" in e.value.one_line() and "--lods 1" in e.value.one_line()
    assert "\n" not in e.value.one_line()


def test_an_opengl_adapter_is_not_enough(monkeypatch):
    """wgpu falls back to OpenGL where there is no Vulkan driver; the renderer needs depth
    copies GL lacks (a traceback before): the chain says so instead."""
    import vegbake.viewer.render  # noqa: F401  (bound before the patch)
    from vegbake.lod import chain
    from vegbake.viewer import gpu

    class Dev:
        class adapter:
            info = {"backend_type": "OpenGL", "device": "llvmpipe (LLVM 15)"}
    monkeypatch.setattr(gpu, "get_device", lambda: Dev())
    assert chain._no_gpu() == "only an OpenGL adapter, llvmpipe (LLVM 15)"
    Dev.adapter.info = {"backend_type": "Vulkan", "device": "llvmpipe"}
    assert chain._no_gpu() is None


@requires_gpu()
def test_bench_renders_lod0_once_and_matches_measure_criteria(small_tree, tmp_path):
    """Bench's rows equal measure_criteria's (the same frames, exposure and floor); a second
    level at the same height renders one frame per azimuth; the cache returns the same row
    without rendering; other bytes miss it."""
    from vegbake.cache import Cache
    from vegbake.io.gltf_write import write_glb_bytes
    from vegbake.lod.chain import share_levels
    from vegbake.lod.measure import AZIMUTHS, measure_criteria
    from vegbake.lod.measured import Bench, _scene
    from vegbake.pipeline import Context

    levels = share_levels(small_tree, (0.55, 0.30), Context(verbosity=0))
    placed = tuple(dataclasses.replace(lv, switch_height=64.0 / 2 ** lv.index) for lv in levels)
    glb = write_glb_bytes(small_tree.replace(lods=placed))
    cache = Cache(tmp_path / "cache")
    bench = Bench(glb, cache=cache)
    rows = [bench.criteria(1, 16.0, full=True), bench.criteria(2, 16.0, full=True)]
    n_az = len(AZIMUTHS)
    assert bench.renders == n_az * (2 + 1 + 1)      # LOD 0 and its floor once, each level once
    old = measure_criteria(_scene(glb), levels=[1, 2], heights={1: [16.0], 2: [16.0]})
    ref = {(r["level"], r["pixels"]): r for r in old}
    for r in rows:
        o = ref[(r["level"], r["pixels"])]
        for c in ("c1", "c2", "c2_pixels", "c2_surface", "c3", "c4", "flip"):
            assert r[c] == pytest.approx(o[c], rel=1e-12, abs=1e-15), c
        assert r["pass"] == o["pass"] and r["azimuths"] == list(AZIMUTHS)
    again = Bench(glb, cache=cache)
    assert again.criteria(2, 16.0, full=True) == rows[1] and again.renders == 0
    assert again.hits == 1
    assert again._loaded is None            # a cached rung never reads the chain's scene
    from vegbake.lod.measured import CACHE_KIND

    other = Bench(write_glb_bytes(small_tree.replace(lods=placed[:2])), cache=cache)
    assert cache.get(CACHE_KIND, other.parts(1, 16.0, full=True)) is None
    assert cache.get(CACHE_KIND, bench.parts(1, 16.0, full=True)) is not None


@requires_gpu()
def test_bench_keeps_lod0_and_one_levels_renderer(small_tree):
    """A renderer holds its level's buffers and maps (about 200 MiB each on the 157 000-triangle
    conifer, whose LOD stage peaked at 2279 MiB holding them all; 1806 MiB now): the bench keeps
    LOD 0's and the level it measures, and a level measured again after its renderer was
    released gives the same row."""
    from vegbake.io.gltf_write import write_glb_bytes
    from vegbake.lod.chain import share_levels
    from vegbake.lod.measured import Bench
    from vegbake.pipeline import Context

    levels = share_levels(small_tree, (0.55, 0.30), Context(verbosity=0))
    placed = tuple(dataclasses.replace(lv, switch_height=64.0 / 2 ** lv.index) for lv in levels)
    bench = Bench(write_glb_bytes(small_tree.replace(lods=placed)))
    first = bench.criteria(1, 16.0, full=True)
    assert set(bench.renderers) == {0, 1}
    bench.criteria(2, 16.0, full=True)
    assert set(bench.renderers) == {0, 2}
    assert bench.criteria(1, 16.0, full=True) == first
    bench.release()
    assert bench.renderers == {}


@requires_gpu()
def test_impostor_is_baked_once_per_content(small_tree, tmp_path):
    """The second bake of the same LOD 0 reads the first from the cache: the same arrays, so
    the same file bytes."""
    import numpy as np

    from vegbake.cache import Cache
    from vegbake.io.gltf_write import write_glb_bytes
    from vegbake.lod.bakecache import cached_impostor

    cache = Cache(tmp_path / "cache")
    lod0 = write_glb_bytes(small_tree)
    a, hit_a = cached_impostor(small_tree, lod0, switch_height=16.0, cache=cache)
    b, hit_b = cached_impostor(small_tree, lod0, switch_height=16.0, cache=cache)
    assert (hit_a, hit_b) == (False, True) and b.seconds == 0.0 < a.seconds
    for k in ("color", "normal_depth", "positions", "faces", "weights", "rows", "pivot",
              "source", "center", "sun", "uvs", "normals", "level_gain"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
        assert getattr(a, k).dtype == getattr(b, k).dtype, k
    assert (a.curve is None) == (b.curve is None)
    assert a.gain_first_lod == b.gain_first_lod and isinstance(b.gain_first_lod, int)

    def file(imp):
        return write_glb_bytes(small_tree.replace(meta={**small_tree.meta, "impostor": imp}))
    assert file(a) == file(b)


@requires_gpu()
def test_the_impostor_is_measured_as_the_file_drawing_it_from_each_rung_writes_it(
        impostor_small, monkeypatch):
    """The chain writes the impostor static where its sway at its switch height is under half
    a pixel (``STATIC_PX``), so each rung of its search is measured on a file whose impostor
    is static or swaying as it would be drawn from that rung; the mesh levels keep the one
    file.  Before, every rung was measured swaying (the placeholder switch height's state),
    unlike the file written (ez-tree oak at 5.7 px: C2 surface 1.71 measured, 1.85 written)."""
    from test_export import read_glb
    from vegbake.lod import measured
    from vegbake.lod.impostor import STATIC_PX

    tree, _ = impostor_small
    imp = tree.meta["impostor"]
    calls = []

    class Fake:
        def __init__(self, glb, **kw):
            doc, _ = read_glb(glb)
            self.sways = bool(doc["nodes"][0]["extras"]["vegbake_lod"]["levels"][-1]["animated"])
            self.renders = self.hits = 0

        def release(self, keep=None):
            pass

        def criteria(self, k, h, viewport=None, *, full=False):
            calls.append((k, h, self.sways))
            ok = k == 1 or h == 5.7
            return {"pass": ok, **{c: 0.0 for c in measured.ROW_KEYS if c != "pass"}}

    monkeypatch.setattr(measured, "Bench", Fake)
    heights, _ = measured.measure_chain(tree.replace(lods=()), tree.lods, imp, top=2000.0)
    assert heights == [256.0, 5.7]
    rungs = [(h, s) for k, h, s in calls if k == 2]
    assert [h for h, _ in rungs] == [32.0, 22.6, 16.0, 11.3, 8.0, 5.7]
    want = [imp.sway_m * h / imp.height >= STATIC_PX for h, _ in rungs]
    assert [s for _, s in rungs] == want, (rungs, imp.sway_m, imp.height)
    assert any(want) and not all(want)                # both: swaying at 22.6-32 px, static below
    assert all(s for k, _, s in calls if k == 1)      # the mesh level: the placeholder file


def test_the_impostor_takes_the_finer_grid_only_where_the_default_passes_nowhere(monkeypatch):
    """lod/impostor_grid.py: the default grid's impostor is kept where it passes at some rung
    (the finer grid is not baked: ez-tree oak_large passes at 5.7 px on 12 x 12 and fails on
    16 x 16); where it passes nowhere the chain bakes and measures one on FALLBACK_GRID and
    keeps it where it passes (ash_medium: from 22.6 px), else the default's; only where the
    default came within FALLBACK_NEAR of passing at some rung (the demo tree, 1.27, bakes no
    second impostor)."""
    import types

    from vegbake.lod import bakecache, impostor_grid, measured

    near = {"C1": 0.01, "C2": 0.8, "C3": 0.180, "C4": 1.55}       # ash_medium's 22.6 px: 1.20
    far = {"C1": 0.01, "C2": 0.8, "C3": 0.191, "C4": 1.2}         # 1.27 of C3's limit

    def run(passes, rung=near):
        baked = []

        def bake(tree, glb, *, switch_height, cache, log=None, grid=None):
            views = 12 if grid is None else grid[0]
            baked.append(views)
            return types.SimpleNamespace(views=views), False

        def chain(tree, levels, imp, *, top, log=None, cache=None):
            ok = passes[imp.views]
            h = {12: 5.7, 16: 22.6}[imp.views] if ok else 8.0
            return [256.0, h], [{}, {"criteria": {"pass": ok, "views": imp.views},
                                     "rungs": {22.6: rung, 8.0: {**rung, "C3": 0.4}}}]

        monkeypatch.setattr(bakecache, "cached_impostor", bake)
        monkeypatch.setattr(measured, "measure_chain", chain)
        imp, _, heights, results, _ = impostor_grid.measure_impostor_grids(
            None, (None, None), b"", top=1080.0)
        return baked, imp.views, heights[-1]

    assert impostor_grid.FALLBACK_GRID[0] == 16
    assert run({12: True, 16: False}) == ([12], 12, 5.7)
    assert run({12: False, 16: True}) == ([12, 16], 16, 22.6)
    assert run({12: False, 16: False}) == ([12, 16], 12, 8.0)
    assert run({12: False, 16: True}, far) == ([12], 12, 8.0)
    assert impostor_grid.nearest_pass({22.6: near, 8.0: far}) == pytest.approx(0.180 / 0.15)
    assert impostor_grid.nearest_pass({}) == float("inf")
