"""Procedural bark textures (albedo and normal map) for the bark material.

Bark is furrowed along the branch: the height field is 1/f noise stretched along v
(the texture's length direction), the normal map comes from its gradient.
"""

from __future__ import annotations

import numpy as np

from ..wind.noise import spectral_noise

__all__ = ["bark_textures"]


def bark_textures(size: int = 256, *, rng: np.random.Generator) -> dict:
    """Albedo (h, w, 3) and tangent-space normal map (h, w, 3) in [0, 1], tiling.

    Parameters
    ----------
    size : int
    rng : numpy.random.Generator

    Returns
    -------
    dict
        ``{"albedo": (size, size, 3) float, "normal": (size, size, 3) float}``.
    """
    n = spectral_noise(size, beta=1.6, channels=2, rng=rng)
    # furrows: stretch along v by averaging rows (cheap anisotropy)
    furrow = np.cumsum(n[..., 0], axis=0)
    furrow -= np.linspace(furrow[0], furrow[-1], size)  # keep it tiling in v
    furrow /= np.abs(furrow).max()
    height = 0.7 * furrow + 0.3 * n[..., 1]
    gx = (np.roll(height, -1, 1) - np.roll(height, 1, 1)) * 0.5
    gy = (np.roll(height, -1, 0) - np.roll(height, 1, 0)) * 0.5
    strength = 6.0
    nrm = np.stack([-gx * strength, -gy * strength, np.ones_like(gx)], axis=-1)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    base = np.array([0.33, 0.25, 0.18])
    dark = np.array([0.16, 0.11, 0.08])
    t = np.clip(0.5 + 0.5 * height, 0, 1)[..., None]
    albedo = dark + (base - dark) * t
    return {"albedo": albedo, "normal": nrm * 0.5 + 0.5}
