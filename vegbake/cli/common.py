"""Click options shared by the subcommands (verbosity, --json, --seed, output)."""

from __future__ import annotations

import json

import click

from ..io.files import atomic_write_bytes
from ..pipeline import Context

__all__ = ["verbosity_options", "json_option", "seed_option", "make_context", "emit_json",
           "atomic_write_bytes"]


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


def make_context(verbose: int, quiet: bool, seed: int = 0, as_json: bool = False) -> Context:
    """A pipeline context from the shared options (progress off with -q or --json)."""
    verbosity = 0 if quiet else 1 + verbose
    return Context(seed=seed, verbosity=verbosity, progress=not (quiet or as_json))


def emit_json(report: dict) -> None:
    click.echo(json.dumps(report, indent=2, sort_keys=True, default=float))
