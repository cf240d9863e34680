"""Which FBX reader: the PyPI candidates measured for correctness and speed on ez-tree FBX files.

    # each candidate in its own venv (ufbx and pyufbx both install the module `ufbx`):
    python bench/bench_fbx_readers.py read NAME OUT.npz FILE.fbx...     # in the candidate's venv
    python bench/bench_fbx_readers.py compare REF.obj RESULT.npz...     # in vegbake's venv

``read`` loads every FILE with the candidate NAME (``ufbx``, ``pyufbx``, ``assimp_py``,
``impasse``, ``pyassimp``, or ``vegbake``: vegbake's reader, ufbx in a child process), takes each mesh instance's triangles to the world frame, then to
+Y up and metres from what the file declares (the axes and the unit, as FBX GlobalSettings
holds them), and saves the triangle soup and the load time (best of 3, file in the page cache).
``compare`` matches every triangle of the OBJ the FBX was exported from (loaded by vegbake,
turned by the file's known rotation) to the reader's nearest triangle and reports the worst
corner distance over the tree height (winding kept: only cyclic corner orders match), and the
triangle counts.  docs/pipeline.md ("FBX") has the figures.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

AXES = {"X": 0, "Y": 1, "Z": 2}


def _to_y_up_metres(soup, right, up, front, unit_m):
    """soup (t, 3, 3) in file coordinates -> +X right, +Y up, +Z front, metres.

    right, up, front: signed file axes as (index, sign)."""
    r = np.zeros((3, 3))
    for row, (i, s) in enumerate((right, up, front)):
        r[row, i] = s
    return (soup @ r.T) * unit_m


def _fan(starts, counts, index):
    """Fan-triangulate faces given by (start, count) into (t, 3) index-buffer positions."""
    starts = np.asarray(starts, np.int64)
    counts = np.asarray(counts, np.int64)
    ok = counts >= 3
    starts, counts = starts[ok], counts[ok]
    n_tri = counts - 2
    face = np.repeat(np.arange(len(starts)), n_tri)
    k = np.arange(n_tri.sum()) - np.repeat(np.cumsum(n_tri) - n_tri, n_tri)
    s = starts[face]
    return np.stack([index[s], index[s + k + 1], index[s + k + 2]], axis=1)


# --------------------------------------------------------------------------- candidates


def read_ufbx(path):
    import ufbx  # PyPI ufbx 0.0.5 (the generated bindings of the whole ufbx API)

    scene = ufbx.load_file(str(path))
    st = scene.settings
    soups = []
    views = []  # ufbx 0.0.5 crashed (SIGSEGV) on the next access once a view was released
    for node in scene.nodes:
        mesh = node.mesh
        if mesh is None:
            continue
        vp = mesh.vertex_position
        # Vec3List and FaceList have the buffer protocol (copied at once: the scene owns
        # the memory); Uint32List does not
        views += [memoryview(vp.values), memoryview(mesh.faces)]
        values = np.array(views[-2], np.float64).reshape(-1, 3)
        idx = np.fromiter(vp.indices, np.int64, len(vp.indices))
        faces = np.array(views[-1], np.int64).reshape(-1, 2)
        tri = _fan(faces[:, 0], faces[:, 1], idx)
        m = node.geometry_to_world
        mat = np.array([tuple(m.c0), tuple(m.c1), tuple(m.c2), tuple(m.c3)]).T  # (3, 4)
        world = values @ mat[:, :3].T + mat[:, 3]
        if np.linalg.det(mat[:, :3]) < 0:
            tri = tri[:, ::-1]
        soups.append(world[tri])
    ax = st.axes
    axes = [(int(a) // 2, -1 if int(a) % 2 else 1) for a in (ax.right, ax.up, ax.front)]
    unit = float(st.unit_meters)
    for v in views:
        v.release()
    return np.concatenate(soups), axes, unit


def read_pyufbx(path):
    import ufbx  # PyPI pyufbx 0.0.7 (Cython bindings, numpy arrays)

    with ufbx.Scene.load_file(str(path)) as scene:
        st = scene.settings
        soups = []
        for node in scene.nodes:
            mesh = node.mesh
            if mesh is None:
                continue
            pos = np.asarray(mesh.vertex_positions, np.float64)  # per vertex (float32!)
            idx = np.asarray(mesh.indices, np.int64)  # index -> ... see below
            faces = np.asarray(mesh.faces, np.int64).reshape(-1, 2)
            tri = _fan(faces[:, 0], faces[:, 1], idx)
            m = np.asarray(node.node_to_world, np.float64)  # rows are columns (transposed)
            world = pos @ m[:3, :3] + m[3, :3]
            if np.linalg.det(m[:3, :3]) < 0:
                tri = tri[:, ::-1]
            soups.append(world[tri])
        ax = st.axes
        axes = [(int(a) // 2, -1 if int(a) % 2 else 1) for a in (ax.right, ax.up, ax.front)]
        unit = float(st.unit_meters)
    return np.concatenate(soups), axes, unit


def _assimp_axes(meta):
    def g(key, default):
        v = meta.get(key, default)
        return int(v) if v is not None else default
    up = (g("UpAxis", 1), g("UpAxisSign", 1))
    front = (g("FrontAxis", 2), g("FrontAxisSign", 1))
    right = (g("CoordAxis", 0), g("CoordAxisSign", 1))
    return [right, up, front], float(meta.get("UnitScaleFactor", 1.0) or 1.0) * 0.01


def read_assimp_py(path):
    import assimp_py  # PyPI assimp-py 1.1.0 (bundled assimp)

    scene = assimp_py.import_file(str(path), assimp_py.Process_Triangulate)
    soups = []

    def walk(node, parent):
        m = parent @ np.asarray(node.transformation, np.float64).reshape(4, 4)
        for mi in node.mesh_indices:
            mesh = scene.meshes[mi]
            v = np.asarray(mesh.vertices, np.float64).reshape(-1, 3)
            tri = np.asarray(mesh.indices, np.int64).reshape(-1, 3)
            world = v @ m[:3, :3].T + m[:3, 3]
            soups.append(world[tri])
        for c in node.children:
            walk(c, m)

    walk(scene.root_node, np.eye(4))
    # assimp-py exposes no scene metadata: the FBX importer's axes and unit are not visible
    return np.concatenate(soups), [(0, 1), (1, 1), (2, 1)], 1.0


def _read_assimp_ctypes(path, mod):
    soups = []
    with mod.load(str(path), processing=0x8) as sc:  # aiProcess_Triangulate
        def walk(node, parent):
            m = parent @ np.asarray(node.transformation, np.float64).reshape(4, 4)
            for mesh in node.meshes:
                v = np.asarray(mesh.vertices, np.float64).reshape(-1, 3)
                tri = np.asarray(mesh.faces, np.int64).reshape(-1, 3)
                world = v @ m[:3, :3].T + m[:3, 3]
                soups.append(world[tri])
            for c in node.children:
                walk(c, m)

        walk(sc.rootnode, np.eye(4))
        # pyassimp hands metadata entries as raw typed pointers (casting them crashed
        # with SIGSEGV here): no axes or unit from the file
        meta = {}
    axes, unit = _assimp_axes(meta)
    return np.concatenate(soups), axes, unit


class _nullctx:
    def __init__(self, v):
        self.v = v

    def __enter__(self):
        return self.v

    def __exit__(self, *a):
        return False


def read_pyassimp(path):
    import pyassimp  # PyPI pyassimp 5.2.5 (ctypes on Debian's libassimp5 5.2.5)

    return _read_assimp_ctypes(path, pyassimp)


def read_impasse(path):
    import impasse  # PyPI impasse 5.4.2 (cffi on Debian's libassimp5 5.2.5)

    scene = impasse.load(str(path), processing=0x8)
    soups = []

    def walk(node, parent):
        m = parent @ np.asarray(node.transformation, np.float64).reshape(4, 4)
        for mesh in node.meshes:
            v = np.asarray(mesh.vertices, np.float64).reshape(-1, 3)
            tri = np.asarray(mesh.faces, np.int64).reshape(-1, 3)
            world = v @ m[:3, :3].T + m[:3, 3]
            soups.append(world[tri])
        for c in node.children:
            walk(c, m)

    walk(scene.root_node, np.eye(4))
    meta = {}
    md = getattr(scene, "metadata", None)
    if md:
        meta = dict(md)
    axes, unit = _assimp_axes(meta)
    return np.concatenate(soups), axes, unit


def read_vegbake(path):
    """vegbake's own reader (ufbx in a child process, the arrays back as an npz)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from vegbake.io.fbx import read_fbx

    src = read_fbx(Path(path))
    soup = src.positions[np.concatenate([p.corners[..., 0] for p in src.parts])]
    axes = [(int(np.argmax(np.abs(r))), float(r[np.argmax(np.abs(r))])) for r in src.frame]
    return soup, axes, src.unit_m


READERS = {"vegbake": read_vegbake, "ufbx": read_ufbx, "pyufbx": read_pyufbx, "assimp_py": read_assimp_py,
           "pyassimp": read_pyassimp, "impasse": read_impasse}


def cmd_read(name, out, files):
    reader = READERS[name]
    result = {}
    arrays = {}
    for k, f in enumerate(files):
        times = []
        try:
            for _ in range(3):
                t0 = time.perf_counter()
                soup, axes, unit = reader(f)
                times.append(time.perf_counter() - t0)
        except Exception as exc:  # a candidate that cannot read a file: record why
            result[f] = {"error": f"{type(exc).__name__}: {exc}"[:200]}
            continue
        arrays[f"soup{k}"] = _to_y_up_metres(soup, *axes, unit)
        result[f] = {"seconds": min(times), "triangles": int(len(soup)), "axes": axes,
                     "unit_m": unit, "key": f"soup{k}"}
    np.savez(out, meta=json.dumps({"reader": name, "files": result}), **arrays)
    print(json.dumps({"reader": name, "files": {Path(f).name: {k: v for k, v in r.items()
                                                                 if k != "key"}
                                                for f, r in result.items()}}))


# --------------------------------------------------------------------------- compare


def reference_soup(obj, rotate_deg=0.0):
    """The OBJ's triangles (vegbake's OBJ reader, every object), turned about +Y."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from vegbake.io.obj import read_obj

    src = read_obj(Path(obj))
    tri = np.concatenate([p.corners[..., 0] for p in src.parts])
    soup = src.positions[tri]
    a = math.radians(rotate_deg)
    rot = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    return soup @ rot.T


def soup_error(ref, got):
    """Worst corner distance from each reference triangle to its match in ``got`` (cyclic
    corner orders only), and the unmatched counts.  Both (t, 3, 3)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(got.mean(axis=1))
    _, j = tree.query(ref.mean(axis=1))
    cand = got[j]
    best = np.full(len(ref), np.inf)
    for r in range(3):
        d = np.linalg.norm(np.roll(cand, r, axis=1) - ref, axis=2).max(axis=1)
        best = np.minimum(best, d)
    return float(best.max()), int(len(got) - len(ref)), int(len(np.unique(j)))


def cmd_compare(obj, rotate, results):
    ref = reference_soup(obj, float(rotate))
    height = float(np.ptp(ref[..., 1]))
    for res in results:
        data = np.load(res)
        meta = json.loads(str(data["meta"]))
        for f, r in meta["files"].items():
            if "error" in r:
                print(json.dumps({"reader": meta["reader"], "file": Path(f).name,
                                  "error": r["error"]}))
                continue
            got = data[r["key"]]
            if not np.isfinite(got).all():
                print(json.dumps({"reader": meta["reader"], "file": Path(f).name,
                                  "error": "non-finite positions"}))
                continue
            err, extra, matched = soup_error(ref, got)
            print(json.dumps({"reader": meta["reader"], "file": Path(f).name,
                              "seconds": round(r["seconds"], 4), "triangles": r["triangles"],
                              "reference_triangles": int(len(ref)), "matched": matched,
                              "max_error_over_height": err / height,
                              "height_m": float(np.ptp(got[..., 1]))}))


if __name__ == "__main__":
    if sys.argv[1] == "read":
        cmd_read(sys.argv[2], sys.argv[3], sys.argv[4:])
    elif sys.argv[1] == "compare":
        cmd_compare(sys.argv[2], sys.argv[3], sys.argv[4:])
    else:
        raise SystemExit(__doc__)
