"""The inter-leaf bounce from the AO's own rays (vegbake/bake/bounce.py, the compiled cast's first-hit
record): the AO the same bits as without the record, the recorded hits those of first-hit queries,
the bounce against the disc's view factor, the same bytes for any thread count, and the separate
pass where the record cannot be made."""

from __future__ import annotations

import os

import numpy as np
import pytest

from vegbake import examples
from vegbake.bake import ao, bounce
from vegbake.bake.ao import fast
from vegbake.bake.ao import stage as ao_stage_module
from vegbake.bake.ao.cast import _ROULETTE_STEP
from vegbake.pipeline import Context

from test_bounce import _card, _disc, _empty, _leaves

REQUIRE = os.environ.get("VEGBAKE_REQUIRE_AO_EXT") == "1"
pytestmark = pytest.mark.skipif(not fast.has_cast_hits() and not REQUIRE,
                                reason="the compiled AO extension (with first-hit records) is not built")


def test_the_extension_records_first_hits_where_required():
    """CI (VEGBAKE_REQUIRE_AO_EXT=1) must have built an extension that records first hits."""
    assert fast.has_cast_hits(), "the compiled AO extension cannot record first hits (rebuild it: pip install -e .)"


def _directions(o, a, rays, seed):
    """The directions cast_counts casts (its generator's shifts, the shifted lattice), (p, rays, 3) float32."""
    u0, cb, sb, frames, vshift, _, _ = fast.prepare(o, a, rays, "lattice", np.random.default_rng(seed),
                                                    "stochastic", _ROULETTE_STEP)
    v = u0[None, :] + vshift[:, None]
    v -= np.floor(v)
    v = np.minimum(v, np.float32(1 - 2 ** -24))
    ct, st = np.sqrt(np.float32(1) - v), np.sqrt(v)
    t, b, n = frames[:, None, 0:3], frames[:, None, 3:6], frames[:, None, 6:9]
    return ((st * cb)[..., None] * t + (st * sb)[..., None] * b + ct[..., None] * n).astype(np.float32)


@pytest.mark.parametrize("mode", ["stochastic", "product", "opaque"])
def test_recording_first_hits_leaves_the_ao_counts_and_meets_the_first_leaf(mode):
    """On a tree, with 70 % of the points recorded at every 3rd of 50 rays: the per-point counts are the
    same integers as without the record (every mode), and each recorded hit is the leaf a first-hit
    query (fast.first_hit) of that ray meets, -1 where it meets bark or nothing; with the roulette
    the rays whose first draw passes their first leaf (tau = 0.4 of them) are -2, not recorded."""
    ex = examples.generate("small", seed=0)
    scene = ao.build_scene(ex.trunk, ex.leaves)
    pts = ao.bake_points(ex.trunk, ex.leaves, 1e-5)
    idx = np.random.default_rng(1).choice(len(pts.origins), 1500, replace=False)
    o, a = pts.origins[idx], pts.axes[idx]
    want = np.random.default_rng(2).random(len(idx)) < 0.7
    kw = dict(n_bark=scene.n_bark, max_distance=5.0, bias=1e-5, tau=0.4, mode=mode, max_layers=8,
              roulette_step=_ROULETTE_STEP, rows=10)
    plain, q0, none = fast.cast_counts(scene.fast, o, a, 50, "lattice", np.random.default_rng(5), **kw)
    counts, q1, hits = fast.cast_counts(scene.fast, o, a, 50, "lattice", np.random.default_rng(5), want=want,
                                        stride=3, **kw)
    assert none is None and np.array_equal(plain, counts) and plain.sum() == 50 * len(idx)
    assert hits.shape == (want.sum(), 17) and hits.dtype == np.int32
    assert q1 >= q0 == 50 * len(idx) and (q1 > q0) == (mode == "product")  # its passed leaves: cast again
    d = _directions(o, a, 50, 5)[want][:, ::3].reshape(-1, 3)
    prim = fast.first_hit(scene.fast, np.repeat(o[want].astype(np.float32), 17, axis=0), d, 5.0)
    first = np.where(prim >= scene.n_bark, prim - scene.n_bark, -1)
    assert 0.1 < np.mean(first >= 0) < 0.9 and np.mean(prim >= 0) > np.mean(first >= 0)  # leaves, bark, sky
    kept = np.ones(hits.shape, bool)
    if mode == "stochastic":  # recorded: the rays whose first roulette draw stops them (>= tau)
        rshift = fast.prepare(o, a, 50, "lattice", np.random.default_rng(5), mode, _ROULETTE_STEP)[5]
        draw = np.arange(0, 50, 3)[None, :] * _ROULETTE_STEP + rshift[want][:, None]
        kept = draw - np.floor(draw) >= 0.4
        assert 0.5 < kept.mean() < 0.7 and np.all(hits[~kept] == -2)
    assert np.array_equal(hits[kept], first.reshape(hits.shape)[kept])


def test_the_bounce_from_the_ao_rays_covers_the_discs_view_factor():
    """test_bounce's analytic case through the AO: a card under a coaxial disc (R = 1 at h = 1) gathers
    light * R^2 / (R^2 + h^2) on its upper side and nothing below, from the ~256 of its 1024 AO rays
    recorded (every 2nd, the 0.7 that the default leaves' roulette stops at their first leaf)."""
    card = _card()
    leaves = _leaves(card, _disc(1.0, 1.0))
    res = ao.bake_ao(_empty(), leaves, ao.AOOptions(rays=1024, max_distance=100.0, bias=1e-5), Context(verbosity=0),
                     bounce_rays=256)
    assert res.bounce_hits.shape[1] == 512 and res.bounce_rows.shape == (leaves.n_vertices, 2)
    assert 0.65 < np.mean(res.bounce_hits != -2) < 0.75
    light = np.full((leaves.n_vertices, 3), 0.6)
    b = bounce.bounce_from_hits(leaves, light, light, res.bounce_hits)[res.bounce_rows]
    k = len(card[0])
    assert b[:k, 0].mean() == pytest.approx(0.6 * 0.5, rel=0.02)
    assert b[:k, 1].max() == 0.0 and b[k:, 0].max() == 0.0
    # the same leaves through the separate pass agree within its noise
    sep = bounce.bake_bounce(_empty(), leaves, light, light, max_distance=100.0, bias=1e-5,
                             rng=np.random.default_rng(0), rays=256)
    assert b[:k, 0].mean() == pytest.approx(sep[:k, 0].mean(), rel=0.03)


def test_the_record_is_the_same_for_any_thread_count_and_falls_back_without_the_extension(monkeypatch):
    """bake_ao with the record: the same AO bits as without it, the same hits for 1 and 3 threads; with an
    extension that cannot record (built before), no record: the build's AO stage casts the separate pass."""
    ex = examples.generate("small", seed=0)
    runs = {}
    for threads, rays in ((1, 48), (3, 48), (1, 0)):
        runs[threads, rays] = ao.bake_ao(ex.trunk, ex.leaves, ao.AOOptions(rays=100, threads=threads),
                                         Context(verbosity=0), bounce_rays=rays)
    one, three, plain = runs[1, 48], runs[3, 48], runs[1, 0]
    assert plain.bounce_hits is None and one.bounce_hits.shape[1] == 100  # 0.7 x 100 // 48: every ray
    assert np.array_equal(one.bounce_hits, three.bounce_hits) and np.array_equal(one.bounce_rows, three.bounce_rows)
    for r in (three, plain):
        assert all(np.array_equal(getattr(one, k), getattr(r, k)) for k in ("trunk", "leaves_front", "leaves_back"))
    few = ao.bake_ao(ex.trunk, ex.leaves, ao.AOOptions(rays=64), Context(verbosity=0), bounce_rays=48)
    assert few.bounce_hits is None  # 0.7 x 64 < 48 kept: the bounce's own pass
    monkeypatch.setattr(ao_stage_module, "has_cast_hits", lambda: False)
    old = ao.bake_ao(ex.trunk, ex.leaves, ao.AOOptions(rays=100), Context(verbosity=0), bounce_rays=48)
    assert old.bounce_hits is None and np.array_equal(old.leaves_front, one.leaves_front)


def test_the_build_takes_the_bounce_from_the_ao_rays(tmp_path):
    """A build's AO stage (vegbake.run.build_tree, 100 AO rays): the leaves' bounce is the AO record's
    (every ray recorded where the roulette stops it), the record is not kept on the tree, and the
    factors agree with the separate pass's within its noise."""
    from vegbake.bake.leafset import leaf_color, leaf_transmittance
    from vegbake.bake.stages import BakeOptions
    from vegbake.examples import write_example
    from vegbake.run import build_tree

    write_example(tmp_path / "t.obj", "small", 0)
    ctx = Context(verbosity=0)
    tree = build_tree(str(tmp_path / "t.obj"), bake=BakeOptions(ao_rays=100, leaf_size=32), ctx=ctx)
    res = tree.ao
    assert res.bounce_hits is None and res.bounce_rows is None and res.leaves_bounce.dtype == np.float32
    kw = {"leaf_transmittance": float(leaf_transmittance(tree.leaf)),
          "leaf_color": tuple(float(x) for x in leaf_color(tree.leaf))}
    again = ao.bake_ao(tree.trunk, tree.leaves, ao.AOOptions(rays=100), Context(verbosity=0), bounce_rays=48, **kw)
    assert np.array_equal(again.leaves_front, res.leaves_front)
    b = bounce.bounce_from_hits(tree.leaves, res.leaves_front, res.leaves_back, again.bounce_hits)[again.bounce_rows]
    assert np.array_equal(b.astype(np.float32), res.leaves_bounce)
    md, bias = ao.ray_lengths(tree.trunk, tree.leaves, ao.AOOptions())
    sep = bounce.bake_bounce(tree.trunk, tree.leaves, res.leaves_front, res.leaves_back, max_distance=md, bias=bias,
                             rng=np.random.default_rng(0))
    assert 0.02 < float(sep.mean()) and float(res.leaves_bounce.mean()) == pytest.approx(float(sep.mean()), rel=0.05)
