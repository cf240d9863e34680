"""``vegbake example OUT.obj``: write a procedural example tree and its ground truth."""

from __future__ import annotations

import time
from pathlib import Path

import click

from ..errors import OptionsError
from ..examples import PRESETS, STAGE, example_files, generate, truth_path_for
from .common import emit_json, json_option, seed_option, verbosity_options

__all__ = ["example"]


@click.command("example")
@click.argument("out", metavar="OUT.obj", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--preset", default="paper", show_default=True,
              help=f"Tree recipe: {', '.join(sorted(PRESETS))}.")
@click.option("--force", is_flag=True, help="Overwrite existing files vegbake did not write.")
@seed_option
@verbosity_options
@json_option
def example(out: Path, preset: str, force: bool, seed: int, verbose: int, quiet: bool,
            as_json: bool):
    """Write a procedural example tree OUT.obj (objects Trunk and Leaves), OUT.mtl and
    OUT.truth.json (branch hierarchy, levels, face ranges: the ground truth)."""
    if out.suffix.lower() != ".obj":
        raise OptionsError(f"the output must be an .obj file, got {out.name!r}", stage=STAGE,
                           path=str(out), fix="name it like tree.obj")
    from ..io.files import atomic_write_files
    from ..io.outputs import check_outputs

    start = time.perf_counter()
    tree = generate(preset, seed)
    files = example_files(tree, out)
    check_outputs(list(files), [], force=force, output=out, stage=STAGE)
    atomic_write_files(files, stage=STAGE)
    seconds = time.perf_counter() - start
    report = {**tree.counts(), "seconds": round(seconds, 3), "obj": str(out),
              "truth": str(truth_path_for(out))}
    if as_json:
        emit_json(report)
    elif not quiet:
        click.echo(f"{STAGE}: wrote {out} ({preset}, seed {seed}): {report['branches']} branches, "
                   f"{report['levels']} levels, {report['trunk_triangles']} trunk triangles, "
                   f"{report['leaves']} leaves in {seconds:.2f} s")
        if verbose:
            click.echo(f"{STAGE}: ground truth in {report['truth']}")
