"""PLY reader (ascii, binary little and big endian) that checks the header against the data.

The whole file is one mesh (the trunk).  ``vertex`` gives x, y, z and optional nx, ny, nz
and s, t / u, v / texture_u, texture_v; ``face`` gives ``vertex_indices`` (or
``vertex_index``) lists, triangulated (fans of convex polygons, concave ones ear clipped).
Other elements are read and ignored.  A header whose element counts do not match the data
(too few rows, or bytes/lines left over) is refused, as are face indices past the vertex
count.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError, InvalidMeshError
from ..geometry.polygons import triangulate_polygons
from .source import FIX_FORMAT, STAGE, Part, Source, read_bytes

__all__ = ["read_ply"]

_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2",
          "int16": "i2", "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4",
          "uint": "u4", "uint32": "u4", "float": "f4", "float32": "f4", "double": "f8",
          "float64": "f8"}
_UV_NAMES = (("s", "t"), ("u", "v"), ("texture_u", "texture_v"), ("texture_s", "texture_t"))
_FIX = "re-export the model (the PLY header and its data disagree)"


class _Element:
    def __init__(self, name: str, count: int):
        self.name, self.count = name, count
        self.props: list = []  # (name, dtype str) or (name, (count dtype, item dtype))


def _header(data: bytes, name: str):
    def bad(msg, cls=InputError, fix=FIX_FORMAT):
        return cls(msg, stage=STAGE, path=name, fix=fix)

    if not data.startswith(b"ply"):
        raise bad("not a PLY file (no 'ply' magic)")
    end = data.find(b"end_header")
    if end < 0:
        raise bad("not a readable PLY file (no end_header)")
    body = data.index(b"\n", end) + 1 if b"\n" in data[end:] else len(data)
    try:
        lines = data[:end].decode("ascii").replace("\r", "").split("\n")
    except UnicodeDecodeError:
        raise bad("not a readable PLY file (header is not ASCII)") from None
    fmt, elements = None, []
    for number, line in enumerate(lines[1:], start=2):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        try:
            if words[0] == "format":
                fmt = words[1]
                if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
                    raise ValueError(f"format {fmt!r}")
            elif words[0] == "element":
                count = int(words[2])
                if count < 0:
                    raise ValueError("negative count")
                elements.append(_Element(words[1], count))
            elif words[0] == "property":
                if not elements:
                    raise ValueError("property before any element")
                if words[1] == "list":
                    elements[-1].props.append((words[4], (_TYPES[words[2]], _TYPES[words[3]])))
                else:
                    elements[-1].props.append((words[2], _TYPES[words[1]]))
            else:
                raise ValueError(f"unknown keyword {words[0]!r}")
        except (IndexError, KeyError, ValueError) as exc:
            raise bad(f"PLY header line {number} {line.strip()[:60]!r} is invalid ({exc})",
                      InvalidMeshError, _FIX) from None
    if fmt is None:
        raise bad("PLY header has no format line", InvalidMeshError, _FIX)
    return fmt, elements, body


def _binary(data: bytes, pos: int, el: _Element, order: str, name: str):
    """(columns dict, new position) of one binary element."""
    lists = [p for p in el.props if isinstance(p[1], tuple)]

    def short(what):
        return InvalidMeshError(f"the header declares {el.count} '{el.name}' elements but the "
                                f"data ends inside {what}", stage=STAGE, path=name, fix=_FIX)

    if not lists:
        dt = np.dtype([(n, order + t) for n, t in el.props])
        if pos + dt.itemsize * el.count > len(data):
            raise short(f"'{el.name}' {(len(data) - pos) // max(dt.itemsize, 1) + 1}")
        rows = np.frombuffer(data, dt, count=el.count, offset=pos)
        return {n: rows[n] for n, _ in el.props}, pos + dt.itemsize * el.count
    if el.count == 0:
        return {n: np.zeros(0) for n, _ in el.props}, pos
    # guess every list has the length of the first row's, then check
    fields, off, empty = [], pos, False
    for n, t in el.props:
        if isinstance(t, tuple):
            if off + np.dtype(t[0]).itemsize > len(data):
                raise short(f"'{el.name}' 1")
            k = int(np.frombuffer(data, order + t[0], count=1, offset=off)[0])
            fields.append((n + "__n", order + t[0]))
            fields.append((n, order + t[1], (max(k, 1),)))
            empty |= k == 0
            off += np.dtype(t[0]).itemsize + k * np.dtype(t[1]).itemsize
        else:
            fields.append((n, order + t))
            off += np.dtype(t).itemsize
    dt = np.dtype(fields)
    if not empty and pos + dt.itemsize * el.count <= len(data):
        rows = np.frombuffer(data, dt, count=el.count, offset=pos)
        uniform = all(np.all(rows[n + "__n"] == rows[n].shape[1])
                      for n, t in el.props if isinstance(t, tuple))
        if uniform:
            return {n: rows[n] for n, _ in el.props}, pos + dt.itemsize * el.count
    # mixed list lengths: walk the rows
    cols: dict = {n: [] for n, _ in el.props}
    for i in range(el.count):
        for n, t in el.props:
            if isinstance(t, tuple):
                cdt, idt = np.dtype(order + t[0]), np.dtype(order + t[1])
                if pos + cdt.itemsize > len(data):
                    raise short(f"'{el.name}' {i + 1}")
                k = int(np.frombuffer(data, cdt, count=1, offset=pos)[0])
                pos += cdt.itemsize
                if k < 0 or pos + k * idt.itemsize > len(data):
                    raise short(f"'{el.name}' {i + 1}")
                cols[n].append(np.frombuffer(data, idt, count=k, offset=pos))
                pos += k * idt.itemsize
            else:
                sdt = np.dtype(order + t)
                if pos + sdt.itemsize > len(data):
                    raise short(f"'{el.name}' {i + 1}")
                cols[n].append(np.frombuffer(data, sdt, count=1, offset=pos)[0])
                pos += sdt.itemsize
    return {n: (v if isinstance(t, tuple) else np.asarray(v)) for (n, t), v in
            zip(el.props, cols.values())}, pos


def _ascii(lines: list, start: int, el: _Element, name: str):
    """(columns dict, next line) of one ascii element."""
    if start + el.count > len(lines):
        raise InvalidMeshError(f"the header declares {el.count} '{el.name}' elements, the "
                               f"file has {max(len(lines) - start, 0)}", stage=STAGE,
                               path=name, fix=_FIX)
    rows = lines[start:start + el.count]
    lists = [p for p in el.props if isinstance(p[1], tuple)]
    cols: dict = {}
    try:
        if not lists:
            arr = np.array([r.split() for r in rows], dtype=np.float64) if rows else \
                np.zeros((0, len(el.props)))
            if arr.ndim != 2 or arr.shape[1] != len(el.props):
                raise ValueError("wrong number of values on a line")
            for j, (n, _) in enumerate(el.props):
                cols[n] = arr[:, j]
        else:
            cols = {n: [] for n, _ in el.props}
            for r in rows:
                tok = r.split()
                k = 0
                for n, t in el.props:
                    if isinstance(t, tuple):
                        m = int(tok[k])
                        if m < 0 or k + 1 + m > len(tok):
                            raise ValueError("list longer than its line")
                        cols[n].append(np.asarray(tok[k + 1:k + 1 + m], np.float64))
                        k += 1 + m
                    else:
                        cols[n].append(float(tok[k]))
                        k += 1
                if k != len(tok):
                    raise ValueError("extra values on a line")
            cols = {n: (v if isinstance(t, tuple) else np.asarray(v)) for (n, t), v in
                    zip(el.props, cols.values())}
    except (ValueError, IndexError) as exc:
        raise InvalidMeshError(f"'{el.name}' data is not what the header declares ({exc})",
                               stage=STAGE, path=name, fix=_FIX) from None
    return cols, start + el.count


def _faces(column, positions: np.ndarray, name: str):
    """(t, 3) triangles (fans of convex polygons, concave ones ear clipped), triangulated
    count, dropped short-face count."""
    n_vertices = len(positions)
    if isinstance(column, np.ndarray) and column.ndim == 2:
        polys = column.astype(np.int64)
        counts = np.full(len(polys), polys.shape[1])
        flat = polys.reshape(-1)
    else:
        counts = np.array([len(c) for c in column], np.int64)
        flat = np.concatenate([np.asarray(c, np.int64) for c in column]) if len(column) else \
            np.zeros(0, np.int64)
    if len(counts) and counts.min() == 0:
        k = int(np.flatnonzero(counts == 0)[0])
        raise InvalidMeshError(f"face {k + 1} has no vertices ({int((counts == 0).sum())} such "
                               "faces): the header's element counts do not match the data",
                               stage=STAGE, path=name, fix=_FIX)
    if len(flat) and (flat.min() < 0 or flat.max() >= n_vertices):
        bad = int(np.count_nonzero((flat < 0) | (flat >= n_vertices)))
        raise InvalidMeshError(f"{bad} face indices are out of range ({n_vertices} vertices)",
                               stage=STAGE, path=name, fix=_FIX)
    # fans for triangles and convex polygons, ear clipping for concave ones
    corner, _, _ = triangulate_polygons(positions, flat, counts)
    tri = flat[corner] if len(corner) else np.zeros((0, 3), np.int64)
    return tri, int(np.count_nonzero(counts > 3)), int(np.count_nonzero(counts < 3))


def read_ply(path: Path) -> Source:
    """Read a PLY file into a :class:`Source` with one part (the trunk)."""
    name = str(path)
    data = read_bytes(path)
    fmt, elements, body = _header(data, name)
    cols: dict = {}
    if fmt == "ascii":
        text = data[body:].decode("ascii", "replace").replace("\r", "")
        lines = [ln for ln in text.split("\n") if ln.strip()]
        at = 0
        for el in elements:
            cols[el.name], at = _ascii(lines, at, el, name)
        if at != len(lines):
            raise InvalidMeshError(f"{len(lines) - at} lines follow the last element the header "
                                   "declares (its element counts are too small)", stage=STAGE,
                                   path=name, fix=_FIX)
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        pos = body
        for el in elements:
            cols[el.name], pos = _binary(data, pos, el, order, name)
        if pos != len(data):
            raise InvalidMeshError(f"{len(data) - pos} bytes follow the last element the header "
                                   "declares (its element counts are too small)", stage=STAGE,
                                   path=name, fix=_FIX)
    vert = cols.get("vertex")
    if vert is None or not all(k in vert for k in "xyz"):
        raise InvalidMeshError("has no 'vertex' element with x, y, z", stage=STAGE, path=name,
                               fix="export the tree as a triangle mesh")
    positions = np.stack([np.asarray(vert[k], np.float64) for k in "xyz"], axis=1)
    normals = None
    if all(k in vert for k in ("nx", "ny", "nz")):
        normals = np.stack([np.asarray(vert[k], np.float64) for k in ("nx", "ny", "nz")], axis=1)
    uvs = None
    for a, b in _UV_NAMES:
        if a in vert and b in vert:
            uvs = np.stack([np.asarray(vert[a], np.float64),
                            1.0 - np.asarray(vert[b], np.float64)], axis=1)  # v up -> glTF v down
            break
    face = cols.get("face", {})
    column = face.get("vertex_indices", face.get("vertex_index"))
    tri, n_poly, n_short = (_faces(column, positions, name) if column is not None
                            else (np.zeros((0, 3), np.int64), 0, 0))
    c = np.empty((len(tri), 3, 3), np.int64)
    c[..., 0] = tri
    c[..., 1] = tri if uvs is not None else -1
    c[..., 2] = tri if normals is not None else -1
    parts = [Part(path.stem, "", c)] if len(tri) else []
    src = Source(positions, uvs if uvs is not None else np.zeros((0, 2)),
                 normals if normals is not None else np.zeros((0, 3)), parts, [path.stem],
                 single_mesh=True)
    unused = len(positions) - len(np.unique(tri)) if len(tri) else 0
    src.counts.update(triangulated=n_poly, short_faces=n_short, unused_vertices=unused,
                      skipped_geometry=0 if column is not None or not len(positions) else 1)
    return src
