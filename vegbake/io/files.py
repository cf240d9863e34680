"""Writing files atomically: temporary files beside the targets, then renames.

A failed or interrupted write never leaves a partial output file or a temporary file:
every target is first written to a hidden temporary file in its own directory; only when
all of them are complete are they renamed into place, with SIGINT/SIGTERM/SIGHUP held
back for the few microseconds of the renames so a set of files (``.gltf`` + ``.bin``)
lands whole or not at all.  An interrupt before that point removes the temporaries.

Two processes writing the same set of several files (two builds of one ``.gltf``) take an
exclusive ``flock`` on the targets' directory for their renames, so the set on disk is always
one writer's ``.gltf`` with that writer's ``.bin``, never a mix (no lock file is left
behind).  A single file needs no lock: its rename is atomic.

Temporary names are short whatever the target's name (a legal 255-byte name stays
legal): ``.{name}.{random}.tmp`` with names over :data:`_SHORT` bytes cut and suffixed with
a hash (:func:`temp_prefix`).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import signal
import tempfile
import threading
from pathlib import Path

from ..errors import ExportError

__all__ = ["atomic_write_bytes", "atomic_write_files", "cannot_write", "TEMP_PREFIX", "temp_prefix",
           "temp_glob", "directory_lock"]

#: Temporary files are ``.{name}.{random}.tmp`` beside their target.
TEMP_PREFIX = "."
#: Longest target name (bytes) used whole in a temporary name.
_SHORT = 64


def temp_prefix(path) -> str:
    """``.{name}.`` for a target, with a name longer than :data:`_SHORT` bytes cut to 40
    bytes plus ``~`` and 8 hex digits of its sha1 (the temporary stays under 100 bytes)."""
    name = Path(path).name
    raw = os.fsencode(name)
    if len(raw) > _SHORT:
        head = raw[:40].decode("utf-8", "ignore")  # whole characters only
        name = f"{head}~{hashlib.sha1(raw).hexdigest()[:8]}"
    return f"{TEMP_PREFIX}{name}."


def temp_glob(path) -> str:
    """The glob pattern of the temporary files of target ``path`` (in its directory)."""
    import glob

    return glob.escape(temp_prefix(path)) + "*.tmp"


@contextlib.contextmanager
def directory_lock(paths):
    """Hold an exclusive ``flock`` on each distinct parent directory of ``paths`` (sorted,
    so two writers never deadlock).  Where the file system cannot lock a directory, the
    block runs unlocked."""
    try:
        import fcntl
    except ImportError:  # not POSIX
        yield
        return
    fds = []
    try:
        for d in sorted({os.path.realpath(Path(p).parent) for p in paths}):
            try:
                fd = os.open(d, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0)
                             | getattr(os, "O_CLOEXEC", 0))
            except OSError:
                continue
            fds.append(fd)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX)
            except OSError:
                pass
        yield
    finally:
        for fd in fds:
            os.close(fd)  # closing releases the lock

_HELD = tuple(s for s in (getattr(signal, n, None) for n in ("SIGINT", "SIGTERM", "SIGHUP"))
              if s is not None)


@contextlib.contextmanager
def _signals_held():
    """Hold back SIGINT/SIGTERM/SIGHUP: recorded while the block runs, raised again after it.

    A process-directed signal may be taken by any thread that does not block it (the AO
    casters, the progress timer), and Python runs its handler in the main thread at the next
    bytecode, so masking the main thread alone does not hold it (measured: the rename case of
    tests/test_signals.py lost the output in 3 of 4 runs that way). Swapping the Python-level
    handlers for a recorder holds the signal whichever thread takes it.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list = []
    old = {}
    for sig in _HELD:
        handler = signal.getsignal(sig)
        if handler is None:  # installed outside Python: leave it alone
            continue
        old[sig] = handler
        signal.signal(sig, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
        for sig in dict.fromkeys(pending):
            signal.raise_signal(sig)


def _temp_for(path: Path, data: bytes) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=temp_prefix(path), suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual file mode
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return tmp


def atomic_write_files(files: dict, *, stage: str = "export") -> None:
    """Write ``{path: bytes}`` so that either every file is replaced or none is.

    The renames run in reverse order of ``files`` (side files such as the ``.bin`` before
    the ``.gltf`` that names them) with the interrupt signals held and the targets'
    directories locked (:func:`directory_lock`) against another writer of the same set.

    Raises
    ------
    ExportError
        A target cannot be written (one line); nothing was replaced.
    """
    temps: list = []
    current = None
    try:
        for path, data in files.items():
            current = Path(path)
            temps.append((_temp_for(current, data), current))
        # a set of files (.gltf + .bin) is renamed under the folder's lock, so another writer
        # of the same set cannot interleave; one file's rename is atomic by itself and takes
        # no lock (batch workers writing .glb files into one folder never wait on each other)
        lock = directory_lock([p for _, p in temps]) if len(temps) > 1 else contextlib.nullcontext()
        with lock, _signals_held():
            for tmp, path in reversed(temps):
                current = path
                os.replace(tmp, path)
    except BaseException as exc:
        for tmp, _ in temps:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        if isinstance(exc, OSError):
            raise cannot_write(exc, current, stage) from None
        raise


def cannot_write(exc: OSError, path, stage: str = "export") -> ExportError:
    """The one-line error for an output ``path`` the OS refused (``exc``): problem and fix."""
    import errno

    code = errno.errorcode.get(exc.errno or 0)
    fix = ("choose an output on a writable file system" if exc.errno == errno.EROFS
           else "choose a writable output path")
    return ExportError(f"cannot write ({exc.strerror or exc}{f', {code}' if code else ''})",
                       stage=stage, path=str(path), fix=fix)


def atomic_write_bytes(path, data: bytes, *, stage: str = "export") -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    atomic_write_files({Path(path): data}, stage=stage)
