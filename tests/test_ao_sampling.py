"""Tests of vegbake.bake.ao's sample sets: cosine-weighted directions, stratification, the
low-discrepancy nets against scipy, Owen scrambling, the Fibonacci lattice and blue noise."""

from __future__ import annotations

import numpy as np
import pytest

from vegbake.bake import ao


@pytest.mark.parametrize("method", ao.SAMPLING_METHODS)
def test_cosine_hemisphere_moments(method):
    rng = np.random.default_rng(1)
    n = np.array([[0.3, -0.8, 0.52]])
    n /= np.linalg.norm(n)
    count = 1024 if method == "blue-noise" else 4096  # the blue-noise set costs O(n^2) to build
    u = ao.unit_square_samples(1, count, method, rng)
    assert u.shape == (1, count, 2) and u.min() >= 0 and u.max() < 1
    d = ao.cosine_hemisphere(u, n)[0]
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    cos = d @ n[0]
    assert cos.min() >= 0
    # cosine-weighted: E[cos] = 2/3, E[cos^2] = 1/2
    assert abs(cos.mean() - 2 / 3) < 0.01 * np.sqrt(4096 / count)
    assert abs((cos ** 2).mean() - 0.5) < 0.01 * np.sqrt(4096 / count)


def test_stratified_one_sample_per_cell():
    u = ao.unit_square_samples(3, 64, "stratified", np.random.default_rng(2))
    cells = np.floor(u[..., 0] * 8) * 8 + np.floor(u[..., 1] * 8)
    for row in cells:
        assert sorted(row.tolist()) == list(range(64))


def test_orthonormal_basis_is_orthonormal():
    rng = np.random.default_rng(3)
    n = rng.normal(size=(1000, 3))
    n[:3] = [[0, 0, 1], [0, 0, -1], [0, 1, 0]]
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    t, b = ao.orthonormal_basis(n)
    for a, c in [(t, b), (t, n), (b, n)]:
        np.testing.assert_allclose((a * c).sum(1), 0, atol=1e-12)
    np.testing.assert_allclose(np.cross(t, b), n, atol=1e-12)


def test_low_discrepancy_matches_scipy():
    import warnings

    from scipy.stats import qmc

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for n in (64, 256):
            ours = ao.unit_square_samples(1, n, "sobol", np.random.default_rng(0))[0]
            # undo the Cranley-Patterson shift: the unshifted net contains (0, 0)
            base = ao._low_discrepancy("sobol", n)
            ref = qmc.Sobol(2, scramble=False).random(n)
            np.testing.assert_array_equal(base[np.lexsort(base.T[::-1])], ref[np.lexsort(ref.T[::-1])])
            d = (ours - base) - (ours - base)[0]
            np.testing.assert_allclose(d - np.round(d), 0.0, atol=1e-12)  # one shift modulo 1
        np.testing.assert_allclose(ao._low_discrepancy("halton", 100),
                                   qmc.Halton(2, scramble=False).random(100), atol=1e-12)


def test_owen_scrambled_sobol_keeps_the_net_property():
    """Every point's 64 samples put exactly one sample in each elementary interval of area 1/64."""
    u = ao.unit_square_samples(5, 64, "sobol-owen", np.random.default_rng(4))
    assert not np.allclose(u[0], u[1])  # independent scrambles
    for bx in (1, 2, 4, 8, 16, 32, 64):
        by = 64 // bx
        cells = np.floor(u[..., 0] * bx) * by + np.floor(u[..., 1] * by)
        for row in cells:
            assert sorted(row.tolist()) == list(range(64)), (bx, by)


def test_lattice_and_blue_noise_sets():
    lat = ao.fibonacci_lattice(89)
    assert sorted(np.floor(lat[:, 0] * 89).tolist()) == list(range(89))  # one per column
    u = ao.unit_square_samples(2, 89, "lattice", np.random.default_rng(0))
    d = np.mod(u[1] - u[0], 1.0)
    np.testing.assert_allclose(d - d[0], 0.0, atol=1e-6)  # each point: one shift of one lattice
    bn = ao.blue_noise(64)
    diff = np.abs(bn[:, None] - bn[None])
    diff = np.minimum(diff, 1 - diff)
    dist = np.sqrt((diff ** 2).sum(-1)) + np.eye(64)
    # blue noise keeps its points apart: 0.5 / sqrt(n) (random points: about 0.1 / sqrt(n))
    assert dist.min() > 0.5 / np.sqrt(64)
