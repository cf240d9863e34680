"""Leaf optical parameters from PROSPECT-D: slab coefficients, colours, specular constants.

The multipole slab (:mod:`vegbake.bake.multipole`) needs ``sigma_a``, ``sigma_s'`` and
``eta``.  Instead of magic numbers they are *fitted*: at one wavelength (510 nm by
default, Kusternig §3.5.1) the slab's ``R_tot`` and ``T_tot`` at a reference lamina
thickness are made equal to PROSPECT-D's leaf reflectance and transmittance for the
given biochemistry; ``eta`` is PROSPECT's own refractive index at that wavelength.
Colours come from PROSPECT's spectra through the CIE 1931 2 degree observer under
D65 into linear sRGB (colour-science).

All functions are pure; nothing is cached.

References
----------
- J.-B. Féret et al., "PROSPECT-D: towards modeling leaf optical properties through a
  complete lifecycle", Remote Sensing of Environment 193 (2017) 204-215
  (PyPI package ``prosail``).
- L. Bousquet et al., "Leaf BRDF measurements and model for specular and diffuse
  components differentiation", Remote Sensing of Environment 98 (2005) 201-211.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import BakeError, OptionsError
from .multipole import total_reflectance, total_transmittance

__all__ = [
    "LeafBiochemistry",
    "LeafOptics",
    "DEFAULT_WAVELENGTH",
    "RGB_WAVELENGTHS",
    "REFERENCE_THICKNESS",
    "BOUSQUET_ROUGHNESS",
    "BOUSQUET_INDEX",
    "prospect_spectra",
    "prospect_refractive_index",
    "fit_slab_coefficients",
    "spectrum_to_linear_srgb",
    "linear_to_srgb",
    "srgb_to_linear",
    "leaf_optics",
]

#: Dominant green wavelength used by Kusternig §3.5.1 (nm).
DEFAULT_WAVELENGTH = 510.0
#: Wavelengths (nm) for the optional RGB mode: three HL2 maps, red, green, blue.
RGB_WAVELENGTHS = (610.0, 550.0, 465.0)
#: Lamina thickness (mm) at which the slab is fitted to PROSPECT: a typical
#: dicot leaf blade is 0.1-0.3 mm thick.
REFERENCE_THICKNESS = 0.2
#: Beckmann roughness ``m`` and refractive index for the Cook-Torrance leaf
#: specular (PHYSICS.md §4: Bousquet et al. 2005 measured ``n`` about 1.3-1.5
#: and ``m`` about 0.2-0.55; these are mid-range values of those ranges).
BOUSQUET_ROUGHNESS = 0.35
BOUSQUET_INDEX = 1.45

_WAVELENGTH_RANGE = (400.0, 2500.0)


@dataclass(frozen=True)
class LeafBiochemistry:
    """PROSPECT-D leaf parameters (defaults: a healthy green dicot leaf).

    Attributes
    ----------
    n : float
        Structure parameter (number of layers), 1-3.
    cab : float
        Chlorophyll a+b, ug/cm^2.
    car : float
        Carotenoids, ug/cm^2.
    cbrown : float
        Brown pigments, arbitrary units (0-1).
    cw : float
        Equivalent water thickness, cm.
    cm : float
        Dry matter per area, g/cm^2.
    ant : float
        Anthocyanins, ug/cm^2.
    """

    n: float = 1.5
    cab: float = 40.0
    car: float = 8.0
    cbrown: float = 0.0
    cw: float = 0.01
    cm: float = 0.009
    ant: float = 0.0

    def __post_init__(self):
        for name, value in asdict(self).items():
            if not np.isfinite(value) or value < 0:
                raise OptionsError(f"leaf biochemistry {name} must be finite and >= 0, got {value}",
                                   stage="leaf", fix=f"pass a non-negative --{name}")
        if self.n < 1.0:
            raise OptionsError(f"PROSPECT structure parameter N must be >= 1, got {self.n}",
                               stage="leaf", fix="pass --n between 1 and 3")


@dataclass(frozen=True)
class LeafOptics:
    """Fitted slab optics and colours of a leaf.

    Attributes
    ----------
    wavelengths : tuple of float
        nm; one (single-wavelength mode) or three (R, G, B mode).
    sigma_a, sigma_s : tuple of float
        Absorption and reduced scattering coefficients per wavelength, 1/mm.
    eta : tuple of float
        PROSPECT refractive index per wavelength.
    reference_thickness : float
        Thickness (mm) at which the slab matches PROSPECT.
    prospect_r, prospect_t : tuple of float
        PROSPECT reflectance and transmittance at ``wavelengths``.
    transmittance_rgb, reflectance_rgb : tuple of float
        Linear-sRGB colour of PROSPECT's transmittance / reflectance spectra (D65).
    biochemistry : LeafBiochemistry
    """

    wavelengths: tuple
    sigma_a: tuple
    sigma_s: tuple
    eta: tuple
    reference_thickness: float
    prospect_r: tuple
    prospect_t: tuple
    transmittance_rgb: tuple
    reflectance_rgb: tuple
    biochemistry: LeafBiochemistry = field(default_factory=LeafBiochemistry)


def prospect_spectra(biochemistry: LeafBiochemistry = LeafBiochemistry()):
    """PROSPECT-D reflectance and transmittance, 400-2500 nm in 1 nm steps.

    Parameters
    ----------
    biochemistry : LeafBiochemistry

    Returns
    -------
    wavelengths : (2101,) float
        nm.
    reflectance, transmittance : (2101,) float
    """
    import prosail

    b = biochemistry
    wl, r, t = prosail.run_prospect(b.n, b.cab, b.car, b.cbrown, b.cw, b.cm, ant=b.ant,
                                    prospect_version="D")
    return np.asarray(wl, dtype=np.float64), np.asarray(r, np.float64), np.asarray(t, np.float64)


def _check_wavelength(wavelength):
    w = np.asarray(wavelength, dtype=np.float64)
    if np.any(~np.isfinite(w)) or np.any(w < _WAVELENGTH_RANGE[0]) or np.any(w > _WAVELENGTH_RANGE[1]):
        raise OptionsError(f"wavelength must be within 400-2500 nm (PROSPECT), got {wavelength}",
                           stage="leaf", fix="pass --wavelength 510 (or within 400-2500)")
    return w


def prospect_refractive_index(wavelength):
    """PROSPECT-D's leaf refractive index at ``wavelength`` (linear interpolation).

    Parameters
    ----------
    wavelength : (...) float
        nm.

    Returns
    -------
    (...) float
    """
    from prosail import spectral_lib

    w = _check_wavelength(wavelength)
    grid = np.arange(400.0, 2501.0)
    return np.interp(w, grid, np.asarray(spectral_lib.prospectd.nr, dtype=np.float64))


def fit_slab_coefficients(reflectance, transmittance, thickness, eta, *, n=5):
    """``sigma_a`` and ``sigma_s'`` (1/mm) with ``R_tot = reflectance`` and ``T_tot = transmittance``.

    Solves the two multipole equations for a slab of ``thickness`` mm in log space
    (Levenberg-Marquardt from scipy); fails loudly when no slab matches.

    Parameters
    ----------
    reflectance, transmittance : float
        Targets in (0, 1), ``reflectance + transmittance < 1``.
    thickness : float
        mm.
    eta : float
        Relative refractive index (>= 1).
    n : int, optional
        Dipole pairs.

    Returns
    -------
    sigma_a, sigma_s : float
    """
    from scipy.optimize import least_squares

    r, t = float(reflectance), float(transmittance)
    if not (0 < r < 1 and 0 < t < 1 and r + t < 1):
        raise BakeError(f"cannot fit a slab to R={r:.4g}, T={t:.4g}: need 0 < R, T and R + T < 1",
                        stage="leaf", fix="check the leaf biochemistry and wavelength")
    target = np.log([r, t])

    def residual(p):
        sa, ss = np.exp(p)
        return np.log([total_reflectance(sa, ss, thickness, eta, n=n),
                       total_transmittance(sa, ss, thickness, eta, n=n)]) - target

    best = None
    for start in ((np.log(5.0), np.log(10.0)), (np.log(1.0), np.log(30.0)), (np.log(20.0), np.log(2.0))):
        res = least_squares(residual, start, method="lm", xtol=1e-14, ftol=1e-14, gtol=1e-14)
        if best is None or res.cost < best.cost:
            best = res
        if best.cost < 1e-20:
            break
    if best is None or not np.all(np.isfinite(best.x)) or np.max(np.abs(best.fun)) > 1e-6:
        raise BakeError(f"no multipole slab of {thickness} mm reproduces R={r:.4g}, T={t:.4g}",
                        stage="leaf", fix="use another reference thickness or wavelength")
    sa, ss = np.exp(best.x)
    return float(sa), float(ss)


def spectrum_to_linear_srgb(wavelengths, values):
    """Linear-sRGB colour of a reflectance/transmittance spectrum under D65.

    CIE 1931 2 degree observer, 400-780 nm (PROSPECT starts at 400 nm); a perfect
    reflector maps to (1, 1, 1).

    Parameters
    ----------
    wavelengths : (n,) float
        nm, evenly spaced.
    values : (n,) float
        Factor in [0, 1].

    Returns
    -------
    (3,) float
    """
    from ..quiet import import_colour

    colour = import_colour()
    wl = np.asarray(wavelengths, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    keep = (wl >= 400.0) & (wl <= 780.0)
    shape = colour.SpectralShape(400.0, 780.0, 1.0)
    sd = colour.SpectralDistribution(dict(zip(wl[keep], v[keep]))).align(shape)
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().align(shape)
    illuminant = colour.SDS_ILLUMINANTS["D65"].copy().align(shape)
    xyz = colour.sd_to_XYZ(sd, cmfs, illuminant, method="Integration") / 100.0
    white = colour.RGB_COLOURSPACES["sRGB"].whitepoint
    rgb = colour.XYZ_to_RGB(xyz, "sRGB", illuminant=white, chromatic_adaptation_transform=None,
                            apply_cctf_encoding=False)
    return np.asarray(rgb, dtype=np.float64)


def linear_to_srgb(x):
    """sRGB transfer function (IEC 61966-2-1), ``(...)`` in [0, 1] -> ``(...)`` (float32 stays float32)."""
    x = np.asarray(x)
    x = np.clip(x if x.dtype == np.float32 else x.astype(np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, x * 12.92, np.power(x, 1 / 2.4) * 1.055 - 0.055).astype(x.dtype)


def srgb_to_linear(x):
    """Inverse of :func:`linear_to_srgb` (float32 stays float32)."""
    x = np.asarray(x)
    x = np.clip(x if x.dtype == np.float32 else x.astype(np.float64), 0.0, 1.0)
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4)).astype(x.dtype)


def leaf_optics(biochemistry: LeafBiochemistry = LeafBiochemistry(), *,
                wavelengths=(DEFAULT_WAVELENGTH,),
                reference_thickness: float = REFERENCE_THICKNESS, n: int = 5) -> LeafOptics:
    """Fit the slab to PROSPECT-D at each wavelength and compute the leaf's colours.

    Parameters
    ----------
    biochemistry : LeafBiochemistry
    wavelengths : sequence of float, optional
        nm; one value (default 510) or three for the RGB mode (:data:`RGB_WAVELENGTHS`).
    reference_thickness : float, optional
        mm.
    n : int, optional
        Dipole pairs.

    Returns
    -------
    LeafOptics
    """
    wl = tuple(float(w) for w in np.atleast_1d(_check_wavelength(wavelengths)))
    if len(wl) not in (1, 3):
        raise OptionsError(f"need one wavelength or three (R, G, B), got {len(wl)}",
                           stage="leaf", fix="pass one --wavelength or use --rgb")
    if not (np.isfinite(reference_thickness) and reference_thickness > 0):
        raise OptionsError(f"reference thickness must be > 0 mm, got {reference_thickness}",
                           stage="leaf")
    grid, r, t = prospect_spectra(biochemistry)
    rs = np.interp(wl, grid, r)
    ts = np.interp(wl, grid, t)
    eta = prospect_refractive_index(np.asarray(wl))
    fits = [fit_slab_coefficients(a, b, reference_thickness, e, n=n) for a, b, e in zip(rs, ts, eta)]
    return LeafOptics(
        wavelengths=wl,
        sigma_a=tuple(f[0] for f in fits),
        sigma_s=tuple(f[1] for f in fits),
        eta=tuple(float(e) for e in eta),
        reference_thickness=float(reference_thickness),
        prospect_r=tuple(float(v) for v in rs),
        prospect_t=tuple(float(v) for v in ts),
        transmittance_rgb=tuple(float(v) for v in spectrum_to_linear_srgb(grid, t)),
        reflectance_rgb=tuple(float(v) for v in spectrum_to_linear_srgb(grid, r)),
        biochemistry=biochemistry,
    )
