"""Which files a build reads: the model, its side files, the leaf set and the config.

This is what ``vegbake build --depfile`` lists for make and what the build stamp hashes
(:mod:`vegbake.stamp`).  The list is conservative, as a compiler lists every header it
opened: an OBJ's ``mtllib`` files and the textures they name are listed (when they exist)
even though today's OBJ reader takes the material names from the OBJ itself, so an edit to
them costs one rebuild and never a missed one.  Files that do not exist are left out (a
depfile naming a missing file would make ``make`` fail or rebuild forever).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import struct
from pathlib import Path
from urllib.parse import unquote

__all__ = ["build_inputs", "side_files", "leaf_set_files", "sha256_file", "gltf_json"]

#: MTL statements whose last token is a texture file.
_MTL_MAPS = ("map_ka", "map_kd", "map_ks", "map_ke", "map_ns", "map_d", "map_bump", "bump",
             "disp", "decal", "refl", "norm", "map_pr", "map_pm", "map_ps", "map_rma", "map_orm")
_MTLLIB = re.compile(rb"^[ \t]*mtllib[ \t]+([^\r\n]+)", re.MULTILINE)


def sha256_file(path) -> str:
    """Hex sha256 of a file's bytes."""
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def _existing(paths) -> list[Path]:
    out = []
    for p in paths:
        if p.is_file() and p not in out:
            out.append(p)
    return out


def _named_files(base: Path, rest: str) -> list[Path]:
    """Files named by the rest of an OBJ/MTL line: the whole rest if it exists (names with
    spaces), else each whitespace-separated token, else the last token."""
    rest = rest.strip()
    if not rest:
        return []
    whole = base / rest
    if whole.is_file():
        return [whole]
    tokens = rest.split()
    return [base / t for t in tokens]


def _obj_side_files(path: Path, data: bytes) -> list[Path]:
    mtls = []
    for m in _MTLLIB.finditer(data):
        mtls += _named_files(path.parent, m.group(1).decode("utf-8", "replace"))
    mtls = _existing(mtls)
    textures = []
    for mtl in mtls:
        try:
            text = mtl.read_text("utf-8", "replace")
        except OSError:
            continue
        for line in text.splitlines():
            parts = line.strip().split(None, 1)
            if len(parts) == 2 and parts[0].lower() in _MTL_MAPS:
                whole = mtl.parent / parts[1].strip()
                textures.append(whole if whole.is_file() else mtl.parent / parts[1].split()[-1])
    return _existing(mtls + textures)


def gltf_json(path, *, max_bytes: int | None = None) -> dict:
    """The JSON of a .gltf, or the JSON chunk of a .glb (the binary chunk is not read).

    Parameters
    ----------
    max_bytes : int, optional
        Refuse (ValueError) a JSON larger than this without reading it: for looking at a
        file that may be anything, such as an existing output path.

    Raises
    ------
    OSError
        The file cannot be read.
    ValueError
        Not a glTF file ("it is not a glTF file", or what is wrong with the GLB container).
    """
    with open(path, "rb") as fh:
        head = fh.read(20)
        if head[:4] == b"glTF":
            if len(head) < 20:
                raise ValueError("truncated GLB header")
            length, kind = struct.unpack_from("<I4s", head, 12)
            if kind != b"JSON":
                raise ValueError("first GLB chunk is not JSON")
            if max_bytes is not None and length > max_bytes:
                raise ValueError("GLB JSON chunk too large")
            data = fh.read(length)
            if len(data) != length:
                raise ValueError("truncated GLB JSON chunk")
        else:
            if max_bytes is not None and os.fstat(fh.fileno()).st_size > max_bytes:
                raise ValueError("too large for a glTF JSON")
            data = head + fh.read()
    try:
        doc = json.loads(data)
    except ValueError:
        raise ValueError("it is not a glTF file") from None
    if not isinstance(doc, dict):
        raise ValueError("it is not a glTF file")
    return doc


def _gltf_side_files(path: Path) -> list[Path]:
    try:
        doc = gltf_json(path)
    except (OSError, ValueError):
        return []
    uris = []
    for key in ("buffers", "images"):
        for item in doc.get(key) or []:
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and uri and not uri.startswith("data:") and "://" not in uri:
                uris.append(path.parent / unquote(uri))
    return _existing(uris)


def side_files(path) -> list[Path]:
    """Files a model file refers to: an OBJ's .mtl files and their textures, a glTF's
    external buffers and images.  Only files that exist, in first-mention order."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".gltf", ".glb"):
        return _gltf_side_files(path)
    if suffix != ".obj":
        return []
    try:
        return _obj_side_files(path, path.read_bytes())
    except OSError:
        return []


def leaf_set_files(leaf_dir) -> list[Path]:
    """The manifest of a baked leaf set and the files it lists (what ``--leaf DIR`` reads)."""
    d = Path(leaf_dir)
    manifest = d / "leaf.json"
    if not manifest.is_file():
        return []
    files = [manifest]
    try:
        entries = json.loads(manifest.read_text("utf-8")).get("files", {})
    except (OSError, ValueError, AttributeError):
        return files
    for key in sorted(entries):
        entry = entries[key]
        if isinstance(entry, dict):
            name = entry.get("npy") or entry.get("png")
            if isinstance(name, str):
                files.append(d / name)
    return _existing(files)


def build_inputs(source, *, config=None, leaf_dir=None) -> list[Path]:
    """Every file a build of ``source`` reads, the source first.

    Parameters
    ----------
    source : str or Path
        The model (OBJ, glTF/GLB, PLY).
    config : str or Path, optional
        The ``--config`` TOML.
    leaf_dir : str or Path, optional
        The ``--leaf`` directory.

    Returns
    -------
    list of Path
        Source, its side files, the leaf set files, the config; duplicates removed.
    """
    source = Path(source)
    files = [source, *side_files(source)]
    if leaf_dir is not None:
        files += leaf_set_files(leaf_dir)
    if config is not None:
        files.append(Path(config))
    out = []
    for p in files:
        if p not in out:
            out.append(p)
    return out
