"""The HL2 basis, the slab optics and bake options, and the direction grid of the fit
(Kusternig §3.5, Habel et al. 2007; the frames are explained in :mod:`vegbake.bake.hl2`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import OptionsError

_S3, _S6, _S2 = np.sqrt(3.0), np.sqrt(6.0), np.sqrt(2.0)

#: The HL2 basis, rows b0, b1, b2 in tangent space (z = surface normal);
#: ValveSoftware/source-sdk-2013 ``src/public/mathlib/bumpvects.h``.
HL2_BASIS = np.array([
    [np.sqrt(2.0 / 3.0), 0.0, 1.0 / _S3],
    [-1.0 / _S6, 1.0 / _S2, 1.0 / _S3],
    [-1.0 / _S6, -1.0 / _S2, 1.0 / _S3],
])
#: The basis mirrored into the back hemisphere (z -> -z): use it with a light
#: direction in the *viewed* side's frame, where light from behind has l_z < 0.
HL2_BASIS_BACK = HL2_BASIS * np.array([1.0, 1.0, -1.0])

#: Ways of representing the thickness dependence of the kernel.
KERNEL_METHODS = ("svd", "levels")


@dataclass(frozen=True)
class SlabOptics:
    """The slab's optical coefficients at one wavelength.

    Attributes
    ----------
    sigma_a, sigma_s : float
        Absorption and reduced scattering coefficients, 1/mm.
    eta : float
        Relative refractive index.
    """

    sigma_a: float
    sigma_s: float
    eta: float


@dataclass(frozen=True)
class HL2Options:
    """Options of the HL2 bake (defaults: see docs/accuracy.md for why).

    Attributes
    ----------
    n_azimuth, n_elevation : int
        Fit-direction grid over the lit hemisphere: azimuths x equal-solid-angle bands.
    kernel_rank : int
        Number of kernel components (SVD rank or thickness levels).
    kernel_method : str
        ``"svd"`` or ``"levels"`` (:data:`KERNEL_METHODS`).
    shadows : bool
        Horizon self-shadowing from the lit side's height field.
    horizon_steps : int
        Samples per azimuth when marching the horizon (geometric spacing).
    horizon_distance : float
        How far the horizon is searched, mm.
    shadow_softness : float
        Slope (tan) below the sampled horizon over which the light fades out.
    kernel_tolerance : float
        Fraction of ``T_tot`` allowed outside the kernel window (it is renormalised).
    supersample : int
        Sub-samples per texel side when integrating the profile over a texel.
    workers : int
        Threads for scipy.fft (-1: all).
    """

    n_azimuth: int = 8
    n_elevation: int = 4
    kernel_rank: int = 4
    kernel_method: str = "svd"
    shadows: bool = True
    horizon_steps: int = 6
    horizon_distance: float = 1.0
    shadow_softness: float = 0.05
    kernel_tolerance: float = 1e-4
    supersample: int = 5
    workers: int = -1

    def __post_init__(self):
        if self.kernel_method not in KERNEL_METHODS:
            raise OptionsError(f"kernel method {self.kernel_method!r} is invalid, it must be one of "
                               f"{', '.join(KERNEL_METHODS)}", stage="hl2")
        for name in ("n_azimuth", "n_elevation", "kernel_rank", "horizon_steps", "supersample"):
            if int(getattr(self, name)) < 1:
                raise OptionsError(f"{name} must be >= 1, got {getattr(self, name)}", stage="hl2")
        if self.n_azimuth < 3:
            raise OptionsError(f"n_azimuth must be >= 3 to fit 3 coefficients, got {self.n_azimuth}",
                               stage="hl2")
        if not (self.horizon_distance > 0 and self.shadow_softness > 0 and 0 < self.kernel_tolerance < 0.5):
            raise OptionsError("horizon_distance, shadow_softness must be > 0 and kernel_tolerance "
                               "in (0, 0.5)", stage="hl2")


# --------------------------------------------------------------------------- directions

def hemisphere_directions(n_azimuth: int, n_elevation: int):
    """A grid of directions over the upper hemisphere with equal solid angles.

    Bands equal in ``cos(theta)`` (centres ``mu_j = (j + 1/2)/n_elevation``) times
    ``n_azimuth`` azimuths ``phi_k = 2 pi k / n_azimuth`` (azimuth 0 along +x,
    counter-clockwise toward +y).

    Parameters
    ----------
    n_azimuth, n_elevation : int

    Returns
    -------
    dirs : (n, 3) float
        Unit vectors, ``n = n_azimuth n_elevation``, azimuth fastest.
    weights : (n,) float
        Solid angle of each, summing to ``2 pi``.
    azimuth_index : (n,) int
        Which azimuth each direction has.
    """
    mu = (np.arange(n_elevation) + 0.5) / n_elevation
    phi = 2.0 * np.pi * np.arange(n_azimuth) / n_azimuth
    m, p = np.meshgrid(mu, phi, indexing="ij")
    s = np.sqrt(1.0 - m * m)
    dirs = np.stack([s * np.cos(p), s * np.sin(p), m], axis=-1).reshape(-1, 3)
    weights = np.full(len(dirs), 2.0 * np.pi / len(dirs))
    azimuth_index = np.tile(np.arange(n_azimuth), n_elevation)
    return dirs, weights, azimuth_index


def hl2_projection_matrix(dirs, weights):
    """Weighted least-squares map from per-direction values to HL2 coefficients.

    ``c = P f`` minimises ``sum_j w_j (f_j - sum_i c_i (l_j . b_i))^2``.

    Parameters
    ----------
    dirs : (n, 3) float
        Lit-side directions.
    weights : (n,) float

    Returns
    -------
    (3, n) float
    """
    b = np.asarray(dirs, np.float64) @ HL2_BASIS.T
    w = np.asarray(weights, np.float64)
    gram = (b * w[:, None]).T @ b
    return np.linalg.solve(gram, (b * w[:, None]).T)
