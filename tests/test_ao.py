"""Tests of vegbake.bake.ao: analytic cones, planes, tint, determinism, accuracy."""

from __future__ import annotations

import numpy as np
import pytest

from vegbake.bake import ao
from vegbake.errors import OptionsError
from vegbake.pipeline import Context
from vegbake.tree import Mesh

UP = np.array([0.0, 1.0, 0.0])
GREY = (1.0, 1.0, 1.0)


# --------------------------------------------------------------------------- #
# Fixtures built in code
# --------------------------------------------------------------------------- #

def mesh(positions, faces, normals=None, name="") -> Mesh:
    positions = np.asarray(positions, dtype=np.float64)
    if normals is None:
        normals = np.tile(UP, (len(positions), 1))
    normals = np.broadcast_to(np.asarray(normals, dtype=np.float64), positions.shape).copy()
    return Mesh(positions, normals, np.zeros((len(positions), 2)), np.asarray(faces, dtype=np.int64), name)


def disc(height: float, radius: float, segments: int = 256) -> Mesh:
    """Horizontal disc (triangle fan) centred on the +Y axis, equal in area to the circle."""
    # polygon radius chosen so the polygon's area equals the circle's: the cone it subtends
    # then has the same solid-angle weight to first order
    ang = np.arange(segments) * 2 * np.pi / segments
    r = radius * np.sqrt(2 * np.pi / segments / np.sin(2 * np.pi / segments))
    rim = np.stack([r * np.cos(ang), np.full(segments, height), r * np.sin(ang)], axis=1)
    pos = np.vstack([[0.0, height, 0.0], rim])
    i = np.arange(segments)
    faces = np.stack([np.zeros(segments, int), 1 + i, 1 + (i + 1) % segments], axis=1)
    return mesh(pos, faces)


def receiver(size: float = 1e-3) -> Mesh:
    """A tiny upward-facing triangle at the origin (its vertices are the baked points)."""
    return mesh([[0, 0, 0], [size, 0, 0], [0, 0, size]], [[0, 2, 1]])


def merge(*meshes: Mesh) -> Mesh:
    pos, nrm, faces, off = [], [], [], 0
    for m in meshes:
        pos.append(m.positions)
        nrm.append(m.normals)
        faces.append(m.faces + off)
        off += m.n_vertices
    return mesh(np.vstack(pos), np.vstack(faces), np.vstack(nrm))


def open_plane(y: float = 0.0, half: float = 1000.0) -> Mesh:
    """A square plane with a centre vertex (index 0), facing +Y."""
    pos = [[0, y, 0], [-half, y, -half], [half, y, -half], [half, y, half], [-half, y, half]]
    return mesh(pos, [[0, 2, 1], [0, 3, 2], [0, 4, 3], [0, 1, 4]])


def point_accessibility(trunk, leaves, *, rays=4096, sampling="lattice", tau=0.0, color=GREY, seed=0,
                        n_points=4, max_distance=10.0, mode="product"):
    """Accessibility of n_points upward-facing points at (about) the origin."""
    scene = ao.build_scene(trunk, leaves)
    rng = np.random.default_rng(seed)
    origins = np.zeros((n_points, 3))
    origins[:, 0] = np.linspace(0, 1e-4, n_points)
    origins[:, 1] = 1e-6
    axes = np.tile(UP, (n_points, 1))
    values, stderr, cast, n = ao.accessibility(scene, origins, axes, rays=rays, sampling=sampling, rng=rng,
                                               max_distance=max_distance, bias=1e-6,
                                               transmit=ao.leaf_hit_transmittance(tau, color), mode=mode)
    assert np.all(n == rays)
    return values, stderr


def mc_sigma(p: float, n: int) -> float:
    """Standard error of the mean of n Bernoulli(p) samples: sqrt(p(1-p)/n)."""
    return float(np.sqrt(p * (1 - p) / n))


# --------------------------------------------------------------------------- #
# Analytic cases
# --------------------------------------------------------------------------- #

@pytest.mark.parametrize("t0_deg", [15.0, 30.0, 45.0, 60.0, 75.0])
@pytest.mark.parametrize("tau", [0.0, 0.3, 0.7])
def test_cone_accessibility(t0_deg, tau):
    """A point under a disc subtending half-angle t0 sees 1 - (1 - tau) sin^2 t0."""
    t0 = np.radians(t0_deg)
    cap = disc(1.0, np.tan(t0))
    if tau == 0.0:
        trunk, leaves = merge(receiver(), cap), None
    else:
        trunk, leaves = receiver(), cap
    rays = 4096
    values, _ = point_accessibility(trunk, leaves, rays=rays, tau=tau)
    expected = ao.cone_accessibility(t0, tau)
    s = np.sin(t0) ** 2
    # Monte Carlo bound for independent samples; Sobol points do far better, so 4 sigma is loose
    tol = 4 * (1 - tau) * mc_sigma(s, rays) + 1e-3
    err = np.abs(values - expected)
    assert err.max() <= tol, (t0_deg, tau, err.max(), tol)
    np.testing.assert_allclose(values[:, 0], values[:, 1])  # grey occluder: no tint


@pytest.mark.parametrize("sampling", ["random", "stratified", "halton"])
def test_cone_all_samplers(sampling):
    t0 = np.radians(40.0)
    rays = 1024
    values, stderr = point_accessibility(receiver(), disc(1.0, np.tan(t0)), rays=rays, tau=0.5,
                                         sampling=sampling, n_points=16)
    expected = ao.cone_accessibility(t0, 0.5)
    sigma = 0.5 * mc_sigma(np.sin(t0) ** 2, rays)
    assert np.abs(values - expected).max() <= 4.5 * sigma
    # the reported standard error is of the size of the Monte Carlo error
    assert 0.5 * sigma < stderr.mean() < 1.5 * sigma


def test_bake_cone_through_bake_ao():
    """The same analytic case through the stage: trunk receiver, translucent leaf disc."""
    t0 = np.radians(50.0)
    result = ao.bake_ao(receiver(), disc(1.0, np.tan(t0)), ao.AOOptions(rays=4096, max_distance=10.0),
                        Context(progress=False), leaf_transmittance=0.3, leaf_color=GREY)
    expected = ao.cone_accessibility(t0, 0.3)
    assert result.trunk.shape == (3, 3) and result.trunk.dtype == np.float32
    assert np.abs(result.trunk - expected).max() < 4 * 0.7 * mc_sigma(np.sin(t0) ** 2, 4096)
    # the disc's own vertices: front (up) sees the open sky; back (down) sees the open sky but
    # for the 1 mm receiver below, which a ray can really hit (seen: one ray of 4096 from a rim
    # vertex aimed at the origin)
    np.testing.assert_array_equal(result.leaves_front, 1.0)
    assert result.leaves_back.min() >= 1.0 - 1.5 / 4096
    assert result.rays_cast >= 3 * 4096 and result.seconds > 0


def test_open_plane_sees_one():
    result = ao.bake_ao(open_plane(), None, ao.AOOptions(rays=256), Context(progress=False))
    np.testing.assert_array_equal(result.trunk, 1.0)
    assert result.leaves_front.shape == (0, 3) and result.leaves_back.shape == (0, 3)


def test_under_opaque_plane_sees_nothing():
    ground = open_plane(0.0)
    roof = mesh(open_plane(1.0).positions, open_plane(1.0).faces, -UP)
    result = ao.bake_ao(merge(ground, roof), None, ao.AOOptions(rays=256), Context(progress=False))
    # the centre of the ground sees the sky only beyond the roof's edge: cos^2(atan 1000) = 1e-6
    assert result.trunk[0].max() < 1e-3


def test_own_leaf_does_not_block_either_side():
    quad = mesh([[-0.05, 0, -0.1], [0.05, 0, -0.1], [0.05, 0, 0.1], [-0.05, 0, 0.1]],
                [[0, 1, 2], [0, 2, 3]], UP)
    result = ao.bake_ao(receiver(1e-3), quad, ao.AOOptions(rays=256, max_distance=5.0),
                        Context(progress=False))
    np.testing.assert_array_equal(result.leaves_front, 1.0)
    np.testing.assert_array_equal(result.leaves_back, 1.0)


def test_leaf_under_bark_front_occluded_back_open():
    t0 = np.radians(45.0)
    quad = mesh([[-0.01, 0, -0.01], [0.01, 0, -0.01], [0.01, 0, 0.01], [-0.01, 0, 0.01]],
                [[0, 1, 2], [0, 2, 3]], UP)
    result = ao.bake_ao(disc(1.0, np.tan(t0)), quad, ao.AOOptions(rays=1024, max_distance=10.0),
                        Context(progress=False))
    assert np.abs(result.leaves_front - ao.cone_accessibility(t0, 0.0)).max() < 0.03
    np.testing.assert_array_equal(result.leaves_back, 1.0)


# --------------------------------------------------------------------------- #
# Translucent tint and multiple layers
# --------------------------------------------------------------------------- #

def test_tint_greener_under_leaves_than_under_bark():
    t0 = np.radians(60.0)
    color = ao.DEFAULT_LEAF_COLOR
    leafy, _ = point_accessibility(receiver(), disc(1.0, np.tan(t0)), tau=0.3, color=color)
    barky, _ = point_accessibility(merge(receiver(), disc(1.0, np.tan(t0))), None)
    per_hit = ao.leaf_hit_transmittance(0.3, color)
    np.testing.assert_allclose(per_hit, [0.18, 0.3, 0.08])
    expected = ao.cone_accessibility(t0, per_hit)
    assert np.abs(leafy - expected).max() < 0.01
    g, r, b = leafy[:, 1], leafy[:, 0], leafy[:, 2]
    assert np.all(g > r) and np.all(r > b)
    np.testing.assert_allclose(barky[:, 0], barky[:, 1])
    np.testing.assert_allclose(barky[:, 1], barky[:, 2])
    green_excess = lambda v: v[:, 1] - 0.5 * (v[:, 0] + v[:, 2])  # noqa: E731
    assert np.all(green_excess(leafy) > green_excess(barky) + 0.05)


def test_two_layers_multiply():
    t0 = np.radians(50.0)
    two = merge(disc(1.0, np.tan(t0)), disc(2.0, 2 * np.tan(t0)))
    values, _ = point_accessibility(receiver(), two, tau=0.5)
    expected = ao.cone_accessibility(t0, 0.25)
    assert np.abs(values - expected).max() < 4 * 0.75 * mc_sigma(np.sin(t0) ** 2, 4096) + 1e-3


def test_max_layers_truncates():
    t0 = np.radians(50.0)
    stack = merge(*[disc(1.0 + k, (1.0 + k) * np.tan(t0)) for k in range(3)])
    scene = ao.build_scene(receiver(), stack)
    args = dict(rays=1024, sampling="sobol", max_distance=20.0, bias=1e-6,
                transmit=ao.leaf_hit_transmittance(0.9, GREY), min_throughput=0.0)
    o, a = np.array([[0, 1e-6, 0]]), UP[None]
    full = ao.accessibility(scene, o, a, rng=np.random.default_rng(0), max_layers=3, **args)[0]
    cut = ao.accessibility(scene, o, a, rng=np.random.default_rng(0), max_layers=2, **args)[0]
    assert abs(full[0, 0] - ao.cone_accessibility(t0, 0.9 ** 3)) < 0.02
    assert abs(cut[0, 0] - ao.cone_accessibility(t0, 0.0)) < 0.02  # 3 layers needed: counted blocked


# --------------------------------------------------------------------------- #
# Smoothing
# --------------------------------------------------------------------------- #

def test_smoothing_keeps_constants_and_welds_seams():
    # two triangles sharing an edge by position only (duplicated vertices: a seam)
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 1], [1, 0, 0], [0, 0, 1], [1, 0, 1]], float)
    faces = np.array([[0, 2, 1], [3, 4, 5]])
    const = np.full((6, 3), 0.4)
    np.testing.assert_allclose(ao.smooth_vertex_values(pos, faces, const, 3), 0.4)
    v = np.zeros((6, 1))
    v[5] = 1.0
    welded = ao.smooth_vertex_values(pos, faces, v, 1, weld_tolerance=1e-9)
    split = ao.smooth_vertex_values(pos + np.arange(6)[:, None] * 1e-3, faces, v, 2, weld_tolerance=1e-9)
    assert welded[0, 0] == 0  # vertex 0 is not a neighbour of 5 after one pass
    assert welded[3, 0] > 0 and welded[1, 0] > 0  # nor is 1, but its seam twin 3 is
    assert split[0, 0] == 0 and split[1, 0] == 0  # without the weld nothing crosses the seam
    smooth2 = ao.smooth_vertex_values(pos, faces, v, 2, weld_tolerance=1e-9)
    assert smooth2[0, 0] > 0


def test_smoothing_noise_guard_keeps_real_edges():
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 1]], float)
    faces = np.array([[0, 2, 1]])
    v = np.array([[0.0], [1.0], [1.0]])
    stderr = np.full(3, 0.01)
    kept = ao.smooth_vertex_values(pos, faces, v, 4, stderr=stderr, noise_sigmas=1.0)
    np.testing.assert_allclose(kept, v, atol=1e-12)  # a 1.0 step is 70 sigma: not noise
    noisy = ao.smooth_vertex_values(pos, faces, v, 1, stderr=np.full(3, 1.0), noise_sigmas=1.0)
    assert 0.3 < noisy[0, 0] < 0.7


# --------------------------------------------------------------------------- #
# The stage on a tree
# --------------------------------------------------------------------------- #

@pytest.fixture(scope="module")
def small_tree():
    from vegbake.examples import generate

    ex = generate("small", seed=0)
    return ex.trunk, ex.leaves


def test_deterministic(small_tree):
    trunk, leaves = small_tree
    opt = ao.AOOptions(rays=16)
    a = ao.bake_ao(trunk, leaves, opt, Context(seed=3, progress=False))
    b = ao.bake_ao(trunk, leaves, opt, Context(seed=3, progress=False))
    c = ao.bake_ao(trunk, leaves, opt, Context(seed=4, progress=False))
    for x, y, z in [(a.trunk, b.trunk, c.trunk), (a.leaves_front, b.leaves_front, c.leaves_front),
                    (a.leaves_back, b.leaves_back, c.leaves_back)]:
        np.testing.assert_array_equal(x, y)
        assert not np.array_equal(x, z)
    assert a.rays_cast == b.rays_cast
    assert a.trunk.shape == (trunk.n_vertices, 3) and a.leaves_front.shape == (leaves.n_vertices, 3)
    for arr in (a.trunk, a.leaves_front, a.leaves_back):
        assert arr.dtype == np.float32 and arr.min() >= 0 and arr.max() <= 1


def test_default_rms_against_4096_ray_reference(small_tree):
    """Default options: RMS error <= 2% against a 4096-ray reference on a vertex subset."""
    trunk, leaves = small_tree
    opt = ao.AOOptions()
    result = ao.bake_ao(trunk, leaves, opt, Context(progress=False))
    baked = np.concatenate([result.trunk, result.leaves_front, result.leaves_back])
    max_distance, bias = ao.ray_lengths(trunk, leaves, opt)
    origins, axes = ao.sample_points(trunk, leaves, bias)
    rng = np.random.default_rng(11)
    # 800 slots: the RMS over 160 moved by +-10 % with the subset alone
    sub = np.sort(rng.choice(len(origins), 800, replace=False))
    ref, _, _, _ = ao.accessibility(ao.build_scene(trunk, leaves), origins[sub], axes[sub], rays=4096,
                                 sampling="lattice", rng=rng, max_distance=max_distance, bias=bias,
                                 transmit=ao.leaf_hit_transmittance(ao.DEFAULT_LEAF_TRANSMITTANCE))
    rms = float(np.sqrt(np.mean((baked[sub] - ref) ** 2)))
    assert rms <= 0.02, rms
    # the crown darkens the tree (paper fig. 4) and leaves make the shade green
    assert 0.2 < ref.mean() < 0.95
    assert baked[:, 1].mean() > baked[:, 0].mean() > baked[:, 2].mean()


def _pilot_inputs(trunk, leaves):
    """The scene, points, axes and cast options the build's pilot sees (tau 0.3, roulette)."""
    scene = ao.build_scene(trunk, leaves)
    max_distance, bias = ao.ray_lengths(trunk, leaves, ao.AOOptions())
    origins, axes = ao.sample_points(trunk, leaves, bias)
    kw = dict(sampling="lattice", max_distance=max_distance, bias=bias,
              transmit=ao.leaf_hit_transmittance(0.3), mode="stochastic")
    return scene, origins, axes, kw


def test_pilot_picks_the_ray_count_for_the_target(small_tree):
    """rays=None: the pilot's count follows the target (error ~ rays^-0.6) and is deterministic."""
    trunk, leaves = small_tree
    scene, origins, axes, kw = _pilot_inputs(trunk, leaves)
    fine = ao.auto_rays(scene, origins, axes, 0.02, rng=np.random.default_rng(0), **kw)
    coarse = ao.auto_rays(scene, origins, axes, 0.04, rng=np.random.default_rng(0), **kw)
    again = ao.auto_rays(scene, origins, axes, 0.02, rng=np.random.default_rng(0), **kw)
    assert fine == again
    lo, hi = sorted(fine["pilot_rms"])
    assert lo == 32 and hi in (64, 128) and 0.4 <= fine["alpha"] <= 0.9
    assert fine["pilot_rms"][lo] > fine["pilot_rms"][hi]
    # rays ~ target^(-1/alpha): halving the target costs 2^(1/alpha) = 2.2-5.7x the rays
    assert 2.0 < fine["rays"] / coarse["rays"] < 6.0
    r = ao.bake_ao(trunk, leaves, ao.AOOptions(), Context(progress=False))
    used, hi = r.pilot["reused_points"], max(r.pilot["pilot_rms"])
    assert r.rays > 0 and r.primary_rays == r.rays * (r.points - used) + 2 * hi * used


def test_pilot_casts_from_pilot_points(small_tree, monkeypatch):
    """The pilot's second level casts PILOT_POINTS (8000) slots where the tree has 16x that, a
    sixteenth of a smaller tree (at least 500), and an explicit ``sample`` wins; the first level
    (which only fits alpha) at most PILOT_LO_POINTS (2000) of them; each level casts both
    randomisations of its subset in one call (bench/bench_ao_pilot.py: 8000 points narrow the
    rays the pilot picks, so that the target sits nearer the 2 % limit)."""
    from vegbake.bake.ao import cast, pilot

    assert (ao.PILOT_POINTS, ao.PILOT_LO_POINTS) == (8000, 2000)
    assert pilot.pilot_points(10 ** 6) == (2000, 8000)
    assert pilot.pilot_points(16 * 3000) == (2000, 3000)
    assert pilot.pilot_points(16 * 1000) == (1000, 1000)
    assert pilot.pilot_points(3000) == (500, 500) and pilot.pilot_points(300) == (300, 300)
    assert pilot.pilot_points(10 ** 6, sample=700) == (700, 700)
    trunk, leaves = small_tree
    scene, origins, axes, kw = _pilot_inputs(trunk, leaves)
    seen = []
    real = cast.accessibility

    def counting(scene, o, a, **k):
        seen.append(len(o))
        return real(scene, o, a, **k)

    monkeypatch.setattr(cast, "accessibility", counting)
    reps = 1 + 16 * 3000 // len(origins)
    big, big_axes = np.tile(origins, (reps, 1))[:16 * 3000], np.tile(axes, (reps, 1))[:16 * 3000]
    p = ao.auto_rays(scene, big, big_axes, 0.02, rng=np.random.default_rng(0), **kw)
    assert seen == [2 * 2000, 2 * 3000] and p["points"] == [2000, 3000]
    seen.clear()
    ao.auto_rays(scene, big, big_axes, 0.02, rng=np.random.default_rng(0), sample=700, **kw)
    assert seen == [2 * 700] * 2


def test_the_bake_keeps_the_pilots_estimates_instead_of_casting_them_again(small_tree, monkeypatch):
    """rays=None: where the pilot's second level is as good as the bake's count (two independent
    128-ray estimates, averaged), its points keep that average and the bake casts only the others;
    the reused values are the pilot's own bits; the bake stays within 2 % of the reference
    (test_default_rms_against_4096_ray_reference)."""
    from vegbake.bake.ao import cast, stage

    trunk, leaves = small_tree
    calls = []
    real = cast.accessibility

    def counting(scene, o, a, **k):
        out = real(scene, o, a, **k)
        calls.append((len(o), k["rays"], out[0]))
        return out

    monkeypatch.setattr(cast, "accessibility", counting)
    monkeypatch.setattr(stage, "accessibility", counting)
    r = ao.bake_ao(trunk, leaves, ao.AOOptions(), Context(progress=False))
    used = r.pilot["reused_points"]
    hi = max(r.pilot["pilot_rms"])
    n_hi = r.pilot["points"][1]
    assert [c[:2] for c in calls] == [(2 * r.pilot["points"][0], 32), (2 * n_hi, hi), (r.points - used, r.rays)]
    assert 0 < used <= n_hi and r.rays <= hi * 2 ** (1 / (2 * r.pilot["alpha"]))
    assert r.primary_rays == r.rays * (r.points - used) + 2 * hi * used
    v = calls[1][2]
    means = np.clip(0.5 * (v[:n_hi] + v[n_hi:]), 0, 1).astype(np.float32)
    baked = np.concatenate([r.trunk, r.leaves_front, r.leaves_back])
    inner = (baked > 1e-6).all(axis=1) & (baked < 1 - 1e-6).all(axis=1)  # not the trivially exact 0 and 1
    pilot_rows = {tuple(m) for m in means}
    from_pilot = np.array([tuple(x) in pilot_rows for x in baked[inner]])
    # every pilot point's slots (twins share a point) carry its average, no other slot does
    assert used * 0.8 <= from_pilot.sum() <= 1.2 * n_hi, (from_pilot.sum(), used)
    # with explicit rays nothing is reused
    calls.clear()
    ao.bake_ao(trunk, leaves, ao.AOOptions(rays=64), Context(progress=False))
    assert [c[:2] for c in calls] == [(r.points, 64)]


def test_reused_pilot_points_keep_their_first_hits_for_the_bounce(small_tree):
    """The bounce's record of a leaf point the pilot cast comes from the pilot's rays: every leaf
    point has a row with recorded rays, about as many as the bake's own points."""
    trunk, leaves = small_tree
    r = ao.bake_ao(trunk, leaves, ao.AOOptions(), Context(progress=False), bounce_rays=48)
    assert r.pilot["reused_points"] > 0 and r.bounce_hits is not None
    assert r.bounce_rows.shape == (leaves.n_vertices, 2) and r.bounce_rows.max() < len(r.bounce_hits)
    recorded = (r.bounce_hits != -2).sum(axis=1)
    assert recorded.min() > 0
    # no wider than the bake's own record (the pilot's 128-ray record keeps every j-th column)
    stride = int(r.rays * (1 - 0.3) // 48)
    assert r.bounce_hits.shape[1] == -(-r.rays // stride)
    # the record keeps at least about bounce_rays rays per row whichever cast it came from (the
    # stride is an integer: 128 pilot rays keep every ray, ~90 after the roulette)
    assert 0.6 * 48 < np.median(recorded) < 2 * 48 and np.percentile(recorded, 5) > 0.5 * 48


def test_leaves_none_and_empty_leaf_mesh(small_tree):
    trunk, _ = small_tree
    r = ao.bake_ao(trunk, None, ao.AOOptions(rays=4), Context(progress=False))
    assert r.trunk.shape == (trunk.n_vertices, 3) and r.leaves_front.shape == (0, 3)
    np.testing.assert_allclose(r.trunk[:, 0], r.trunk[:, 1])  # bark only: grey


# --------------------------------------------------------------------------- #
# Options and errors
# --------------------------------------------------------------------------- #

def test_invalid_sampling_message():
    with pytest.raises(OptionsError) as info:
        ao.AOOptions(sampling="x")
    assert ("sampling 'x' is invalid, it must be one of 'lattice', 'sobol-owen', 'blue-noise', 'sobol', 'halton', "
            "'stratified', 'random'") in str(info.value)
    assert str(info.value).startswith("ao:")


@pytest.mark.parametrize("field,value", [("rays", 0), ("rays", 2.5), ("smoothing", -1), ("max_layers", -1),
                                         ("max_distance", 0.0), ("max_distance", float("nan")),
                                         ("bias", -1.0), ("min_throughput", 1.0)])
def test_invalid_options(field, value):
    with pytest.raises(OptionsError):
        ao.AOOptions(**{field: value})


def test_invalid_leaf_parameters():
    with pytest.raises(OptionsError):
        ao.leaf_hit_transmittance(1.5)
    with pytest.raises(OptionsError):
        ao.leaf_hit_transmittance(0.3, (0, 0, 0))


def test_nonfinite_mesh_is_a_bake_error():
    from vegbake.errors import BakeError

    bad = receiver()
    bad.positions[0, 0] = np.nan
    with pytest.raises(BakeError):
        ao.bake_ao(bad, None, ao.AOOptions(rays=4), Context(progress=False))



def test_zero_normals_are_counted():
    m = receiver()
    m.normals[0] = 0.0
    ctx = Context(progress=False)
    r = ao.bake_ao(m, None, ao.AOOptions(rays=16), ctx)
    assert np.all(r.trunk == 1.0)
    assert any("zero or non-finite normal" in line for line in ctx.warning_lines())


def test_result_does_not_depend_on_thread_count():
    """Chunks carry their own seeds: 1, 2 or 3 threads give identical bytes (translucent, roulette)."""
    from vegbake.examples import generate

    ex = generate("small", seed=0)
    runs = [ao.bake_ao(ex.trunk, ex.leaves, ao.AOOptions(rays=16, threads=t), Context(verbosity=0))
            for t in (1, 2, 3)]
    for other in runs[1:]:
        for name in ("trunk", "leaves_front", "leaves_back"):
            assert getattr(runs[0], name).tobytes() == getattr(other, name).tobytes()
        assert runs[0].rays_cast == other.rays_cast
    adaptive = [ao.bake_ao(ex.trunk, ex.leaves, ao.AOOptions(rays=64, min_rays=16, target_error=0.05, threads=t),
                           Context(verbosity=0)) for t in (1, 2)]
    assert adaptive[0].trunk.tobytes() == adaptive[1].trunk.tobytes()
    assert adaptive[0].primary_rays == adaptive[1].primary_rays
    # the default: the pilot picks the rays and the bake keeps its points' estimates (and first hits)
    auto = [ao.bake_ao(ex.trunk, ex.leaves, ao.AOOptions(threads=t), Context(verbosity=0), bounce_rays=48)
            for t in (1, 3)]
    assert auto[0].pilot["reused_points"] > 0 and auto[0].rays == auto[1].rays
    for name in ("trunk", "leaves_front", "leaves_back", "bounce_hits", "bounce_rows"):
        assert getattr(auto[0], name).tobytes() == getattr(auto[1], name).tobytes(), name


# --------------------------------------------------------------------------- #
# Throughput pieces: roulette, shared points, adaptive rounds, sample sets
# --------------------------------------------------------------------------- #

@pytest.mark.parametrize("tau", [0.3, 0.7])
def test_roulette_matches_product_with_fewer_queries(tau):
    """Two translucent layers: both leaf models give 1 - (1 - tau^2) sin^2 t0; roulette casts fewer queries."""
    t0 = np.radians(50.0)
    two = merge(disc(1.0, np.tan(t0)), disc(2.0, 2 * np.tan(t0)))
    scene = ao.build_scene(receiver(), two)
    o, a = np.zeros((8, 3)), np.tile(UP, (8, 1))
    o[:, 1] = 1e-6
    expected = ao.cone_accessibility(t0, tau * tau)
    out = {}
    for mode in ao.TRANSMISSION_MODES:
        v, se, q, n = ao.accessibility(scene, o, a, rays=4096, sampling="lattice", rng=np.random.default_rng(0),
                                       max_distance=10.0, bias=1e-6, transmit=ao.leaf_hit_transmittance(tau, GREY),
                                       mode=mode, min_throughput=0.0)
        out[mode] = (v, q)
        sigma = np.sqrt(np.sin(t0) ** 2 * (1 - np.sin(t0) ** 2) / 4096)  # bound on the direction noise
        assert np.abs(v - expected).max() < 5 * sigma + 4 * np.sqrt(tau * tau / 4096), mode
    s2 = np.sin(t0) ** 2
    if scene.fast is not None:  # the compiled path: the layers are passed inside one occlusion query
        assert out["product"][1] == out["stochastic"][1] == 8 * 4096
        return
    # product: every ray into the cone queries 3 times; roulette: 1 + tau + tau^2 on average
    assert out["product"][1] == pytest.approx(8 * 4096 * (1 + 2 * s2), rel=0.02)
    assert out["stochastic"][1] == pytest.approx(8 * 4096 * (1 + s2 * (tau + tau * tau)), rel=0.05)


def test_seam_twins_and_coincident_cards_share_points():
    """Slots at one position with one axis are one point and get one value."""
    a = mesh([[0, 0, 0], [1, 0, 0], [0, 0, 1]], [[0, 2, 1]])
    b = mesh([[0, 0, 0], [1, 0, 0], [0, 0, 1]], [[0, 2, 1]])  # a UV-seam copy
    roof = mesh(open_plane(1.0).positions * [1e-3, 1, 1e-3], open_plane(1.0).faces, -UP)
    trunk = merge(a, b, roof)
    card = [[-0.05, 0.5, -0.1], [0.05, 0.5, -0.1], [0.05, 0.5, 0.1], [-0.05, 0.5, 0.1]]
    leaves = merge(mesh(card, [[0, 1, 2], [0, 2, 3]], UP), mesh(card, [[0, 2, 1], [0, 3, 2]], -UP))
    opt = ao.AOOptions(rays=64)
    _, bias = ao.ray_lengths(trunk, leaves, opt)
    pts = ao.bake_points(trunk, leaves, bias)
    # 3 seam twins on the trunk; the second card's front lies on the first's back and vice versa
    assert pts.shared_twins == 3 + 8 and len(pts.origins) == trunk.n_vertices + 2 * leaves.n_vertices - 11
    r = ao.bake_ao(trunk, leaves, opt, Context(progress=False))
    np.testing.assert_array_equal(r.trunk[:3], r.trunk[3:6])
    np.testing.assert_array_equal(r.leaves_front[:4], r.leaves_back[4:])
    np.testing.assert_array_equal(r.leaves_back[:4], r.leaves_front[4:])
    assert r.points == len(pts.origins) and r.primary_rays == 64 * r.points


def test_share_cards_gives_one_value_per_card_side():
    t0 = np.radians(45.0)
    quad = mesh([[-0.01, 0, -0.01], [0.01, 0, -0.01], [0.01, 0, 0.01], [-0.01, 0, 0.01]],
                [[0, 1, 2], [0, 2, 3]], UP)
    r = ao.bake_ao(disc(1.0, np.tan(t0)), quad, ao.AOOptions(rays=1024, max_distance=10.0, share_cards=True),
                   Context(progress=False))
    assert np.all(r.leaves_front == r.leaves_front[0]) and np.all(r.leaves_back == 1.0)
    assert abs(r.leaves_front[0, 0] - ao.cone_accessibility(t0, 0.0)) < 0.03


def test_adaptive_rounds_stop_settled_points():
    """Open points stop after the first round; points under a cone edge go on to the maximum."""
    assert ao.round_sizes(256, 32) == [32, 32, 64, 128]
    assert ao.round_sizes(100, 32) == [32, 32, 36]
    assert ao.round_sizes(64, None) == [64]
    t0 = np.radians(45.0)
    scene = ao.build_scene(merge(receiver(), disc(1.0, np.tan(t0))), None)
    o = np.array([[0.0, 1e-6, 0.0], [0.0, 2.0, 0.0]])  # under the disc / above it
    v, se, q, n = ao.accessibility(scene, o, np.tile(UP, (2, 1)), rays=256, min_rays=32, target_error=0.02,
                                   sampling="lattice", rng=np.random.default_rng(0), max_distance=10.0, bias=1e-6,
                                   transmit=ao.leaf_hit_transmittance(0.0))
    assert n.tolist() == [256, 32] and q == 256 + 32
    assert v[1, 0] == 1.0 and abs(v[0, 0] - 0.5) < 0.05


def test_reused_points_carry_the_bakes_kind_of_standard_error(small_tree, monkeypatch):
    """The smoothing's noise guard reads each point's standard error: a reused point's is that of
    the mean of its two pilot estimates from their own (sqrt(se1^2 + se2^2) / 2, never 0), the kind
    the bake's points carry, not a one-degree-of-freedom distance that can be 0."""
    from vegbake.bake.ao import cast, stage

    trunk, leaves = small_tree
    calls = []
    real = cast.accessibility

    def keep(scene, o, a, **k):
        out = real(scene, o, a, **k)
        calls.append(out)
        return out

    monkeypatch.setattr(cast, "accessibility", keep)
    monkeypatch.setattr(stage, "accessibility", keep)
    reuse = {}
    opt = ao.AOOptions()
    scene, origins, axes, kw = _pilot_inputs(trunk, leaves)
    ao.auto_rays(scene, origins, axes, opt.target_rms, rng=np.random.default_rng(0), reuse=reuse, **kw)
    se = calls[-1][1]
    m = len(reuse["index"])
    np.testing.assert_allclose(reuse["stderr"], 0.5 * np.sqrt(se[:m] ** 2 + se[m:] ** 2))
    assert reuse["stderr"].min() > 0
    # and the bake's smoothing runs over reused and cast points alike
    r = ao.bake_ao(trunk, leaves, ao.AOOptions(smoothing=1), Context(progress=False))
    assert r.pilot["reused_points"] > 0 and np.isfinite(r.trunk).all()

