"""The bake stages of the pipeline: leaf set + HL2 maps, bark textures, translucent AO.

Each is ``stage(tree, options, ctx) -> tree`` over :class:`vegbake.tree.Tree`.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Any

from ..tree import Tree

__all__ = ["BakeOptions", "leaf_stage", "bark_stage", "ao_stage"]


@dataclass(frozen=True)
class BakeOptions:
    """Options of the bake stages.

    Attributes
    ----------
    ao : bool
        Bake translucency-aware per-vertex AO.
    hl2 : bool
        Make (or read) the leaf texture set and its HL2 maps.
    leaf_dir : str, optional
        Reuse a baked leaf set (``vegbake leaf make/bake`` output).
    leaf_size : int
        Side of the procedural leaf textures.
    ao_rays : int, optional
        Rays per vertex (None: the AO default).
    bark_size : int
        Side of the procedural bark textures (0: none).
    ao_device : str
        "cpu" (default), "gpu" or "auto": where the AO rays are cast (``AOOptions.device``).
    """

    ao: bool = True
    hl2: bool = True
    leaf_dir: str | None = None
    leaf_size: int = 512
    ao_rays: int | None = None
    bark_size: int = 256
    ao_device: str = "cpu"


def leaf_stage(tree: Tree, options: BakeOptions, ctx) -> Tree:
    """Attach the leaf texture set with its HL2 coefficient maps.

    Leaves that keep the input's materials get one HL2 set per material, baked from that
    material's own texture (:mod:`vegbake.bake.leafestimate`), or the ``--leaf`` set when
    given; otherwise the procedural leaf (or the ``--leaf`` set).
    """
    if tree.leaves is None or not (options.hl2 or options.leaf_dir):
        return tree
    from .leafset import read_leaf_bake

    kept = [(i, m) for i, m in enumerate(tree.materials) if m.kind == "leaves"]
    if kept:
        return _input_leaf_bakes(tree, kept, options, ctx)
    if options.leaf_dir:
        leaf = read_leaf_bake(options.leaf_dir)
    else:
        from .leafcache import procedural_leaf_bake

        leaf, hit = procedural_leaf_bake(options.leaf_size, ctx.seed, cache=ctx.cache,
                                         progress=lambda done, total: ctx.step("leaf", done,
                                                                               total))
        ctx.counts["leaf_cache_hit"] = bool(hit)
    ctx.counts["leaf_texture_size"] = int(leaf.size)
    return tree.replace(leaf=leaf)


def _input_leaf_bakes(tree: Tree, kept, options: BakeOptions, ctx) -> Tree:
    """One HL2 set per kept leaf material, from its colour (+ alpha or opacity) texture."""
    import numpy as np

    from ..io.textures import decode
    from .leafestimate import estimate_leaf_bake, leaf_extent_mm
    from .leafset import make_leaf_bake, read_leaf_bake

    given = read_leaf_bake(options.leaf_dir) if options.leaf_dir else None
    bakes = []
    assert tree.leaves is not None  # only called with leaf materials kept
    fm = tree.leaves.face_material
    for i, m in kept:
        if given is not None:
            bakes.append(given)
            continue
        if m.base_color is None and m.opacity is None:
            # a leaf material without a texture beside textured ones: the procedural leaf
            bakes.append(make_leaf_bake(size=options.leaf_size, seed=ctx.seed))
            continue
        rgba = decode(m.base_color.image) if m.base_color is not None else None
        if rgba is not None and rgba.shape[-1] < 3:  # grey (+ alpha): to RGB (+ alpha)
            rgba = np.concatenate([np.repeat(rgba[..., :1], 3, -1), rgba[..., 1:]], -1)
        factor = np.asarray(m.base_color_factor[:3], np.float32)
        if rgba is not None and not np.all(factor == 1.0):
            from .optics import linear_to_srgb, srgb_to_linear

            # the colour the output shows is texture x factor (linear): estimate from that
            rgb = linear_to_srgb(srgb_to_linear(rgba[..., :3]) * factor)
            rgba = np.concatenate([rgb, rgba[..., 3:]], -1)
        opacity = None
        if m.opacity is not None:
            op = decode(m.opacity.image)
            opacity = op[..., 3] if (m.opacity_channel == "a" and op.shape[-1] in (2, 4)) \
                else op[..., 0]
        if rgba is None:
            assert opacity is not None  # a material without either took the procedural leaf
            c = np.asarray(m.base_color_factor[:3], np.float32) ** (1 / 2.2)
            rgba = np.broadcast_to(c, opacity.shape + (3,)).copy()
        normal = decode(m.normal.image)[..., :3] if m.normal is not None else None
        src = m.base_color or m.opacity
        side = max(src.image.width, src.image.height) or options.leaf_size
        size = int(min(options.leaf_size, side))
        extent = leaf_extent_mm(tree.leaves, None if fm is None else fm == i)
        if not np.isfinite(extent) or extent <= 0:
            extent = 96.0
            ctx.warn("leaf", f"leaf material {m.name!r}: its cards have no UV area; the HL2 "
                     "bake assumes the texture spans 96 mm")
        ctx.log("leaf", f"material {m.name!r}: HL2 from {src.image.name} ({size}x{size}, "
                f"{extent:.0f} mm across)", level=2)
        bakes.append(estimate_leaf_bake(rgba, size=size, extent_mm=extent, opacity=opacity,
                                        normal=normal, name=src.image.name))
    ctx.counts["leaf_texture_size"] = int(bakes[0].size)
    return tree.replace(leaf=bakes[0], leaf_bakes=tuple(bakes))


def bark_stage(tree: Tree, options: BakeOptions, ctx) -> Tree:
    """Procedural bark albedo and normal map (not for bark that keeps the input's materials)."""
    if options.bark_size <= 0 or any(m.kind == "bark" for m in tree.materials):
        return tree
    from .bark import bark_textures

    meta = dict(tree.meta)
    meta["bark_textures"] = bark_textures(options.bark_size, rng=ctx.rng("bark"))
    return tree.replace(meta=meta)


def ao_stage(tree: Tree, options: BakeOptions, ctx) -> Tree:
    """Translucency-aware per-vertex AO of bark and (both sides of) leaves."""
    if not options.ao:
        return tree
    from .ao import AOOptions, bake_ao

    kw: dict[str, Any] = {}
    if tree.leaf is not None:
        from .leafset import leaf_color, leaf_transmittance

        kw = {"leaf_transmittance": float(leaf_transmittance(tree.leaf)),
              "leaf_color": tuple(float(x) for x in leaf_color(tree.leaf))}
    threads = int(getattr(ctx, "threads", 0) or 0)
    opts = AOOptions(device=options.ao_device, threads=threads) if options.ao_rays is None else \
        AOOptions(rays=options.ao_rays, device=options.ao_device, threads=threads)
    ctx.counts["ao_threads"] = threads or (os.cpu_count() or 1)
    import dataclasses

    from .bounce import BOUNCE_RAYS

    res = bake_ao(tree.trunk, tree.leaves, opts, ctx, bounce_rays=BOUNCE_RAYS, **kw)
    ctx.counts["ao_rays"] = int(res.rays_cast)
    ctx.counts["ao_rays_per_point"] = int(res.rays)
    ctx.counts["ao_rays_per_second"] = float(res.rays_cast / max(res.seconds, 1e-9))
    if tree.leaves is not None and tree.leaves.n_faces:
        from .ao import ray_lengths
        from .bounce import bake_bounce, bounce_from_hits

        t0 = time.perf_counter()
        if res.bounce_hits is not None and res.bounce_rows is not None:  # from the AO's own rays
            b = bounce_from_hits(tree.leaves, res.leaves_front, res.leaves_back, res.bounce_hits)
            bounce = b[res.bounce_rows].astype("float32")
            how = f"{res.bounce_hits.shape[1]} of the AO's rays per side"
        else:
            max_distance, bias = ray_lengths(tree.trunk, tree.leaves, opts)
            bounce = bake_bounce(tree.trunk, tree.leaves, res.leaves_front, res.leaves_back,
                                 max_distance=max_distance, bias=bias, rng=ctx.rng("bounce"), threads=threads)
            how = f"{BOUNCE_RAYS} rays per side"
        ctx.counts["ao_bounce_seconds"] = time.perf_counter() - t0  # within the AO stage's time
        ctx.log("ao", f"inter-leaf bounce: {len(bounce)} leaf vertices x 2 sides, {how}, in "
                      f"{ctx.counts['ao_bounce_seconds']:.2f} s (mean factor {float(bounce.mean()):.3f})", level=2)
        res = dataclasses.replace(res, leaves_bounce=bounce)
    res = dataclasses.replace(res, bounce_hits=None, bounce_rows=None) if res.bounce_hits is not None else res
    return tree.replace(ao=res)
