"""Wind data: weights, rows, frames, packing, noise, leaf binding, and the numpy oracle."""

import dataclasses

import numpy as np
import pytest

from synthetic import simple_tree
from vegbake.errors import OptionsError
from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
from vegbake.pipeline import Context
from vegbake.wind import animate
from vegbake.wind.frames import branch_frames, matrix_to_quaternion
from vegbake.wind.noise import encode_noise, spectral_noise
from vegbake.wind.params import WindParams, params_to_toml, read_config
from vegbake.wind.stage import WindOptions, wind


def baked(continuation=False, seed=0):
    tree, truth = simple_tree(continuation)
    ctx = Context(seed=seed, verbosity=0)
    return wind(hierarchy(tree, HierarchyOptions(), ctx), WindOptions(noise_size=64), ctx)


Q = 0.5 / 65535 + 1e-7  # weights are stored as 16-bit codes: half a step


def test_weights_linear_normalised_and_propagated():
    t = baked()
    w, b = t.wind, t.branches
    vb = b.vertex_branch
    assert w.levels == 3
    assert w.weights.min() >= 0 and w.weights.max() <= 1
    # each level's longest branch reaches 1 at its tip; the stem is linear in height
    stem = vb == 0
    np.testing.assert_allclose(w.weights[stem, 0], b.vertex_s[stem] / b.length[0], atol=Q)
    assert w.weights[stem, 0].max() == 1.0
    assert w.weights[vb == 1, 1].max() == 1.0
    np.testing.assert_array_equal(np.round(w.weights * 65535) / 65535, w.weights.astype(np.float64))
    # a child's vertices all carry the parent's weight at the attachment point, matched to
    # the parent's rendered surface between two rings: within a ring spacing's chord for
    # the default bend, exact for bend 1
    a = w.weights[vb == 1, 0]
    assert np.ptp(a) == 0 and a[0] == pytest.approx(b.attach_s[1] / b.length[0], abs=0.02)
    lin = wind(t.replace(wind=None), WindOptions(noise_size=64, params=WindParams(
        bend=(1.0, 1.0, 1.0, 1.0))), Context(verbosity=0)).wind
    assert lin.weights[vb == 1, 0][0] == pytest.approx(b.attach_s[1] / b.length[0], abs=Q)
    # the twig (level 2) carries level-0 and level-1 weights of its attachment point
    tw = w.weights[vb == 3]
    assert np.ptp(tw[:, 0]) == 0 and np.ptp(tw[:, 1]) == 0
    assert tw[0, 1] == pytest.approx(b.attach_s[3] / b.length[1], abs=0.02)
    assert lin.weights[vb == 3][0, 1] == pytest.approx(b.attach_s[3] / b.length[1], abs=Q)
    # weights past the vertex's own level are 0, rows -1
    assert np.all(w.weights[stem, 1:] == 0) and np.all(w.rows[stem, 1:] == -1)


def test_continuation_chain_is_one_logical_branch():
    t = baked(continuation=True)
    w, b = t.wind, t.branches
    vb = b.vertex_branch
    # both stem segments share row 0 and weights run on from 0 to 1 over 4 m
    assert np.all(w.rows[(vb == 0) | (vb == 1), 0] == 0)
    assert w.weights[vb == 0, 0].max() == pytest.approx(0.5, abs=0.01)
    assert w.weights[vb == 1, 0].min() == pytest.approx(0.5, abs=0.01)
    assert w.weights[vb == 1, 0].max() == 1.0
    assert len(w.table) == 4  # the continuation adds no row


def test_frames_orthonormal_and_perpendicular():
    rng = np.random.default_rng(3)
    axis = rng.normal(size=(500, 3))
    axis[:3] = [[0, 1, 0], [0, -1, 0], [0.01, 0.9999, 0]]
    axis /= np.linalg.norm(axis, axis=1)[:, None]
    up, right = branch_frames(axis)
    for a, b in ((up, axis), (right, axis), (up, right)):
        np.testing.assert_allclose(np.einsum("ij,ij->i", a, b), 0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(up, axis=1), 1, atol=1e-12)
    np.testing.assert_allclose(np.cross(right, up), axis, atol=1e-12)
    q = matrix_to_quaternion(np.stack([right, up, axis], axis=2))
    np.testing.assert_allclose(animate.quat_rotate(q, np.array([0, 0, 1.0])), axis, atol=1e-9)


def test_packed_texel_decodes_to_frame_and_phase():
    t = baked()
    w = t.wind
    q, phase = animate.decode_packed(w.packed)
    np.testing.assert_allclose(phase, w.phase, atol=1e-6)
    np.testing.assert_allclose(animate.quat_rotate(q, np.array([0, 1.0, 0])), w.up, atol=1e-6)
    np.testing.assert_allclose(animate.quat_rotate(q, np.array([1.0, 0, 0])), w.right, atol=1e-6)
    assert w.table.shape == (4, 16) and w.table.dtype == np.float32  # 64 bytes per row


def test_noise_tiles_and_has_1_over_f2_spectrum():
    n = spectral_noise(128, beta=2.0, channels=1, rng=np.random.default_rng(0))[..., 0]
    assert np.abs(n).max() == pytest.approx(1.0)
    # periodic: the DFT makes it tile, the wrap-around difference is like any neighbour's
    assert np.abs(n[0] - n[-1]).mean() < 3 * np.abs(np.diff(n, axis=0)).mean()
    p = np.abs(np.fft.fft2(n)) ** 2
    f = np.hypot(*np.meshgrid(np.fft.fftfreq(128), np.fft.fftfreq(128)))
    sel = (f > 0.02) & (f < 0.3)
    slope = np.polyfit(np.log(f[sel]), np.log(p[sel]), 1)[0]
    assert slope == pytest.approx(-2.0, abs=0.25)
    codes = encode_noise(n[..., None])
    assert codes.dtype == np.uint16
    np.testing.assert_allclose(animate.decode_noise(codes)[..., 0], n, atol=1.0 / 65535)
    with pytest.raises(OptionsError):
        spectral_noise(4, rng=np.random.default_rng(0))


def test_sample_noise_wraps_and_interpolates():
    noise = np.random.default_rng(0).random((8, 8, 2))
    # texel centres return texel values
    u = (np.arange(8) + 0.5) / 8
    np.testing.assert_allclose(animate.sample_noise(noise, u, np.full(8, 0.5 / 8)), noise[0])
    # wrapping by whole tiles changes nothing
    np.testing.assert_allclose(animate.sample_noise(noise, u + 3, np.full(8, 0.5 / 8 - 2)), noise[0])
    mid = animate.sample_noise(noise, np.array([1.0 / 8]), np.array([0.5 / 8]))
    np.testing.assert_allclose(mid[0], 0.5 * (noise[0, 0] + noise[0, 1]))


def _params(t, **kw):
    """Artist parameters resolved for the baked tree ``t`` (its level lengths)."""
    return WindParams(**kw).resolved(t.height, level_length=t.wind.params["levelLength"])


def _oracle(t, params, time):
    w = t.wind
    noise = animate.decode_noise(w.noise)
    bark = animate.animate_bark(t.trunk.positions, w.weights, w.rows, w.packed, noise, params,
                                time, w.levels, w.curve)
    leaves, _ = animate.animate_leaves(t.leaves.positions, t.leaves.normals, w.leaf_weights,
                                       w.leaf_rows, w.leaf_pivot, w.packed, noise, params, time,
                                       w.levels, w.leaf_curve)
    return bark, leaves


def test_zero_wind_moves_nothing():
    t = baked()
    p = _params(t, strength=0.0)
    for time in (0.0, 1.7, 13.0):
        bark, leaves = _oracle(t, p, time)
        np.testing.assert_allclose(bark, t.trunk.positions, atol=1e-12)
        np.testing.assert_allclose(leaves, t.leaves.positions, atol=1e-12)


def test_tip_moves_more_than_base_and_no_tearing():
    t = baked()
    b, w = t.branches, t.wind
    p = _params(t, strength=1.5)
    vb = b.vertex_branch
    for time in np.linspace(0, 20, 9):
        bark, _ = _oracle(t, p, time)
        d = np.linalg.norm(bark - t.trunk.positions, axis=1)
        stem = vb == 0
        s = b.vertex_s[stem]
        assert d[stem][s < 0.05].max() < 1e-9
        assert d[stem][s > 3.9].min() > d[stem][s < 1.0].max()
        # each child's base follows the parent surface next to it
        for c in range(1, b.n_branches):
            base_v = (vb == c) & (b.vertex_s < 1e-3 + b.vertex_s[vb == c].min())
            par = b.parent[c]
            pv = np.nonzero(vb == par)[0]
            near = pv[np.argmin(np.abs(b.vertex_s[pv] - b.attach_s[c]))]
            gap = np.abs(d[base_v] - d[near]).max()
            assert gap < 1e-3 * t.height, (c, gap)


def test_leaves_move_with_their_branch():
    t = baked()
    w = t.wind
    p = _params(t, strength=1.0, leaf_turn=0.0, gust=0.0, flutter=0.0)
    bark, leaves = _oracle(t, p, 4.2)
    bound_disp = animate.branch_displacement(w.leaf_weights, w.leaf_rows, w.packed,
                                             animate.decode_noise(w.noise), p, 4.2, w.levels,
                                             w.leaf_curve)
    np.testing.assert_allclose(leaves - t.leaves.positions, bound_disp, atol=1e-12)
    assert np.linalg.norm(bound_disp, axis=1).min() > 0
    # with flutter and turning on, the petiole stays with the branch, the tip moves more
    p2 = _params(t, strength=1.0)
    _, leaves2 = _oracle(t, p2, 4.2)
    piv = w.leaf_pivot[:, :3]
    rel = np.linalg.norm(t.leaves.positions - piv, axis=1)
    extra = np.linalg.norm(leaves2 - t.leaves.positions - animate.branch_displacement(
        w.leaf_weights, w.leaf_rows, w.packed, animate.decode_noise(w.noise), p2, 4.2, w.levels,
        w.leaf_curve),
        axis=1)
    assert np.all(extra <= rel * 2.0 + 1e-9)
    assert extra[rel == rel.max()].min() > 0


def test_leaf_binding_to_its_twig():
    t = baked()
    assert t.wind.leaf_branch.tolist() == [3, 3]
    # pivots are the midpoints of the quads' bottom edges
    lp = t.leaves.positions
    np.testing.assert_allclose(t.wind.leaf_pivot[0, :3], 0.5 * (lp[0] + lp[1]), atol=1e-9)


def test_same_seed_same_data_other_seed_other_phases():
    a, b, c = baked(seed=5), baked(seed=5), baked(seed=6)
    assert np.array_equal(a.wind.table, b.wind.table)
    assert np.array_equal(a.wind.noise, b.wind.noise)
    assert not np.array_equal(a.wind.phase, c.wind.phase)


def test_params_toml_round_trip_and_errors(tmp_path):
    p = WindParams(strength=2.0, direction=30.0, amplitude=(0.1, 0.2, 0.3, 0.4))
    f = tmp_path / "wind.toml"
    f.write_text(params_to_toml(p))
    assert read_config(f) == p
    r = p.resolved(10.0)
    back = WindParams.from_extension(r.to_extension())
    assert back.direction == pytest.approx(30.0)
    assert dataclasses.replace(back, direction=30.0) == r
    f.write_text("[wind]\nstrenght = 2\n")
    with pytest.raises(OptionsError, match="unknown wind option"):
        read_config(f)
    f.write_text("[wind]\namplitude = [1, 2]\n")
    with pytest.raises(OptionsError, match="4 values"):
        read_config(f)
    f.write_text("[wind\n")
    with pytest.raises(OptionsError, match="not valid TOML"):
        read_config(f)
    with pytest.raises(OptionsError, match="not found"):
        read_config(tmp_path / "missing.toml")


def test_no_tearing_on_an_example_tree(tmp_path):
    """Every child's base ring moves with the rendered surface of its parent."""
    from vegbake import metrics
    from vegbake.examples import generate

    ex = generate("demo", seed=0)
    ctx = Context(verbosity=0)
    t = wind(hierarchy(ex.to_tree(), HierarchyOptions(), ctx), WindOptions(noise_size=64), ctx)
    gap, where, when = metrics.own_tear_gaps(t, strength=2.0, times=(0.0, 3.3, 17.9))
    assert (t.branches.parent >= 0).sum() > 10
    moved = metrics.skeleton_stretch(t, strength=2.0, times=(3.3,))  # the tree moves
    p = metrics.oracle_params(t, 2.0)
    d = animate.branch_displacement(t.wind.weights, t.wind.rows, t.wind.packed,
                                    animate.decode_noise(t.wind.noise), p, 3.3, t.wind.levels)
    assert np.linalg.norm(d, axis=1).max() > 1e-3 * t.height and moved[0].max() > 0
    # 4x below the 0.1 % target: the bend is a chord between rings only to first order, and a
    # child turning rigidly with its parent's cross-section turns its base ring's extent along
    # the parent, which the parent's two-ring blend does not (docs/wind.md, "Cross-sections";
    # 1e-4 before the rings turned)
    assert gap.max() < 2.5e-4, (gap.max(), where[np.argmax(gap)], when[np.argmax(gap)])


def test_cross3_is_np_cross_to_the_bit():
    """The oracle's cross product (animate.cross3) is np.cross, broadcasting and dtypes kept."""
    from vegbake.wind.animate import cross3

    rng = np.random.default_rng(3)
    for sa, sb in [((500, 3), (500, 3)), ((3,), (500, 3)), ((500, 3), (3,)), ((5, 1, 3), (1, 7, 3))]:
        for dt in (np.float64, np.float32):
            a = (rng.normal(size=sa) * 10.0 ** rng.uniform(-6, 6, sa)).astype(dt)
            b = rng.normal(size=sb) * 10.0 ** rng.uniform(-6, 6, sb)
            ref, ours = np.cross(a, b), cross3(a, b)
            assert ours.shape == ref.shape and ours.dtype == ref.dtype
            assert np.array_equal(ours, ref)
