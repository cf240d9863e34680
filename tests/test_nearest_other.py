"""hierarchy.orphans.nearest_other (parents._nearest_other): the k-d path gives the loop's edges exactly, in linear time.

The loop compares each unreached branch's ends with every allowed segment, O(branches x
segments): 8 `paper` trees side by side in one file left 14 548 of 15 448 branches unreached
(the ground tolerance is 2 % of the whole scene's diagonal), 48 s of a 64 s hierarchy stage.
"""

from __future__ import annotations

import numpy as np
import pytest

from vegbake.geometry.capsules import Capsules
from vegbake.hierarchy import orphans as O
from vegbake.hierarchy import parents as P


def random_capsules(rng, n_branch, per):
    """n_branch polylines of ``per`` points each (random walks), as Capsules."""
    start = rng.uniform(-5, 5, (n_branch, 1, 3))
    steps = rng.normal(scale=rng.uniform(0.05, 0.6, (n_branch, 1, 1)), size=(n_branch, per, 3))
    pts = start + np.cumsum(steps, axis=1)
    seg_len = np.linalg.norm(np.diff(pts, axis=1), axis=2)
    cum = np.concatenate([np.zeros((n_branch, 1)), np.cumsum(seg_len, axis=1)], axis=1)
    count = np.full(n_branch, per)
    radius = np.full((n_branch, per), 0.02)
    return Capsules.from_polylines(pts, cum, count, radius), pts[:, 0], pts[:, -1]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kd_path_equals_the_loop(seed):
    rng = np.random.default_rng(seed)
    caps, end0, end1 = random_capsules(rng, 300, 7)
    which = np.sort(rng.choice(300, 120, replace=False))
    allowed = ~np.isin(np.arange(300), which)
    fast = P._nearest_other(caps, end0, end1, which, allowed=allowed)
    slow = O.nearest_other_loop(caps, end0, end1, which, allowed=allowed)
    for x, y in zip(fast, slow):
        assert np.array_equal(x, y)
    assert len(fast[0]) == 120 and np.all(allowed[fast[2]])


def test_ties_and_shared_points_follow_the_loop():
    """Two allowed branches through the same point: the loop's first (lowest) segment wins."""
    rng = np.random.default_rng(5)
    caps, end0, end1 = random_capsules(rng, 40, 5)
    # branch 1 is a copy of branch 0: every distance ties
    a = caps.a.copy(); b = caps.b.copy()
    m0, m1 = caps.owner == 0, caps.owner == 1
    a[m1], b[m1] = a[m0], b[m0]
    caps = Capsules(a, b, caps.ra, caps.rb, caps.sa, caps.sb, caps.owner)
    which = np.arange(2, 40)
    allowed = np.zeros(40, bool)
    allowed[:2] = True
    fast = P._nearest_other(caps, end0, end1, which, allowed=allowed)
    slow = O.nearest_other_loop(caps, end0, end1, which, allowed=allowed)
    for x, y in zip(fast, slow):
        assert np.array_equal(x, y)
    assert np.all(fast[2] == 0)
