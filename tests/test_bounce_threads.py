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
