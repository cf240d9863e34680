"""``vegbake shaders OUT/``: the reference shaders, expanded, for other engines."""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import OptionsError
from .common import emit_json, json_option, verbosity_options

__all__ = ["shaders_cmd"]


@click.command("shaders")
@click.argument("out", type=click.Path(file_okay=False, path_type=Path))
@click.option("--lang", "language", type=click.Choice(["glsl", "wgsl", "hlsl", "js"]),
              default="glsl", show_default=True,
              help="Shading language (hlsl: the wind and leaf translucency as includes for "
                   "Unreal custom nodes and Unity Shader Graph; js: the wind as a float64 "
                   "JavaScript module, js/wind.mjs).")
@click.option("--target", type=click.Choice(["vulkan", "opengl", "webgl"]), default="vulkan",
              show_default=True,
              help="GLSL flavour: vulkan (separate samplers, set = N), opengl (combined "
                   "samplers, no set =) or webgl (the wind as a GLSL ES 3.00 chunk).")
@click.option("-D", "--define", "defines", multiple=True, metavar="NAME=VALUE",
              help="Template value, e.g. -D POISSON_TAPS=12 (repeatable).  "
                   "[default: the templates' own values]")
@click.option("--force", is_flag=True,
              help="Overwrite files in OUT that vegbake did not write (a shader of the same "
                   "name you edited, say).")
@json_option
@verbosity_options
def shaders_cmd(out, language, target, defines, force, as_json, verbose, quiet):
    """Write every shader stage to OUT/ with its includes and variables expanded."""
    from ..io.files import atomic_write_files
    from ..io.outputs import check_outputs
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
    data = {out / f.name: f.text.encode() for f in files}
    if target != "webgl" and language != "js":  # one file each, nothing to list
        data[out / "shaders.json"] = manifest(files).encode()
    # a file of the same name that vegbake did not write (the user's own bark.frag) is
    # refused before anything is written; then every file lands, or none
    check_outputs(list(data), [], force=force, stage="shaders")
    atomic_write_files(data, stage="shaders")
    if as_json:
        emit_json({"out": str(out), "language": language, "target": target,
                   "files": [f.name for f in files]})
    elif not quiet:
        click.echo(f"shaders: wrote {len(files)} {language} ({files[0].target if files else target}) "
                   f"files to {out}")
