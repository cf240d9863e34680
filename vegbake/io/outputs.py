"""Output-path safety: the format from the extension, and never overwriting a user's file.

A build writes the output, the files derived from it (the ``.bin`` of ``--format gltf``)
and an optional depfile.  :func:`check_outputs` refuses, before any work, a target that

- is one of the build's inputs (the model, its side files, the config, the leaf set);
- is a directory, FIFO, device or symlink;
- exists and was not written by vegbake (unless ``force``).

vegbake's own files are recognised by content: a ``.glb``/``.gltf`` whose
``asset.generator`` starts with ``vegbake``; a ``.bin`` named by such a ``.gltf`` beside it;
a depfile whose first rule targets the output.  So re-running a build (or ``make``)
replaces its previous output without ``--force``.
"""

from __future__ import annotations

import os
import stat
import struct
from pathlib import Path

from ..errors import OptionsError
from .inputs import gltf_json

__all__ = ["output_format", "check_outputs", "written_by_vegbake", "OUTPUT_SUFFIXES"]

#: Output extension -> format.
OUTPUT_SUFFIXES = {".glb": "glb", ".gltf": "gltf"}
_MAX_JSON = 64 << 20


def output_format(output: Path | None, fmt: str | None, stage: str = "build") -> str:
    """The output format: ``--format`` and the ``-o`` extension must agree.

    Without ``-o`` the format is ``fmt`` (default glb); without ``--format`` the
    extension decides.  ``-o x.glb --format gltf`` is refused, as is an extension that is
    neither ``.glb`` nor ``.gltf``.
    """
    if output is None:
        return fmt or "glb"
    suffix = Path(output).suffix.lower()
    by_ext = OUTPUT_SUFFIXES.get(suffix)
    if by_ext is None:
        want = fmt or "glb"
        raise OptionsError(f"output extension {suffix or '(none)'!r} is not .glb or .gltf",
                           stage=stage, path=str(output),
                           fix=f"pass -o {Path(output).with_suffix('.' + want).name}")
    if fmt is not None and fmt != by_ext:
        raise OptionsError(f"--format {fmt} does not match the output extension {suffix}",
                           stage=stage, path=str(output),
                           fix=f"pass -o {Path(output).with_suffix('.' + fmt).name} or drop "
                               "--format (the extension decides)")
    return by_ext


def _vegbake_doc(path: Path) -> dict | None:
    """The glTF JSON of ``path`` if vegbake wrote it (``asset.generator``), else None."""
    try:
        doc = gltf_json(path, max_bytes=_MAX_JSON)
    except (OSError, ValueError, UnicodeDecodeError, struct.error):
        return None
    asset = doc.get("asset")
    gen = asset.get("generator") if isinstance(asset, dict) else None
    return doc if isinstance(gen, str) and gen.startswith("vegbake") else None


def _bin_of_vegbake_gltf(path: Path) -> bool:
    gltf = path.with_suffix(".gltf")
    doc = _vegbake_doc(gltf) if gltf.is_file() else None
    buffers = doc.get("buffers", []) if doc else []
    return isinstance(buffers, list) and any(isinstance(b, dict) and b.get("uri") == path.name
                                             for b in buffers)


def _depfile_of(path: Path, output: Path | None) -> bool:
    try:
        with open(path, "rb") as fh:
            first = fh.read(4096).decode("utf-8").split("\n", 1)[0]
    except (OSError, UnicodeDecodeError):
        return False
    targets = first.split(":", 1)[0].replace("\\ ", "\0").split()
    names = {Path(t.replace("\0", " ").replace("$$", "$")).name for t in targets}
    return output is not None and ":" in first and Path(output).name in names


def written_by_vegbake(path, output=None) -> bool:
    """Whether the existing file ``path`` is one vegbake wrote (see the module docstring)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".glb", ".gltf"):
        return _vegbake_doc(path) is not None
    if suffix == ".bin":
        return _bin_of_vegbake_gltf(path)
    if suffix == ".d":
        return _depfile_of(path, output)
    head = _head(path, 4096)
    if suffix in (".obj", ".mtl"):  # `vegbake example` writes a header comment
        return head.startswith(b"# vegbake example")
    if suffix == ".json":           # the example's ground truth
        return path.name.endswith(".truth.json") and b'"preset"' in head[:200]
    if suffix == ".png":            # screenshots carry Software = vegbake in a text chunk
        return head.startswith(b"\x89PNG") and b"vegbake" in head
    return False


def _head(path: Path, n: int) -> bytes:
    try:
        with open(path, "rb") as fh:
            return fh.read(n)
    except OSError:
        return b""


def _same(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


def _check_writable_parent(target: Path, stage: str) -> None:
    """The nearest existing ancestor of a new file must be a directory we may write in."""
    parent = Path(os.path.abspath(target)).parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OptionsError(f"cannot create the output: {parent} is not a directory", stage=stage,
                           path=str(target), fix="choose another output path")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OptionsError(f"cannot write in {parent} (permission denied)", stage=stage,
                           path=str(target), fix="choose a writable output directory")


def check_outputs(targets, inputs, *, force: bool = False, output=None,
                  stage: str = "build") -> None:
    """Refuse targets that would destroy data (see the module docstring).

    Parameters
    ----------
    targets : list of Path
        Every file the build will write.
    inputs : list of Path
        Every file the build reads.
    force : bool
        Overwrite existing files vegbake did not write (never inputs, never non-files).
    output : Path, optional
        The main output (recognises its depfile).

    Raises
    ------
    OptionsError
        One line naming the target and the fix.
    """
    targets = [Path(t) for t in targets]
    for t in targets:
        for i in inputs:
            if _same(t, Path(i)):
                what = "the input" if Path(i) == Path(inputs[0]) else "an input of this build"
                raise OptionsError(f"the output would overwrite {what} ({i})", stage=stage,
                                   path=str(t), fix="pass -o with another name")
        try:
            st = os.lstat(t)
        except FileNotFoundError:
            _check_writable_parent(t, stage)
            continue
        except OSError as exc:
            raise OptionsError(f"cannot check the output path ({exc.strerror})", stage=stage,
                               path=str(t), fix="choose another output path") from None
        if stat.S_ISLNK(st.st_mode):
            if not force:
                raise OptionsError("the output is a symbolic link; vegbake would replace the "
                                   "link", stage=stage, path=str(t),
                                   fix="pass -o with the real path, or --force")
            continue
        if stat.S_ISDIR(st.st_mode):
            raise OptionsError("the output is a directory", stage=stage, path=str(t),
                               fix=f"pass -o {Path(t) / 'tree.glb'}")
        if not stat.S_ISREG(st.st_mode):
            raise OptionsError("the output is not a regular file (FIFO, device or socket)",
                               stage=stage, path=str(t), fix="choose another output path")
        if not force and not written_by_vegbake(t, output):
            derived = output is not None and Path(t) != Path(output)
            raise OptionsError(f"{'the derived file' if derived else 'the output'} exists and "
                               "was not written by vegbake", stage=stage, path=str(t),
                               fix="pass --force to overwrite it, or choose another output path")
