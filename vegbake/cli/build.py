"""``vegbake build``: load -> segment/hierarchy -> wind -> bakes -> export."""

from __future__ import annotations

import time
import tracemalloc
from pathlib import Path

import click

from ..bake.stages import BakeOptions, ao_stage, bark_stage, leaf_stage
from ..hierarchy.stage import HierarchyOptions, hierarchy
from ..io.load import LoadOptions, load_tree
from ..lod import LodOptions, lod_stage
from ..pipeline import run_stages
from ..wind.stage import WindOptions, wind
from ..job import run_job
from .buildopts import build_options, job_from_options
from ..io.files import atomic_write_files
from ..io.outputs import output_format
from .common import cache_options, emit_json, json_option, make_context, verbosity_options

__all__ = ["build", "build_tree", "export_tree"]


def build_tree(path, *, load=LoadOptions(), hier=HierarchyOptions(), wind_opts=WindOptions(),
               bake=BakeOptions(), lod=LodOptions(), ctx):
    """Run every stage on ``path`` and return the finished tree."""
    t0 = time.perf_counter()
    tree = load_tree(path, load, ctx)
    ctx.times["load"] = time.perf_counter() - t0
    if lod.budget:
        from ..lod.budget import apply_budget

        bake, lod, plan = apply_budget(tree, bake, lod, ctx)
        ctx.counts["budget"] = plan
    ctx.log("load", f"{tree.trunk.n_faces} trunk triangles, "
                    f"{tree.leaves.n_faces if tree.leaves is not None else 0} leaf triangles")
    stages = [("hierarchy", hierarchy, hier), ("wind", wind, wind_opts),
              ("leaf", leaf_stage, bake), ("bark", bark_stage, bake), ("ao", ao_stage, bake),
              ("lod", lod_stage, lod)]
    return run_stages(tree, stages, ctx)


def export_tree(tree, out: Path, fmt: str, ctx, *, compact: bool = False) -> dict:
    """Write ``tree`` to ``out`` atomically; returns ``{path: bytes written}``.

    ``compact`` selects the 16-bit wind encodings (docs/format.md, "Encodings")."""
    from ..io.gltf_write import write_glb_bytes, write_gltf_files

    t0 = time.perf_counter()
    ctx.step("export", 0, 2)  # encode (PNG maps, accessors), then write
    files = ({out: write_glb_bytes(tree, compact=compact)} if fmt == "glb"
             else write_gltf_files(tree, out, compact=compact))
    ctx.step("export", 1, 2)
    atomic_write_files(files)  # all files or none (.gltf + .bin), interrupts leave nothing
    ctx.step("export", 2, 2)
    ctx.times["export"] = time.perf_counter() - t0
    return {str(p): len(d) for p, d in files.items()}


@click.command("build")
@click.argument("input", type=click.Path(dir_okay=True, path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path), default=None,
              help="Output file (default: INPUT with .glb/.gltf beside it).")
@click.option("--format", "fmt", type=click.Choice(["glb", "gltf"]), default=None,
              help="glb or gltf (.gltf + .bin)  [default: from the -o extension, else glb]")
@click.option("--force", is_flag=True,
              help="Overwrite existing output files that vegbake did not write (never inputs).")
@click.option("--trace-memory", is_flag=True,
              help="Trace Python allocations and report the peak (peak_traced_bytes in --json); "
                   "slows the build several times.")
@click.option("--depfile", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write a make depfile (OUT.d) listing every input the build read.  "
                   "[default: none]")
@build_options
@cache_options
@json_option
@verbosity_options
def build(input, output, fmt, force, trace_memory, depfile, cache_dir, no_cache, as_json, verbose,
          quiet, **options):
    """Bake INPUT (OBJ, glTF/GLB, PLY) into a glTF with wind data and lighting bakes."""
    ctx = make_context(verbose, quiet, options["seed"], as_json, cache_dir=cache_dir,
                       cache=not no_cache)
    fmt = output_format(output, fmt)
    if output is None:
        output = input.with_suffix("." + fmt)
    job = job_from_options(fmt=fmt, **options)
    tracemalloc_on = bool(trace_memory)  # not -vv: tracing makes builds 5-9x slower
    if tracemalloc_on:
        tracemalloc.start()
    report = run_job(input, output, job, ctx, depfile=depfile, force=force)
    for line in ctx.warning_lines():
        if not quiet:
            click.echo(line, err=True)
    if tracemalloc_on:
        report["peak_traced_bytes"] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    if as_json:
        emit_json(report)
    elif not quiet:
        size = sum(report["files"].values())
        click.echo(f"build: wrote {output} ({size / 1e6:.2f} MB) in {report['seconds']:.2f} s")
