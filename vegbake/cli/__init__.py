"""The ``vegbake`` command line: a click group, one module per command."""

from __future__ import annotations

import os
import signal
import sys
import threading


def _leave_at_once(signum, frame):  # pragma: no cover - runs in a child process
    """Ctrl-C (SIGTERM, SIGHUP) while vegbake's own modules import: nothing to clean up yet."""
    try:
        os.write(2, f"vegbake: interrupted ({signal.Signals(signum).name})\n".encode())
    finally:
        os._exit(128 + signum)


_SIGNAL_NAMES = ("SIGINT", "SIGTERM", "SIGHUP")


def _install_early_handlers() -> None:
    """Before the first heavy import (click), when this process is the ``vegbake`` command
    (the console script or ``python -m vegbake``): an interrupt while importing used to print
    a KeyboardInterrupt traceback, since :func:`main` installs its handlers only once called.
    Dispositions someone set on purpose (``nohup``'s ignored SIGHUP) are kept."""
    argv0 = (sys.argv[0] if sys.argv else "").replace("\\", "/")
    if not (os.path.basename(argv0).startswith("vegbake")
            or argv0.endswith("vegbake/__main__.py")):
        return  # imported by another program (tests, a library user): main() installs them
    if threading.current_thread() is not threading.main_thread():
        return
    for name in _SIGNAL_NAMES:
        sig = getattr(signal, name, None)
        if sig is not None and signal.getsignal(sig) in (signal.SIG_DFL,
                                                         signal.default_int_handler, None):
            signal.signal(sig, _leave_at_once)


_install_early_handlers()

import importlib  # noqa: E402 - after the handlers, on purpose

import click  # noqa: E402

from .. import __version__  # noqa: E402
from ..errors import VegbakeError
from ..quiet import capture_python_warnings

__all__ = ["main", "cli"]

#: command name -> "module:attribute"; imported only when the command runs.
COMMANDS = {
    "batch": "vegbake.cli.batch:batch",
    "blender": "vegbake.cli.blender:blender_cmd",
    "build": "vegbake.cli.build:build",
    "check": "vegbake.cli.check:check",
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


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"],
                                             "show_default": True})
@click.version_option(__version__, "--version", prog_name="vegbake")
def cli():
    """Bake generator trees into game-ready glTF with GPU wind and leaf translucency."""


class Interrupted(BaseException):
    """SIGINT, SIGTERM or SIGHUP arrived: unwinds like KeyboardInterrupt (temporary files removed)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


_INTERRUPT_CODES = frozenset(128 + getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP")
                             if hasattr(signal, n))


def _raise_interrupted(signum, frame):
    raise Interrupted(signum)


def _install_signal_handlers() -> None:
    """SIGINT/SIGTERM/SIGHUP raise :class:`Interrupted` so every ``finally`` and temp-file
    cleanup runs (not KeyboardInterrupt, which click turns into a blank line and "Aborted")."""
    if threading.current_thread() is not threading.main_thread():
        return
    for name in _SIGNAL_NAMES:
        sig = getattr(signal, name, None)
        if sig is not None and signal.getsignal(sig) in (signal.SIG_DFL, signal.default_int_handler,
                                                         None, _leave_at_once):
            signal.signal(sig, _raise_interrupted)


def _usage_line(exc: click.ClickException) -> str:
    """A click error as one line: what is wrong and where to look."""
    msg = " ".join(exc.format_message().split()).rstrip(".")
    ctx = getattr(exc, "ctx", None)
    if isinstance(exc, click.UsageError) and ctx is not None:
        return f"{ctx.command_path}: {msg}; see '{ctx.command_path} --help'"
    return msg


def main(argv=None):
    """Entry point: run the group; every failure is one ``vegbake: ...`` line on stderr.

    A :class:`VegbakeError` or a click usage error exits 2, an interrupt (Ctrl-C, SIGTERM,
    SIGHUP) exits 128 + the signal number after removing temporary files.  Python warnings
    raised while running are counted and printed as ``vegbake: warning:`` lines (unless
    ``-q``), or left to Python when it was started with ``-W``/``PYTHONWARNINGS``.
    """
    _install_signal_handlers()
    args = sys.argv[1:] if argv is None else list(argv)
    quiet = any(a in ("-q", "--quiet") for a in args)
    with capture_python_warnings() as caught:
        code = _run(args, quiet)
    if not quiet and code not in _INTERRUPT_CODES:  # an interrupt is one line, nothing more
        for line in caught.lines():
            click.echo(line, err=True)
    if argv is None and code in _INTERRUPT_CODES:
        # The command line was interrupted: every temporary file is gone and every output is
        # whole or absent. Leave without the interpreter's teardown, which, with a bake's native
        # objects (Embree scenes, OpenImageIO buffers) still held by the unwound frames, could
        # crash (SIGSEGV, 1 of 3 CI runs of test_sigterm_from_outside_at_random_times).
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:  # noqa: BLE001 - a closed pipe must not change the exit code
                pass
        os._exit(code)
    if argv is None:
        _leave(code)
    sys.exit(code)


def _leave(code: int) -> None:
    """End the console command with ``code`` without the interpreter's teardown (freeing some
    700 modules and the build's arrays: 0.05-0.1 s of every ``vegbake build``, docs/bench.md).

    Every output is written and closed by now; the ``atexit`` handlers still run (temporary
    folders' finalizers, Dask's), and the streams are flushed.  The normal exit is kept where
    it could matter: another non-daemon thread still running (the interpreter would wait for
    it), Python started with ``-W``/``PYTHONWARNINGS`` (warnings raised while tearing down,
    ResourceWarning, are then wanted), or a stream that cannot be flushed (a closed pipe: the
    interpreter reports it as before)."""
    import atexit

    if sys.warnoptions or any(t.is_alive() and not t.daemon for t in threading.enumerate()
                              if t is not threading.main_thread()):
        return
    atexit._run_exitfuncs()
    try:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
    except Exception:  # noqa: BLE001 - left to the interpreter's own exit
        return
    os._exit(code)


def _run(args, quiet: bool = False) -> int:
    try:
        cli.main(args=args, prog_name="vegbake", standalone_mode=False, obj={"quiet": quiet})
    except VegbakeError as exc:
        click.echo(f"vegbake: error: {exc.one_line()}", err=True)
        return exc.exit_code
    except click.exceptions.Abort:  # a KeyboardInterrupt click caught first
        click.echo("vegbake: interrupted (SIGINT)", err=True)
        return 130
    except click.exceptions.NoArgsIsHelpError as exc:  # bare `vegbake` or group: its help
        click.echo(exc.ctx.get_help() if exc.ctx is not None else exc.format_message())
        return 0
    except click.ClickException as exc:
        click.echo(f"vegbake: error: {_usage_line(exc)}", err=True)
        return 2 if exc.exit_code in (1, 2) else exc.exit_code
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except KeyboardInterrupt:
        click.echo("vegbake: interrupted (SIGINT)", err=True)
        return 130
    except Interrupted as exc:
        name = signal.Signals(exc.signum).name
        click.echo(f"vegbake: interrupted ({name})", err=True)
        return 128 + exc.signum
    except BrokenPipeError:
        return 141
    except MemoryError as exc:  # outside a stage (a stage's is an OutOfMemoryError above)
        detail = " ".join(str(exc).split())[:160]
        command = next((a for a in args if not a.startswith("-")), "")
        click.echo(f"vegbake: error: {command + ': ' if command else ''}out of memory"
                   f"{f' ({detail})' if detail else ''}; use smaller sizes (see 'vegbake "
                   f"{command + ' ' if command else ''}--help') or a machine with more memory",
                   err=True)
        return 2
    except RecursionError:  # a reader without its own check met deeply nested input
        click.echo("vegbake: error: an input is nested too deeply to read (deep JSON or TOML); "
                   "check the files given, or report the command line", err=True)
        return 2
    return 0
