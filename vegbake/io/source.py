"""What every format reader hands to the mesh builder, and safe reading of input files.

A reader turns a file into a :class:`Source`: flat position/uv/normal arrays and a list of
:class:`Part` (one object/material piece as indexed triangle corners).  :func:`read_bytes`
is the only way readers touch the disk: it refuses FIFOs, devices, directories and
symlink loops with one line instead of blocking or raising a traceback.
"""

from __future__ import annotations

import errno
import os
import stat
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError

__all__ = ["STAGE", "FIX_FORMAT", "Part", "Source", "read_bytes", "check_regular_file",
           "short", "stack"]

STAGE = "load"
FIX_FORMAT = "export the tree as OBJ, glTF/GLB, FBX or PLY"


@dataclass(eq=False)
class Part:
    """One object/material piece of the source file, as indexed corners.

    ``corners`` is (t, 3, 3) int64: per triangle corner the (position, uv, normal)
    row in the source arrays, -1 where the file gives no uv or normal.
    """

    name: str
    material: str
    corners: np.ndarray
    aliases: tuple = ()


@dataclass
class Source:
    """What a format reader hands to the builder."""

    positions: np.ndarray
    uvs: np.ndarray
    normals: np.ndarray
    parts: list
    objects: list  # every object name found, in file order (faceless ones included)
    counts: dict = field(default_factory=dict)
    single_mesh: bool = False  # PLY: everything is the trunk
    #: ``{name: vegbake.materials.Material}`` the file (or its .mtl) defines
    materials: dict = field(default_factory=dict)
    #: (3, 3) rotation the file declares from its coordinates to +Y up (row vectors:
    #: ``p @ frame.T``), or None where the format declares none (OBJ, PLY).
    frame: np.ndarray | None = None
    #: The declared up axis of the file's coordinates ("Y", "Z", "-Z" ...), or None.
    declared_up: str | None = None
    #: Metres per file unit the file declares (FBX UnitScaleFactor / 100; 1 otherwise).
    unit_m: float = 1.0


def short(exc: BaseException) -> str:
    """An exception's text on one line, at most 120 characters."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 120 else text[:117] + "..."


def stack(arrays: list, width: int) -> np.ndarray:
    """Concatenate (n_i, width) arrays; (0, width) when there are none."""
    return np.concatenate(arrays) if arrays else np.zeros((0, width))


def _kind(mode: int) -> str | None:
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "is a directory, not a file"
    if stat.S_ISFIFO(mode):
        return "is a FIFO (named pipe), not a regular file"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "is a device, not a regular file"
    if stat.S_ISSOCK(mode):
        return "is a socket, not a regular file"
    return "is not a regular file"


def _os_error(exc: OSError, name: str, stage: str) -> InputError:
    if exc.errno == errno.ENOENT:
        return InputError("file not found", stage=stage, path=name, fix="check the path")
    if exc.errno == errno.ELOOP:
        return InputError("is a symlink loop (too many levels of symbolic links)", stage=stage,
                          path=name, fix="point the link at a real file")
    if exc.errno in (errno.EACCES, errno.EPERM):
        return InputError("cannot read the file (permission denied)", stage=stage, path=name,
                          fix="check the file permissions")
    if exc.errno == errno.EISDIR:
        return InputError("is a directory, not a file", stage=stage, path=name,
                          fix="pass the file inside it")
    if exc.errno == errno.ENAMETOOLONG:
        return InputError("file name too long", stage=stage, path=name[:80] + "...",
                          fix="use a shorter path")
    return InputError(f"cannot read the file ({exc.strerror or short(exc)})", stage=stage,
                      path=name, fix="check the file")


def check_regular_file(path, stage: str = STAGE, fix: str = "pass a regular file") -> None:
    """Raise :class:`InputError` unless ``path`` is an existing regular file (links followed)."""
    name = str(path)
    try:
        mode = os.stat(path).st_mode
    except OSError as exc:
        raise _os_error(exc, name, stage) from None
    except ValueError:  # embedded NUL byte
        raise InputError("invalid file name", stage=stage, path=repr(name),
                         fix="check the path") from None
    problem = _kind(mode)
    if problem:
        raise InputError(problem, stage=stage, path=name, fix=fix)


def read_bytes(path, size: int = -1, *, stage: str = STAGE) -> bytes:
    """The bytes of a regular file (at most ``size``); anything else is one-line :class:`InputError`.

    The file is opened non-blocking and checked with ``fstat`` before reading, so a FIFO
    or device never blocks.
    """
    name = str(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise _os_error(exc, name, stage) from None
    except ValueError:
        raise InputError("invalid file name", stage=stage, path=repr(name),
                         fix="check the path") from None
    try:
        problem = _kind(os.fstat(fd).st_mode)
        if problem:
            raise InputError(problem, stage=stage, path=name, fix="pass a regular file")
        with os.fdopen(fd, "rb", closefd=False) as fh:
            return fh.read(size)
    except OSError as exc:
        if isinstance(exc, InputError):
            raise
        raise _os_error(exc, name, stage) from None
    finally:
        os.close(fd)
