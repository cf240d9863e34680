"""Vectorised OBJ reader: ``v``, ``vt``, ``vn``, ``f``, ``o``, ``g``, ``usemtl`` (the rest is ignored).

The whole file is classified line by line with numpy and each statement block parsed with
one ``np.fromstring``; convex polygons are fan triangulated, concave ones ear clipped
(:mod:`vegbake.geometry.polygons`).  A UTF-8 byte order mark is skipped.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import InputError, InvalidMeshError
from ..geometry.polygons import triangulate_polygons
from .source import FIX_FORMAT, STAGE, Part, Source, read_bytes

__all__ = ["read_obj"]

# line kinds of the OBJ classifier
_K_OTHER, _K_V, _K_VT, _K_VN, _K_F, _K_O, _K_G, _K_MTL = range(8)
_SP, _NL, _SLASH = 32, 10, 47
#: One face corner: v, v/vt, v//vn or v/vt/vn.
_CORNER = re.compile(r"^[+-]?\d+(/[+-]?\d*/[+-]?\d+|/[+-]?\d+)?$")


def read_obj(path: Path) -> Source:
    """Vectorised OBJ reader (v, vt, vn, f, o, g, usemtl; the rest is ignored)."""
    name = str(path)
    data = read_bytes(path)
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]  # UTF-8 byte order mark (Windows editors)
    if b"\x00" in data[:1 << 16]:
        raise InputError("not an OBJ file (binary data)", stage=STAGE, path=name,
                         fix=FIX_FORMAT)
    if not data or data.isspace():
        raise InvalidMeshError("is empty (no vertices or faces)", stage=STAGE, path=name,
                               fix="export the tree as a triangle mesh")
    # normalise whitespace and comments without changing line numbers
    if b"\r" in data:
        data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    if b"\t" in data or b"\f" in data or b"\v" in data:
        data = data.replace(b"\t", b" ").replace(b"\f", b" ").replace(b"\v", b" ")
    if b"#" in data:
        data = _strip_comments(data)
    if not data.endswith(b"\n"):
        data += b"\n"
    buf, starts, ends = _lines(data)
    if (buf[starts] == _SP).any():  # indented lines (a byte search for b"\n " is slower)
        data = re.sub(rb"(?m)^ +", b"", data)
        buf, starts, ends = _lines(data)
    kind = _classify(buf, starts, ends)

    idx = {k: np.flatnonzero(kind == k) for k in (_K_V, _K_VT, _K_VN, _K_F)}
    if len(idx[_K_V]) == 0 and len(idx[_K_F]) == 0:
        raise InputError("not an OBJ file (no 'v' or 'f' lines)", stage=STAGE, path=name,
                         fix=FIX_FORMAT)

    # blank the statement keywords so each block is plain numbers
    work = buf.copy()
    for k, width in ((_K_V, 1), (_K_VT, 2), (_K_VN, 2), (_K_F, 1)):
        for j in range(width):
            work[starts[idx[k]] + j] = _SP

    positions = _parse_floats(work, starts, ends, idx[_K_V], 3, 3, "v", name)
    uvs = _parse_floats(work, starts, ends, idx[_K_VT], 1, 2, "vt", name)
    normals = _parse_floats(work, starts, ends, idx[_K_VN], 3, 3, "vn", name)
    uvs[:, 1] = 1.0 - uvs[:, 1]  # OBJ v is up from the image bottom, glTF v is down

    corner, count = _parse_faces(work, starts, ends, idx[_K_F], name)
    lines = idx[_K_F].astype(np.int64)
    n_short = int(np.count_nonzero(count < 3))
    n_poly = int(np.count_nonzero(count > 3))
    if n_short == 0 and n_poly == 0:  # all triangles
        tri_line = lines
        corners = _resolve_indices(corner.reshape(-1, 3, 3), tri_line, idx, len(positions),
                                   len(uvs), len(normals), name)
    else:
        corner = _resolve_indices(corner[:, None, :], np.repeat(lines, count), idx,
                                  len(positions), len(uvs), len(normals), name)[:, 0, :]
        # fans for triangles and convex polygons, ear clipping for the others
        tri, poly, _ = triangulate_polygons(positions, corner[:, 0], count)
        corners, tri_line = corner[tri], lines[poly]

    # objects (last o/g) and materials (last usemtl) of each face line
    parts, objects = _obj_parts(data, kind, starts, ends, corners, tri_line)
    src = Source(positions, uvs, normals, parts, objects)
    src.counts.update(triangulated=n_poly, short_faces=n_short)
    if b"mtllib" in data:
        src.materials = obj_materials(path, data)
    return src




def obj_materials(path: Path, data: bytes) -> dict:
    """``{name: Material}`` of the ``mtllib`` files an OBJ names (:mod:`vegbake.io.mtl`).

    A name that is the whole rest of the line is one file (names with spaces), else each
    whitespace-separated token is; missing ``.mtl`` files define nothing (the build falls
    back to vegbake's procedural materials, as before).
    """
    from .inputs import mtllib_matches
    from .mtl import read_mtl
    from .textures import resolve

    libs, missing = [], []
    for m in mtllib_matches(data):
        rest = m.group(1).decode("utf-8", "replace").strip()
        whole = resolve(rest, base=path.parent, root=path.parent, referrer=path,
                        what=f"mtllib {rest!r}")  # confined before it is even looked at
        names = [rest] if whole is not None and whole.is_file() else rest.split()
        for n in names:
            p = resolve(n, base=path.parent, root=path.parent, referrer=path,
                        what=f"mtllib {n!r}")
            if p is not None and p.is_file():
                if p not in libs:
                    libs.append(p)
            elif p is not None:
                missing.append(f"mtllib {p}: file not found")
    out = read_mtl(libs, root=path.parent, referrer=path) if libs else {}
    if missing:
        out[MISSING_MTL] = missing  # the loader says so (materials_select)
    return out


#: Key of :func:`obj_materials`'s result listing ``mtllib`` files that do not exist.
MISSING_MTL = "\0missing mtllib"


def _strip_comments(data: bytes) -> bytes:
    """``data`` without its ``#`` comments (each up to, not including, its newline)."""
    parts, pos = [], 0
    for _ in range(1024):  # a header of a few comment lines: cut them out directly
        i = data.find(b"#", pos)
        if i < 0:
            return b"".join(parts + [data[pos:]])
        parts.append(data[pos:i])
        pos = data.find(b"\n", i)
        if pos < 0:
            return b"".join(parts)
    return b"".join(parts) + re.sub(rb"#[^\n]*", b"", data[pos:])


def _lines(data: bytes):
    """The bytes of ``data`` (newline-terminated) as uint8, and each line's start and end."""
    buf = np.frombuffer(data, np.uint8)
    ends = np.flatnonzero(buf == _NL)
    starts = np.empty_like(ends)
    starts[0] = 0
    starts[1:] = ends[:-1] + 1
    return buf, starts, ends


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
        flat = np.fromstring(block, dtype=np.float64, sep=" ")  # the array itself: no copy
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
    """Raw (c, 3) OBJ index triples of every corner (0 = absent) and (n,) corners per line.

    Corners are ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn``.  An index 0 (OBJ counts from 1,
    or from -1 backwards) is refused with its line number.
    """
    n = len(lines)
    if n == 0:
        return np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    block = _block(work, starts, ends, lines)  # a copy, ours to change
    slash = np.flatnonzero(block == _SLASH)
    if len(slash):
        _refuse_zero_index(block, slash, lines, name)
    if len(slash) > 1 and (np.diff(slash) == 1).any():  # "//": v//vn corners
        block = np.frombuffer(block.tobytes().replace(b"//", b"/0/"), np.uint8).copy()
        slash = np.flatnonzero(block == _SLASH)
    _, corner_at = _split_tokens(block)
    count = _per_line(block, corner_at)  # corners per face line
    n_tok = len(corner_at)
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
    block[slash] = _SP  # digits only
    try:
        flat = np.fromstring(block, dtype=np.int64, sep=" ")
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

    return corner, count


def _refuse_zero_index(block: np.ndarray, slash: np.ndarray, lines: np.ndarray,
                       name: str) -> None:
    """One-line error for a texture or normal index that is 0 (``f 1//0``; OBJ counts from 1,
    or back from -1): that is no element, and was read as "absent".

    ``slash`` holds the positions of every ``/`` in ``block`` (which ends with a newline):
    such a field starts after one, so only the bytes after slashes are looked at."""
    def is_sep(b):
        return (b == _SP) | (b == _SLASH) | (b == _NL)

    nxt = block[slash + 1]
    cand = slash[nxt == 48] + 1
    signed = (nxt == 43) | (nxt == 45)
    if signed.any():
        s2 = slash[signed]
        cand = np.union1d(cand, s2[block[s2 + 2] == 48] + 2)
    if len(cand) == 0:
        return
    bad = []
    for c in cand.tolist():  # few: indices have no leading zeros unless they are 0
        e = c
        while block[e] == 48:
            e += 1
        if is_sep(block[e]):
            bad.append(c)  # a texture or normal field (a vertex 0 is out of range below)
            if len(bad) > 1000:
                break
    if not bad:
        return
    bad = np.asarray(bad)
    nl = np.flatnonzero(block == _NL)
    which = np.searchsorted(nl, bad)
    first, ln = int(bad[0]), int(which[0])
    line_start = int(nl[ln - 1]) + 1 if ln else 0
    spaces = np.flatnonzero(block[line_start:first] == _SP)
    tok_start = line_start + int(spaces[-1]) + 1 if len(spaces) else line_start
    tok_end = first + int(np.flatnonzero((block[first:] == _SP) | (block[first:] == _NL))[0])
    k = int(np.count_nonzero(block[tok_start:first] == _SLASH))
    text = bytes(block[tok_start:tok_end]).decode("ascii", "replace")
    field = ("vertex", "texture coordinate", "normal")[min(k, 2)]
    raise InvalidMeshError(
        f"line {int(lines[which[0]]) + 1}: face corner {text!r} has {field} index 0 "
        f"({len(np.unique(which))} face line(s) with an index 0; OBJ indices start at 1, or count "
        "back from -1)", stage=STAGE, path=name,
        fix="re-export the model (its faces point at elements that are not in the file)")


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
            zero = " (OBJ indices start at 1, or count back from -1)" \
                if raw[first, k] == 0 else ""
            raise InvalidMeshError(
                f"line {int(tri_line[first]) + 1}: face index {int(raw[first, k])} is out of "
                f"range{zero}, the file has {sizes[j]} '{('v', 'vt', 'vn')[j]}' lines "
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
        parts.append(Part(obj, mat, corners[rows]))
        if obj not in seen:
            seen.add(obj)
            objects.append(obj)
    return parts, objects

