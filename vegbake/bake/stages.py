"""The bake stages of the pipeline: leaf set + HL2 maps, bark textures, translucent AO.

Each is ``stage(tree, options, ctx) -> tree`` over :class:`vegbake.tree.Tree`.
"""

from __future__ import annotations

from dataclasses import dataclass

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
    """

    ao: bool = True
    hl2: bool = True
    leaf_dir: str | None = None
    leaf_size: int = 512
    ao_rays: int | None = None
    bark_size: int = 256


def leaf_stage(tree: Tree, options: BakeOptions, ctx) -> Tree:
    """Attach the leaf texture set with its HL2 coefficient maps."""
    if tree.leaves is None or not (options.hl2 or options.leaf_dir):
        return tree
    from .leafset import make_leaf_bake, read_leaf_bake

    if options.leaf_dir:
        leaf = read_leaf_bake(options.leaf_dir)
    else:
        leaf = make_leaf_bake(size=options.leaf_size, seed=ctx.seed,
                              progress=lambda done, total: ctx.step("leaf", done, total))
    ctx.counts["leaf_texture_size"] = int(leaf.size)
    return tree.replace(leaf=leaf)


def bark_stage(tree: Tree, options: BakeOptions, ctx) -> Tree:
    """Procedural bark albedo and normal map."""
    if options.bark_size <= 0:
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

    kw = {}
    if tree.leaf is not None:
        from .leafset import leaf_color, leaf_transmittance

        kw = {"leaf_transmittance": float(leaf_transmittance(tree.leaf)),
              "leaf_color": tuple(float(x) for x in leaf_color(tree.leaf))}
    opts = AOOptions() if options.ao_rays is None else AOOptions(rays=options.ao_rays)
    res = bake_ao(tree.trunk, tree.leaves, opts, ctx, **kw)
    ctx.counts["ao_rays"] = int(res.rays_cast)
    ctx.counts["ao_rays_per_point"] = int(res.rays)
    ctx.counts["ao_rays_per_second"] = float(res.rays_cast / max(res.seconds, 1e-9))
    return tree.replace(ao=res)
