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

from .resources import MAX_SIDE_FILE_BYTES, SideFileTooLarge, read_side_file, resolve_resource

__all__ = ["build_inputs", "side_files", "leaf_set_files", "sha256_file", "gltf_json",
           "MAX_SIDE_FILE_BYTES"]

#: MTL statements whose last token is a texture file.
_MTL_MAPS = ("map_ka", "map_kd", "map_ks", "map_ke", "map_ns", "map_d", "map_bump", "bump",
             "disp", "decal", "refl", "norm", "map_pr", "map_pm", "map_ps", "map_rma", "map_orm")
_MTLLIB = re.compile(rb"^[ \t]*mtllib[ \t]+([^\r\n]+)", re.MULTILINE)


def mtllib_matches(data: bytes):
    """The matches of ``_MTLLIB.finditer(data)``, in order, found without scanning every line.

    The multiline pattern tries each of a big OBJ's lines (0.1-0.25 s on the `paper` OBJ's
    13 MB); the word ``mtllib`` is rare, so each occurrence is found by ``bytes.find`` and the
    same pattern is matched at the start of its line: the same matches.
    """
    pos, seen = 0, -1
    while True:
        i = data.find(b"mtllib", pos)
        if i < 0:
            return
        pos = i + 6
        start = data.rfind(b"\n", 0, i) + 1
        if start == seen or data[start:i].strip(b" \t"):
            continue
        seen = start
        m = _MTLLIB.match(data, start)
        if m is not None:
            yield m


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


def _named_files(base: Path, rest: str, resolve) -> list[Path]:
    """Files named by the rest of an OBJ/MTL line: the whole rest if it exists (names with
    spaces), else each whitespace-separated token.  ``resolve(name)`` turns a name into a
    confined path (:func:`vegbake.io.resources.resolve_resource`)."""
    rest = rest.strip()
    if not rest:
        return []
    whole = resolve(rest)
    if whole is not None and whole.is_file():
        return [whole]
    return [p for p in (resolve(t) for t in rest.split()) if p is not None]


def _read_side_file(path: Path, referrer: Path, what: str) -> str:
    """The text of a side file (an .mtl), refused past :data:`MAX_SIDE_FILE_BYTES`."""
    return read_side_file(path, referrer=referrer, what=what).decode("utf-8", "replace")


def _obj_side_files(path: Path, data: bytes, allow_outside: bool = False) -> list[Path]:
    root = path.parent

    def resolver(base, referrer, what):
        return lambda name: resolve_resource(name, base=base, root=root, referrer=referrer,
                                             what=what, allow_outside=allow_outside)

    mtls = []
    for m in mtllib_matches(data):
        mtls += _named_files(path.parent, m.group(1).decode("utf-8", "replace"),
                             resolver(path.parent, path, "mtllib"))
    mtls = _existing(mtls)
    textures = []
    for mtl in mtls:
        try:
            text = _read_side_file(mtl, path, "the material library")
        except SideFileTooLarge:
            raise
        except OSError:
            continue
        material = "(before any newmtl)"
        for line in text.splitlines():
            parts = line.strip().split(None, 1)
            if len(parts) == 2 and parts[0].lower() == "newmtl":
                material = parts[1].strip()
            elif len(parts) == 2 and parts[0].lower() in _MTL_MAPS:
                resolve = resolver(mtl.parent, mtl, f"material {material!r} {parts[0]}")
                whole = resolve(parts[1].strip())
                if whole is None or not whole.is_file():
                    whole = resolve(parts[1].split()[-1])
                if whole is not None:
                    textures.append(whole)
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
    except RecursionError:
        raise ValueError("its JSON is nested too deeply to read") from None
    except ValueError:
        raise ValueError("it is not a glTF file") from None
    if not isinstance(doc, dict):
        raise ValueError("it is not a glTF file")
    return doc


def _image_materials(doc: dict) -> dict:
    """image index -> the name of the first material that samples it (for messages)."""
    textures = doc.get("textures") if isinstance(doc.get("textures"), list) else []
    out: dict = {}

    def sources(tex):
        found = [tex.get("source")]
        for ext in (tex.get("extensions") or {}).values() if isinstance(tex.get("extensions"),
                                                                         dict) else ():
            if isinstance(ext, dict):
                found.append(ext.get("source"))
        return [s for s in found if isinstance(s, int) and not isinstance(s, bool)]

    def walk(node, name):
        if isinstance(node, dict):
            idx = node.get("index")
            if isinstance(idx, int) and not isinstance(idx, bool) and 0 <= idx < len(textures) \
                    and isinstance(textures[idx], dict):
                for s in sources(textures[idx]):
                    out.setdefault(s, name)
            for v in node.values():
                walk(v, name)
        elif isinstance(node, list):
            for v in node:
                walk(v, name)

    materials = doc.get("materials") if isinstance(doc.get("materials"), list) else []
    for i, mat in enumerate(materials):
        if isinstance(mat, dict):
            walk(mat, mat.get("name") if isinstance(mat.get("name"), str) else f"#{i}")
    return out


def _gltf_side_files(path: Path, allow_outside: bool = False) -> list[Path]:
    try:
        doc = gltf_json(path)
    except (OSError, ValueError):
        return []
    uris = []
    users = None
    for key in ("buffers", "images"):
        items = doc.get(key)
        for i, item in enumerate(items if isinstance(items, list) else []):
            uri = item.get("uri") if isinstance(item, dict) else None
            if not isinstance(uri, str) or not uri or uri.startswith("data:"):
                continue
            what = f"{key[:-1]} {i}"
            if key == "images":
                users = _image_materials(doc) if users is None else users
                if i in users:
                    what = f"material {users[i]!r} {what}"
            p = resolve_resource(uri, base=path.parent, root=path.parent, referrer=path,
                                 what=what, percent=True, allow_outside=allow_outside)
            if p is not None:
                uris.append(p)
    return _existing(uris)


#: An FBX texture's relative file name: ASCII ``RelativeFilename: "..."``, binary the node
#: name followed by its one string property (``S``, uint32 length, bytes).
_FBX_RELATIVE_ASCII = re.compile(rb'RelativeFilename:\s*"([^"\r\n]*)"')
_FBX_RELATIVE_BINARY = re.compile(rb"RelativeFilenameS(....)", re.DOTALL)


def _fbx_side_files(path: Path, allow_outside: bool = False) -> list[Path]:
    """The texture files an FBX names by ``RelativeFilename`` that exist beside it (embedded
    textures are listed too when their file is there: conservative, as for the OBJ).  A name
    outside the model's folder is left out: the reader refuses it only if it must read it."""
    try:
        data = path.read_bytes()
    except OSError:
        return []
    names = [m.group(1) for m in _FBX_RELATIVE_ASCII.finditer(data)]
    for m in _FBX_RELATIVE_BINARY.finditer(data):
        n = int.from_bytes(m.group(1), "little")
        names.append(data[m.end():m.end() + n])
    out = []
    for raw in names:
        name = raw.decode("utf-8", "replace").replace("\\", "/")
        if not name:
            continue
        try:
            p = resolve_resource(name, base=path.parent, root=path.parent, referrer=path,
                                 what="texture", allow_outside=allow_outside)
        except (OSError, ValueError):
            continue
        if p is not None:
            out.append(p)
    return _existing(out)


def side_files(path, *, allow_outside: bool = False) -> list[Path]:
    """Files a model file refers to: an OBJ's .mtl files and their textures, a glTF's
    external buffers and images, an FBX's external textures.  Only files that exist, in
    first-mention order.

    Raises
    ------
    InputError
        A name points outside the model's folder (and not ``allow_outside``,
        :func:`vegbake.io.resources.resolve_resource`), or an .mtl is implausibly large."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".gltf", ".glb"):
        return _gltf_side_files(path, allow_outside)
    if suffix == ".fbx":
        return _fbx_side_files(path, allow_outside)
    if suffix != ".obj":
        return []
    try:
        data = path.read_bytes()
    except OSError:
        return []
    return _obj_side_files(path, data, allow_outside)


def leaf_set_files(leaf_dir, *, allow_outside: bool = False) -> list[Path]:
    """The manifest of a baked leaf set and the files it lists (what ``--leaf DIR`` reads),
    confined to the leaf set's folder like a model's resources."""
    d = Path(leaf_dir)
    manifest = d / "leaf.json"
    if not manifest.is_file():
        return []
    files = [manifest]
    try:
        entries = json.loads(manifest.read_text("utf-8")).get("files", {})
    except (OSError, ValueError, AttributeError, RecursionError):
        return files
    for key in sorted(entries):
        entry = entries[key]
        if isinstance(entry, dict):
            name = entry.get("npy") or entry.get("png")
            if isinstance(name, str):
                p = resolve_resource(name, base=d, root=d, referrer=manifest,
                                     what=f"leaf.json file {key!r}", allow_outside=allow_outside,
                                     stage="leaf")
                if p is not None:
                    files.append(p)
    return _existing(files)


def build_inputs(source, *, config=None, leaf_dir=None, allow_outside: bool = False) -> list[Path]:
    """Every file a build of ``source`` reads, the source first.

    Parameters
    ----------
    source : str or Path
        The model (OBJ, glTF/GLB, PLY).
    config : str or Path, optional
        The ``--config`` TOML.
    leaf_dir : str or Path, optional
        The ``--leaf`` directory.
    allow_outside : bool
        ``--allow-outside-resources``: side files may lie outside the model's (leaf set's)
        folder.

    Returns
    -------
    list of Path
        Source, its side files, the leaf set files, the config; duplicates removed.

    Raises
    ------
    InputError
        A side file outside the model's folder (:mod:`vegbake.io.resources`), or an .mtl
        too large to be one.
    """
    source = Path(source)
    files = [source, *side_files(source, allow_outside=allow_outside)]
    if leaf_dir is not None:
        files += leaf_set_files(leaf_dir, allow_outside=allow_outside)
    if config is not None:
        files.append(Path(config))
    out = []
    for p in files:
        if p not in out:
            out.append(p)
    return out
