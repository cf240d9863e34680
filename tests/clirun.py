"""Run the vegbake CLI in-process and capture what it prints (tests only)."""

from __future__ import annotations

import contextlib
import io


def run_cli(args):
    """``(exit code, stdout, stderr)`` of ``vegbake ARGS`` run through :func:`vegbake.cli.main`."""
    from vegbake.cli import main

    err, out = io.StringIO(), io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            main(list(args))
            code = 0
        except SystemExit as exc:
            code = exc.code
    return code, out.getvalue(), err.getvalue()
