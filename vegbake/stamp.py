"""The build stamp: what an output was built from, and whether it still is up to date.

Every glTF that ``vegbake build`` writes carries in ``asset.extras.vegbake_build``::

    {"stamp": 1, "version": "0.1.0",
     "source": "../trees/oak.obj", "config": null, "leaf": null,
     "inputs": [{"path": "../trees/oak.obj", "sha256": "..."}, ...],
     "options": {...the normalised build options...}}

Paths are relative to the output's directory (POSIX separators), so a project tree that
moves as a whole keeps valid stamps, and the same input and options always give the same
bytes.  Nothing in it depends on the clock, the host or the user.

:func:`stale_reasons` re-derives the input list from the recorded source, config and leaf
set (an OBJ that now names another .mtl is noticed), hashes the files, and compares the
version and (when given) the options.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from . import __version__
from .errors import InputError
from .io.inputs import build_inputs, gltf_json, sha256_file

__all__ = ["STAMP_KEY", "STAMP_FORMAT", "make_stamp", "read_stamp", "stale_reasons",
           "relative_to_output"]

#: Key of the stamp in ``asset.extras``.
STAMP_KEY = "vegbake_build"
#: Version of the stamp's layout.
STAMP_FORMAT = 1


def relative_to_output(path, output) -> str:
    """``path`` relative to the directory of ``output``, POSIX separators."""
    rel = os.path.relpath(os.path.abspath(path), os.path.dirname(os.path.abspath(output)))
    return Path(rel).as_posix()


def _from_output(rel: str, output) -> Path:
    return Path(os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(output)), rel)))


def make_stamp(output, source, inputs, options: dict, *, config=None, leaf_dir=None) -> dict:
    """The stamp of ``output`` built from ``inputs`` (as :func:`build_inputs` lists them).

    Parameters
    ----------
    output : str or Path
        The glb/gltf about to be written.
    source, config, leaf_dir : str or Path
        What the build was asked to read (``config``, ``leaf_dir`` optional).
    inputs : list of Path
        Every file the build reads; each is hashed now, before the build reads it, so an
        input edited during the build leaves a stamp that says stale.
    options : dict
        Normalised options (JSON types only).
    """
    from .errors import InputError

    rel = lambda p: None if p is None else relative_to_output(p, output)  # noqa: E731
    hashed = []
    for p in inputs:
        try:
            hashed.append({"path": rel(p), "sha256": sha256_file(p)})
        except OSError as exc:
            raise InputError(f"cannot read the file ({exc.strerror or exc})", stage="build",
                             path=str(p), fix="check that it exists and is readable") from None
    return {"stamp": STAMP_FORMAT, "version": __version__, "source": rel(source),
            "config": rel(config), "leaf": rel(leaf_dir), "inputs": hashed, "options": options}


def read_stamp(output) -> dict:
    """The stamp of a vegbake output.

    Raises
    ------
    OSError
        The file cannot be read.
    ValueError
        Not a glTF, or no stamp in it (the message says which).
    """
    output = Path(output)
    doc = gltf_json(output)
    _check_glb_length(output)
    asset = doc.get("asset")
    extras = asset.get("extras") if isinstance(asset, dict) else None
    stamp = extras.get(STAMP_KEY) if isinstance(extras, dict) else None
    if not isinstance(stamp, dict):
        raise ValueError("it has no vegbake build stamp (built by another tool or an older "
                         "vegbake)")
    if stamp.get("stamp") != STAMP_FORMAT:
        raise ValueError(f"unknown build stamp format {stamp.get('stamp')!r}")
    _check_stamp(stamp)
    return stamp


def _check_glb_length(output: Path) -> None:
    """A GLB whose header promises more bytes than the file has was cut short (a copy or a
    download that stopped): its JSON may be whole, its binary chunk is not."""
    import struct

    with open(output, "rb") as fh:
        head = fh.read(12)
        size = os.fstat(fh.fileno()).st_size
    if head[:4] == b"glTF" and len(head) == 12:
        length = struct.unpack_from("<I", head, 8)[0]
        if length > size:
            raise ValueError(f"it is truncated (its header says {length} bytes, the file has "
                             f"{size})")


def _check_stamp(stamp: dict) -> None:
    """The stamp's fields have the types :func:`make_stamp` writes (a hand-edited or damaged
    stamp is a reason, not a TypeError)."""
    def bad(what):
        return ValueError(f"its build stamp is malformed ({what})")

    if not isinstance(stamp.get("source"), str):
        raise bad("'source' must be a path string")
    for key in ("config", "leaf"):
        if stamp.get(key) is not None and not isinstance(stamp[key], str):
            raise bad(f"'{key}' must be a path string or null")
    inputs = stamp.get("inputs", [])
    if not isinstance(inputs, list) or not all(
            isinstance(e, dict) and isinstance(e.get("path"), str)
            and isinstance(e.get("sha256"), str) for e in inputs):
        raise bad("'inputs' must be a list of {path, sha256}")
    if stamp.get("options") is not None and not isinstance(stamp["options"], dict):
        raise bad("'options' must be an object")


_UNUSED = object()


def _option_diffs(old, new, prefix="") -> list[str]:
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for k in sorted(set(old) | set(new)):
            out += _option_diffs(old.get(k, _UNUSED), new.get(k, _UNUSED), f"{prefix}{k}.")
        return out
    name = prefix[:-1]
    if name == "load.up_axis" and new == "AUTO" and old is not _UNUSED:
        return []  # stamped: the axis auto resolved to from the (hashed) input
    if old is _UNUSED:
        return [f"option {name} is now {json.dumps(new)} (unused in the build)"]
    if new is _UNUSED:
        return [f"option {name} was {json.dumps(old)} (unused now)"]
    if old != new:
        return [f"option {name} was {json.dumps(old)}, now {json.dumps(new)}"]
    return []


def _companions(output: Path) -> list[str]:
    """Reasons from a .gltf's own .bin (missing or of the wrong size)."""
    if output.suffix.lower() != ".gltf":
        return []
    doc = gltf_json(output)
    out = []
    for buf in doc.get("buffers") or []:
        uri = buf.get("uri")
        if isinstance(uri, str) and not uri.startswith("data:"):
            from .io.resources import OutsideResource, resolve_resource

            try:
                p = resolve_resource(uri, base=output.parent, root=output.parent,
                                     referrer=output, what="buffer", percent=True,
                                     allow_outside=False, stage="stale")
            except OutsideResource:
                out.append(f"its buffer {uri} is outside its folder")
                continue
            if p is None or not p.is_file():
                out.append(f"its buffer {uri} is missing")
            elif p.stat().st_size != buf.get("byteLength"):
                out.append(f"its buffer {uri} has the wrong size")
    return out


def stale_reasons(output, options: dict | None = None) -> list[str]:
    """Why ``output`` is out of date; an empty list when it is up to date.

    Parameters
    ----------
    output : str or Path
        A glb/gltf written by ``vegbake build``.
    options : dict, optional
        The normalised options wanted now; ``None`` compares inputs and version only.

    Returns
    -------
    list of str
        Short reasons, most important first ("input ../oak.obj changed", ...).
    """
    output = Path(output)
    if not output.exists():
        return [f"{output} does not exist"]
    try:
        stamp = read_stamp(output)
    except (OSError, ValueError) as exc:
        return [f"{output} cannot be checked: {getattr(exc, 'strerror', None) or exc}"]
    reasons = []
    if stamp.get("version") != __version__:
        reasons.append(f"built by vegbake {stamp.get('version')}, this is {__version__}")
    if options is not None:
        reasons += _option_diffs(stamp.get("options"), options)
    reasons += _companions(output)
    if (stamp.get("options") or {}).get("pp2"):  # --pp2: its textures beside it
        from .io.pp2 import pp2_paths

        reasons += [f"its Pivot Painter 2 texture {p.name} is missing"
                    for p in pp2_paths(output) if not p.is_file()]
    recorded = {e["path"]: e["sha256"] for e in stamp.get("inputs", [])}
    source = stamp.get("source")
    if source is None or not _from_output(source, output).is_file():
        return reasons + [f"input {source} is missing"]
    resolve = lambda k: None if stamp.get(k) is None else _from_output(stamp[k], output)  # noqa: E731
    load = (stamp.get("options") or {}).get("load") if isinstance(stamp.get("options"), dict) \
        else None
    allow = bool(load.get("allow_outside_resources")) if isinstance(load, dict) else False
    try:
        now = build_inputs(_from_output(source, output), config=resolve("config"),
                           leaf_dir=resolve("leaf"), allow_outside=allow)
    except InputError as exc:  # a side file outside the model's folder, an oversized .mtl
        return reasons + [f"input {source} cannot be built: {exc.message}"]
    now_rel = {}
    for p in now:
        now_rel[relative_to_output(p, output)] = p
    for rel in recorded:
        if rel not in now_rel:
            reasons.append(f"input {rel} is missing" if not _from_output(rel, output).exists()
                           else f"input {rel} is no longer read")
    for rel, p in now_rel.items():
        if rel not in recorded:
            reasons.append(f"new input {rel}")
        elif not p.is_file():
            reasons.append(f"input {rel} is missing")
        else:
            try:
                digest = sha256_file(p)
            except OSError as exc:
                reasons.append(f"input {rel} cannot be read ({exc.strerror or exc})")
                continue
            if digest != recorded[rel]:
                reasons.append(f"input {rel} changed")
    return reasons
