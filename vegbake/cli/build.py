"""``vegbake build``: load -> segment/hierarchy -> wind -> bakes -> export."""

from __future__ import annotations

import time
import tracemalloc
from pathlib import Path

import click

from ..bake.stages import BakeOptions, ao_stage, bark_stage, leaf_stage
from ..errors import OptionsError
from ..hierarchy.stage import HierarchyOptions, hierarchy
from ..io.load import LoadOptions, load_tree
from ..pipeline import run_stages
from ..wind.params import WindParams, read_config
from ..wind.stage import WindOptions, wind
from .common import (atomic_write_bytes, emit_json, json_option, make_context, seed_option,
                     verbosity_options)

__all__ = ["build", "build_tree", "export_tree"]


def build_tree(path, *, load=LoadOptions(), hier=HierarchyOptions(), wind_opts=WindOptions(),
               bake=BakeOptions(), ctx):
    """Run every stage on ``path`` and return the finished tree."""
    t0 = time.perf_counter()
    tree = load_tree(path, load, ctx)
    ctx.times["load"] = time.perf_counter() - t0
    ctx.log("load", f"{tree.trunk.n_faces} trunk triangles, "
                    f"{tree.leaves.n_faces if tree.leaves is not None else 0} leaf triangles")
    stages = [("hierarchy", hierarchy, hier), ("wind", wind, wind_opts),
              ("leaf", leaf_stage, bake), ("bark", bark_stage, bake), ("ao", ao_stage, bake)]
    return run_stages(tree, stages, ctx)


def export_tree(tree, out: Path, fmt: str, ctx, *, compact: bool = False) -> dict:
    """Write ``tree`` to ``out`` atomically; returns ``{path: bytes written}``.

    ``compact`` selects the 16-bit wind encodings (docs/format.md, "Encodings")."""
    from ..io.gltf_write import write_glb_bytes, write_gltf_files

    t0 = time.perf_counter()
    files = ({out: write_glb_bytes(tree, compact=compact)} if fmt == "glb"
             else write_gltf_files(tree, out, compact=compact))
    for p, data in files.items():
        atomic_write_bytes(p, data)
    ctx.times["export"] = time.perf_counter() - t0
    return {str(p): len(d) for p, d in files.items()}


@click.command("build")
@click.argument("input", type=click.Path(dir_okay=True, path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path), default=None,
              help="Output file (default: INPUT with .glb/.gltf beside it).")
@click.option("--format", "fmt", type=click.Choice(["glb", "gltf"]), default=None,
              help="glb (default) or gltf (.gltf + .bin).")
@click.option("--trunk", default=None, help="Name of the trunk object (default: by name/material).")
@click.option("--leaves", default=None, help="Name of the leaves object.")
@click.option("--up-axis", type=click.Choice(["Y", "Z", "y", "z"]), default="Y", show_default=True,
              help="Up axis of the input (Z for Z-up exports).")
@click.option("--scale", type=float, default=1.0, show_default=True, help="Multiply positions.")
@click.option("--config", type=click.Path(path_type=Path), default=None,
              help="TOML file with a [wind] table of artist parameters.")
@click.option("--noise-size", type=int, default=128, show_default=True,
              help="Side of the tiling wind-noise texture.")
@click.option("--no-ao", is_flag=True, help="Skip the ambient-occlusion bake.")
@click.option("--no-hl2", is_flag=True, help="Skip the leaf texture set / HL2 bake.")
@click.option("--leaf", "leaf_dir", type=click.Path(path_type=Path), default=None,
              help="Reuse a baked leaf set (from `vegbake leaf make/bake`).")
@click.option("--leaf-size", type=int, default=512, show_default=True,
              help="Side of the procedural leaf textures.")
@click.option("--ao-rays", type=int, default=None, help="AO rays per vertex.")
@click.option("--compact", is_flag=True,
              help="16-bit wind weights/rows, no float noise copy: smaller, for engines that "
                   "load the file directly (Blender 4.2's importer destroys 16-bit rows).")
@seed_option
@json_option
@verbosity_options
def build(input, output, fmt, trunk, leaves, up_axis, scale, config, noise_size, no_ao, no_hl2,
          leaf_dir, leaf_size, ao_rays, compact, seed, as_json, verbose, quiet):
    """Bake INPUT (OBJ, glTF/GLB, PLY) into a glTF with wind data and lighting bakes."""
    ctx = make_context(verbose, quiet, seed, as_json)
    if fmt is None:
        fmt = "gltf" if output is not None and output.suffix.lower() == ".gltf" else "glb"
    if output is None:
        output = input.with_suffix("." + fmt)
    if output.resolve() == input.resolve():
        raise OptionsError("output would overwrite the input", stage="build", path=str(input),
                           fix="pass -o OUT.glb")
    if scale <= 0 or scale != scale:
        raise OptionsError(f"--scale must be > 0, got {scale}", stage="build", fix="pass --scale 0.01")
    if ao_rays is not None and ao_rays < 1:
        raise OptionsError(f"--ao-rays must be >= 1, got {ao_rays}", stage="build", fix="pass --ao-rays 64")
    params = read_config(config) if config is not None else WindParams()
    wind_opts = WindOptions(noise_size=noise_size, params=params)
    bake = BakeOptions(ao=not no_ao, hl2=not no_hl2, leaf_dir=str(leaf_dir) if leaf_dir else None,
                       leaf_size=leaf_size, ao_rays=ao_rays)
    load = LoadOptions(trunk=trunk, leaves=leaves, up_axis=up_axis.upper(), scale=scale)
    t0 = time.perf_counter()
    tracemalloc_on = verbose >= 2
    if tracemalloc_on:
        tracemalloc.start()
    tree = build_tree(input, load=load, wind_opts=wind_opts, bake=bake, ctx=ctx)
    written = export_tree(tree, output, fmt, ctx, compact=compact)
    total = time.perf_counter() - t0
    for line in ctx.warning_lines():
        if not quiet:
            click.echo(line, err=True)
    report = {"input": str(input), "output": str(output), "files": written,
              "seconds": total, "times": ctx.times, "counts": ctx.counts,
              "warnings": [{"stage": s, "message": m, "count": n}
                           for (s, m), n in ctx.warnings.items()]}
    if tracemalloc_on:
        report["peak_traced_bytes"] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    if as_json:
        emit_json(report)
    elif not quiet:
        size = sum(written.values())
        click.echo(f"build: wrote {output} ({size / 1e6:.2f} MB) in {total:.2f} s")
