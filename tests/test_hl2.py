"""HL2 translucency maps: basis, projection, fast path vs brute force, accuracy, flat leaf."""

import numpy as np
import pytest

from vegbake.bake.hl2 import (HL2_BASIS, HL2_BASIS_BACK, HL2Options, SlabOptics, bake_hl2,
                              convolve_transmittance, decode_normals, encode_normals, evaluate_hl2,
                              height_from_normals, hemisphere_directions, hl2_error,
                              hl2_projection_matrix, horizon_tangents, irradiance, kernel_basis,
                              kernel_radius, normals_from_height, project_irradiance,
                              transmittance_kernels, transmitted_bruteforce)
from vegbake.bake.leafset import procedural_hl2_inputs
from vegbake.bake.multipole import total_transmittance, transmittance_enclosed
from vegbake.errors import BakeError, OptionsError

# The slab PROSPECT-D gives at 510 nm for the default leaf (see test_optics).
SLAB = SlabOptics(5.760281, 5.440520, 1.4861)


def test_basis_orthonormal_and_mirrored():
    np.testing.assert_allclose(HL2_BASIS @ HL2_BASIS.T, np.eye(3), atol=1e-15)
    l = np.array([0.3, -0.5, 0.81])
    l /= np.linalg.norm(l)
    np.testing.assert_allclose((HL2_BASIS @ l) @ HL2_BASIS, l, atol=1e-15)
    assert np.sum((HL2_BASIS @ l) ** 2) == pytest.approx(1.0)
    np.testing.assert_allclose(HL2_BASIS_BACK[:, 2], -HL2_BASIS[:, 2])
    # a light from behind, in the viewed side's frame, sees the same weights
    l_view = l * np.array([1, 1, -1])
    np.testing.assert_allclose(HL2_BASIS_BACK @ l_view, HL2_BASIS @ l, atol=1e-15)


def test_hemisphere_grid():
    d, w, az = hemisphere_directions(12, 6)
    assert d.shape == (72, 3) and np.all(d[:, 2] > 0)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0)
    assert w.sum() == pytest.approx(2 * np.pi)
    # the quadrature integrates cos over the hemisphere (pi) to within the band error
    assert np.sum(w * d[:, 2]) == pytest.approx(np.pi, rel=1e-12)
    np.testing.assert_array_equal(az[:12], np.arange(12))


def test_projection_matches_least_squares(rng):
    inp = procedural_hl2_inputs(96, 3, side="front")
    th = horizon_tangents(inp["height"], inp["texel_mm"], 12)
    e, slow = project_irradiance(inp["normals"], tan_horizon=th, mask=inp["mask"], n_azimuth=12,
                                 n_elevation=6)
    assert 0 < slow < 1
    dirs, w, az = hemisphere_directions(12, 6)
    E = irradiance(inp["normals"], dirs, tan_horizon=th, azimuth_index=az, mask=inp["mask"])
    ref = np.einsum("in,nhw->ihw", hl2_projection_matrix(dirs, w), E.astype(np.float64))
    assert np.abs(e - ref).max() < 1e-6 * np.abs(ref).max()


def test_linear_irradiance_is_exact():
    # an unclamped, unshadowed cosine is reproduced exactly: e_i = n . b_i
    n = np.zeros((4, 4, 3), np.float32)
    n[..., 2] = 1.0
    e, slow = project_irradiance(n)
    assert slow == 0.0
    np.testing.assert_allclose(e[:, 0, 0], HL2_BASIS[:, 2], atol=1e-7)


def test_normals_height_round_trip():
    y, x = np.mgrid[0:64, 0:64] * (2 * np.pi / 64)
    h = (0.05 * np.sin(x) * np.cos(2 * y)).astype(np.float32)
    n = normals_from_height(h, 0.1)
    # y is toward the top: a height rising toward the top of the image tilts n to -y
    ramp = np.repeat(np.arange(8, dtype=np.float32)[::-1, None], 8, axis=1) * 0.01
    assert normals_from_height(ramp, 0.1)[4, 4, 1] < 0
    back = height_from_normals(n, 0.1)
    assert np.abs(back - (h - h.mean())).max() < 0.02 * np.abs(h).max()
    np.testing.assert_allclose(decode_normals(encode_normals(n)), n, atol=1e-6)
    with pytest.raises(BakeError):
        decode_normals(np.full((2, 2, 3), 0.5))


def test_horizon_shadows_a_wall():
    h = np.zeros((32, 32), np.float32)
    h[:, 20:] = 1.0                                          # a 1 mm wall to the right (+x)
    th = horizon_tangents(h, 0.1, 4, steps=8, distance=2.0)
    # the wall is 5 texels away and 1 mm high: slope 2; the sparse march samples
    # a little behind its foot and under-estimates it
    assert 1.0 / 0.7 <= th[0, 10, 15] <= 2.0 + 1e-6
    assert th[2, 10, 15] == 0.0                               # looking left: open
    assert th.min() >= 0.0


def test_kernels_normalised_and_radius():
    r = kernel_radius(0.4, 0.1, SLAB)
    inside = transmittance_enclosed(r * 0.1, SLAB.sigma_a, SLAB.sigma_s, 0.4, SLAB.eta)
    assert inside >= (1 - 1e-4) * total_transmittance(SLAB.sigma_a, SLAB.sigma_s, 0.4, SLAB.eta)
    k = transmittance_kernels([0.15, 0.4], 0.1, SLAB, r)
    np.testing.assert_allclose(k.sum(axis=(1, 2)),
                               total_transmittance(SLAB.sigma_a, SLAB.sigma_s, [0.15, 0.4], SLAB.eta),
                               rtol=1e-12)
    raw = transmittance_kernels([0.4], 0.1, SLAB, r, normalize=False)
    assert raw.sum() == pytest.approx(k[1].sum(), rel=2e-3)  # texel integration is already close
    np.testing.assert_allclose(k, k[:, ::-1, :])             # symmetric
    np.testing.assert_allclose(k, np.swapaxes(k, 1, 2))


def test_flat_leaf_is_analytic():
    # flat, uniform thickness: t(l) = T_tot cos(theta) exactly (away from the map edge)
    size, d = 64, 0.25
    n = np.zeros((size, size, 3), np.float32)
    n[..., 2] = 1.0
    c = bake_hl2(n, np.zeros((size, size)), np.full((size, size), d), np.ones((size, size)), 0.1, SLAB)
    t_tot = total_transmittance(SLAB.sigma_a, SLAB.sigma_s, d, SLAB.eta)
    r = kernel_radius(d, 0.1, SLAB) + 1
    inner = c[r:-r, r:-r]
    np.testing.assert_allclose(inner, t_tot / np.sqrt(3), rtol=2e-6)
    dirs, _, _ = hemisphere_directions(7, 5)
    t = evaluate_hl2(inner, dirs)
    np.testing.assert_allclose(t, t_tot * dirs[:, 2, None, None] * np.ones_like(t), rtol=3e-6)


@pytest.fixture(scope="module")
def crop64():
    """A 64x64 crop of the 1024 procedural leaf across the midrib and a secondary vein.

    ``leaf_thickness`` keeps the whole leaf's thicknesses: the bake builds its kernel
    basis over the leaf's range and histogram, not the crop's.
    """
    inp = procedural_hl2_inputs(1024, 0, side="front")
    box = (slice(560, 624), slice(480, 544))
    out = {k: (v[box] if isinstance(v, np.ndarray) else v) for k, v in inp.items()}
    out["leaf_thickness"] = inp["thickness"][inp["mask"] > 0]
    assert out["mask"].min() > 0.99 and np.ptp(out["thickness"]) > 0.15
    return out


@pytest.fixture(scope="module")
def crop64_brute(crop64):
    """Projected irradiance of the crop and its brute-force per-texel convolution."""
    inp = crop64
    o = HL2Options()
    th = horizon_tangents(inp["height"], inp["texel_mm"], o.n_azimuth)
    e, _ = project_irradiance(inp["normals"], tan_horizon=th, mask=inp["mask"], n_azimuth=o.n_azimuth,
                             n_elevation=o.n_elevation)
    radius = kernel_radius(float(inp["leaf_thickness"].max()), inp["texel_mm"], inp["slab"])
    return e, radius, transmitted_bruteforce(e, inp["thickness"], inp["texel_mm"], inp["slab"], radius)


@pytest.mark.parametrize("method,rank,tol", [("svd", 4, 0.01), ("levels", 24, 0.01)])
def test_fast_path_matches_bruteforce(crop64, crop64_brute, method, rank, tol):
    """FFT + low-rank thickness kernels vs a per-texel spatial sum with each texel's own kernel."""
    inp = crop64
    e, radius, brute = crop64_brute
    lt = inp["leaf_thickness"]
    basis = kernel_basis(lt.min(), lt.max(), inp["texel_mm"], inp["slab"], rank=rank, method=method,
                         radius=radius, thickness_values=lt)
    fast = convolve_transmittance(e, inp["thickness"], basis, inp["slab"])
    rel_max = np.abs(fast - brute).max() / np.abs(brute).max()
    rel_rms = np.sqrt(np.mean((fast - brute) ** 2) / np.mean(brute ** 2))
    assert rel_max < tol and rel_rms < tol / 3, (rel_max, rel_rms)


def test_hl2_accuracy_on_procedural_leaf():
    """Relative RMS error over leaf texels and back-hemisphere directions, default options."""
    inp = procedural_hl2_inputs(512, 0, side="front")
    err = hl2_error(**inp, n_azimuth=16, n_elevation=8)
    assert err["rms"] < 0.03, err


def test_bake_is_deterministic():
    inp = procedural_hl2_inputs(64, 5, side="back")
    a = bake_hl2(inp["normals"], inp["height"], inp["thickness"], inp["mask"], inp["texel_mm"], inp["slab"])
    b = bake_hl2(inp["normals"], inp["height"], inp["thickness"], inp["mask"], inp["texel_mm"], inp["slab"])
    assert a.tobytes() == b.tobytes()
    assert np.all(a[inp["mask"] <= 0].sum(axis=-1) < a.max())   # small bleed only


def test_bad_inputs():
    n = np.zeros((8, 8, 3), np.float32)
    n[..., 2] = 1
    with pytest.raises(BakeError):
        bake_hl2(n, None, np.ones((8, 8)), np.zeros((8, 8)), 0.1, SLAB)         # empty mask
    with pytest.raises(BakeError):
        bake_hl2(n, None, np.zeros((8, 8)), np.ones((8, 8)), 0.1, SLAB)         # zero thickness
    with pytest.raises(BakeError):
        bake_hl2(n, None, np.ones((4, 4)), np.ones((8, 8)), 0.1, SLAB)          # sizes differ
    with pytest.raises(OptionsError):
        HL2Options(kernel_method="nope")
    with pytest.raises(OptionsError):
        HL2Options(n_azimuth=2)
