"""The inter-leaf bounce bake cast in threads (vegbake.bake.bounce): the same factors for any count."""

import numpy as np

from vegbake import examples
from vegbake.bake import bounce


def test_the_bounce_factors_do_not_depend_on_the_thread_count(monkeypatch):
    ex = examples.generate("small", seed=0)
    n = ex.leaves.n_vertices
    ao = np.full((n, 3), 0.6)
    monkeypatch.setattr(bounce, "_CHUNK", 48 * 97)  # 97 points a chunk: many chunks, an uneven last one
    kw = dict(max_distance=5.0, bias=1e-5, rays=48)
    one = bounce.bake_bounce(ex.trunk, ex.leaves, ao, ao, rng=np.random.default_rng(4), threads=1, **kw)
    three = bounce.bake_bounce(ex.trunk, ex.leaves, ao, ao, rng=np.random.default_rng(4), threads=3, **kw)
    assert 2 * n > 10 * 97 and one.shape == (n, 2)
    assert np.array_equal(one, three) and 0.0 < float(one.mean()) < 1.0


def test_the_compiled_first_hit_meets_what_embreex_meets():
    import os

    import pytest

    from vegbake.bake.ao import fast
    from vegbake.bake.ao.sampling import cosine_hemisphere, unit_square_samples
    from vegbake.bake.ao.scene import build_scene

    if not fast.has_first_hit():
        if os.environ.get("VEGBAKE_REQUIRE_AO_EXT") == "1":
            pytest.fail("the compiled AO extension has no first_hit (rebuild it: pip install -e .)")
        pytest.skip("the compiled AO extension (with first_hit) is not built")
    ex = examples.generate("small", seed=0)
    scene = build_scene(ex.trunk, ex.leaves, device="cpu")
    rng = np.random.default_rng(5)
    idx = rng.choice(ex.leaves.n_vertices, min(2000, ex.leaves.n_vertices), replace=False)
    axes = np.asarray(ex.leaves.normals, np.float64)[idx]
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    o = np.repeat((np.asarray(ex.leaves.positions)[idx] + 1e-4 * axes).astype(np.float32), 32, axis=0)
    d = cosine_hemisphere(unit_square_samples(len(idx), 32, "lattice", rng, dtype=np.float32),
                          axes.astype(np.float32)).reshape(-1, 3)
    ours = fast.first_hit(scene.fast, o, d, 5.0)
    theirs = np.asarray(scene.embree.run(o, np.ascontiguousarray(d), dists=np.full(len(o), 5.0, np.float32)), np.int64)
    assert 0.2 < np.mean(theirs >= 0) < 1.0  # some rays hit, some escape
    assert np.mean(ours == theirs) > 0.9995  # the same primitive but for ties (Embree 3 against embreex's 2)
    near = fast.first_hit(scene.fast, o, d, 1e-3)
    assert np.mean(near >= 0) < np.mean(ours >= 0)  # max_distance holds
