"""PROSPECT-D derived optics: the slab fit, refractive index, colours."""

import numpy as np
import pytest

from vegbake.bake.multipole import total_reflectance, total_transmittance
from vegbake.bake.optics import (RGB_WAVELENGTHS, LeafBiochemistry, fit_slab_coefficients,
                                 leaf_optics, linear_to_srgb, prospect_refractive_index,
                                 prospect_spectra, spectrum_to_linear_srgb, srgb_to_linear)
from vegbake.errors import BakeError, OptionsError


def test_prospect_default_leaf():
    wl, r, t = prospect_spectra()
    i = int(np.searchsorted(wl, 510))
    assert wl[i] == 510
    assert 0.05 < r[i] < 0.09 and 0.03 < t[i] < 0.08       # PHYSICS.md §3: R ~ 0.07, T ~ 0.05


def test_fit_reproduces_prospect():
    o = leaf_optics()
    assert o.wavelengths == (510.0,)
    sa, ss, eta = o.sigma_a[0], o.sigma_s[0], o.eta[0]
    assert eta == pytest.approx(prospect_refractive_index(510.0))
    assert total_reflectance(sa, ss, 0.2, eta) == pytest.approx(o.prospect_r[0], rel=1e-8)
    assert total_transmittance(sa, ss, 0.2, eta) == pytest.approx(o.prospect_t[0], rel=1e-8)
    # the values the docs quote (PROSPECT-D via prosail, default biochemistry)
    assert sa == pytest.approx(5.7603, rel=1e-3) and ss == pytest.approx(5.4405, rel=1e-3)


def test_fit_known_slab():
    r = total_reflectance(0.5, 10.0, 0.2, 1.4)
    t = total_transmittance(0.5, 10.0, 0.2, 1.4)
    sa, ss = fit_slab_coefficients(r, t, 0.2, 1.4)
    assert sa == pytest.approx(0.5, rel=1e-6) and ss == pytest.approx(10.0, rel=1e-6)


def test_fit_impossible():
    with pytest.raises(BakeError):
        fit_slab_coefficients(0.6, 0.5, 0.2, 1.4)
    with pytest.raises(BakeError):
        fit_slab_coefficients(0.0, 0.5, 0.2, 1.4)


def test_rgb_mode():
    o = leaf_optics(wavelengths=RGB_WAVELENGTHS)
    assert len(o.sigma_a) == 3
    # chlorophyll absorbs blue most: sigma_a(465) > sigma_a(610) > sigma_a(550)
    assert o.sigma_a[2] > o.sigma_a[0] > o.sigma_a[1]


def test_colours():
    wl = np.arange(400.0, 781.0)
    # 400-780 nm only and the 4-digit sRGB white: within 0.5% of white
    np.testing.assert_allclose(spectrum_to_linear_srgb(wl, np.ones_like(wl)), 1.0, atol=5e-3)
    o = leaf_optics()
    t = np.asarray(o.transmittance_rgb)
    assert t[1] > t[0] > t[2]                                  # green leaf
    x = np.linspace(0, 1, 11)
    np.testing.assert_allclose(srgb_to_linear(linear_to_srgb(x)), x, atol=1e-12)
    assert linear_to_srgb(np.float32(0.5)).dtype == np.float32


def test_more_chlorophyll_transmits_less():
    lo = leaf_optics(LeafBiochemistry(cab=20.0))
    hi = leaf_optics(LeafBiochemistry(cab=60.0))
    assert hi.prospect_t[0] < lo.prospect_t[0]
    assert hi.sigma_a[0] > lo.sigma_a[0]


@pytest.mark.parametrize("kw", [dict(cab=-1.0), dict(n=0.5), dict(cw=np.nan)])
def test_bad_biochemistry(kw):
    with pytest.raises(OptionsError):
        LeafBiochemistry(**kw)


def test_bad_wavelength():
    with pytest.raises(OptionsError):
        leaf_optics(wavelengths=(300.0,))
    with pytest.raises(OptionsError):
        leaf_optics(wavelengths=(500.0, 600.0))
