"""The wind holds its shape (docs/wind.md): branches keep their length, children stay on their
parents, leaves turn rigidly about the petiole, time wraps exactly, the declared bound holds,
and nothing breaks anywhere in the documented parameter space (hypothesis)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vegbake import metrics
from vegbake.errors import OptionsError
from vegbake.examples import PRESETS, generate
from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
from vegbake.pipeline import Context
from vegbake.wind import animate
from vegbake.wind.params import RANGES, WindParams
from vegbake.wind.stage import WindOptions, max_displacement, wind

TIMES = (0.0, 2.9, 7.7, 19.3)


@pytest.fixture(scope="module")
def presets():
    """Every example preset through hierarchy and wind."""
    out = {}
    for name in sorted(PRESETS):
        ctx = Context(verbosity=0)
        tree = hierarchy(generate(name, seed=0).to_tree(), HierarchyOptions(), ctx)
        out[name] = wind(tree, WindOptions(noise_size=64), ctx)
    return out


def _params(tree, **kw):
    return WindParams(**kw).resolved(tree.height, level_length=tree.wind.params["levelLength"])


def _leaves(tree, params, t):
    w = tree.wind
    return animate.animate_leaves(tree.leaves.positions, tree.leaves.normals, w.leaf_weights,
                                  w.leaf_rows, w.leaf_pivot, w.packed,
                                  animate.decode_noise(w.noise), params, t, w.levels, w.leaf_curve)


def _bark(tree, params, t):
    w = tree.wind
    return animate.animate_bark(tree.trunk.positions, w.weights, w.rows, w.packed,
                                animate.decode_noise(w.noise), params, t, w.levels, w.curve)


# ------------------------------------------------------------------ the bend
@pytest.mark.parametrize("m", [0.0, 0.5, 1.0, 2.0, 3.0])
def test_bend_series_is_the_rod_integral(m):
    u = np.array([0.0, 0.2, 0.9, np.pi / 2])
    x = np.linspace(0.0, 1.0, 40001)
    exact = np.trapezoid(np.exp(1j * u[:, None] * x[None] ** m), x, axis=1) - 1.0
    gx, gy = animate.bend_series(u, m)
    np.testing.assert_allclose(gx + 1j * gy, exact, atol=2e-6)
    assert gx[0] == 0.0 and gy[0] == 0.0


def _straight_rod(n=400, length=2.0):
    """One branch row along a tilted axis: points, weights and the packed texel."""
    from vegbake.wind.frames import branch_frames, pack_rows

    axis = np.array([[0.3, 0.9, -0.2]])
    axis /= np.linalg.norm(axis)
    up, right = branch_frames(axis)
    packed, _ = pack_rows(axis, up, right, np.array([0.37]), np.zeros((1, 3)),
                          np.array([length]), np.array([0]))
    s = np.linspace(0.0, length, n)
    pts = s[:, None] * axis
    weights = np.zeros((n, 4))
    weights[:, 0] = s / length
    rows = np.full((n, 4), -1)
    rows[:, 0] = 0
    return pts, weights, rows, packed, length


@pytest.mark.parametrize("bend", [1.0, 1.5, 2.0, 4.0])
@pytest.mark.parametrize("strength", [1.0, 3.0, 10.0])
def test_straight_branch_keeps_its_length(bend, strength):
    pts, weights, rows, packed, length = _straight_rod()
    noise = np.random.default_rng(1).uniform(-1, 1, (16, 16, 3))
    p = WindParams(strength=strength, bend=(bend,) * 4, amplitude=(0.5, 0, 0, 0)).resolved(
        length, level_length=(length, 0, 0, 0))
    l0 = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
    for t in TIMES:
        moved = animate.animate_bark(pts, weights, rows, packed, noise, p, t, 1)
        l1 = np.linalg.norm(np.diff(moved, axis=0), axis=1).sum()
        assert abs(l1 / l0 - 1) < 2e-5, (t, l1 / l0 - 1)
        assert np.linalg.norm(moved[-1] - pts[-1]) > 0.05 * length   # it does bend


def test_example_presets_keep_lengths_and_joints(presets):
    """Issue #10 at strength 3: every branch within 1 % of its length, joints within 0.1 %."""
    for name, tree in presets.items():
        stretch, _ = metrics.skeleton_stretch(tree, strength=3.0, times=TIMES)
        gap, _, _ = metrics.own_tear_gaps(tree, strength=3.0, times=TIMES)
        assert stretch.max() <= 0.01, (name, stretch.max())
        assert gap.max() <= 1e-3, (name, gap.max())
        bark = _bark(tree, _params(tree, strength=3.0), 7.7)
        assert np.abs(bark - tree.trunk.positions).max() > 0.02 * tree.height   # it sways


# ------------------------------------------------------------------ leaves
def _leaf_edges(tree):
    f = tree.leaves.faces
    return np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])


def test_leaves_turn_rigidly_about_the_petiole(presets):
    for name, tree in presets.items():
        w = tree.wind
        e = _leaf_edges(tree)
        rest = tree.leaves.positions
        leaf = w.leaf_of_vertex
        lo = np.full((leaf.max() + 1, 3), np.inf)
        hi = np.full((leaf.max() + 1, 3), -np.inf)
        for i in range(3):
            np.minimum.at(lo[:, i], leaf, rest[:, i])
            np.maximum.at(hi[:, i], leaf, rest[:, i])
        size = np.linalg.norm(hi - lo, axis=1)[leaf[e[:, 0]]]
        l0 = np.linalg.norm(rest[e[:, 0]] - rest[e[:, 1]], axis=1)
        edge0 = rest[e[:, 1]] - rest[e[:, 0]]
        n0 = tree.leaves.normals
        p = _params(tree, strength=3.0)
        noise = animate.decode_noise(w.noise)
        for t in TIMES:
            pos, nrm = _leaves(tree, p, t)
            l1 = np.linalg.norm(pos[e[:, 0]] - pos[e[:, 1]], axis=1)
            assert (np.abs(l1 - l0) / size).max() <= 1e-5, name
            # normals rotate with the leaf: unit, same angle to every edge
            np.testing.assert_allclose(np.linalg.norm(nrm, axis=1), 1.0, atol=1e-9)
            edge1 = pos[e[:, 1]] - pos[e[:, 0]]
            np.testing.assert_allclose(np.einsum("ij,ij->i", nrm[e[:, 0]], edge1),
                                       np.einsum("ij,ij->i", n0[e[:, 0]], edge0), atol=1e-9)
            # the petiole moves exactly with the twig point it hangs from
            piv = w.leaf_pivot[:, :3].astype(np.float64)
            piv_t, _ = animate.animate_leaves(piv, n0, w.leaf_weights, w.leaf_rows,
                                              w.leaf_pivot, w.packed, noise, p, t, w.levels,
                                              w.leaf_curve)
            d = animate.branch_displacement(w.leaf_weights, w.leaf_rows, w.packed, noise, p, t,
                                            w.levels, w.leaf_curve)
            np.testing.assert_allclose(piv_t, piv + d, atol=1e-12)
            assert np.abs(pos - rest - d).max() > 1e-3 * tree.height   # the leaves do turn


@pytest.mark.parametrize("curve", ["auto", "off"])
def test_petiole_stays_on_its_twig(presets, curve):
    """The petiole keeps its distance to the bent skeleton of the branch it is bound to, with
    the data the file holds: demo's curve offsets (auto keeps them: without them its pieces
    would slide), or none (--curve-offsets off, the straight-rod bend for bark and leaves)."""
    tree = presets["demo"]
    if curve == "off":
        tree = wind(tree, WindOptions(noise_size=64, curve_offsets="off"), Context(verbosity=0))
    assert (tree.wind.curve is not None) == (curve == "auto")
    br, w = tree.branches, tree.wind
    offset, att, brow, level_length = metrics._chain_tables(tree)
    from vegbake.wind.weights import branch_point_weights

    b, k = br.skeleton_s.shape
    branch = np.repeat(np.arange(b), k)
    sw, sr = branch_point_weights(br, branch, br.skeleton_s.reshape(-1), offset, att, brow,
                                  level_length)
    from vegbake.wind.curve import curve_offsets, tree_curve_table

    sc = curve_offsets(tree_curve_table(tree), branch, br.skeleton_s.reshape(-1))
    assert np.abs(sc).max() > 1e-4 * tree.height          # demo's branches curve
    if w.curve is None:                                   # the straight-rod bend, both
        sc = None
    first = np.unique(w.leaf_of_vertex, return_index=True)[1]
    piv = w.leaf_pivot[first, :3].astype(np.float64)
    lb = w.leaf_branch
    noise = animate.decode_noise(w.noise)
    p = _params(tree, strength=3.0)

    def dist(skel, pts):
        a, c = skel[lb, :-1], skel[lb, 1:]
        d = c - a
        tt = np.clip(np.einsum("lkj,lkj->lk", pts[:, None] - a, d)
                     / np.maximum(np.einsum("lkj,lkj->lk", d, d), 1e-30), 0, 1)
        return np.linalg.norm(pts[:, None] - a - tt[..., None] * d, axis=2).min(axis=1)

    d0 = dist(br.skeleton, piv)
    for t in TIMES:
        skel = br.skeleton + animate.branch_displacement(sw, sr, w.packed, noise, p, t,
                                                         w.levels, sc).reshape(b, k, 3)
        dp = animate.branch_displacement(w.leaf_weights[first], w.leaf_rows[first], w.packed,
                                         noise, p, t, w.levels,
                                         None if w.leaf_curve is None else w.leaf_curve[first])
        assert np.abs(dist(skel, piv + dp) - d0).max() <= 1e-3 * tree.height


# ------------------------------------------------------------------ time
def test_speeds_are_whole_tiles_per_period():
    p = WindParams(speed=(0.0513, 0.09, 0.1601, 0.3), flutter_speed=0.61, gust_speed=3.1,
                   period=600.0).resolved(7.3, level_length=(7, 3, 1, 0.5))
    for f in (*p.speed, p.flutter_speed, p.gust_speed / p.gust_scale):
        assert abs(f * p.period - round(f * p.period)) < 1e-9
    assert p.speed[0] == pytest.approx(0.0513, abs=1 / 1200)
    assert p == p.resolved(7.3)                     # idempotent


def test_motion_repeats_after_the_period_and_is_smooth_at_1e6_s(presets):
    tree = presets["small"]
    p = _params(tree, strength=2.0)
    for t in (3.1, 1234.5):
        for k in (1, 7, 278):
            b0, b1 = _bark(tree, p, t), _bark(tree, p, t + k * p.period)
            l0, l1 = _leaves(tree, p, t)[0], _leaves(tree, p, t + k * p.period)[0]
            assert np.abs(b1 - b0).max() <= 1e-7 * tree.height
            assert np.abs(l1 - l0).max() <= 1e-7 * tree.height
    # frame to frame across a wrap near t = 1e6 s: no step above 3x the median step
    t0 = 278 * p.period - 1.0                       # 1 000 799 s
    frames = [_bark(tree, p, t0 + i / 60.0) for i in range(121)]
    step = np.array([np.abs(b - a).max() for a, b in zip(frames, frames[1:])])
    assert step.max() <= 3.0 * np.median(step), (step.max(), np.median(step))
    assert np.median(step) > 0


# ------------------------------------------------------------------ bounds
@pytest.mark.parametrize("strength", [0.5, 1.0, 3.0, 10.0])
def test_no_vertex_leaves_the_grown_rest_box(presets, strength):
    for name, tree in presets.items():
        w = tree.wind
        base = WindParams.from_extension(w.params)
        bark_b, leaf_b = max_displacement(w, base, tree.leaves.positions)
        p = dataclasses.replace(base, strength=strength)
        worst = 0.0
        for t in TIMES:
            for pos, rest, bound in ((_bark(tree, p, t), tree.trunk.positions, bark_b),
                                     (_leaves(tree, p, t)[0], tree.leaves.positions, leaf_b)):
                lo, hi = rest.min(axis=0), rest.max(axis=0)
                grow = strength * bound
                assert (pos >= lo - grow - 1e-9).all() and (pos <= hi + grow + 1e-9).all(), name
                worst = max(worst, np.linalg.norm(pos - rest, axis=1).max() / grow)
        if strength == 1.0:
            assert worst > 0.1, (name, worst)       # the bound is not vacuous


# ------------------------------------------------------------------ ranges
@pytest.mark.parametrize("kw", [dict(strength=10.5), dict(strength=-1.0), dict(bend=(0.5, 1, 1, 1)),
                                dict(speed=(0.1, 0.1, 3.0, 0.1)), dict(period=10.0),
                                dict(gust=-0.1), dict(amplitude=(0.1, -0.1, 0.1, 0.1)),
                                dict(gust_scale=1e-9)])
def test_parameters_out_of_range_are_one_line_errors(kw):
    with pytest.raises(OptionsError) as exc:
        WindParams(**kw)
    assert "\n" not in str(exc.value.message)


# ------------------------------------------------------------------ stability (hypothesis)
def _in(name):
    lo, hi = RANGES[name]
    return st.floats(lo, hi, allow_nan=False)


four_speeds = st.tuples(*[_in("speed")] * 4)
four_bends = st.tuples(*[_in("bend")] * 4)


@st.composite
def wind_params(draw):
    h = draw(st.floats(0.05, 50.0))
    ll = draw(st.tuples(*[st.one_of(st.just(0.0), st.floats(1e-6, 2.0))] * 4))
    p = WindParams(strength=draw(_in("strength")), direction=draw(_in("direction")),
                   amplitude=draw(st.tuples(*[st.floats(0.0, 0.1)] * 4)),
                   speed=draw(four_speeds), bend=draw(four_bends), push=draw(_in("push")),
                   leaf_turn=draw(_in("leaf_turn")), gust=draw(_in("gust")),
                   flutter=draw(_in("flutter")), flutter_speed=draw(_in("flutter_speed")),
                   gust_speed=draw(_in("gust_speed")),
                   gust_scale=draw(st.one_of(st.just(0.0), st.floats(0.01, 5.0))),
                   period=draw(_in("period")))
    return p.resolved(h, level_length=tuple(x * h for x in ll)), h


@st.composite
def vertices(draw, n=24):
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    rows = rng.integers(-1, 6, (n, 4))
    weights = rng.uniform(0, 1, (n, 4))
    weights[rng.random((n, 4)) < 0.3] = 0.0
    weights[rng.random((n, 4)) < 0.1] = 1.0
    q = rng.normal(size=(6, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    packed = q * (1 + rng.uniform(0, 1, 6))[:, None]
    packed[rng.random(6) < 0.2] = 0.0                # degenerate (zero) rows
    pos = rng.normal(size=(n, 3))
    pivot = np.concatenate([pos + rng.normal(scale=0.1, size=(n, 3)) * (rng.random((n, 1)) > 0.2),
                            rng.uniform(0, 1, (n, 1))], axis=1)
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    noise = rng.uniform(-1, 1, (8, 8, 3))
    curve = rng.normal(scale=0.3, size=(n, 4, 3)) * (rng.random((n, 1, 1)) > 0.3)
    return dict(pos=pos, weights=weights, rows=rows, packed=packed, pivot=pivot, nrm=nrm,
                noise=noise, curve=curve)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(wind_params(), vertices(), st.floats(0.0, 1e7), st.floats(1e-3, 0.1))
def test_stable_everywhere_in_the_parameter_space(ph, v, t, dt):
    """No NaN, displacement within strength x bound in every frame (so no jump between frames
    beyond twice the bound)."""
    p, _ = ph
    rel = np.linalg.norm(v["pos"] - v["pivot"][:, :3], axis=1)
    c = v["curve"]                                   # curved branches' offsets
    bark_bound = p.strength * animate.displacement_bound(v["weights"], v["rows"], p, curve=c)
    leaf_bound = p.strength * animate.displacement_bound(v["weights"], v["rows"], p, rel=rel,
                                                         curve=c)
    prev = None
    for tt in (t, t + dt):
        b = animate.animate_bark(v["pos"], v["weights"], v["rows"], v["packed"], v["noise"], p, tt,
                                 curve=c)
        lp, ln = animate.animate_leaves(v["pos"], v["nrm"], v["weights"], v["rows"], v["pivot"],
                                        v["packed"], v["noise"], p, tt, curve=c)
        assert np.isfinite(b).all() and np.isfinite(lp).all() and np.isfinite(ln).all()
        assert (np.linalg.norm(b - v["pos"], axis=1) <= bark_bound * (1 + 1e-9) + 1e-12).all()
        assert (np.linalg.norm(lp - v["pos"], axis=1) <= leaf_bound * (1 + 1e-9) + 1e-12).all()
        np.testing.assert_allclose(np.linalg.norm(ln, axis=1), 1.0, atol=1e-9)
        if prev is not None:
            # two frames' displacements, each within the bound: a level whose turn flips
            # (a zero level length saturates it at pi/2 for any sway) turns what the levels
            # above it moved to the other side (docs/wind.md, "Cross-sections")
            jump_b = np.linalg.norm(b - prev[0], axis=1)
            jump_l = np.linalg.norm(lp - prev[1], axis=1)
            assert (jump_b <= 2 * bark_bound * (1 + 1e-9) + 1e-12).all()
            assert (jump_l <= 2 * leaf_bound * (1 + 1e-9) + 1e-12).all()
        prev = (b, lp)


@settings(max_examples=100, deadline=None)
@given(st.floats(0.0, 10.0), st.floats(1.0, 4.0), st.floats(0.0, 0.5), st.floats(0.0, 1e6))
def test_straight_branches_keep_their_length_for_any_parameters(strength, bend, amp, t):
    pts, weights, rows, packed, length = _straight_rod(n=300)
    noise = np.random.default_rng(2).uniform(-1, 1, (8, 8, 3))
    p = WindParams(strength=strength, bend=(bend,) * 4, amplitude=(amp * length, 0, 0, 0)).resolved(
        length, level_length=(length, 0, 0, 0))
    moved = animate.animate_bark(pts, weights, rows, packed, noise, p, t, 1)
    l0 = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
    l1 = np.linalg.norm(np.diff(moved, axis=0), axis=1).sum()
    assert abs(l1 / l0 - 1) < 5e-5


# ------------------------------------------------------------------ ez-tree (not our generator)
def test_eztree_leaves_rigid_and_bound_holds(eztree_built):
    """On one tree of every ez-tree preset at strength 3: leaf edges kept to 1e-5 of the leaf
    size, the petiole rides on its twig, and no vertex leaves the rest box grown by 3 x the
    bound (all seeds are measured by bench/bench_wind_shape.py)."""
    seen = set()
    for name, (entry, tree, _, _) in eztree_built.items():
        if entry.preset in seen:
            continue
        seen.add(entry.preset)
        w = tree.wind
        p = metrics.oracle_params(tree, 3.0)      # the file's (stiffness-limited) amplitudes
        bark_b, leaf_b = max_displacement(w, WindParams.from_extension(w.params),
                                          tree.leaves.positions)
        e = _leaf_edges(tree)
        rest = tree.leaves.positions
        l0 = np.linalg.norm(rest[e[:, 0]] - rest[e[:, 1]], axis=1)
        size = np.ptp(rest, axis=0).max()
        noise = animate.decode_noise(w.noise)
        for t in TIMES[1:2]:
            pos, _ = _leaves(tree, p, t)
            l1 = np.linalg.norm(pos[e[:, 0]] - pos[e[:, 1]], axis=1)
            assert (np.abs(l1 - l0) <= 1e-5 * np.maximum(l0, 1e-3 * size)).all(), name
            bark = _bark(tree, p, t)
            for q, r, b in ((bark, tree.trunk.positions, bark_b), (pos, rest, leaf_b)):
                assert (q >= r.min(axis=0) - 3 * b - 1e-9).all(), name
                assert (q <= r.max(axis=0) + 3 * b + 1e-9).all(), name
            piv = w.leaf_pivot[:, :3].astype(np.float64)
            piv_t, _ = animate.animate_leaves(piv, tree.leaves.normals, w.leaf_weights,
                                              w.leaf_rows, w.leaf_pivot, w.packed, noise, p, t,
                                              w.levels, w.leaf_curve)
            d = animate.branch_displacement(w.leaf_weights, w.leaf_rows, w.packed, noise, p, t,
                                            w.levels, w.leaf_curve)
            np.testing.assert_allclose(piv_t, piv + d, atol=1e-12)


def test_eztree_branches_keep_their_length(eztree_built):
    """Issue #10 on the ez-tree corpus at strength 3, with the amplitudes the wind stage wrote:
    every branch of vegbake's own hierarchy within 1 % of its skeleton length, and every
    logical branch of the generator (continuation chain, over its own ring centres) *and every
    generator segment of it* within 1 %, the zigzag twigs of bush_3 included (their rings,
    thinner than the weld tolerance, collapse; the skeleton still runs through them).  The
    curve offsets are what holds the segments: without them a segment of a curved chain
    stretched by up to 12 % while the chain kept its length (points slid along it), and with
    the full default amplitudes ash_medium's chains by more than 5 %."""
    worst = {"own": [], "chain": [], "segment": []}
    for name, (_, tree, truth, ctx) in eztree_built.items():
        own, _ = metrics.skeleton_stretch(tree, strength=3.0, times=TIMES)
        worst["own"].append((float(own.max()), name))
        ch = metrics.true_chain_stretch(tree, truth, strength=3.0, times=TIMES)
        worst["chain"].append((float(ch.max()), name))
        seg = metrics.true_stretch(tree, truth, strength=3.0, times=TIMES)
        worst["segment"].append((float(seg.max()), name))
        assert len(ctx.counts["amplitude_scale"]) == tree.wind.levels
        # --curve-offsets auto keeps them: without them pieces of the curved chains slide
        assert ctx.counts["curve_offsets"] and tree.wind.curve is not None, name
        assert ctx.counts["stretch_without_curve"] > 0.008, name
    for key, values in worst.items():
        assert max(values)[0] <= 0.01, (key, max(values))
    _, tree, truth, _ = eztree_built["ash_medium_s1"]
    straight = tree.replace(wind=dataclasses.replace(tree.wind, curve=None, leaf_curve=None))
    assert metrics.true_stretch(straight, truth, times=TIMES).max() > 0.03
    full = WindParams()                                   # the unlimited default amplitudes
    assert metrics.true_chain_stretch(straight, truth, times=TIMES, params=full).max() > 0.05
    # 18.3 % without the offsets, 2.63 % with them (20.4 / 0.89 % under level 3's old bend
    # exponent 1.2: a twig bent more towards its tip leaves more of the second order, which
    # is why the limit lowers ash_medium_s1's level 3 to 0.26 of the default, 0.30 before)
    assert metrics.true_chain_stretch(tree, truth, times=TIMES, params=full).max() < 0.03


def test_stiffness_limit_keeps_straight_trees_and_explicit_amplitudes(presets, eztree_built):
    """The limit lowers only default amplitudes, only where branches are curved: every example
    preset keeps the full height-fraction default but paper's twigs (level 3 at 0.64, 0.84
    under level 3's old bend exponent 1.2: their ring centres sit off the smoothed skeleton and
    turn with the cross-section, docs/wind.md "Cross-sections" and "The twigs' bend
    exponent"); an explicit amplitude is written as given."""
    for name, tree in presets.items():
        full = np.asarray(_params(tree).amplitude)
        got = np.asarray(tree.wind.params["amplitude"])
        if name == "paper":
            np.testing.assert_allclose(got[:3], full[:3], rtol=1e-12)
            assert 0.6 * full[3] <= got[3] < full[3], name
            continue
        np.testing.assert_allclose(got, full, rtol=1e-12, err_msg=name)
    entry, tree, _, ctx = eztree_built["ash_medium_s1"]
    scale = np.asarray(ctx.counts["amplitude_scale"])
    assert (scale <= 1).all() and scale.min() < 0.5
    full = np.asarray(_params(tree).amplitude)[:len(scale)]
    np.testing.assert_allclose(tree.wind.params["amplitude"][:len(scale)], scale * full,
                               rtol=1e-12)
    mine = (0.5, 0.4, 0.3, 0.2)
    rebuilt = wind(tree, WindOptions(noise_size=32, params=WindParams(amplitude=mine)),
                   Context(verbosity=0))
    assert tree.wind.params["amplitude"] != list(mine)
    assert rebuilt.wind.params["amplitude"] == list(mine)


def test_bisection_on_the_lines_over_the_target_is_the_full_one(presets, eztree_built,
                                                               monkeypatch):
    """The stiffness limit bisects on the lines over the target at the full amplitude only
    (checked on all at the end): the same factors as the bisection over every line, on the
    paper preset (level 3 limited) and ez-tree ash_medium_s1 (levels 2 and 3 limited)."""
    import vegbake.wind.stage as stage
    from vegbake.wind import stiffness as S

    def full_bisection(lines, w, rows, level, curve, packed, params, **kw):
        scale = np.ones(4)
        for lv, _, worst in S._level_checks(lines, w, rows, level, curve, packed, params,
                                            S.DESIGN_STRENGTH):
            if worst(1.0, None).max() > S.STRETCH_TARGET:
                scale[lv] = S._bisect(lambda c: worst(c, None).max() <= S.STRETCH_TARGET)
        return scale

    seen = []

    def both(*a, **kw):
        got = S.limit_amplitudes(*a, **kw)
        seen.append((got[1], full_bisection(*a, **kw)))
        return got

    monkeypatch.setattr(stage, "limit_amplitudes", both)
    wind(presets["paper"], WindOptions(noise_size=64), Context(verbosity=0))
    wind(eztree_built["ash_medium_s1"][1], WindOptions(noise_size=32), Context(verbosity=0))
    assert len(seen) == 2
    for got, want in seen:
        np.testing.assert_array_equal(got, want)
    assert seen[0][0][3] < 1 and (seen[1][0][2:] < 1).all()
