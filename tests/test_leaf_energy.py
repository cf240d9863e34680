"""A leaf from a user's texture reflects and transmits no more light than it receives
(vegbake/bake/leafestimate.py ``conserve_energy``, docs/translucency.md §16)."""

from __future__ import annotations

import math

import numpy as np


def _leaf(linear_rgb, n=64):
    y, x = np.mgrid[0:n, 0:n] + 0.5
    inside = ((x - n / 2) / (0.31 * n)) ** 2 + ((y - n / 2) / (0.44 * n)) ** 2 < 1
    from vegbake.bake.optics import linear_to_srgb

    rgba = np.zeros((n, n, 4), np.float32)
    rgba[..., :3] = linear_to_srgb(np.asarray(linear_rgb, np.float64))
    rgba[..., 3] = inside
    return rgba


def _rho_tau(bake):
    """(k, 3) reflectance + transmittance at normal incidence over the leaf's texels, as the
    viewer and the Cycles harness read the maps (HL2 at l_ts = (0, 0, -1) x tint x gain)."""
    from vegbake.bake.optics import srgb_to_linear

    im = bake.images
    rho = srgb_to_linear(im["front_albedo"][..., :3])
    t = np.maximum(im["front_hl2"].sum(-1) / math.sqrt(3.0), 0.0)[..., None]
    tau = t * srgb_to_linear(im["front_translucency"]) * np.asarray(bake.params["translucency_gain"])
    return (rho + tau)[im["front_albedo"][..., 3] > 0.5]


def test_a_bright_yellow_leaf_absorbs_some_of_every_channel():
    """Aspen Small's autumn yellow (linear 0.60, 0.36, 0.02): the translucency ``albedo T/R``
    of the fitted PROSPECT-D leaf (R 0.46, T 0.49 in red) kept the texture's brighter albedo
    as the reflectance, so the leaf reflected and transmitted 1.36 of the red (1.51 at most)
    before the energy check; Cycles' bounces built that red up (docs/translucency.md §16)."""
    from vegbake.bake.leafestimate import estimate_leaf_bake

    bake = estimate_leaf_bake(_leaf((0.60, 0.36, 0.02)), size=64, extent_mm=60.0)
    total = _rho_tau(bake)
    assert total.max() <= 1.0 + 1e-4, total.max(axis=0)
    assert total[:, 0].mean() > 0.99                      # capped at 1, not below
    assert "energy" in bake.params["estimate"]


def test_a_green_leaf_is_left_as_it_was():
    """A leaf PROSPECT-D can make (the default leaf's reflectance, twice over) is far from the
    bound: the check changes none of its texels."""
    from vegbake.bake.leafestimate import estimate_leaf_bake
    from vegbake.bake.optics import LeafBiochemistry, leaf_optics

    lam = 2 * np.array(leaf_optics(LeafBiochemistry()).reflectance_rgb)
    bake = estimate_leaf_bake(_leaf(lam), size=64, extent_mm=60.0)
    assert _rho_tau(bake).max() < 0.9
    assert "(0.0 % of" in bake.params["estimate"]["energy"]
