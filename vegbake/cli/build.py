"""``vegbake build``: load -> segment/hierarchy -> wind -> bakes -> export."""

from __future__ import annotations

import time
import tracemalloc
from pathlib import Path

import click

from ..api import build as build_file
from ..io.outputs import output_format
from ..run import build_tree, export_tree  # noqa: F401  (re-exported: tests, benches)
from .buildopts import (DEPFILE_BESIDE, SECTIONS, build_options, force_option, format_option,
                        job_from_options)
from .helpfmt import SectionedCommand
from .common import cache_options, emit_json, json_option, make_context, verbosity_options

__all__ = ["build", "build_tree", "export_tree"]


@click.command("build", cls=SectionedCommand, sections=SECTIONS)
@click.argument("input", type=click.Path(dir_okay=True, path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path), default=None,
              help="Output file.  [default: INPUT with .glb/.gltf beside it]")
@format_option(None)
@force_option
@click.option("--trace-memory", is_flag=True,
              help="Trace Python allocations and report the peak (peak_traced_bytes in --json); "
                   "slows the build several times.")
@click.option("--depfile", type=click.Path(dir_okay=False), default=None, is_flag=False,
              flag_value=DEPFILE_BESIDE, metavar="[FILE]",
              help="Also write a make depfile listing every input the build read; a bare "
                   "--depfile writes OUT.d beside the output (as `batch --depfile` does).  "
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
    if depfile is not None:
        depfile = Path(f"{output}.d") if depfile == DEPFILE_BESIDE else Path(depfile)
    tracemalloc_on = bool(trace_memory)  # not -vv: tracing makes builds 5-9x slower
    if tracemalloc_on:
        tracemalloc.start()
    report = build_file(input, output, job, depfile=depfile, force=force, ctx=ctx)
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
