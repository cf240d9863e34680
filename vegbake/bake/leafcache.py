"""The procedural leaf set through the content-addressed cache (:mod:`vegbake.cache`).

The procedural set depends only on its side, the seed and :class:`LeafOptions`, so a forest
bakes it once: later builds read the very arrays back (byte-identical outputs).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .leafset import LeafBake, LeafOptions, make_leaf_bake

__all__ = ["procedural_leaf_bake", "KIND"]

#: Cache folder of procedural leaf sets; bump the version when the entry layout changes.
KIND = "leafset-v1"


def _parts(size: int, seed: int, options: LeafOptions) -> dict:
    return {"size": int(size), "seed": int(seed), "options": dataclasses.asdict(options)}


def procedural_leaf_bake(size: int, seed: int, options: LeafOptions = LeafOptions(), *,
                         cache=None, progress=None) -> tuple[LeafBake, bool]:
    """:func:`~vegbake.bake.leafset.make_leaf_bake`, read from ``cache`` when it holds it.

    Parameters
    ----------
    size, seed : int
    options : LeafOptions, optional
    cache : vegbake.cache.Cache, optional
        None bakes every time.
    progress : callable, optional
        ``progress(done, total)`` of a fresh bake.

    Returns
    -------
    (LeafBake, bool)
        The bake, and whether it came from the cache.
    """
    parts = _parts(size, seed, options)
    if cache is not None:
        hit = cache.get(KIND, parts)
        if hit is not None:
            header, arrays = hit
            try:
                images = {k[4:]: v for k, v in arrays.items() if k.startswith("img_")}
                bake = LeafBake(size=int(header["size"]), images=images,
                                hl2_scale=arrays["hl2_scale"], hl2_bias=arrays["hl2_bias"],
                                params=header["params"])
            except (KeyError, TypeError, ValueError):
                bake = None
            if bake is not None and bake.size == size:
                return bake, True
    bake = make_leaf_bake(size=size, seed=seed, options=options, progress=progress)
    if cache is not None:
        arrays = {f"img_{k}": np.asarray(v) for k, v in bake.images.items()}
        arrays.update(hl2_scale=np.asarray(bake.hl2_scale), hl2_bias=np.asarray(bake.hl2_bias))
        cache.put(KIND, parts, {"size": int(bake.size), "params": bake.params}, arrays)
    return bake, False
