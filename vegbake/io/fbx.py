"""FBX input (binary and ASCII 7.x) through ufbx (PyPI ``ufbx``, the bindings of ufbx's C library).

Chosen by measurement against the other PyPI readers (``bench/bench_fbx_readers.py``,
docs/pipeline.md "FBX"): the only candidate that is both right on every test file (axes,
``UnitScaleFactor``, ASCII) and fast.

Every mesh instance becomes one :class:`~vegbake.io.source.Part` per material (named after
its node, the mesh name an alias), in world space: positions by the node's
``geometry_to_world`` matrix (pivots, pre/post rotations and geometric transforms included),
normals by its inverse transpose, the winding flipped under a mirroring matrix.  Polygons are
fan triangulated (counted, as for OBJ).  Coordinates stay in the file's own axes and units:
the loader turns them with what the file declares (``GlobalSettings`` ``UpAxis``,
``FrontAxis``, ``CoordAxis`` and ``UnitScaleFactor``, :attr:`Source.frame` and
:attr:`Source.unit_m`) unless ``--up-axis`` says otherwise.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from ..errors import InputError, InvalidMeshError
from .source import STAGE, Part, Source, read_bytes, short, stack

__all__ = ["read_fbx"]

_FIX = "re-export the FBX (binary or ASCII 7.x), or export the tree as OBJ or glTF"
_NAMES = "XYZ"


def _axis(a) -> tuple[int, float] | None:
    v = int(a)
    if not 0 <= v <= 5:
        return None
    return v // 2, (-1.0 if v % 2 else 1.0)


def _frame(axes):
    """(3, 3) matrix taking file coordinates to (right, up, front) = (+X, +Y, +Z), and the
    declared up axis name; ``(None, None)`` when the file declares no complete frame."""
    parts = [_axis(axes.right), _axis(axes.up), _axis(axes.front)]
    if any(p is None for p in parts) or len({p[0] for p in parts}) != 3:
        return None, None
    m = np.zeros((3, 3))
    for row, (k, s) in enumerate(parts):
        m[row, k] = s
    k, s = parts[1]
    return m, ("-" if s < 0 else "") + _NAMES[k]


def _fan(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Fan triangles of (begin, count) faces: (t, 3) index-buffer positions, the face of each
    triangle, the number of polygons with more than 3 corners and of faces with fewer."""
    begin, count = faces[:, 0].astype(np.int64), faces[:, 1].astype(np.int64)
    short_faces = int(np.count_nonzero(count < 3))
    keep = np.flatnonzero(count >= 3)
    n_tri = count[keep] - 2
    face = np.repeat(keep, n_tri)
    k = np.arange(int(n_tri.sum())) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)
    s = begin[face]
    tri = np.stack([s, s + k + 1, s + k + 2], axis=1)
    return tri, face, int(np.count_nonzero(count > 3)), short_faces


def _merge_normals(values: np.ndarray, index: np.ndarray):
    """One normal for corners whose normals agree to 2**-20 (~1e-6).

    Exporters write FBX normals per polygon corner (``ByPolygonVertex``), and Blender's
    decode of its custom normals leaves the corners of one smooth vertex ~1e-7 apart: as
    distinct values they would split every vertex (a Blender export of the ``paper`` tree
    had 237 446 distinct normals on 103 011 positions).  The first of each group is kept.

    Parameters
    ----------
    values : (n, 3) float64
    index : (c,) int64
        Per polygon corner, the row of ``values``.

    Returns
    -------
    (m, 3) float64, (c,) int64
    """
    if len(values) == 0:
        return values, index
    key = np.round(values * 2.0 ** 20).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")  # groups in first-occurrence order
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return values[first[order]], rank[inv.reshape(-1)][index]


def _uints(values) -> np.ndarray:
    return np.fromiter(values, np.int64, len(values))


def read_fbx(path: Path) -> Source:
    """Read a binary or ASCII FBX into a :class:`Source` (world space, the file's axes and units).

    ufbx runs in a child process (``python -m vegbake.io.fbx FILE``) that hands the arrays
    back as an ``.npz`` on its stdout and leaves with ``os._exit``: the ufbx 0.0.5 bindings
    were measured to crash (SIGSEGV) in the garbage collector after some reads of a mesh's
    material list, which must not take a build down.  The round trip costs about the child's
    start (docs/pipeline.md "FBX").
    """
    name = str(path)
    read_bytes(path, 1)  # a FIFO, device or unreadable file: the usual one-line errors
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    try:
        proc = subprocess.run([sys.executable, "-m", "vegbake.io.fbx", os.fspath(path)],
                              stdin=subprocess.DEVNULL, capture_output=True, env=env)
    except OSError as exc:
        raise InputError(f"cannot start the FBX reader ({short(exc)})", stage=STAGE, path=name,
                         fix="check that Python can start a child process") from None
    out = proc.stdout
    if proc.returncode == 2 and out.startswith(b"ERROR "):
        raise InvalidMeshError(out[6:].decode("utf-8", "replace").strip(), stage=STAGE,
                               path=name, fix=_FIX)
    if proc.returncode != 0 or not out.startswith(b"PK"):
        why = (proc.stderr.decode("utf-8", "replace").strip().splitlines() or [""])[-1]
        raise InvalidMeshError(f"the FBX reader failed (exit {proc.returncode}"
                               f"{': ' + why[:100] if why else ''})", stage=STAGE, path=name,
                               fix=_FIX)
    return _unpack(out, path)


def _pack(src: Source) -> bytes:
    buf = io.BytesIO()
    records, blobs = getattr(src, "fbx_materials", ([], []))
    meta = {"parts": [[p.name, p.material, list(p.aliases)] for p in src.parts],
            "objects": src.objects, "counts": src.counts, "declared_up": src.declared_up,
            "unit_m": src.unit_m, "materials": records}
    arrays = {f"part{k}": p.corners for k, p in enumerate(src.parts)}
    arrays.update({f"blob{k}": np.frombuffer(b, np.uint8) for k, b in enumerate(blobs)})
    if src.frame is not None:
        arrays["frame"] = src.frame
    np.savez(buf, meta=np.frombuffer(json.dumps(meta).encode(), np.uint8),
             positions=src.positions, uvs=src.uvs, normals=src.normals, **arrays)
    return buf.getvalue()


def _unpack(data: bytes, path: Path) -> Source:
    from .fbx_materials import build

    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        meta = json.loads(z["meta"].tobytes().decode())
        parts = [Part(n, m, z[f"part{k}"], tuple(a)) for k, (n, m, a) in enumerate(meta["parts"])]
        src = Source(z["positions"], z["uvs"], z["normals"], parts, meta["objects"],
                     meta["counts"])
        src.frame = z["frame"] if "frame" in z.files else None
        blobs = [z[f"blob{k}"].tobytes() for k in range(sum(f.startswith("blob")
                                                            for f in z.files))]
    src.materials = build(meta["materials"], blobs, path)
    src.declared_up = meta["declared_up"]
    src.unit_m = float(meta["unit_m"])
    return src


_HOLD: list = []


def _child(path: str) -> int:
    """The child's work: read ``path`` with ufbx, write the npz (or ``ERROR message``)."""
    import gc

    gc.disable()  # the crash was in the cyclic collector; the child is short-lived
    out = sys.stdout.buffer
    try:
        import ufbx
    except ImportError:
        out.write(b"ERROR reading FBX needs the ufbx package (pip install ufbx)")
        return 2
    try:
        data = read_bytes(path)
        # use_blender_pbr_material: Blender's exporter writes its Principled BSDF into the
        # Phong properties (roughness as ShininessExponent); ufbx undoes that for its files
        scene = ufbx.load_memory(data, filename=path, ignore_animation=True,
                                 load_external_files=False, use_blender_pbr_material=True)
    except ufbx.UfbxError as exc:
        out.write(f"ERROR not a readable FBX file ({short(exc)})".encode())
        return 2
    except Exception as exc:  # noqa: BLE001 - any failure is one line in the parent
        out.write(f"ERROR cannot read the FBX file ({short(exc)})".encode())
        return 2
    keep: list = [scene]
    _HOLD.append(keep)  # never freed: the bindings' deallocation is what crashed
    try:
        src = _scene_source(scene, keep, path)
    except (ValueError, IndexError, TypeError, MemoryError) as exc:
        out.write(f"ERROR cannot read the FBX data ({short(exc)})".encode())
        return 2
    out.write(_pack(src))
    return 0


def _values(lst, width: int, keep: list) -> np.ndarray:
    keep.append(lst)
    view = memoryview(lst)
    keep.append(view)
    return np.array(view, np.float64).reshape(-1, width)


def _scene_source(scene, keep: list, name: str) -> Source:
    pos, uv, nrm, parts, objects, all_mats = [], [], [], [], [], []
    n_pos = n_uv = n_nrm = 0
    counts = {"triangulated": 0, "short_faces": 0, "skipped_geometry": 0}
    for node in scene.nodes:
        mesh = node.mesh
        if mesh is None:
            continue
        node_name = str(node.name or "")
        if node_name not in objects:
            objects.append(node_name)
        # material names first: index access only (ufbx 0.0.5's list iterator yields
        # generators), and read after the mesh's arrays they crashed (SIGSEGV) on an
        # assimp ASCII file
        mats = node.materials
        keep.append(mats)
        objs = [mats[i] for i in range(len(mats))]
        keep += objs  # freeing a Material right after reading its name crashed
        all_mats += objs
        materials = [str(m_.name or "") for m_ in objs]
        vp = mesh.vertex_position
        if not vp.exists or mesh.num_faces == 0:
            counts["skipped_geometry"] += 1
            continue
        keep += [node, mesh]
        faces = _values(mesh.faces, 2, keep).astype(np.int64)
        tri_idx, tri_face, n_poly, n_short = _fan(faces)
        counts["triangulated"] += n_poly
        counts["short_faces"] += n_short
        if len(tri_idx) == 0:
            continue
        m = node.geometry_to_world
        mat = np.array([tuple(m.c0), tuple(m.c1), tuple(m.c2), tuple(m.c3)], np.float64).T
        lin, shift = mat[:, :3], mat[:, 3]
        det = float(np.linalg.det(lin))
        if det < 0:
            tri_idx = tri_idx[:, ::-1]  # a mirroring node keeps the faces front facing

        v = _values(vp.values, 3, keep) @ lin.T + shift
        corners = np.empty((len(tri_idx), 3, 3), np.int64)
        corners[..., 0] = _uints(vp.indices)[tri_idx] + n_pos
        pos.append(v)
        n_pos += len(v)
        uv_attr = mesh.vertex_uv
        if uv_attr.exists:
            t = _values(uv_attr.values, 2, keep)
            t[:, 1] = 1.0 - t[:, 1]  # FBX's v is up from the bottom, glTF's down from the top
            corners[..., 1] = _uints(uv_attr.indices)[tri_idx] + n_uv
            uv.append(t)
            n_uv += len(t)
        else:
            corners[..., 1] = -1
        n_attr = mesh.vertex_normal
        if n_attr.exists and abs(det) > 0:
            nv, n_idx = _merge_normals(_values(n_attr.values, 3, keep),
                                       _uints(n_attr.indices))
            nv = nv @ np.linalg.inv(lin)  # inverse transpose
            corners[..., 2] = n_idx[tri_idx] + n_nrm
            nrm.append(nv)
            n_nrm += len(nv)
        else:
            corners[..., 2] = -1

        mesh_name = str(mesh.name or "")
        aliases = tuple(a for a in (mesh_name,) if a and a != node_name)
        if len(materials) <= 1:
            parts.append(Part(node_name, materials[0] if materials else "", corners, aliases))
            continue
        face_mat = _uints(mesh.face_material)[tri_face] if len(mesh.face_material) else \
            np.zeros(len(tri_face), np.int64)
        for k in np.unique(face_mat):  # one part per material, in material order
            sel = face_mat == k
            label = materials[int(k)] if 0 <= int(k) < len(materials) else ""
            parts.append(Part(node_name, label, corners[sel], aliases))
    src = Source(stack(pos, 3), stack(uv, 2), stack(nrm, 3), parts, objects, counts)
    from .fbx_materials import collect

    blobs: list = []
    src.fbx_materials = (collect(all_mats, keep, blobs), blobs)
    settings = scene.settings
    src.frame, src.declared_up = _frame(settings.axes)
    unit = float(settings.unit_meters)
    src.unit_m = unit if np.isfinite(unit) and unit > 0 else 0.01  # FBX's default: centimetres
    return src


if __name__ == "__main__":
    code = _child(sys.argv[1])
    sys.stdout.flush()
    os._exit(code)  # never the interpreter's teardown (see read_fbx)
