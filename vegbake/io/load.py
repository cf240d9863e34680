"""Load a generator tree (OBJ, glTF/GLB, PLY) into the :class:`~vegbake.tree.Tree` document.

The model must be split into a trunk object (trunk and every branch, each a separate
triangle tube) and an optional leaves object (paper §5.1).  Objects are OBJ ``o``/``g``
groups or glTF nodes; each is also known by its material name.

OBJ is read by a vectorised parser of our own (the whole file is classified line by
line with numpy, each statement block parsed with one ``np.fromstring``); glTF/GLB and
PLY go through ``trimesh.load(..., process=False)``.  Every format ends in the same
mesh builder, which drops degenerate and duplicate triangles (counted warnings),
makes glTF-style vertices from the unique (position, uv, normal) corners in
first-occurrence order, and fills missing UVs (zeros) and normals (area weighted).

Output frames follow ``docs/conventions.md``: right handed, +Y up, metres, float64.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError, InvalidMeshError, OptionsError, VegbakeError
from ..pipeline import Context
from ..tree import Mesh, Tree

__all__ = [
    "LoadOptions",
    "load_tree",
    "TRUNK_KEYWORDS",
    "LEAF_KEYWORDS",
    "UP_AXES",
    "FORMATS",
]

STAGE = "load"

#: Object or material names containing one of these (case-insensitive) are the trunk.
TRUNK_KEYWORDS = ("trunk", "bark", "branch", "stem", "wood")
#: Object or material names containing one of these (case-insensitive) are the leaves.
LEAF_KEYWORDS = ("leaf", "leaves", "foliage", "needle")
#: Accepted ``up_axis`` values.
UP_AXES = ("Y", "Z")
#: File extension -> format name.
FORMATS = {".obj": "obj", ".gltf": "gltf", ".glb": "gltf", ".ply": "ply"}

#: A triangle is degenerate when |cross| <= this * (longest edge)^2 (collinear corners).
DEGENERATE_RTOL = 1e-12

_FIX_FORMAT = "export the tree as OBJ, glTF/GLB or PLY"

# line kinds of the OBJ classifier
_K_OTHER, _K_V, _K_VT, _K_VN, _K_F, _K_O, _K_G, _K_MTL = range(8)
_SP, _NL, _SLASH = 32, 10, 47
#: One face corner: v, v/vt, v//vn or v/vt/vn.
_CORNER = re.compile(r"^[+-]?\d+(/[+-]?\d*/[+-]?\d+|/[+-]?\d+)?$")


@dataclass(frozen=True)
class LoadOptions:
    """Options of the load stage.

    Attributes
    ----------
    trunk : str or None
        Exact (case-insensitive) object or material name of the trunk; ``None`` picks
        objects whose name or material contains a :data:`TRUNK_KEYWORDS` word.
    leaves : str or None
        Same for the leaves (:data:`LEAF_KEYWORDS`).  Leaves are optional.
    up_axis : str
        ``"Y"`` (glTF, default) or ``"Z"`` (Z-up exports are rotated so +Z becomes +Y:
        ``(x, y, z) -> (x, z, -y)``).
    scale : float
        Multiplies positions (source units -> metres).
    """

    trunk: str | None = None
    leaves: str | None = None
    up_axis: str = "Y"
    scale: float = 1.0


@dataclass(eq=False)
class _Part:
    """One object/material piece of the source file, as indexed corners.

    ``corners`` is (t, 3, 3) int64: per triangle corner the (position, uv, normal)
    row in the source arrays, -1 where the file gives no uv or normal.
    """

    name: str
    material: str
    corners: np.ndarray
    aliases: tuple = ()


@dataclass
class _Source:
    """What a format reader hands to the builder."""

    positions: np.ndarray
    uvs: np.ndarray
    normals: np.ndarray
    parts: list
    objects: list  # every object name found, in file order (faceless ones included)
    counts: dict = field(default_factory=dict)
    single_mesh: bool = False  # PLY: everything is the trunk


# --------------------------------------------------------------------------- public


def load_tree(path, options: LoadOptions = LoadOptions(), ctx: Context | None = None) -> Tree:
    """Read a tree model file into a :class:`Tree`.

    Parameters
    ----------
    path : str or os.PathLike
        ``.obj``, ``.gltf``, ``.glb`` or ``.ply`` file.
    options : LoadOptions
    ctx : Context, optional
        Receives counted warnings (dropped triangles, triangulated polygons, filled
        attributes).

    Returns
    -------
    Tree
        ``trunk`` and ``leaves`` (``None`` when the file has no leaves object);
        ``meta`` holds the counts and the chosen object names.

    Raises
    ------
    InputError
        Missing, unreadable or unsupported file.
    InvalidMeshError
        Unusable content: no faces, no trunk object, non-finite values, bad indices.
    OptionsError
        Invalid ``up_axis`` or ``scale``.
    """
    ctx = ctx if ctx is not None else Context()
    path = Path(path)
    name = str(path)
    up = _check_options(options, name)
    fmt = _check_file(path)
    try:
        if fmt == "obj":
            src = _read_obj(path)
        else:
            src = _read_trimesh(path, fmt)
        return _assemble(src, path, fmt, up, options, ctx)
    except VegbakeError:
        raise
    except (ValueError, IndexError, UnicodeDecodeError, OverflowError) as exc:
        raise InvalidMeshError(f"cannot read the {fmt.upper()} data ({_short(exc)})",
                               stage=STAGE, path=name, fix=_FIX_FORMAT) from exc
    except MemoryError as exc:
        raise InputError("not enough memory to load the file", stage=STAGE, path=name,
                         fix="split the model or free memory") from exc


# --------------------------------------------------------------------------- checks


def _short(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 120 else text[:117] + "..."


def _check_options(options: LoadOptions, name: str) -> str:
    up = str(options.up_axis).strip().upper().lstrip("+")
    if up not in UP_AXES:
        raise OptionsError(f"up axis {options.up_axis!r} is invalid, it must be one of "
                           f"{', '.join(UP_AXES)}", stage=STAGE, path=name,
                           fix="pass --up-axis Y or --up-axis Z")
    try:
        scale = float(options.scale)
    except (TypeError, ValueError):
        scale = math.nan
    if not (math.isfinite(scale) and scale > 0):
        raise OptionsError(f"scale {options.scale!r} is invalid, it must be a finite number > 0",
                           stage=STAGE, path=name, fix="pass --scale 0.01 for centimetres")
    for label, value in (("trunk", options.trunk), ("leaves", options.leaves)):
        if value is not None and not str(value).strip():
            raise OptionsError(f"--{label} name is empty", stage=STAGE, path=name,
                               fix=f"pass --{label} NAME or leave it out")
    return up


def _check_file(path: Path) -> str:
    name = str(path)
    if not path.exists():
        raise InputError("file not found", stage=STAGE, path=name,
                         fix="check the path")
    if path.is_dir():
        raise InputError("is a directory, not a mesh file", stage=STAGE, path=name,
                         fix="pass the .obj/.glb/.gltf/.ply file inside it")
    fmt = FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise InputError(f"unsupported format {path.suffix or '(no extension)'!r} "
                         f"(vegbake reads {', '.join(sorted(FORMATS))})",
                         stage=STAGE, path=name, fix=_FIX_FORMAT)
    if not os.access(path, os.R_OK):
        raise InputError("cannot read the file (permission denied)", stage=STAGE, path=name,
                         fix="check the file permissions")
    return fmt


def _read_bytes(path: Path, size: int = -1) -> bytes:
    """The file's bytes; OS errors become one-line :class:`InputError`."""
    try:
        with open(path, "rb") as fh:
            return fh.read(size)
    except PermissionError as exc:
        raise InputError("cannot read the file (permission denied)", stage=STAGE,
                         path=str(path), fix="check the file permissions") from exc
    except IsADirectoryError as exc:
        raise InputError("is a directory, not a mesh file", stage=STAGE, path=str(path),
                         fix="pass the mesh file inside it") from exc
    except OSError as exc:
        raise InputError(f"cannot read the file ({exc.strerror or _short(exc)})",
                         stage=STAGE, path=str(path), fix="check the file") from exc


def _check_readable(path: Path) -> None:
    _read_bytes(path, 1)


# --------------------------------------------------------------------------- OBJ


def _read_obj(path: Path) -> _Source:
    """Vectorised OBJ reader (v, vt, vn, f, o, g, usemtl; the rest is ignored)."""
    name = str(path)
    data = _read_bytes(path)
    if b"\x00" in data[:1 << 16]:
        raise InputError("not an OBJ file (binary data)", stage=STAGE, path=name,
                         fix=_FIX_FORMAT)
    if not data or data.isspace():
        raise InvalidMeshError("is empty (no vertices or faces)", stage=STAGE, path=name,
                               fix="export the tree as a triangle mesh")
    # normalise whitespace and comments without changing line numbers
    if b"\r" in data:
        data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    if b"\t" in data or b"\f" in data or b"\v" in data:
        data = data.replace(b"\t", b" ").replace(b"\f", b" ").replace(b"\v", b" ")
    if b"#" in data:
        data = re.sub(rb"#[^\n]*", b"", data)
    if data.startswith(b" ") or b"\n " in data:
        data = re.sub(rb"(?m)^ +", b"", data)
    if not data.endswith(b"\n"):
        data += b"\n"
    buf = np.frombuffer(data, np.uint8)

    ends = np.flatnonzero(buf == _NL)
    starts = np.empty_like(ends)
    starts[0] = 0
    starts[1:] = ends[:-1] + 1
    kind = _classify(buf, starts, ends)

    idx = {k: np.flatnonzero(kind == k) for k in (_K_V, _K_VT, _K_VN, _K_F)}
    if len(idx[_K_V]) == 0 and len(idx[_K_F]) == 0:
        raise InputError("not an OBJ file (no 'v' or 'f' lines)", stage=STAGE, path=name,
                         fix=_FIX_FORMAT)

    # blank the statement keywords so each block is plain numbers
    work = buf.copy()
    for k, width in ((_K_V, 1), (_K_VT, 2), (_K_VN, 2), (_K_F, 1)):
        for j in range(width):
            work[starts[idx[k]] + j] = _SP

    positions = _parse_floats(work, starts, ends, idx[_K_V], 3, 3, "v", name)
    uvs = _parse_floats(work, starts, ends, idx[_K_VT], 1, 2, "vt", name)
    normals = _parse_floats(work, starts, ends, idx[_K_VN], 3, 3, "vn", name)
    uvs[:, 1] = 1.0 - uvs[:, 1]  # OBJ v is up from the image bottom, glTF v is down

    corners, tri_line, n_poly, n_short = _parse_faces(work, starts, ends, idx[_K_F], name)
    corners = _resolve_indices(corners, tri_line, idx, len(positions), len(uvs),
                               len(normals), name)

    # objects (last o/g) and materials (last usemtl) of each face line
    parts, objects = _obj_parts(data, kind, starts, ends, corners, tri_line)
    src = _Source(positions, uvs, normals, parts, objects)
    src.counts.update(triangulated=n_poly, short_faces=n_short)
    return src


def _classify(buf: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Kind of each line from its first bytes (after whitespace normalisation)."""
    n = len(buf)
    c = [buf[np.minimum(starts + j, n - 1)] for j in range(3)]
    length = ends - starts
    c = [np.where(length > j, cj, _NL) for j, cj in enumerate(c)]
    sep1 = (c[1] == _SP) | (c[1] == _NL)
    sep2 = (c[2] == _SP) | (c[2] == _NL)
    kind = np.full(len(starts), _K_OTHER, np.int8)
    kind[(c[0] == ord("v")) & (c[1] == _SP)] = _K_V
    kind[(c[0] == ord("v")) & (c[1] == ord("t")) & sep2] = _K_VT
    kind[(c[0] == ord("v")) & (c[1] == ord("n")) & sep2] = _K_VN
    kind[(c[0] == ord("f")) & (c[1] == _SP)] = _K_F
    kind[(c[0] == ord("o")) & sep1] = _K_O
    kind[(c[0] == ord("g")) & sep1] = _K_G
    maybe = np.flatnonzero((c[0] == ord("u")) & (length >= 6))
    for i in maybe:  # few lines: usemtl
        s = int(starts[i])
        if bytes(buf[s:s + 6]) == b"usemtl" and (length[i] == 6 or buf[s + 6] == _SP):
            kind[i] = _K_MTL
    return kind


def _block(work: np.ndarray, starts: np.ndarray, ends: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """The bytes of ``lines`` (each with its newline) concatenated, as uint8."""
    if len(lines) == 0:
        return np.zeros(0, np.uint8)
    brk = np.flatnonzero(np.diff(lines) != 1)
    first = np.r_[lines[0], lines[brk + 1]]
    last = np.r_[lines[brk], lines[-1]]
    if len(first) <= 4096:
        return np.concatenate([work[starts[a]:ends[b] + 1] for a, b in zip(first, last)])
    keep = np.zeros(len(starts), bool)
    keep[lines] = True
    return work[np.repeat(keep, ends - starts + 1)]


def _split_tokens(block: np.ndarray):
    """Token start mask and start offsets; separators are space and newline."""
    ws = (block == _SP) | (block == _NL)
    start = ~ws
    start[1:] &= ws[:-1]
    return start, np.flatnonzero(start)


def _per_line(block: np.ndarray, tok: np.ndarray) -> np.ndarray:
    """Number of tokens on each newline-terminated line of ``block``."""
    nl = np.flatnonzero(block == _NL)
    return np.diff(np.searchsorted(tok, nl), prepend=0)


def _parse_floats(work, starts, ends, lines, minimum, width, what, name) -> np.ndarray:
    """(n, width) float64 from the ``what`` lines (extra values ignored, missing -> 0)."""
    n = len(lines)
    if n == 0:
        return np.zeros((0, width))
    block = _block(work, starts, ends, lines)
    try:
        flat = np.fromstring(block.tobytes(), dtype=np.float64, sep=" ")
    except ValueError:
        _raise_bad_line(work, starts, ends, lines, float, what, name)
    _, tok = _split_tokens(block)
    if len(flat) != len(tok):
        _raise_bad_line(work, starts, ends, lines, float, what, name)
    if len(flat) == n * width:
        count = _per_line(block, tok)
        if np.all(count == width):
            return flat.reshape(n, width)
    else:
        count = _per_line(block, tok)
    short = np.flatnonzero(count < minimum)
    if len(short):
        line = int(lines[short[0]]) + 1
        raise InvalidMeshError(
            f"line {line}: '{what}' needs at least {minimum} numbers, found "
            f"{int(count[short[0]])} ({len(short)} such lines)", stage=STAGE, path=name,
            fix="re-export the model")
    off = np.cumsum(count) - count
    out = np.zeros((n, width))
    for j in range(width):
        has = count > j
        out[has, j] = flat[off[has] + j]
    return out


def _raise_bad_line(work, starts, ends, lines, conv, what, name):
    """Find the first line of a block that does not parse and raise on it."""
    for i in lines:
        text = bytes(work[starts[i]:ends[i]]).decode("utf-8", "replace")
        try:
            for t in text.split():
                if conv is float:
                    float(t)
                elif not _CORNER.match(t):
                    raise ValueError(t)
        except ValueError:
            shown = text.strip()
            shown = shown if len(shown) <= 60 else shown[:57] + "..."
            raise InvalidMeshError(f"line {int(i) + 1}: cannot read '{what}' values "
                                   f"{shown!r}", stage=STAGE, path=name,
                                   fix="re-export the model as a plain OBJ") from None
    raise InvalidMeshError(f"cannot read the '{what}' lines", stage=STAGE, path=name,
                           fix="re-export the model as a plain OBJ")


def _parse_faces(work, starts, ends, lines, name):
    """Raw (t, 3, 3) OBJ index triples (0 = absent), each triangle's line, counts.

    Corners are ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn``.  Polygons with more than 3
    corners are fan triangulated; faces with fewer than 3 corners are dropped (counted).
    """
    n = len(lines)
    if n == 0:
        return np.zeros((0, 3, 3), np.int64), np.zeros(0, np.int64), 0, 0
    block = _block(work, starts, ends, lines)
    raw = block.tobytes()
    if b"//" in raw:
        raw = raw.replace(b"//", b"/0/")
        block = np.frombuffer(raw, np.uint8)
    _, corner_at = _split_tokens(block)
    count = _per_line(block, corner_at)  # corners per face line
    n_tok = len(corner_at)
    slash = np.flatnonzero(block == _SLASH)
    per = np.zeros(n_tok, np.int64)  # slashes per corner
    if len(slash):
        # every slash sits between two numbers: no empty fields, no trailing slash
        before, after = block[slash - 1], block[np.minimum(slash + 1, len(block) - 1)]
        if not (((before - np.uint8(48)) <= 9).all()
                and (((after - np.uint8(48)) <= 9) | (after == 45) | (after == 43)).all()):
            _raise_bad_line(work, starts, ends, lines, int, "f", name)
        per = np.bincount(np.searchsorted(corner_at, slash) - 1, minlength=n_tok)
        if per.max() > 2:
            _raise_bad_line(work, starts, ends, lines, int, "f", name)
    digits = block.copy()
    digits[slash] = _SP
    try:
        flat = np.fromstring(digits.tobytes(), dtype=np.int64, sep=" ")
    except ValueError:
        _raise_bad_line(work, starts, ends, lines, int, "f", name)
    if len(flat) != int(per.sum()) + n_tok:
        _raise_bad_line(work, starts, ends, lines, int, "f", name)
    corner = np.zeros((n_tok, 3), np.int64)
    if np.all(per == 2):
        corner[:] = flat.reshape(n_tok, 3)
    else:
        off = np.cumsum(per + 1) - (per + 1)
        for j in range(3):
            has = per >= j
            corner[has, j] = flat[off[has] + j]

    n_short = int(np.count_nonzero(count < 3))
    n_poly = int(np.count_nonzero(count > 3))
    if n_short == 0 and n_poly == 0:
        return corner.reshape(n, 3, 3), lines.astype(np.int64), 0, 0
    # fan triangulation: line l with c corners at offset o -> (o, o+i, o+i+1), i=1..c-2
    first = np.cumsum(count) - count
    n_tri = np.maximum(count - 2, 0)
    line_of_tri = np.repeat(np.arange(n), n_tri)
    i = np.arange(len(line_of_tri)) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri) + 1
    o = first[line_of_tri]
    tri = np.stack([o, o + i, o + i + 1], axis=1)
    return corner[tri], lines[line_of_tri].astype(np.int64), n_poly, n_short


def _resolve_indices(corners, tri_line, idx, n_v, n_vt, n_vn, name):
    """OBJ 1-based / negative indices -> 0-based rows, -1 where absent; checks range."""
    out = np.empty_like(corners)
    sizes = (n_v, n_vt, n_vn)
    kinds = (_K_V, _K_VT, _K_VN)
    labels = ("vertex", "texture coordinate", "normal")
    for j in range(3):
        raw = corners[..., j]
        res = raw - 1
        neg = raw < 0
        if neg.any():
            # relative: -1 is the last element defined before the face line
            before = np.searchsorted(idx[kinds[j]], tri_line)
            res = np.where(neg, before[:, None] + raw, res)
        if j > 0:
            res = np.where(raw == 0, -1, res)
            bad = (res >= sizes[j]) | (res < -1) | (neg & (res < 0))
        else:
            bad = (res < 0) | (res >= sizes[j])
        if bad.any():
            t = np.flatnonzero(bad.any(axis=1))
            first = int(t[0])
            k = int(np.flatnonzero(bad[first])[0])
            raise InvalidMeshError(
                f"line {int(tri_line[first]) + 1}: face index {int(raw[first, k])} is out of "
                f"range, the file has {sizes[j]} '{('v', 'vt', 'vn')[j]}' lines "
                f"({int(bad.sum())} bad {labels[j]} indices on "
                f"{len(np.unique(tri_line[t]))} face lines)", stage=STAGE, path=name,
                fix="re-export the model (its faces point at elements that are not in the file)")
        out[..., j] = res
    return out


def _obj_parts(data, kind, starts, ends, corners, tri_line):
    """Split triangles into (object, material) parts in file order."""

    def text(i):
        s, e = int(starts[i]), int(ends[i])
        return data[s:e].decode("utf-8", "replace")

    group_lines = np.flatnonzero((kind == _K_O) | (kind == _K_G))
    mtl_lines = np.flatnonzero(kind == _K_MTL)
    group_names = [" ".join(text(i).split()[1:]) for i in group_lines]
    mtl_names = [" ".join(text(i).split()[1:]) for i in mtl_lines]
    objects = list(dict.fromkeys(g for g in group_names if g))

    gi = np.searchsorted(group_lines, tri_line) - 1  # -1: before any o/g
    mi = np.searchsorted(mtl_lines, tri_line) - 1
    names = np.array(["", *group_names], dtype=object)
    mats = np.array(["", *mtl_names], dtype=object)
    # parts keyed by (object name, material name), in order of first triangle
    name_ids = {n: k for k, n in enumerate(dict.fromkeys(names))}
    mat_ids = {n: k for k, n in enumerate(dict.fromkeys(mats))}
    nid = np.array([name_ids[n] for n in names], np.int64)[gi + 1]
    mid = np.array([mat_ids[n] for n in mats], np.int64)[mi + 1]
    key = nid * (len(mat_ids) + 1) + mid
    uniq, first, inv = np.unique(key, return_index=True, return_inverse=True)
    order = np.argsort(inv, kind="stable")  # triangles grouped by part, file order kept
    bounds = np.cumsum(np.bincount(inv, minlength=len(uniq)))
    by_name = list(name_ids)
    by_mat = list(mat_ids)
    parts = []
    seen = set(objects)
    for u in np.argsort(first, kind="stable"):
        k = int(uniq[u])
        obj, mat = by_name[k // (len(mat_ids) + 1)], by_mat[k % (len(mat_ids) + 1)]
        rows = order[(bounds[u - 1] if u else 0):bounds[u]]
        parts.append(_Part(obj, mat, corners[rows]))
        if obj not in seen:
            seen.add(obj)
            objects.append(obj)
    return parts, objects


# --------------------------------------------------------------------------- glTF / PLY


def _read_trimesh(path: Path, fmt: str) -> _Source:
    """glTF/GLB (named nodes, node transforms applied) or PLY (one trunk mesh)."""
    import trimesh

    name = str(path)
    _check_readable(path)
    try:
        loaded = trimesh.load(str(path), process=False, force="scene")
    except MemoryError:
        raise
    except Exception as exc:  # trimesh raises many types on bad files
        raise InputError(f"not a readable {fmt.upper()} file ({_short(exc)})", stage=STAGE,
                         path=name, fix=_FIX_FORMAT) from exc

    pieces = []
    if fmt == "ply":
        for geom in loaded.geometry.values():
            pieces.append((path.stem, "", geom, None))
    else:
        for node in loaded.graph.nodes_geometry:
            transform, geom_name = loaded.graph[node]
            pieces.append((str(node), str(geom_name), loaded.geometry[geom_name], transform))

    pos, uv, nrm, parts, objects = [], [], [], [], []
    n_pos = n_uv = n_nrm = 0
    skipped = 0
    for obj, geom_name, geom, transform in pieces:
        faces = getattr(geom, "faces", None)
        if faces is None or not hasattr(geom, "vertices"):
            skipped += 1  # point clouds, paths
            continue
        v = np.asarray(geom.vertices, np.float64).reshape(-1, 3)
        f = np.asarray(faces, np.int64).reshape(-1, 3)
        normals = _given_normals(geom)
        if transform is not None:
            t = np.asarray(transform, np.float64)
            v = v @ t[:3, :3].T + t[:3, 3]
            if normals is not None:
                normals = normals @ np.linalg.inv(t[:3, :3])  # inverse transpose
            if np.linalg.det(t[:3, :3]) < 0:
                f = f[:, ::-1]  # a mirroring node keeps the faces front facing
        visual = getattr(geom, "visual", None)
        tex = getattr(visual, "uv", None)
        if tex is not None:
            tex = np.asarray(tex, np.float64)
            tex = tex[:, :2].copy() if tex.ndim == 2 and len(tex) == len(v) else None
        if tex is not None:
            tex[:, 1] = 1.0 - tex[:, 1]  # trimesh keeps v up from the bottom; glTF is down
        material = getattr(getattr(visual, "material", None), "name", None) or ""
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise InvalidMeshError(f"mesh {obj!r} has face indices out of range "
                                   f"({int(((f < 0) | (f >= len(v))).sum())} bad of {f.size}; "
                                   f"{len(v)} vertices)", stage=STAGE, path=name,
                                   fix="re-export the model")
        c = np.empty((len(f), 3, 3), np.int64)
        c[..., 0] = f + n_pos
        c[..., 1] = f + n_uv if tex is not None else -1
        c[..., 2] = f + n_nrm if normals is not None else -1
        pos.append(v)
        n_pos += len(v)
        if tex is not None:
            uv.append(tex)
            n_uv += len(tex)
        if normals is not None:
            nrm.append(normals)
            n_nrm += len(normals)
        aliases = (geom_name,) if geom_name and geom_name != obj else ()
        if obj not in objects:
            objects.append(obj)
        parts.append(_Part(obj, str(material), c, aliases))
    src = _Source(_stack(pos, 3), _stack(uv, 2), _stack(nrm, 3), parts, objects,
                  single_mesh=fmt == "ply")
    src.counts["skipped_geometry"] = skipped
    return src


def _stack(arrays: list, width: int) -> np.ndarray:
    return np.concatenate(arrays) if arrays else np.zeros((0, width))


def _given_normals(geom):
    """Normals stored in the file, or None (trimesh would compute them on access)."""
    cache = getattr(geom, "_cache", None)
    try:
        present = cache is not None and "vertex_normals" in cache
    except TypeError:
        present = False
    if not present:
        return None
    n = np.asarray(geom.vertex_normals, np.float64).reshape(-1, 3)
    return n if len(n) == len(geom.vertices) else None


# --------------------------------------------------------------------------- selection


def _has_word(text: str, words) -> bool:
    low = text.lower()
    return any(w in low for w in words)


def _classify_part(part: _Part) -> str | None:
    """'leaves', 'trunk' or None; the object name decides before the material."""
    for label in (part.name, *part.aliases, part.material):
        if _has_word(label, LEAF_KEYWORDS):
            return "leaves"
        if _has_word(label, TRUNK_KEYWORDS):
            return "trunk"
    return None


def _by_name(parts, wanted: str):
    low = wanted.strip().lower()
    hit = [p for p in parts if p.name.lower() == low or any(a.lower() == low for a in p.aliases)]
    return hit or [p for p in parts if p.material.lower() == low]


def _found(src: _Source, limit: int = 12) -> str:
    """The object (and extra material) names for an error message, at most ``limit``."""
    names = [o or "(unnamed)" for o in src.objects]
    mats = sorted({p.material for p in src.parts if p.material and p.material not in names})

    def cut(items):
        more = len(items) - limit
        return ", ".join(items[:limit]) + (f" and {more} more" if more > 0 else "")

    text = cut(names) or "no named objects"
    if mats:
        text += "; materials: " + cut(mats)
    return text


def _select(src: _Source, options: LoadOptions, name: str):
    """(trunk parts, leaf parts, ignored parts) by override name or keyword."""
    parts = src.parts
    if src.single_mesh:
        return list(parts), [], []
    with_faces = {p.name for p in parts}
    faceless = [o for o in src.objects if o not in with_faces]

    def override(label, wanted):
        hit = _by_name(parts, wanted)
        if not hit:
            if any(o.lower() == wanted.strip().lower() for o in faceless):
                raise InvalidMeshError(f"{label} object {wanted!r} has no faces",
                                       stage=STAGE, path=name,
                                       fix=f"pass --{label} with an object that has faces "
                                       f"(found: {_found(src)})")
            raise InvalidMeshError(f"has no object named {wanted!r} (found: {_found(src)})",
                                   stage=STAGE, path=name,
                                   fix=f"pass --{label} with one of those names")
        return hit

    def ids(chosen):
        return {id(p) for p in chosen} if chosen else set()

    kinds = [_classify_part(p) for p in parts]
    leaves = override("leaves", options.leaves) if options.leaves is not None else None
    trunk = override("trunk", options.trunk) if options.trunk is not None else None
    if trunk is not None and leaves is not None and ids(trunk) & ids(leaves):
        raise OptionsError(f"--trunk {options.trunk!r} and --leaves {options.leaves!r} name the "
                           "same object", stage=STAGE, path=name,
                           fix="pass two different objects")
    if trunk is None:
        taken = ids(leaves)
        rest = [(p, k) for p, k in zip(parts, kinds) if id(p) not in taken]
        trunk = [p for p, k in rest if k == "trunk"]
        one_left = (bool(rest) and len({p.name for p, _ in rest}) == 1
                    and not any(k for _, k in rest))
        if not trunk and one_left and (options.leaves is not None or not any(kinds)):
            # one object left and no names to go by: it is the trunk
            trunk = [p for p, _ in rest]
        if not trunk:
            empty = [o for o in faceless if _has_word(o, TRUNK_KEYWORDS)]
            if empty:
                raise InvalidMeshError(f"trunk object {empty[0]!r} has no faces",
                                       stage=STAGE, path=name,
                                       fix="pass --trunk NAME with an object that has faces")
            raise InvalidMeshError(f"has no trunk object (found: {_found(src)})",
                                   stage=STAGE, path=name, fix="pass --trunk NAME")
    if leaves is None:
        taken = ids(trunk)
        leaves = [p for p, k in zip(parts, kinds) if k == "leaves" and id(p) not in taken]
        if not leaves:
            empty = [o for o in faceless if _has_word(o, LEAF_KEYWORDS)]
            if empty:
                raise InvalidMeshError(f"leaves object {empty[0]!r} has no faces",
                                       stage=STAGE, path=name,
                                       fix="pass --leaves NAME with the leaf object, or "
                                       "remove the empty object")
    taken = ids(trunk) | ids(leaves)
    ignored = [p for p in parts if id(p) not in taken]
    return trunk, leaves, ignored


# --------------------------------------------------------------------------- building


def _assemble(src: _Source, path: Path, fmt: str, up: str, options: LoadOptions,
              ctx: Context) -> Tree:
    name = str(path)
    n_faces = sum(len(p.corners) for p in src.parts)
    if n_faces == 0:
        skipped = src.counts.get("skipped_geometry", 0)
        found = f"{len(src.positions)} vertices" + (
            f", {skipped} point/line geometries skipped" if skipped else "")
        raise InvalidMeshError(f"has no faces ({found})", stage=STAGE, path=name,
                               fix="export the tree as a triangle mesh")
    for arr, what in ((src.positions, "vertex positions"), (src.uvs, "texture coordinates"),
                      (src.normals, "normals")):
        bad = int(np.count_nonzero(~np.isfinite(arr).all(axis=1))) if arr.size else 0
        if bad:
            raise InvalidMeshError(f"{bad} {what} are not finite (nan or inf)", stage=STAGE,
                                   path=name, fix="fix or re-export the model")

    positions = src.positions * float(options.scale)
    normals = src.normals
    if up == "Z":
        positions = _z_up_to_y_up(positions)
        normals = _z_up_to_y_up(normals)

    trunk_parts, leaf_parts, ignored = _select(src, options, name)
    if src.single_mesh and options.leaves is not None:
        ctx.warn(STAGE, f"--leaves ignored: a {fmt.upper()} file holds one mesh (the trunk)")
    if ignored:
        names = ", ".join(dict.fromkeys(p.name or p.material or "(unnamed)" for p in ignored))
        ctx.warn(STAGE, f"ignored objects that are neither trunk nor leaves ({names}); "
                 "name them with --trunk/--leaves", len(ignored))
    if src.counts.get("triangulated"):
        ctx.warn(STAGE, "triangulated polygons with more than 3 corners",
                 src.counts["triangulated"])
    if src.counts.get("short_faces"):
        ctx.warn(STAGE, "dropped faces with fewer than 3 corners", src.counts["short_faces"])
    if src.counts.get("skipped_geometry"):
        ctx.warn(STAGE, "skipped geometry without faces (points, lines)",
                 src.counts["skipped_geometry"])

    stats: dict = {}
    trunk = _build_mesh(positions, src.uvs, normals, trunk_parts, "trunk", ctx, stats, name)
    leaves = None
    if leaf_parts:
        leaves = _build_mesh(positions, src.uvs, normals, leaf_parts, "leaves", ctx, stats, name)

    meta = {
        "format": fmt,
        "up_axis": up,
        "scale": float(options.scale),
        "objects": [o or "(unnamed)" for o in src.objects],
        "materials": list(dict.fromkeys(p.material for p in src.parts if p.material)),
        "trunk_objects": _labels(trunk_parts),
        "leaf_objects": _labels(leaf_parts),
        "ignored_objects": _labels(ignored),
        "source_vertices": int(len(src.positions)),
        "source_faces": int(n_faces),
        "triangulated_polygons": int(src.counts.get("triangulated", 0)),
        "dropped_short_faces": int(src.counts.get("short_faces", 0)),
        "trunk_vertices": trunk.n_vertices,
        "trunk_triangles": trunk.n_faces,
        "leaf_vertices": leaves.n_vertices if leaves is not None else 0,
        "leaf_triangles": leaves.n_faces if leaves is not None else 0,
    }
    for key in ("dropped_degenerate", "dropped_duplicate", "filled_uvs", "computed_normals"):
        meta[key] = int(stats.get(key, 0))
    return Tree(source=name, trunk=trunk, leaves=leaves, meta=meta)


def _labels(parts) -> list:
    return list(dict.fromkeys(p.name or p.material or "(unnamed)" for p in parts))


def _z_up_to_y_up(v: np.ndarray) -> np.ndarray:
    """Rotate -90 degrees about +X: (x, y, z) -> (x, z, -y) (proper rotation)."""
    if v.size == 0:
        return v
    return np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1)


def _corner_keys(c: np.ndarray, n_v: int, n_t: int, n_n: int) -> np.ndarray:
    """One int64 per (v, vt, vn) corner triple (absent uv/normal = -1)."""
    c = c.reshape(-1, 3)
    if (n_v + 1) * (n_t + 1) * (n_n + 1) < 2 ** 62:
        return (c[:, 0] * (n_t + 1) + (c[:, 1] + 1)) * (n_n + 1) + (c[:, 2] + 1)
    # too many for one integer: rank the rows instead
    _, inv = np.unique(c, axis=0, return_inverse=True)
    return inv.reshape(-1).astype(np.int64)


def _first_of_each_set(faces: np.ndarray, n_vertices: int) -> np.ndarray:
    """(m,) bool: the triangle is the first with its (unordered) vertex set."""
    if len(faces) == 0:
        return np.zeros(0, bool)
    srt = np.sort(faces, axis=1)
    if n_vertices < 2 ** 21:
        key = (srt[:, 0] * n_vertices + srt[:, 1]) * n_vertices + srt[:, 2]
        _, first = np.unique(key, return_index=True)
    else:
        _, first = np.unique(srt, axis=0, return_index=True)
    keep = np.zeros(len(faces), bool)
    keep[first] = True
    return keep


def _first_order_unique(keys: np.ndarray):
    """np.unique in first-occurrence order: (first index per unique, inverse)."""
    uniq, first, inv = np.unique(keys, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return first[order], rank[inv.reshape(-1)]


def _build_mesh(positions, uvs, normals, parts, label, ctx, stats, name) -> Mesh:
    """Merge parts, drop bad triangles, and make glTF vertices."""
    corners = np.concatenate([p.corners for p in parts])
    names = list(dict.fromkeys(p.name or p.material or "(unnamed)" for p in parts))
    obj = "+".join(names) if len(names) <= 4 else f"{names[0]}+... ({len(names)} objects)"
    material = "+".join(dict.fromkeys(p.material for p in parts if p.material))
    n_in = len(corners)

    # degenerate: a repeated position index, or (near) collinear corners
    v = corners[..., 0]
    repeated = (v[:, 0] == v[:, 1]) | (v[:, 1] == v[:, 2]) | (v[:, 0] == v[:, 2])
    p = positions[v]
    e1, e2, e3 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 2] - p[:, 1]
    cross = np.linalg.norm(np.cross(e1, e2), axis=1)
    longest = np.max(np.stack([np.einsum("ij,ij->i", e, e) for e in (e1, e2, e3)]), axis=0)
    degenerate = repeated | (cross <= DEGENERATE_RTOL * longest)
    n_degen = int(degenerate.sum())
    corners = corners[~degenerate]

    # glTF vertices: unique (v, vt, vn) corners, first-occurrence order
    keys = _corner_keys(corners, len(positions), len(uvs), len(normals))
    first, inverse = _first_order_unique(keys)
    flat = corners.reshape(-1, 3)[first]  # (v, vt, vn) of each output vertex
    faces = inverse.reshape(-1, 3).astype(np.int64)

    # duplicate: the same set of glTF vertices as an earlier triangle (any winding).  Its
    # vertices all belong to the kept one, so no vertex becomes unused.
    keep = _first_of_each_set(faces, len(first))
    n_dup = int(len(faces) - keep.sum())
    corners, faces = corners[keep], faces[keep]
    if len(faces) == 0:
        raise InvalidMeshError(f"the {label} ({obj}) has no usable triangles ({n_in} faces, "
                               f"{n_degen} degenerate, {n_dup} duplicate)", stage=STAGE,
                               path=name, fix="re-export the model")
    if n_degen:
        ctx.warn(STAGE, "dropped degenerate triangles (repeated vertex or zero area)", n_degen)
    if n_dup:
        ctx.warn(STAGE, "dropped duplicate triangles (same vertices as an earlier one)", n_dup)
    stats["dropped_degenerate"] = stats.get("dropped_degenerate", 0) + n_degen
    stats["dropped_duplicate"] = stats.get("dropped_duplicate", 0) + n_dup

    out_pos = positions[flat[:, 0]]

    out_uv = np.zeros((len(flat), 2))
    has_uv = flat[:, 1] >= 0
    out_uv[has_uv] = uvs[flat[has_uv, 1]]
    n_fill = int(np.count_nonzero(~has_uv))
    if n_fill:
        ctx.warn(STAGE, f"{label} vertices without UVs: set to (0, 0)", n_fill)
    stats["filled_uvs"] = stats.get("filled_uvs", 0) + n_fill

    out_n = np.zeros((len(flat), 3))
    has_n = flat[:, 2] >= 0
    out_n[has_n] = normals[flat[has_n, 2]]
    length = np.linalg.norm(out_n, axis=1)
    need = ~has_n | (length <= 1e-12)
    ok = ~need
    out_n[ok] /= length[ok, None]
    n_comp = int(np.count_nonzero(need))
    if n_comp:
        smooth = _area_weighted_normals(positions, corners[..., 0])
        out_n[need] = smooth[flat[need, 0]]
        ctx.warn(STAGE, f"{label} vertices without normals: computed area-weighted normals", n_comp)
    stats["computed_normals"] = stats.get("computed_normals", 0) + n_comp
    return Mesh(positions=out_pos, normals=out_n, uvs=out_uv, faces=faces, name=obj,
                material=material)


def _area_weighted_normals(positions: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(n, 3) unit normals per source position, area weighted over ``tri`` (t, 3).

    Positions no triangle touches (or whose faces cancel) get +Y.
    """
    p = positions[tri]
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])  # length = 2 * area
    acc = np.zeros((len(positions), 3))
    for j in range(3):
        np.add.at(acc, tri[:, j], fn) if len(tri) < 4096 else _scatter_add(acc, tri[:, j], fn)
    length = np.linalg.norm(acc, axis=1)
    out = np.zeros_like(acc)
    out[:, 1] = 1.0
    ok = length > 1e-300
    out[ok] = acc[ok] / length[ok, None]
    return out


def _scatter_add(acc: np.ndarray, index: np.ndarray, values: np.ndarray) -> None:
    """acc[index] += values with repeats, via bincount (faster than np.add.at)."""
    for k in range(acc.shape[1]):
        acc[:, k] += np.bincount(index, weights=values[:, k], minlength=len(acc))
