"""Peers of the AO bake, run on the same trees, points and distance as vegbake.

* :func:`plain_lattice_loop` -- what a user would write in 20 lines on embreex: two
  geometries (bark, leaves), a Fibonacci lattice per point with a random shift, cast
  in threads; translucent leaves by the deterministic product (one intersection query
  per leaf layer, ``geomID`` and ``tfar`` from embreex's full output).
* :func:`blender_bake` -- Blender Cycles' AO bake to a POINT colour attribute
  (``bench/blender_ao.py`` run inside ``blender -b``), adaptive sampling and denoising
  off, the AO distance set on the world.  Cycles has no translucent-leaf AO: leaves are
  opaque to it, and it bakes the side the normals face.

What Cycles 3.4 computes, measured on scenes with a closed form (tests/test_blender_ao.py):
cosine-weighted AO about the interpolated (here: custom) vertex normal, rays cut at the
world's AO distance, one value per vertex, linear in a FLOAT_COLOR attribute -- vegbake's
reference definition.  The one difference: a ray that leaves below the point's own face
skips its own triangle in Cycles, where vegbake's reference (origin ``bias`` along the
normal) is blocked by it.  Where normals lean far from their faces (ez-tree's crossed
leaf quads: the normal lies in the second quad's plane) the two then answer different
questions; :func:`card_normals` gives each card its own normal for the comparison.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

__all__ = ["plain_lattice_loop", "blender_bake", "blender_available", "card_normals", "card_bend"]


def plain_lattice_loop(trunk, leaves, origins, axes, rays: int, max_distance: float, bias: float,
                       transmit, threads: int = 2, seed: int = 0) -> tuple[np.ndarray, float, int, float]:
    """Plain embreex loop: per-point shifted Fibonacci lattice, cosine-weighted, in threads.

    Returns
    -------
    values : (p, 3) float64
    seconds : float
        Wall time including building the scene.
    queries : int
    cpu_seconds : float
        CPU time of this process (all threads) over the same span.
    """
    import embreex.mesh_construction as emc
    import embreex.rtcore_scene as rtcs

    t0, c0 = time.perf_counter(), time.process_time()
    scene = rtcs.EmbreeScene()
    for mesh in (trunk, leaves):  # geomID 0: bark, 1: leaves
        if mesh is not None and mesh.n_faces:
            emc.TriangleMesh(scene, np.asarray(mesh.positions, np.float32), np.asarray(mesh.faces, np.int32))
    opaque = leaves is None or float(np.max(transmit)) == 0.0
    transmit = np.asarray(transmit, np.float32)
    i = np.arange(rays)
    lattice = np.stack([(i + 0.5) / rays, np.mod(i * 0.6180339887498949, 1.0)], 1)
    origins = np.asarray(origins, np.float32)
    axes = np.asarray(axes, np.float64)
    per = max(1, (1 << 15) // rays)

    def chunk(a):
        n, o0 = axes[a:a + per], origins[a:a + per]
        u = np.mod(lattice[None] + np.random.default_rng([seed, a]).random((len(n), 1, 2)), 1.0)
        # frame about each normal (Duff et al. 2017)
        s = np.where(n[:, 2] >= 0, 1.0, -1.0)
        k = -1.0 / (s + n[:, 2])
        b = n[:, 0] * n[:, 1] * k
        t1 = np.stack([1 + s * n[:, 0] ** 2 * k, s * b, -s * n[:, 0]], 1)
        t2 = np.stack([b, s + n[:, 1] ** 2 * k, -n[:, 1]], 1)
        r, phi = np.sqrt(u[..., 0]), 2 * np.pi * u[..., 1]
        d = ((r * np.cos(phi))[..., None] * t1[:, None] + (r * np.sin(phi))[..., None] * t2[:, None]
             + np.sqrt(1 - u[..., 0])[..., None] * n[:, None]).reshape(-1, 3).astype(np.float32)
        o = np.repeat(o0, rays, axis=0)
        if opaque:
            hit = scene.run(o, d, dists=np.full(len(o), max_distance, np.float32), query="OCCLUDED")
            w = np.repeat((hit < 0).astype(np.float32)[:, None], 3, axis=1)
            return w.reshape(len(n), rays, 3).mean(1), len(o)
        w = np.ones((len(o), 3), np.float32)
        live, rem, q = np.arange(len(o)), np.full(len(o), max_distance, np.float32), 0
        while len(live):
            h = scene.run(o, d, dists=rem.copy(), output=1)
            q += len(live)
            g = h["geomID"]
            w[live[g == 0]] = 0.0
            leaf = g == 1
            live, step = live[leaf], h["tfar"][leaf] + np.float32(bias)
            w[live] *= transmit
            o, d, rem = o[leaf] + d[leaf] * step[:, None], d[leaf], rem[leaf] - step
            keep = (rem > 0) & (w[live].max(1) >= 1.0 / 256)
            w[live[~keep & (rem > 0)]] = 0.0
            live, o, d, rem = live[keep], o[keep], d[keep], rem[keep]
        return w.reshape(len(n), rays, 3).mean(1), q

    with ThreadPoolExecutor(threads) as pool:
        parts = list(pool.map(chunk, range(0, len(origins), per)))
    values = np.concatenate([p[0] for p in parts]) if parts else np.zeros((0, 3))
    return (values.astype(np.float64), time.perf_counter() - t0, int(sum(p[1] for p in parts)),
            time.process_time() - c0)


def _face_normals(mesh):
    p = np.asarray(mesh.positions, np.float64)
    f = np.asarray(mesh.faces, np.int64).reshape(-1, 3)
    return np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]]), f  # length: twice the area


def card_bend(mesh) -> np.ndarray:
    """Angle in degrees between each vertex normal and the plane normal of its faces, (n,).

    ez-tree's Oak Medium models a leaf as two crossed quads that share one normal: on the
    second quad the vertex normal lies in the card's own plane (bend ~90 deg), so half of the
    hemisphere about it lies behind the card.  Vertices without faces get 0.
    """
    ng, f = _face_normals(mesh)
    acc = np.zeros((len(mesh.positions), 3))
    for k in range(3):  # sign-free: flip each face to its vertex's side
        s = np.sign((ng * np.asarray(mesh.normals, np.float64)[f[:, k]]).sum(axis=1, keepdims=True))
        np.add.at(acc, f[:, k], np.where(s == 0, 1.0, s) * ng)
    acc /= np.maximum(np.linalg.norm(acc, axis=1, keepdims=True), 1e-30)
    n = np.asarray(mesh.normals, np.float64)
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-30)
    return np.degrees(np.arccos(np.clip(np.abs((acc * n).sum(axis=1)), 0.0, 1.0)))


def card_normals(mesh):
    """The mesh with each vertex normal replaced by the area-weighted normal of its faces.

    One side per connected card: the one its original normals point to on average, or
    the face winding where they lie in the card's plane (|mean cosine| < 0.5).  For flat
    leaf cards this is the card's own normal: the AO about it has one answer, whatever a
    renderer does about rays that leave below the card's plane (Cycles passes its own
    triangle, vegbake's reference is blocked by it), so Cycles and vegbake estimate the
    same quantity (docs/accuracy.md, "Blender Cycles").
    """
    import dataclasses

    import scipy.sparse
    from scipy.sparse.csgraph import connected_components

    ng, f = _face_normals(mesh)
    nv = len(mesh.positions)
    n0 = np.asarray(mesh.normals, np.float64)
    graph = scipy.sparse.coo_matrix((np.ones(2 * len(f)), (np.r_[f[:, 0], f[:, 0]], np.r_[f[:, 1], f[:, 2]])),
                                    shape=(nv, nv))
    k, label = connected_components(graph, directed=False)
    unit_ng = ng / np.maximum(np.linalg.norm(ng, axis=1, keepdims=True), 1e-30)
    agree = np.zeros(k)
    count = np.zeros(k)
    for c in range(3):
        np.add.at(agree, label[f[:, c]], (unit_ng * n0[f[:, c]]).sum(axis=1))
        np.add.at(count, label[f[:, c]], 1.0)
    side = np.where(agree < -0.5 * np.maximum(count, 1), -1.0, 1.0)
    acc = np.zeros((nv, 3))
    for c in range(3):
        np.add.at(acc, f[:, c], ng)
    length = np.linalg.norm(acc, axis=1, keepdims=True)
    n = np.where(length > 0, side[label][:, None] * acc / np.maximum(length, 1e-30), n0)
    return dataclasses.replace(mesh, normals=n)


def _facing(mesh):
    """Positions, normals and faces, each face wound so that it faces its vertex normals.

    Cycles offsets a bake ray along the geometric normal; a face wound against its
    shading normals (a quarter of ez-tree's leaf quads) would start its rays on the
    wrong side.  Same surface, consistent orientation: what "recalculate normals" does.
    """
    p, n = np.asarray(mesh.positions, np.float64), np.asarray(mesh.normals, np.float64)
    f = np.asarray(mesh.faces, np.int64).copy()
    ng = np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]])
    flip = (ng * n[f].sum(axis=1)).sum(axis=1) < 0
    f[flip] = f[flip][:, [0, 2, 1]]
    return p, n, f


def blender_available() -> str | None:
    """Path of the ``blender`` executable, or None."""
    return shutil.which("blender")


def blender_bake(trunk, leaves, samples: int, max_distance: float, threads: int = 2,
                 timeout: float = 1800) -> dict:
    """Cycles AO bake of trunk and (opaque, front-side) leaves into a POINT colour attribute.

    Returns
    -------
    dict
        ``values`` (n_trunk + n_leaf, 3) float64 per vertex, ``bake_seconds`` and
        ``bake_cpu_seconds`` (the bake operator alone: wall and CPU time of all Blender's
        threads), ``wall_seconds`` (the whole Blender process), ``version``.
    """
    exe = blender_available()
    if exe is None:
        raise RuntimeError("blender is not installed")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        parts = [_facing(trunk)]
        if leaves is not None and leaves.n_vertices:
            parts.append(_facing(leaves))
        offs = np.cumsum([0] + [len(p[0]) for p in parts])
        nrm = np.concatenate([p[1] for p in parts]).astype(np.float64)
        nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
        (tmp / "positions.f32").write_bytes(np.concatenate([p[0] for p in parts]).astype("<f4").tobytes())
        (tmp / "normals.f32").write_bytes(nrm.astype("<f4").tobytes())
        (tmp / "faces.i32").write_bytes(np.concatenate([p[2] + o for p, o in zip(parts, offs)]).astype("<i4").tobytes())
        cmd = [exe, "-b", "--factory-startup", "-noaudio", "--python", str(HERE / "blender_ao.py"), "--",
               str(tmp), str(int(samples)), repr(float(max_distance)), str(int(threads))]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                              env={**os.environ, "PYTHONPATH": ""})
        wall = time.perf_counter() - t0
        if proc.returncode != 0 or not (tmp / "out.f32").exists():
            raise RuntimeError(f"blender failed ({proc.returncode}): {proc.stderr[-2000:]}{proc.stdout[-2000:]}")
        info = json.loads((tmp / "info.json").read_text())
        values = np.frombuffer((tmp / "out.f32").read_bytes(), "<f4").reshape(-1, 4)[:, :3].astype(np.float64)
    return {"values": values, "bake_seconds": info["bake_seconds"], "wall_seconds": wall,
            "bake_cpu_seconds": info["bake_cpu_seconds"],
            "version": info["version"]}
