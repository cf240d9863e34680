"""``vegbake check tree.glb``: worst child-base gap and stretch in strong wind, with limits."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from .common import Real, emit_json, json_option, make_context, require_built, verbosity_options

__all__ = ["check"]


@click.command("check")
@click.argument("path", type=click.Path(path_type=Path))
@click.option("--strength", type=Real("--strength"), default=3.0, show_default=True,
              help="Wind strength of the test (1 is the default breeze).")
@click.option("--seconds", type=Real("--seconds"), default=20.0, show_default=True,
              help="Time span sampled.")
@click.option("--steps", type=int, default=21, show_default=True,
              help="Times sampled in the span.")
@click.option("--max-gap", type=Real("--max-gap"), default=0.1, show_default=True,
              help="Limit of a child's base gap from its parent's surface, % of the tree height.")
@click.option("--max-stretch", type=Real("--max-stretch"), default=5.0, show_default=True,
              help="Limit of a branch's length change, %.")
@click.option("--max-edge", type=float, default=5.0, show_default=True,
              help="Limit of any bark edge's length change, %.")
@verbosity_options
@json_option
def check(path, strength, seconds, steps, max_gap, max_stretch, max_edge, verbose, quiet,
          as_json):
    """Animate a baked tree in strong wind: report the worst child-base gap (per junction
    kind), the worst branch stretch, the worst bark edge length change (which branch, where,
    when) and every stem's base; exit 1 above the limits or on a floating root."""
    require_built(path, "check", "vegbake check {glb}")
    from ..check import CheckOptions, check_file

    ctx = make_context(verbose, quiet, as_json=as_json)
    opts = CheckOptions(strength=strength, seconds=seconds, steps=steps,
                        max_gap=max_gap / 100.0, max_stretch=max_stretch / 100.0,
                        max_edge=max_edge / 100.0)
    rep = check_file(path, opts, ctx)
    if as_json:
        emit_json(rep)
    elif not quiet:
        g, s = rep["gap"], rep["stretch"]

        def at(p):
            return "(" + ", ".join(f"{round(x, 3) + 0.0:.3f}" for x in p) + ")"  # no "-0.000"

        click.echo(f"{rep['file']}: {rep['branches']} branches, strength {rep['strength']:g}, "
                   f"{rep['steps']} times in [{rep['times'][0]:g}, {rep['times'][1]:g}] s")
        click.echo(f"  child-base gap: worst {100 * g['worst']:.4f} % of the height "
                   f"(limit {100 * g['limit']:g} %) on branch {g['branch']} (parent {g['parent']}) "
                   f"at {at(g['where'])}, t = {g['time']:.2f} s; {g['over']} over the limit"
                   f" -- {'ok' if g['ok'] else 'FAIL'}")
        click.echo(f"  stretch: worst {100 * s['worst']:.2f} % (limit {100 * s['limit']:g} %) "
                   f"on branch {s['branch']} from {at(s['where'])}, t = {s['time']:.2f} s; "
                   f"{s['over']} over the limit -- {'ok' if s['ok'] else 'FAIL'}")
        for kind, j in rep["junctions"].items():
            click.echo(f"    {kind} junctions: {j['count']}, worst gap {100 * j['worst']:.4f} % on "
                       f"branch {j['branch']} (parent {j['parent']}) at {at(j['where'])}"
                       f" -- {'ok' if j['ok'] else 'FAIL'}")
        e = rep["edges"]
        click.echo(f"  bark edges: {e['count']:,}, worst length change {100 * e['worst']:.2f} % "
                   f"(limit {100 * e['limit']:g} %) on branch {e['branch']} at {at(e['where'])}, "
                   f"t = {e['time']:.2f} s; {e['over']} over the limit"
                   f" -- {'ok' if e['ok'] else 'FAIL'}")
        wl = rep["welds"]
        click.echo(f"  welded points: {wl['count']:,}, worst gap {100 * wl['worst']:.4f} % of the "
                   f"height (limit {100 * wl['limit']:g} %) on branch {wl['branch']} at "
                   f"{at(wl['where'])}, t = {wl['time']:.2f} s; {wl['over']} over the limit"
                   f" -- {'ok' if wl['ok'] else 'FAIL'}")
        r = rep["roots"]
        click.echo(f"  stems: {r['stems']}, {r['floating']} floating"
                   f" -- {'ok' if r['ok'] else 'FAIL'}")
        for x in r["list"]:
            if x["floating"] or verbose:
                click.echo(f"    stem base at {at(x['at'])}, {x['height']:.3f} m above the lowest "
                           f"bark point (tolerance {x['tolerance']:.3f} m)"
                           + (" -- FLOATING ROOT" if x["floating"] else ""))
    if not rep["ok"]:
        sys.exit(1)
