"""The options that decide a build's bytes, shared by ``build``, ``batch`` and ``stale``."""

from __future__ import annotations

from pathlib import Path

import click

from .common import Real
from .helpfmt import alias_target, deprecated_alias


__all__ = ["build_options", "job_from_options", "BUILD_OPTION_NAMES", "SECTIONS",
           "format_option", "force_option", "DEPFILE_BESIDE"]

#: Parameter names :func:`build_options` adds (``job_from_options`` takes them).
BUILD_OPTION_NAMES = ("trunk", "leaves", "up_axis", "scale", "config", "noise_size", "no_ao",
                      "no_hl2", "leaf_dir", "leaf_size", "ao_rays", "ao_device", "compact", "pp2", "curve_offsets", "lods",
                      "screen_height", "lod_error", "lod_cell", "lod_twig", "lod_ratio", "lod_chain",
                      "twig_leaves", "impostor",
                      "viewport_height", "seed", "strict_textures",
                      "allow_outside_resources", "keep_leaf_normals")


#: ``vegbake build --help`` sections: (title, parameter names).  ``batch`` and ``stale``
#: show the same, with their own options in Output (and Cluster for batch).
SECTIONS = [
    ("Input", ["up_axis", "scale", "allow_outside_resources", "strict_textures",
               "keep_leaf_normals"]),
    ("Hierarchy (the trunk object is segmented into branches)", ["trunk", "leaves"]),
    ("Wind", ["config", "noise_size", "curve_offsets"]),
    ("Bakes", ["no_ao", "ao_rays", "ao_device", "no_hl2", "leaf_dir", "leaf_size", "cache_dir", "no_cache"]),
    ("Levels of detail (docs/lod.md)", ["lods", "lod_chain", "screen_height", "lod_error", "lod_cell",
                                        "lod_ratio", "lod_twig", "twig_leaves", "impostor",
                                        "viewport_height"]),
    ("Output", ["output", "outdir", "fmt", "compact", "pp2", "force", "depfile", "depfiles", "rebuild",
                "seed", "trace_memory", "as_json"]),
    ("Cluster (batch)", ["workers", "scheduler"]),
]


def format_option(default):
    """``--format glb|gltf`` (``build``: from the ``-o`` extension when not given)."""
    return click.option("--format", "fmt", type=click.Choice(["glb", "gltf"]), default=default,
                        show_default=default is not None,
                        help="glb, or gltf (.gltf + .bin)." + ("  [default: from the -o "
                                                                "extension, else glb]"
                                                                if default is None else ""))


def force_option(f):
    return click.option("--force", is_flag=True,
                        help="Overwrite existing output files that vegbake did not write (never "
                             "an input).")(f)


#: What a bare ``--depfile`` writes: OUT.d beside each output (``build`` and ``batch`` alike).
DEPFILE_BESIDE = "<OUT.d>"


def build_options(f):
    """Decorate a command with the build options (in ``vegbake build --help`` order; the
    sections are :data:`SECTIONS`)."""
    opts = [
        click.option("--up-axis", type=click.Choice(["auto", "Y", "Z", "X", "-Y", "-Z", "-X"],
                                                    case_sensitive=False), default="auto",
                     show_default=True, metavar="[auto|Y|Z|X|-Y|-Z|-X]",
                     help="Up axis of the input's coordinates (either case): auto takes the "
                          "file's declared axis (glTF, FBX) or the one the tree's geometry shows "
                          "(OBJ, PLY); a given axis wins, and a warning names the fix when it "
                          "disagrees with the geometry."),
        click.option("--scale", type=Real("--scale"), default=1.0, show_default=True,
                     help="Multiply positions (after the file's own unit: FBX "
                          "UnitScaleFactor; 0.01 for centimetres)."),
        click.option("--allow-outside-resources", is_flag=True,
                     help="Read side files (.mtl, textures, glTF buffers and images, leaf-set "
                          "maps) that the model names outside its own folder (absolute paths, "
                          "../, file: URIs, symbolic links); refused otherwise, since a shared "
                          "model could name a private file (docs/pipeline.md, \"Load\")."),
        click.option("--strict-textures", is_flag=True,
                     help="A texture a material names that is missing, truncated, not an image "
                          "or larger than 16384 on a side is an error (exit 2, no output) "
                          "instead of a warning naming the fallback used."),
        click.option("--keep-leaf-normals", is_flag=True,
                     help="Keep leaf normals that lie more than 45 degrees off their card's "
                          "plane (ez-tree's crossed quads share one normal); by default they "
                          "become the card's own, which the translucency and lighting need "
                          "(docs/translucency.md §10)."),
        click.option("--trunk", default=None, metavar="NAME",
                     help="Name of the trunk object (an object without one is \"(unnamed)\").  "
                          "[default: by name/material]"),
        click.option("--leaves", default=None, metavar="NAME",
                     help="Name of the leaves object.  [default: by name/material]"),
        click.option("--config", type=click.Path(path_type=Path), default=None, metavar="FILE",
                     help="TOML file with a [wind] table of artist parameters.  [default: the "
                          "built-in ones, docs/wind.md]"),
        click.option("--noise-size", type=int, default=128, show_default=True,
                     help="Side of the tiling wind-noise texture."),
        click.option("--curve-offsets", type=click.Choice(["auto", "on", "off"]), default="auto",
                     show_default=True,
                     help="Per-vertex curve offsets that keep curved branches' lengths in the "
                          "bend (48 bytes a vertex, 24 with --compact): auto writes them only "
                          "where a branch or a piece of one would otherwise stretch by more than "
                          "0.8 % at strength 3; off saves the bytes, and points then slide along "
                          "curved branches (docs/wind.md, \"Curved branches\")."),
        click.option("--no-ao", is_flag=True, help="Skip the ambient-occlusion bake."),
        click.option("--ao-rays", type=int, default=None,
                     help="AO rays per vertex.  [default: as many as the tree needs for 1.90 % RMS "
                          "(a pilot measures it), or from --screen-height]"),
        click.option("--ao-device", type=click.Choice(["auto", "cpu", "gpu"]), default="cpu",
                     show_default=True,
                     help="Where the AO rays are cast: cpu (Embree), gpu (wgpu compute; any "
                          "Vulkan/Metal/D3D12 adapter) or auto (the GPU where a hardware one "
                          "exists).  Both give the same AO within its noise, not the same bytes "
                          "(docs/ao.md); cpu is the default, so one input gives one output on "
                          "every machine."),
        click.option("--no-translucency", "no_hl2", is_flag=True, callback=alias_target,
                     help="Skip the leaf texture set and its HL2 translucency bake (the "
                          "leaves are drawn without translucency, as `vegbake view "
                          "--no-translucency` draws them)."),
        deprecated_alias("--no-hl2", "--no-translucency", "no_hl2"),
        click.option("--leaf", "leaf_dir", type=click.Path(path_type=Path), default=None,
                     metavar="DIR",
                     help="Reuse a baked leaf set (from `vegbake leaf make/bake`).  [default: "
                          "bake a procedural one]"),
        click.option("--leaf-size", type=int, default=None,
                     help="Side of the procedural leaf textures.  [default: 512, or from "
                          "--screen-height]"),
        click.option("--lods", type=int, default=None,
                     help="Levels of detail in the file (MSFT_lod), LOD 0 included; 1 writes "
                          "no chain. The default chain: LOD 1 keeps <= 55 % of LOD 0's "
                          "triangles, LOD 2 <= 30 % (bark simplified first, then twigs, then "
                          "leaf cards), the last level is an octahedral impostor; each is drawn "
                          "from the largest tree height on screen at which it passes the image "
                          "criteria against LOD 0, rendered when the file is built (docs/lod.md), "
                          "and a level that passes nowhere from 16 px up is left out. Saves "
                          "(measured): paper draws 54.6 % of its triangles below 256 px and a "
                          "24-triangle impostor below 32 px (its 30 % level is left out: the "
                          "impostor passes from the same height), ez-tree's oak 55 % below 256 "
                          "px (its 30 % level fails) and the impostor below 5.7 px; the file is "
                          "1.05-1.16x one level. Costs: the first build of a tree renders its levels (4.7-8.5x a single-level build, mostly the impostor's views), "
                          "a rebuild reads those renders from the build cache (1.0-1.5x).  "
                          "[default: 4 where a wgpu adapter exists, else 1 with a warning; "
                          "$VEGBAKE_LODS sets another]"),
        click.option("--lod-chain", type=click.Choice(["measured", "halving"]),
                     default="measured", show_default=True,
                     help="measured: the default chain above; halving: switch heights "
                          "SCREEN_HEIGHT / 2^k with the geometry from --lod-error and "
                          "--lod-cell (keeps 96-100 % of the triangles)."),
        click.option("--screen-height", type=Real("--screen-height"), default=None,
                     help="Tree height on screen (pixels) at the closest view: LOD switch "
                          "points (1080 without it), and unless given the number of levels, "
                          "texture sizes and AO rays follow from it.  [default: none]"),
        click.option("--lod-error", type=Real("--lod-error"), default=0.01, show_default=True,
                     help="Largest bark deviation of a level at its switch height, pixels."),
        click.option("--lod-cell", type=Real("--lod-cell"), default=0.05, show_default=True,
                     help="Leaf cluster size of a level at its switch height, pixels."),
        click.option("--lod-ratio", type=Real("--lod-ratio"), default=None,
                     help="Level k keeps about RATIO**k of LOD 0's bark triangles and leaf "
                          "cards, and its switch height follows from the error limits "
                          "(--lod-error, --lod-cell) instead of halving.  [default: none, the "
                          "chain --lod-chain names]"),
        click.option("--lod-twig", type=Real("--lod-twig"), default=0.5, show_default=True,
                     help="Twigs narrower than this at a level's switch height are dropped, "
                          "pixels."),
        click.option("--twig-leaves", type=click.Choice(["drop", "keep"]), default="drop",
                     show_default=True,
                     help="A dropped twig takes its leaves (a twig carrying a kept card stays), "
                          "or its leaves stay where they are."),
        click.option("--impostor", is_flag=True,
                     help="Add an octahedral impostor (views of LOD 0 rendered offscreen "
                          "by the bundled viewer, needs wgpu) as the last level, drawn from "
                          "half the coarsest level's switch height down, to a --lod-chain "
                          "halving or --lod-ratio chain or to LOD 0 alone (the default "
                          "measured chain always ends in one)."),
        click.option("--viewport-height", type=Real("--viewport-height"), default=1080.0,
                     show_default=True,
                     help="Viewport height (pixels) the MSFT_screencoverage fractions refer to."),
        click.option("--compact", is_flag=True,
                     help="16-bit wind weights/rows, no float noise copy: smaller, for engines "
                          "that load the file directly (Blender 4.2's importer destroys 16-bit "
                          "rows)."),
        click.option("--pp2", is_flag=True,
                     help="Also write Unreal Pivot Painter 2 textures beside the output "
                          "(OUT_pp2_pivot_index.exr, OUT_pp2_xvector_extent.exr) and the "
                          "element index as TEXCOORD_1 (docs/engines.md, Unreal)."),
        click.option("--seed", type=int, default=0, show_default=True,
                     help="Seed for every random choice (same seed, same bytes)."),
    ]
    for opt in reversed(opts):
        f = opt(f)
    return f


def job_from_options(*, fmt: str, trunk, leaves, up_axis, scale, config, noise_size, no_ao,
                     no_hl2, leaf_dir, leaf_size, ao_rays, compact, seed, ao_device="cpu", pp2=False, curve_offsets="auto", lods=None, screen_height=None, lod_error=0.01,
                     lod_cell=0.05, lod_twig=0.5, lod_ratio=None, twig_leaves="drop", impostor=False,
                     lod_chain="measured",
                     viewport_height=1080.0, strict_textures=False, allow_outside_resources=False,
                     keep_leaf_normals=False, stage: str = "build"):
    """Check the build options and turn them into a :class:`vegbake.job.BuildJob`.

    Raises
    ------
    OptionsError
        A value out of range (one line with the fix), or an unreadable config.
    """
    from ..bake.stages import BakeOptions
    from ..options import LoadOptions, LodOptions, WindOptions
    from ..job import BuildJob
    from ..wind.params import WindParams, read_config

    from ..validate import check_build_options

    given = {"leaf_size": leaf_size, "ao_rays": ao_rays, "levels": lods}
    fixed = tuple(k for k, v in given.items() if v is not None)
    if leaf_size is None:
        leaf_size = 512
    check_build_options(scale=scale, noise_size=noise_size, leaf_size=leaf_size, ao_rays=ao_rays,
                        seed=seed, config=config, leaf_dir=leaf_dir, no_ao=no_ao, no_hl2=no_hl2,
                        stage=stage,
                        floats={"--screen-height": screen_height, "--viewport-height": viewport_height,
                                "--lod-error": lod_error, "--lod-cell": lod_cell,
                                "--lod-twig": lod_twig, "--lod-ratio": lod_ratio})
    if pp2 and lods is not None and lods > 1:
        from ..errors import OptionsError

        raise OptionsError("--pp2 with --lods is not supported (the Pivot Painter 2 UVs index "
                           "LOD 0's vertices only)", stage=stage,
                           fix="build without --lods, or without --pp2")
    params = read_config(config) if config is not None else WindParams()
    from ..lod.budget import default_levels

    lod = LodOptions(levels=default_levels(stage) if lods is None else lods,
                     viewport_height=viewport_height,
                     error_px=lod_error, cell_px=lod_cell, twig_px=lod_twig, ratio=lod_ratio,
                     twig_leaves=twig_leaves, impostor=bool(impostor), method=lod_chain,
                     budget=screen_height is not None,
                     fixed=fixed,
                     **({} if screen_height is None else {"screen_height": screen_height}))
    return BuildJob(
        lod=lod,
        load=LoadOptions(trunk=trunk, leaves=leaves, up_axis=up_axis.upper(), scale=scale,
                         strict_textures=bool(strict_textures),
                         allow_outside_resources=bool(allow_outside_resources),
                         keep_leaf_normals=bool(keep_leaf_normals)),
        wind=WindOptions(noise_size=noise_size, params=params, curve_offsets=str(curve_offsets)),
        bake=BakeOptions(ao=not no_ao, hl2=not no_hl2,
                         leaf_dir=str(leaf_dir) if leaf_dir else None, leaf_size=leaf_size,
                         ao_rays=ao_rays, ao_device=str(ao_device)),
        seed=seed, fmt=fmt, compact=bool(compact), pp2=bool(pp2),
        config=str(config) if config is not None else None)
