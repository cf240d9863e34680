"""Help in sections, and deprecated option spellings that still work.

``build``, ``batch`` and ``stale`` share about 40 options (:mod:`vegbake.cli.buildopts`); a
flat list of them is hard to read, so :class:`SectionedCommand` prints them under headings
(Input, Hierarchy, Wind, Bakes, Levels of detail, Output) the way gltfpack and glTF-Transform
group theirs.  :func:`deprecated_alias` keeps an old option name working, hidden from the help,
with a one-line note on stderr.
"""

from __future__ import annotations

import click

__all__ = ["SectionedCommand", "deprecated_alias", "alias_target"]


class SectionedCommand(click.Command):
    """A command whose ``--help`` lists its options in titled sections.

    Parameters
    ----------
    sections : list of (str, list of str)
        ``(title, [parameter names])`` in the order shown; options not named in any
        section go last, under "Other options" (``-v``, ``-q``, ``--help``...).
    """

    def __init__(self, *args, sections=(), **kwargs):
        super().__init__(*args, **kwargs)
        self.sections = [(title, list(names)) for title, names in sections]

    def format_options(self, ctx, formatter):
        records = {}
        for param in self.get_params(ctx):
            if isinstance(param, click.Argument):  # the usage line shows them
                continue
            rec = param.get_help_record(ctx)
            if rec is not None:
                records[param.name] = rec
        placed = set()
        for title, names in self.sections:
            rows = [records[n] for n in names if n in records and n not in placed]
            placed.update(names)
            if rows:
                with formatter.section(title):
                    formatter.write_dl(rows)
        rest = [rec for name, rec in records.items() if name not in placed]
        if rest:
            with formatter.section("Other options"):
                formatter.write_dl(rest)


def _meta_key(name: str) -> str:
    return f"vegbake.alias.{name}"


def deprecated_alias(old: str, new: str, name: str):
    """A hidden flag ``old`` that sets the flag parameter ``name`` (spelled ``new``) and says,
    in one line on stderr, that ``old`` is deprecated.  The ``new`` option must use
    :func:`alias_target` as its callback."""

    def note(ctx, param, value):
        if value:
            quiet = isinstance(ctx.find_root().obj, dict) and ctx.find_root().obj.get("quiet")
            if not quiet:
                click.echo(f"vegbake: warning: {old} is deprecated, use {new} (same meaning)",
                           err=True)
            ctx.meta[_meta_key(name)] = True
        return value

    return click.option(old, f"_{name}_alias", is_flag=True, hidden=True, expose_value=False,
                        is_eager=True, callback=note)


def alias_target(ctx, param, value):
    """Callback of an option that has a :func:`deprecated_alias`: true when either was given."""
    return bool(value) or bool(ctx.meta.get(_meta_key(param.name)))
