"""The ``vegbake`` command line: a click group, one module per command."""

from __future__ import annotations

import importlib
import sys

import click

from .. import __version__
from ..errors import VegbakeError

__all__ = ["main", "cli"]

#: command name -> "module:attribute"; imported only when the command runs.
COMMANDS = {
    "batch": "vegbake.cli.batch:batch",
    "build": "vegbake.cli.build:build",
    "example": "vegbake.cli.example:example",
    "inspect": "vegbake.cli.inspect:inspect_cmd",
    "leaf": "vegbake.cli.leaf:leaf",
    "shaders": "vegbake.cli.shaders:shaders_cmd",
    "stale": "vegbake.cli.stale:stale",
    "view": "vegbake.cli.view:view",
}


class LazyGroup(click.Group):
    """A group whose commands are imported on first use (fast ``--help``)."""

    def list_commands(self, ctx):
        return sorted(COMMANDS)

    def get_command(self, ctx, name):
        target = COMMANDS.get(name)
        if target is None:
            return None
        module, attr = target.split(":")
        return getattr(importlib.import_module(module), attr)


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="vegbake")
def cli():
    """Bake generator trees into game-ready glTF with GPU wind and leaf translucency."""


def main(argv=None):
    """Entry point: run the group; a VegbakeError becomes one line and exit code 2."""
    try:
        cli.main(args=argv, prog_name="vegbake", standalone_mode=False)
    except VegbakeError as exc:
        click.echo(f"vegbake: error: {exc.one_line()}", err=True)
        sys.exit(exc.exit_code)
    except click.exceptions.Abort:
        click.echo("vegbake: aborted", err=True)
        sys.exit(130)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        click.echo("vegbake: interrupted", err=True)
        sys.exit(130)
    sys.exit(0)
