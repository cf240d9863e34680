"""Click options shared by the subcommands (verbosity, --json, --seed, output)."""

from __future__ import annotations

import json

import click

from ..io.files import atomic_write_bytes
from ..pipeline import Context

__all__ = ["Real", "verbosity_options", "json_option", "seed_option", "cache_options",
           "make_context", "emit_json", "atomic_write_bytes", "require_built"]

#: What ``vegbake build`` reads and the other commands do not (vegbake.io.load.FORMATS).
SOURCE_ONLY = (".obj", ".ply", ".fbx")


def require_built(path, stage: str, command: str) -> None:
    """Refuse a source model given to a command that reads what ``vegbake build`` wrote.

    ``vegbake view tree.obj`` used to say the OBJ was "not a readable glTF file" and to
    "re-export" it; the fix a new user needs is the build.

    Parameters
    ----------
    path : path-like
        The command's argument.
    stage : str
        The error's stage (the command's name).
    command : str
        The command line to show after the build, with ``{glb}`` for the built file.
    """
    from pathlib import Path

    from ..errors import OptionsError

    p = Path(path)
    if p.suffix.lower() in SOURCE_ONLY:
        glb = p.with_suffix(".glb").name
        raise OptionsError(f"{p.suffix.lower()[1:].upper()} is a source model; `vegbake "
                           f"{stage}` reads the .glb that `vegbake build` writes",
                           stage=stage, path=str(p),
                           fix=f"build it first: `vegbake build {p.name} -o {glb}`, then "
                               f"`{command.format(glb=glb)}`")


class Real(click.ParamType):
    """A float option checked against :data:`vegbake.validate.FLOAT_LIMITS` (finite, in range)
    when it is parsed: ``--screen-height inf`` is a usage error, not an OverflowError."""

    name = "float"

    def __init__(self, flag: str):
        self.flag = flag

    def convert(self, value, param, ctx):
        from ..validate import FLOAT_LIMITS, real_problem

        if isinstance(value, float):
            number = value
        else:
            try:
                number = float(value)
            except (TypeError, ValueError):
                self.fail(f"{value!r} is not a number", param, ctx)
        problem = real_problem(self.flag, number, None if isinstance(value, float) else str(value))
        if problem is not None:
            self.fail(f"{problem} (e.g. {FLOAT_LIMITS[self.flag][2]})", param, ctx)
        return number


def verbosity_options(f):
    """``-v`` (repeatable) and ``-q``."""
    f = click.option("-q", "--quiet", is_flag=True, help="Print only errors.")(f)
    f = click.option("-v", "--verbose", count=True, help="More detail (repeat for more).")(f)
    return f


def json_option(f):
    return click.option("--json", "as_json", is_flag=True,
                        help="Print a machine-readable JSON report on stdout.")(f)


def seed_option(f):
    return click.option("--seed", type=int, default=0, show_default=True,
                        help="Seed for every random choice (same seed, same bytes).")(f)


def cache_options(f):
    """``--cache-dir DIR`` and ``--no-cache`` (vegbake/cache.py)."""
    f = click.option("--no-cache", is_flag=True,
                     help="Bake the procedural leaf set afresh instead of reading it from the "
                          "cache (the bytes are the same either way).")(f)
    f = click.option("--cache-dir", type=click.Path(file_okay=False), default=None,
                     help="Where bakes that depend only on the options (the procedural leaf "
                          "set) are kept between builds, bounded to 512 MB.  [default: "
                          "$VEGBAKE_CACHE_DIR, else $XDG_CACHE_HOME/vegbake, else "
                          "~/.cache/vegbake]")(f)
    return f


def make_context(verbose: int, quiet: bool, seed: int = 0, as_json: bool = False, *,
                 cache_dir=None, cache: bool = False) -> Context:
    """A pipeline context from the shared options (progress off with -q or --json);
    ``cache`` opens the bake cache at ``cache_dir`` (or the default one)."""
    from ..cache import open_cache

    verbosity = 0 if quiet else 1 + verbose
    return Context(seed=seed, verbosity=verbosity, progress=not (quiet or as_json),
                   cache=open_cache(cache_dir, enabled=cache))


def emit_json(report: dict) -> None:
    click.echo(json.dumps(report, indent=2, sort_keys=True, default=float))
