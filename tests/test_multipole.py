"""Donner-Jensen multipole: check values, closed forms against numeric integrals."""

import numpy as np
import pytest
from scipy.integrate import quad

from vegbake.bake.multipole import (boundary_coefficient, diffuse_fresnel_reflectance,
                                    dipole_depths, extrapolation_distance, reflectance_profile,
                                    total_reflectance, total_transmittance,
                                    transmittance_enclosed, transmittance_profile)
from vegbake.errors import BakeError

# PHYSICS.md §2 check value: sigma_a = 0.5/mm, sigma_s' = 10/mm, d = 0.2 mm, eta = 1.4, n = 5.
CHECK = dict(sigma_a=0.5, sigma_s=10.0, thickness=0.2, eta=1.4)


def test_check_value():
    assert abs(diffuse_fresnel_reflectance(1.4) - 0.529569) < 1e-5
    assert abs(boundary_coefficient(1.4) - 3.251417) < 1e-5
    assert abs(total_transmittance(**CHECK, n=5) - 0.343668) < 1e-5
    assert abs(total_reflectance(**CHECK, n=5) - 0.359515) < 1e-5


def test_extrapolation_distance():
    assert extrapolation_distance(0.5, 10.0, 1.4) == pytest.approx(2 * 3.2514166 / 31.5, rel=1e-6)


def test_dipole_depths_layout():
    z_r, z_v = dipole_depths(0.5, 10.0, 0.2, 1.4, n=2)
    assert z_r.shape == z_v.shape == (5,)
    assert z_r[2] == pytest.approx(1 / 10.5)                # the real source at l = 1/sigma_t'
    assert z_v[2] == pytest.approx(-1 / 10.5 - 2 * extrapolation_distance(0.5, 10.0, 1.4))


@pytest.mark.parametrize("profile,total", [(transmittance_profile, total_transmittance),
                                           (reflectance_profile, total_reflectance)])
@pytest.mark.parametrize("params", [CHECK, dict(sigma_a=5.76, sigma_s=5.44, thickness=0.35, eta=1.486)])
def test_radial_integral_equals_total(profile, total, params):
    st = np.sqrt(3 * params["sigma_a"] * (params["sigma_a"] + params["sigma_s"]))
    f = lambda r: 2 * np.pi * r * profile(r, **params)
    num = sum(quad(f, a, b, limit=200, epsabs=1e-13, epsrel=1e-11)[0]
              for a, b in [(0, 0.05), (0.05, 0.5), (0.5, 60 / st)])
    assert num == pytest.approx(float(total(**params)), rel=1e-7, abs=1e-10)


def test_enclosed_tends_to_total():
    rho = np.array([0.0, 0.1, 1.0, 100.0])
    w = transmittance_enclosed(rho, **CHECK)
    assert w[0] == pytest.approx(0.0, abs=1e-15)
    assert np.all(np.diff(w) > 0)
    assert w[-1] == pytest.approx(total_transmittance(**CHECK), rel=1e-12)
    f = lambda r: 2 * np.pi * r * transmittance_profile(r, **CHECK)
    assert w[1] == pytest.approx(quad(f, 0, 0.1, epsabs=1e-13)[0], rel=1e-8)


def test_vectorised_over_r_and_thickness():
    r = np.linspace(0, 1, 7)
    d = np.array([0.1, 0.2, 0.4])[:, None]
    t = transmittance_profile(r, 0.5, 10.0, d, 1.4)
    assert t.shape == (3, 7)
    for i in range(3):
        np.testing.assert_allclose(t[i], [transmittance_profile(x, 0.5, 10.0, d[i, 0], 1.4) for x in r],
                                   rtol=1e-13)
    tt = total_transmittance(0.5, 10.0, d[:, 0], 1.4)
    assert tt.shape == (3,) and np.all(np.diff(tt) < 0)        # thicker transmits less


def test_converged_in_dipole_pairs():
    for d in (0.1, 0.3, 0.6):
        assert total_transmittance(5.76, 5.44, d, 1.486, n=2) == pytest.approx(
            total_transmittance(5.76, 5.44, d, 1.486, n=5), rel=1e-6)


def test_energy_bounds():
    d = np.geomspace(0.11, 2.0, 20)                   # > 1/sigma_t' = 0.1 mm
    r, t = total_reflectance(2.0, 8.0, d, 1.45), total_transmittance(2.0, 8.0, d, 1.45)
    assert np.all(r > 0) and np.all(t > 0) and np.all(r + t < 1)


@pytest.mark.parametrize("kw", [dict(eta=0.9), dict(eta=np.nan), dict(sigma_a=0.0), dict(sigma_s=-1.0),
                                dict(thickness=0.0), dict(thickness=np.inf),
                                dict(thickness=0.05)])      # thinner than 1/sigma_t' = 0.095 mm
def test_degenerate_input_raises(kw):
    params = dict(CHECK)
    params.update(kw)
    with pytest.raises(BakeError):
        total_transmittance(**params)
