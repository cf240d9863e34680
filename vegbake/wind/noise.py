"""Tiling 2D 1/f^beta noise by spectral synthesis (Peitgen & Saupe 1988).

Complex white noise is scaled by |f|^(-beta/2) with the DC term removed, and the
inverse FFT's real part is kept; the DFT makes the texture tile seamlessly.  The
paper uses beta = 2 for smooth swaying.
"""

from __future__ import annotations

import numpy as np

from ..errors import OptionsError

__all__ = ["spectral_noise", "encode_noise"]


def spectral_noise(size: int, *, beta: float = 2.0, channels: int = 3,
                   rng: np.random.Generator) -> np.ndarray:
    """Independent tiling 1/f^beta noise channels, each scaled to max |value| = 1.

    Parameters
    ----------
    size : int
        Texture side in texels (a power of two is not required, >= 8).
    beta : float
        Spectral exponent of the power spectrum (2: "brown" noise).
    channels : int
    rng : numpy.random.Generator

    Returns
    -------
    (size, size, channels) float64
    """
    if int(size) != size or size < 8 or size > 4096:
        raise OptionsError(f"noise size {size} is invalid, it must be an integer in 8..4096",
                           stage="wind", fix="pass --noise-size 128")
    size = int(size)
    f = np.fft.fftfreq(size)
    fx, fy = np.meshgrid(f, f)
    mag = np.hypot(fx, fy)
    mag[0, 0] = 1.0
    amp = mag ** (-beta / 2.0)
    amp[0, 0] = 0.0
    out = np.zeros((size, size, channels))
    for c in range(channels):
        white = rng.standard_normal((size, size)) + 1j * rng.standard_normal((size, size))
        field = np.fft.ifft2(white * amp).real
        field -= field.mean()
        out[..., c] = field / np.abs(field).max()
    return out


def encode_noise(values: np.ndarray) -> np.ndarray:
    """Values in [-1, 1] to 16-bit codes (``value = code / 65535 * 2 - 1``).

    Parameters
    ----------
    values : (s, s, c) float

    Returns
    -------
    (s, s, c) uint16
    """
    return np.round((np.clip(values, -1, 1) + 1.0) * 0.5 * 65535.0).astype(np.uint16)
