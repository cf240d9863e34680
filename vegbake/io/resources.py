"""Resource URIs of a model: confined to the model's folder tree.

A model names other files: an OBJ its ``mtllib`` files, an MTL its ``map_Kd`` (...) textures,
a glTF its external ``buffers`` and ``images``, a leaf set's ``leaf.json`` its maps.  These
names come from a file that may have been shared by anyone, so a name such as
``../../etc/shadow``, ``/etc/passwd``, ``file:///home/me/.ssh/id_rsa`` or a symbolic link that
leads out of the model's folder would make vegbake open a private file, hash it into the
output's build stamp, list it in the depfile or embed it.

:func:`resolve_resource` is the one place where such a name becomes a path.  It resolves
symbolic links and ``..`` and refuses (one line, naming the file, the material or object and
the URI) a target outside the *root*, the folder of the file the user named on the command
line, unless the user passed ``--allow-outside-resources``.  Remote URIs (``http:`` ...) are
not local files: the function returns ``None`` and the caller skips them (images, which the
loader never reads) or refuses them (buffers, which it must read).
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import re
from pathlib import Path
from urllib.parse import unquote, urlsplit

from ..errors import InputError

__all__ = ["resolve_resource", "inside", "allowing_outside", "read_side_file", "ALLOW_FLAG",
           "MAX_SIDE_FILE_BYTES", "SideFileTooLarge", "OutsideResource"]


class OutsideResource(InputError):
    """A resource name points outside the model's folder."""


class SideFileTooLarge(InputError):
    """A side file (.mtl) is too large to be one."""

#: The command-line flag that lifts the confinement.
ALLOW_FLAG = "--allow-outside-resources"
#: Largest side file (.mtl) read: a material library is a few KB; an ``mtllib`` naming a
#: video or a disk image is refused by name instead of being read whole.
MAX_SIDE_FILE_BYTES = 64 << 20

#: ``--allow-outside-resources`` of the build in progress, for readers deep in the loader
#: that are not passed it (:func:`allowing_outside`).
_ALLOW_OUTSIDE = contextvars.ContextVar("vegbake_allow_outside_resources", default=False)


@contextlib.contextmanager
def allowing_outside(allow: bool):
    """Within the block, :func:`resolve_resource` calls that do not say ``allow_outside``
    take ``allow`` (the loader sets it from ``LoadOptions.allow_outside_resources``)."""
    token = _ALLOW_OUTSIDE.set(bool(allow))
    try:
        yield
    finally:
        _ALLOW_OUTSIDE.reset(token)


def read_side_file(path, *, referrer, what: str = "the material library",
                   stage: str = "load") -> bytes:
    """The bytes of a side file (an .mtl), refused by name past :data:`MAX_SIDE_FILE_BYTES`
    before anything is read.

    Raises
    ------
    SideFileTooLarge
        Too large (one line naming the file and the line that named it).
    OSError
        It cannot be read.
    """
    from .source import read_bytes

    size = os.stat(path).st_size
    if size > MAX_SIDE_FILE_BYTES:
        raise SideFileTooLarge(f"{what} is {size / 2**20:.0f} MiB, more than the "
                         f"{MAX_SIDE_FILE_BYTES >> 20} MiB a material library may have",
                         stage=stage, path=str(path),
                         fix=f"check the mtllib line of {referrer}: it names the wrong file")
    return read_bytes(path, MAX_SIDE_FILE_BYTES + 1, stage=stage)

_SCHEME = re.compile(r"^([A-Za-z][A-Za-z0-9+.\-]+):")


def inside(path, root) -> bool:
    """Whether ``path`` (symbolic links and ``..`` resolved) lies in the folder ``root``."""
    real = os.path.realpath(path)
    top = os.path.realpath(root)
    try:
        return os.path.commonpath([real, top]) == top
    except ValueError:  # different drives
        return False


def resolve_resource(uri: str, *, base, root, referrer, what: str, percent: bool = False,
                     allow_outside: bool | None = None, stage: str = "load",
                     flag: str | None = ALLOW_FLAG) -> Path | None:
    """The local path a resource URI names, confined to ``root``.

    Parameters
    ----------
    uri : str
        The name as the file writes it (an MTL map's file name, a glTF ``uri``).
    base : str or Path
        The folder ``uri`` is relative to (the folder of the file that names it).
    root : str or Path
        The folder every resource must lie in (symbolic links resolved): the folder of the
        model (or leaf set) the user named.
    referrer : str or Path
        The file that names the resource (for the error).
    what : str
        What names it, for the error: ``"material 'bark' map_Kd"``, ``"buffer 0"``.
    percent : bool
        ``uri`` is a URI (glTF): ``%XX`` escapes are decoded and ``file:`` URIs accepted as
        paths.  An MTL or OBJ name is a plain file name (a ``%`` is a ``%``).
    allow_outside : bool, optional
        ``--allow-outside-resources``: accept targets outside ``root``.  ``None``: as set by
        :func:`allowing_outside` (default: refuse).
    stage : str
    flag : str or None
        The option that lifts the confinement in this command, for the fix (``None``: the
        command has none).

    Returns
    -------
    Path or None
        The path (as joined, not resolved, so messages and stamps keep the user's names);
        ``None`` for a remote URI (``http:``, ``https:`` ...), which is not a local file.

    Raises
    ------
    OutsideResource
        The target lies outside ``root`` (also through a symbolic link), is an absolute path
        or a ``file:`` URI, and ``allow_outside`` is false.
    """
    if allow_outside is None:
        allow_outside = _ALLOW_OUTSIDE.get()
    text = str(uri)
    scheme = _SCHEME.match(text)
    if scheme is not None and scheme.group(1).lower() == "file":
        parts = urlsplit(text)
        name = unquote(parts.path)
        if parts.netloc not in ("", "localhost"):
            name = None  # a file on another host: not readable here
    elif scheme is not None and percent:
        return None  # http:, https: ...: not a local file
    else:
        name = unquote(text) if percent else text
    if name is not None and "\0" not in name:
        target = Path(base) / name
        if allow_outside:
            return target
        if not os.path.isabs(name) and scheme is None and inside(target, root):
            return target
    elif allow_outside:
        return None
    raise OutsideResource(f"{what} names {text!r}, which is outside the model's folder "
                     f"{Path(root)}", stage=stage, path=str(referrer),
                     fix="copy the file into that folder and name it by a relative path"
                         + (f", or pass {flag} if you trust this model" if flag else ""))
