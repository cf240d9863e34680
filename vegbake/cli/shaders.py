"""``vegbake shaders OUT/``: the reference shaders, expanded, for other engines."""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import OptionsError
from .common import atomic_write_bytes, emit_json, json_option, verbosity_options

__all__ = ["shaders_cmd"]


@click.command("shaders")
@click.argument("out", type=click.Path(file_okay=False, path_type=Path))
@click.option("--lang", "language", type=click.Choice(["glsl", "wgsl"]), default="glsl",
              show_default=True, help="Shading language.")
@click.option("--target", type=click.Choice(["vulkan", "opengl", "webgl"]), default="vulkan",
              show_default=True,
              help="GLSL flavour: vulkan (separate samplers, set = N), opengl (combined "
                   "samplers, no set =) or webgl (the wind as a GLSL ES 3.00 chunk).")
@click.option("-D", "--define", "defines", multiple=True, metavar="NAME=VALUE",
              help="Template value, e.g. -D POISSON_TAPS=12 (repeatable).  "
                   "[default: the templates' own values]")
@json_option
@verbosity_options
def shaders_cmd(out, language, target, defines, as_json, verbose, quiet):
    """Write every shader stage to OUT/ with its includes and variables expanded."""
    from ..shaders.export import export_shaders, manifest

    values = {}
    for d in defines:
        name, eq, value = d.partition("=")
        if not eq or not name.strip() or not value.strip():
            raise OptionsError(f"--define {d!r} is not NAME=VALUE", stage="shaders",
                               fix="pass e.g. -D POISSON_TAPS=12")
        values[name.strip()] = value.strip()
    if out.exists() and not out.is_dir():
        raise OptionsError("OUT exists and is not a folder", stage="shaders", path=str(out),
                           fix="pass a folder path")
    files = export_shaders(language, target, values)
    for f in files:
        atomic_write_bytes(out / f.name, f.text.encode(), stage="shaders")
    if target != "webgl":  # the webgl chunk is one function, nothing to list
        atomic_write_bytes(out / "shaders.json", manifest(files).encode(), stage="shaders")
    if as_json:
        emit_json({"out": str(out), "language": language, "target": target,
                   "files": [f.name for f in files]})
    elif not quiet:
        click.echo(f"shaders: wrote {len(files)} {language} ({files[0].target if files else target}) "
                   f"files to {out}")
