"""The screen-size budget: the cheapest settings whose error stays under one 8-bit step or
half a pixel when the tree is at most ``screen_height`` pixels tall (docs/lod.md, "Budget").

* leaf textures: a card spans its whole texture, so the texture needs
  ``2 x`` (card length in pixels) texels for a texel of at most half a pixel;
* bark textures: the same for the largest metres-per-UV of the bark (the trunk);
* AO rays: the bake's error at N rays is ``AO_RMS_128 * sqrt(128 / N)`` per vertex
  (docs/ao.md); AO multiplies the shaded colour, so a pixel of value ``PIXEL_LEVEL`` changes
  by that times ``PIXEL_LEVEL``, and a pixel averages the ``v`` vertices that fall in it, so
  its error is that over ``sqrt(v)``; the rays are the fewest (a power of two, at most the
  bake's default 128) that bring it under one 8-bit step;
* LOD levels: the default chain's four levels (lod/measured.py places every switch height
  at or below ``screen_height``); the halving chain's switch heights halve from
  ``screen_height`` down to ``MIN_LEVEL_PX``; a level whose largest sway is under half a
  pixel is not animated (lod/chain.py).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["plan_budget", "apply_budget", "default_levels", "MIN_LEVEL_PX", "AO_RMS_128",
           "DEFAULT_LEVELS", "LODS_ENV"]

#: Levels of the default (measured) chain: LOD 0, 55 %, 30 %, the impostor.
DEFAULT_LEVELS = 4
#: The coarsest level is drawn from this tree height on screen down (pixels).
MIN_LEVEL_PX = 32.0
#: Measured per-vertex RMS of the AO bake at 128 rays on the example trees (docs/ao.md).
AO_RMS_128 = 0.02
#: sRGB value of a bright tree pixel (sunlit leaves); darker pixels show AO errors less.
PIXEL_LEVEL = 0.5
STEP = 1.0 / 255.0


def _pow2(x: float, lo: int, hi: int) -> int:
    return int(min(max(lo, 1 << max(0, math.ceil(math.log2(max(x, 1.0))))), hi))


def _card_length(leaves) -> float:
    """Median longest edge of the leaf triangles, metres (a card's length)."""
    p, f = np.asarray(leaves.positions), np.asarray(leaves.faces)
    e = np.stack([np.linalg.norm(p[f[:, i]] - p[f[:, (i + 1) % 3]], axis=1) for i in range(3)], 1)
    return float(np.median(e.max(axis=1)))


def _metres_per_uv(mesh) -> float:
    """95th percentile of edge length over UV length on the mesh (where texels are largest)."""
    p, uv, f = np.asarray(mesh.positions), np.asarray(mesh.uvs), np.asarray(mesh.faces)
    e = np.linalg.norm(p[f[:, 1]] - p[f[:, 0]], axis=1)
    du = np.linalg.norm(uv[f[:, 1]] - uv[f[:, 0]], axis=1)
    ok = du > 1e-9
    return float(np.percentile(e[ok] / du[ok], 95)) if ok.any() else 0.0


def plan_budget(tree, screen_height: float, *, levels: int | None = None) -> dict:
    """Choices and predicted errors for a tree at most ``screen_height`` px tall.

    Parameters
    ----------
    tree : Tree
        As loaded (geometry only).
    screen_height : float
    levels : int, optional
        Levels of detail (None: halve down to :data:`MIN_LEVEL_PX`).

    Returns
    -------
    dict
        ``leaf_size``, ``bark_size``, ``ao_rays``, ``levels`` and ``predicted`` (errors of
        each choice: ``texel_px`` per texture, ``ao_step`` in 8-bit steps).
    """
    height = max(tree.height, 1e-9)
    px_per_m = screen_height / height
    out = {"screen_height": float(screen_height), "predicted": {}}
    leaves = tree.leaves
    if leaves is not None and leaves.n_faces:
        card_px = _card_length(leaves) * px_per_m
        size = _pow2(2.0 * card_px, 16, 2048)
        out["leaf_size"] = size
        out["predicted"]["leaf_texel_px"] = card_px / size
        out["predicted"]["leaf_card_px"] = card_px
    mpu = _metres_per_uv(tree.trunk)
    bark = _pow2(2.0 * mpu * px_per_m, 16, 1024)
    out["bark_size"] = bark
    out["predicted"]["bark_texel_px"] = mpu * px_per_m / bark
    # AO: vertices per covered pixel (covered area ~ half the projected bounding box)
    lo = np.min(tree.trunk.positions, axis=0)
    hi = np.max(tree.trunk.positions, axis=0)
    if leaves is not None and leaves.n_vertices:
        lo = np.minimum(lo, leaves.positions.min(axis=0))
        hi = np.maximum(hi, leaves.positions.max(axis=0))
    width = float(max(hi[0] - lo[0], hi[2] - lo[2]))
    area_px = max(0.5 * (width * px_per_m) * screen_height, 1.0)
    n_vert = tree.trunk.n_vertices + (leaves.n_vertices if leaves is not None else 0)
    per_px = max(n_vert / area_px, 1.0)
    rays = _pow2(128.0 * (AO_RMS_128 * PIXEL_LEVEL / STEP) ** 2 / per_px, 8, 128)
    out["ao_rays"] = rays
    out["predicted"]["ao_vertices_per_px"] = per_px
    out["predicted"]["ao_step"] = (AO_RMS_128 * PIXEL_LEVEL * math.sqrt(128.0 / rays)
                                   / math.sqrt(per_px) / STEP)
    if levels is None:
        levels = 1 + max(0, int(math.floor(math.log2(screen_height / MIN_LEVEL_PX))))
    out["levels"] = int(min(max(levels, 1), 8))
    return out


#: Environment variable that sets the number of levels where ``--lods`` is not given.
LODS_ENV = "VEGBAKE_LODS"


def default_levels(stage: str = "build") -> int:
    """Levels of a build without ``--lods``: ``$VEGBAKE_LODS`` where set (pipelines and test
    suites that want single-level files: ``VEGBAKE_LODS=1``), else :data:`DEFAULT_LEVELS`
    (lod_stage falls back to one level, with a warning, where no wgpu adapter exists).

    Raises
    ------
    OptionsError
        ``$VEGBAKE_LODS`` is not a whole number from 1 to 8.
    """
    import os

    from ..errors import OptionsError

    env = os.environ.get(LODS_ENV)
    if env is None or not env.strip():
        return DEFAULT_LEVELS
    try:
        n = int(env.strip())
    except ValueError:
        n = 0
    if not 1 <= n <= 8:
        raise OptionsError(f"{LODS_ENV}={env!r} is not a number of levels from 1 to 8",
                           stage=stage, fix=f"unset {LODS_ENV}, or set it to 1..8")
    return n


def apply_budget(tree, bake, lod, ctx):
    """New (bake, lod) options from :func:`plan_budget`; options the user gave are kept.

    ``lod.fixed`` names the options given on the command line (``leaf_size``, ``ao_rays``,
    ``bark_size``, ``levels``).
    """
    levels = lod.levels if "levels" in lod.fixed else None
    if levels is None and lod.ratio is None and lod.method == "measured":
        # the default chain: its levels place themselves under the closest view (and a mesh
        # level that passes nowhere is left out), so the count is the default chain's
        levels = DEFAULT_LEVELS
    plan = plan_budget(tree, lod.screen_height, levels=levels)
    changes = {k: plan[k] for k in ("leaf_size", "bark_size", "ao_rays")
               if k in plan and k not in lod.fixed}
    if not bake.ao:
        changes.pop("ao_rays", None)
    bake = dataclasses.replace(bake, **changes)
    lod = dataclasses.replace(lod, levels=plan["levels"])
    plan["chosen"] = sorted(changes) + ([] if "levels" in lod.fixed else ["levels"])
    ctx.log("budget", f"{lod.screen_height:g} px: " + ", ".join(
        f"{k} {plan[k]}" for k in ("leaf_size", "bark_size", "ao_rays", "levels") if k in plan))
    return bake, lod, plan
