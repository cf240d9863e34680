"""The options that decide a build's bytes, shared by ``build``, ``batch`` and ``stale``."""

from __future__ import annotations

from pathlib import Path

import click


__all__ = ["build_options", "job_from_options", "BUILD_OPTION_NAMES"]

#: Parameter names :func:`build_options` adds (``job_from_options`` takes them).
BUILD_OPTION_NAMES = ("trunk", "leaves", "up_axis", "scale", "config", "noise_size", "no_ao",
                      "no_hl2", "leaf_dir", "leaf_size", "ao_rays", "compact", "curve_offsets", "lods",
                      "screen_height", "lod_error", "lod_cell", "lod_twig", "lod_ratio",
                      "twig_leaves", "impostor",
                      "viewport_height", "seed", "strict_textures",
                      "allow_outside_resources")


def build_options(f):
    """Decorate a command with the build options (in ``vegbake build --help`` order)."""
    opts = [
        click.option("--trunk", default=None,
                     help="Name of the trunk object (default: by name/material)."),
        click.option("--leaves", default=None, help="Name of the leaves object.  [default: by name/material]"),
        click.option("--up-axis", type=click.Choice(["auto", "Y", "Z", "X", "-Y", "-Z", "-X"],
                                                    case_sensitive=False), default="auto",
                     show_default=True,
                     help="Up axis of the input's coordinates: auto takes the file's declared "
                          "axis (glTF, FBX) or the one the tree's geometry shows (OBJ, PLY); "
                          "a given axis wins, and a warning names the fix when it disagrees "
                          "with the geometry."),
        click.option("--scale", type=float, default=1.0, show_default=True,
                     help="Multiply positions (after the file's own unit: FBX "
                          "UnitScaleFactor)."),
        click.option("--allow-outside-resources", is_flag=True,
                     help="Read side files (.mtl, textures, glTF buffers and images, leaf-set "
                          "maps) that the model names outside its own folder (absolute paths, "
                          "../, file: URIs, symbolic links); refused otherwise, since a shared "
                          "model could name a private file (docs/pipeline.md, \"Load\")."),
        click.option("--config", type=click.Path(path_type=Path), default=None,
                     help="TOML file with a [wind] table of artist parameters.  [default: the built-in ones, docs/wind.md]"),
        click.option("--noise-size", type=int, default=128, show_default=True,
                     help="Side of the tiling wind-noise texture."),
        click.option("--no-ao", is_flag=True, help="Skip the ambient-occlusion bake."),
        click.option("--no-hl2", is_flag=True, help="Skip the leaf texture set / HL2 bake."),
        click.option("--leaf", "leaf_dir", type=click.Path(path_type=Path), default=None,
                     help="Reuse a baked leaf set (from `vegbake leaf make/bake`).  [default: bake a procedural one]"),
        click.option("--leaf-size", type=int, default=None,
                     help="Side of the procedural leaf textures (default 512, or from "
                          "--screen-height)."),
        click.option("--ao-rays", type=int, default=None,
                     help="AO rays per vertex.  [default: as many as the tree needs for 1.75 % RMS "
                          "(a pilot measures it), or from --screen-height]"),
        click.option("--compact", is_flag=True,
                     help="16-bit wind weights/rows, no float noise copy: smaller, for engines "
                          "that load the file directly (Blender 4.2's importer destroys 16-bit "
                          "rows)."),
        click.option("--curve-offsets", type=click.Choice(["auto", "on", "off"]), default="auto",
                     show_default=True,
                     help="Per-vertex curve offsets that keep curved branches' lengths in the "
                          "bend (48 bytes a vertex, 24 with --compact): auto writes them only "
                          "where a branch or a piece of one would otherwise stretch by more than "
                          "0.8 % at strength 3; off saves the bytes, and points then slide along "
                          "curved branches (docs/wind.md, \"Curved branches\")."),
        click.option("--lods", type=int, default=None,
                     help="Levels of detail in the file (MSFT_lod), LOD 0 included (default 1, "
                          "or from --screen-height)."),
        click.option("--screen-height", type=float, default=None,
                     help="Tree height on screen (pixels) at the closest view: LOD switch "
                          "points (1080 without it), and unless given the number of levels, "
                          "texture sizes and AO rays follow from it (docs/lod.md).  [default: none]"),
        click.option("--lod-error", type=float, default=0.01, show_default=True,
                     help="Largest bark deviation of a level at its switch height, pixels."),
        click.option("--lod-cell", type=float, default=0.05, show_default=True,
                     help="Leaf cluster size of a level at its switch height, pixels."),
        click.option("--lod-ratio", type=float, default=None,
                     help="Level k keeps about RATIO**k of LOD 0's bark triangles and leaf "
                          "cards, and its switch height follows from the error limits "
                          "(--lod-error, --lod-cell) instead of halving (docs/lod.md). "
                          "[default: none, the halving chain]"),
        click.option("--lod-twig", type=float, default=0.5, show_default=True,
                     help="Twigs narrower than this at a level's switch height are dropped, "
                          "pixels."),
        click.option("--twig-leaves", type=click.Choice(["drop", "keep"]), default="drop",
                     show_default=True,
                     help="A dropped twig takes its leaves (a twig carrying a kept card stays), "
                          "or its leaves stay where they are (docs/lod.md)."),
        click.option("--impostor", is_flag=True,
                     help="Add a last level of four crossed cards showing views of LOD 0 "
                          "rendered offscreen by the bundled viewer (needs wgpu)."),
        click.option("--viewport-height", type=float, default=1080.0, show_default=True,
                     help="Viewport height (pixels) the MSFT_screencoverage fractions refer to."),
        click.option("--seed", type=int, default=0, show_default=True,
                     help="Seed for every random choice (same seed, same bytes)."),
        click.option("--strict-textures", is_flag=True,
                     help="A texture a material names that is missing, truncated, not an image "
                          "or larger than 16384 on a side is an error (exit 2, no output) "
                          "instead of a warning naming the fallback used."),
    ]
    for opt in reversed(opts):
        f = opt(f)
    return f


def job_from_options(*, fmt: str, trunk, leaves, up_axis, scale, config, noise_size, no_ao,
                     no_hl2, leaf_dir, leaf_size, ao_rays, compact, seed, curve_offsets="auto", lods=None, screen_height=None, lod_error=0.01,
                     lod_cell=0.05, lod_twig=0.5, lod_ratio=None, twig_leaves="drop", impostor=False,
                     viewport_height=1080.0, strict_textures=False, allow_outside_resources=False,
                     stage: str = "build"):
    """Check the build options and turn them into a :class:`vegbake.job.BuildJob`.

    Raises
    ------
    OptionsError
        A value out of range (one line with the fix), or an unreadable config.
    """
    from ..bake.stages import BakeOptions
    from ..io.load import LoadOptions
    from ..job import BuildJob
    from ..lod import LodOptions
    from ..wind.params import WindParams, read_config
    from ..wind.stage import WindOptions

    from ..validate import check_build_options

    given = {"leaf_size": leaf_size, "ao_rays": ao_rays, "levels": lods}
    fixed = tuple(k for k, v in given.items() if v is not None)
    if leaf_size is None:
        leaf_size = 512
    check_build_options(scale=scale, noise_size=noise_size, leaf_size=leaf_size, ao_rays=ao_rays,
                        seed=seed, config=config, leaf_dir=leaf_dir, no_ao=no_ao, no_hl2=no_hl2,
                        stage=stage)
    params = read_config(config) if config is not None else WindParams()
    lod = LodOptions(levels=1 if lods is None else lods, viewport_height=viewport_height,
                     error_px=lod_error, cell_px=lod_cell, twig_px=lod_twig, ratio=lod_ratio,
                     twig_leaves=twig_leaves, impostor=bool(impostor),
                     budget=screen_height is not None,
                     fixed=fixed,
                     **({} if screen_height is None else {"screen_height": screen_height}))
    return BuildJob(
        lod=lod,
        load=LoadOptions(trunk=trunk, leaves=leaves, up_axis=up_axis.upper(), scale=scale,
                         strict_textures=bool(strict_textures),
                         allow_outside_resources=bool(allow_outside_resources)),
        wind=WindOptions(noise_size=noise_size, params=params, curve_offsets=str(curve_offsets)),
        bake=BakeOptions(ao=not no_ao, hl2=not no_hl2,
                         leaf_dir=str(leaf_dir) if leaf_dir else None, leaf_size=leaf_size,
                         ao_rays=ao_rays),
        seed=seed, fmt=fmt, compact=bool(compact), config=str(config) if config is not None else None)
