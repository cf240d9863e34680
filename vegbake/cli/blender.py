"""``vegbake blender tree.glb -o tree.blend``: a .blend whose tree sways on playback."""

from __future__ import annotations

import time
from pathlib import Path

import click

from ..errors import OptionsError
from .common import emit_json, json_option, require_built, verbosity_options

__all__ = ["blender_cmd"]


@click.command("blender")
@click.argument("tree", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", "out", type=click.Path(dir_okay=False, path_type=Path),
              help="The .blend to write.  [default: TREE with .blend]")
@click.option("--strength", type=click.FloatRange(0.0, 10.0),
              help="The modifier's Strength.  [default: the file's]")
@click.option("--direction", type=click.FloatRange(-360.0, 360.0),
              help="The modifier's Direction, degrees about the up axis (0 = +X, 90 = "
                   "Blender's +Y, glTF's -Z).  [default: the file's]")
@click.option("--addon", "addon", type=click.Path(dir_okay=False, path_type=Path),
              help="Write the Blender add-on (vegbake_wind.zip: Preferences > Add-ons > "
                   "Install from Disk) to this path instead, for trees you import yourself.  "
                   "[default: none, write the .blend]")
@json_option
@verbosity_options
def blender_cmd(tree, out, strength, direction, addon, as_json, verbose, quiet):
    """Import TREE (a vegbake .glb) into Blender 4.2 and save a .blend in which the tree sways
    when the timeline plays (a Geometry Nodes modifier "vegbake wind" with Strength, Direction
    and Time Offset inputs)."""
    from ..blender import make_blend, write_addon_zip

    if addon is not None:
        if tree is not None:
            raise OptionsError("--addon writes the add-on only; it takes no TREE", stage="blender",
                               fix="run `vegbake blender --addon vegbake_wind.zip` on its own")
        if addon.suffix.lower() != ".zip":
            raise OptionsError("the add-on is a .zip", stage="blender", path=str(addon),
                               fix="pass e.g. --addon vegbake_wind.zip")
        if not addon.resolve().parent.is_dir():
            raise OptionsError("the add-on's folder does not exist", stage="blender",
                               path=str(addon), fix="create the folder first")
        n = write_addon_zip(addon)
        if as_json:
            emit_json({"addon": str(addon), "files": n})
        elif not quiet:
            click.echo(f"blender: wrote the add-on {addon} ({n} files); install it in Blender "
                       "4.2+ from Preferences > Add-ons > Install from Disk")
        return
    if tree is None:
        raise OptionsError("no TREE given", stage="blender",
                           fix="pass a vegbake .glb: `vegbake blender tree.glb -o tree.blend`")
    require_built(tree, "blender", "vegbake blender {glb}")
    out = out if out is not None else tree.with_suffix(".blend")
    t0 = time.perf_counter()
    report = make_blend(tree, out, strength, direction)
    seconds = time.perf_counter() - t0
    if as_json:
        emit_json({"tree": str(tree), "out": str(out), "seconds": round(seconds, 3), **report})
    elif not quiet:
        click.echo(f"blender: wrote {out} ({report['vertices']} vertices, "
                   f"{report['leaf_vertices']} on leaves, {report['nodes']} wind nodes; "
                   f"Blender {report['blender']}, {seconds:.1f} s)")
