"""Leaf normal maps and height fields: derived from each other, encoded as textures
(tangent space, x right, y up the image, z out of the side)."""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft

from ..errors import BakeError

# --------------------------------------------------------------------------- normals

def normals_from_height(height, texel_mm: float):
    """Unit tangent-space normals of a height field (central differences).

    Parameters
    ----------
    height : (H, W) float
        Height along the side's outward normal, mm.
    texel_mm : float
        Texel size, mm.

    Returns
    -------
    (H, W, 3) float32
        x right, y toward the top of the image, z out of the surface.
    """
    h = np.asarray(height, dtype=np.float32)
    g_row, g_col = np.gradient(h, float(texel_mm))
    n = np.stack([-g_col, g_row, np.ones_like(h)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return n


def height_from_normals(normals, texel_mm: float):
    """Integrate a normal map into a height field (Frankot & Chellappa 1988, FFT).

    Parameters
    ----------
    normals : (H, W, 3) float
        Unit normals, the convention of :func:`normals_from_height`.
    texel_mm : float

    Returns
    -------
    (H, W) float32
        Height in mm, zero mean (periodic boundary assumed).
    """
    n = np.asarray(normals, dtype=np.float64)
    nz = np.maximum(n[..., 2], 0.05)
    gx = -n[..., 0] / nz              # dh/dx (x = column)
    g_row = n[..., 1] / nz            # dh/d(row) = -dh/dy
    h_, w_ = gx.shape
    wx = 2.0 * np.pi * sfft.fftfreq(w_)[None, :]
    wy = 2.0 * np.pi * sfft.fftfreq(h_)[:, None]
    denom = wx * wx + wy * wy
    denom[0, 0] = 1.0
    f = (-1j * wx * sfft.fft2(gx) - 1j * wy * sfft.fft2(g_row)) / denom
    f[0, 0] = 0.0
    return (np.real(sfft.ifft2(f)) * float(texel_mm)).astype(np.float32)


def encode_normals(normals):
    """Unit normals ``(..., 3)`` -> texture values in [0, 1]: ``(n + 1)/2``."""
    return np.clip((np.asarray(normals, np.float32) + 1.0) * 0.5, 0.0, 1.0)


def decode_normals(encoded):
    """Texture values ``(..., 3)`` in [0, 1] -> unit normals (renormalised)."""
    n = np.asarray(encoded, np.float32) * 2.0 - 1.0
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    if np.any(norm < 1e-6):
        raise BakeError("normal map has zero-length normals", stage="hl2",
                        fix="pass a tangent-space normal map (flat = RGB 128, 128, 255)")
    return n / norm
