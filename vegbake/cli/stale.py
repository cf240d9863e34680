"""``vegbake stale OUT.glb``: is an output up to date with its inputs and options?"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from .buildopts import BUILD_OPTION_NAMES, SECTIONS, build_options, job_from_options
from .common import emit_json, json_option
from .helpfmt import SectionedCommand

__all__ = ["stale"]


@click.command("stale", cls=SectionedCommand, sections=SECTIONS)
@click.argument("outputs", metavar="OUT.glb...", nargs=-1, required=True,
                type=click.Path(dir_okay=False, path_type=Path))
@build_options
@json_option
@click.option("-q", "--quiet", is_flag=True, help="Print nothing; the exit code says it.")
@click.pass_context
def stale(click_ctx, outputs, as_json, quiet, **options):
    """Exit 0 when every OUT is up to date, 1 (with the reason) when one is stale.

    An output is stale when it is missing, has no build stamp, was built by another vegbake
    version, or any input it read (model, .mtl, textures, leaf set, config) changed, appeared
    or went missing.  Give build options (the same as `vegbake build`) to compare them too;
    with none, the options recorded in the stamp are taken as wanted.
    """
    from ..stamp import stale_reasons

    given = any(click_ctx.get_parameter_source(n) == click.core.ParameterSource.COMMANDLINE
                for n in BUILD_OPTION_NAMES)
    records = []
    for out in outputs:
        wanted = None
        if given:
            fmt = "gltf" if out.suffix.lower() == ".gltf" else "glb"
            wanted = job_from_options(fmt=fmt, stage="stale", **options).options()
        reasons = stale_reasons(out, wanted)
        records.append({"output": str(out), "stale": bool(reasons), "reasons": reasons})
    if as_json:
        emit_json({"outputs": records, "stale": sum(r["stale"] for r in records)})
    elif not quiet:
        for r in records:  # one line per output, the same for one output as for many
            if r["stale"]:
                click.echo(f"{r['output']}: stale: {'; '.join(r['reasons'])}")
            else:
                click.echo(f"{r['output']}: up to date")
    sys.exit(1 if any(r["stale"] for r in records) else 0)
