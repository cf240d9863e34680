"""The Embree scene of a tree: bark and leaves in one geometry, told apart by primitive index.

One scene answers both kinds of hit with one query.  Bark triangles come
first, leaf triangles after them, so a hit's ``primID`` says which material was
hit (``primID >= n_bark``: a leaf).  This is embreex's lightest intersection
query: it returns only ``primID``; asking for ``geomID`` (two geometries) makes
it also allocate and fill ``u``, ``v``, ``Ng`` and ``tfar`` for every ray,
which the bake does not use.  The distance to a leaf a ray goes on through is
computed in numpy for those rays only (:func:`hit_distance`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...tree import Mesh
from .fast import backend, new_scene

__all__ = ["AOScene", "build_scene", "hit_distance"]


@dataclass(frozen=True, eq=False)
class AOScene:
    """Embree scene of bark and leaf triangles (float32), built by :func:`build_scene`.

    Attributes
    ----------
    embree : embreex.rtcore_scene.EmbreeScene or None
        None when the tree has no triangles.
    n_bark, n_leaf : int
        Triangle counts; primitive ``i`` is bark for ``i < n_bark``, a leaf after.
    vertices : (v, 3) float32
    faces : (n_bark + n_leaf, 3) int32
    leaf_planes : (n_leaf, 4) float64
        Plane ``(n, n . v0)`` of each leaf triangle (unnormalised ``n``), for
        :func:`hit_distance`.
    fast : capsule or None
        The same triangles in an Embree 3 scene of the compiled path
        (:mod:`~vegbake.bake.ao.fast`), None where it is not in use.
    gpu : GPUScene or None
        The same triangles in a BVH on the GPU (:mod:`~vegbake.bake.ao.gpu`),
        built with ``device="gpu"``; it then casts the shifted sample sets.
    """

    embree: object
    n_bark: int
    n_leaf: int
    vertices: np.ndarray
    faces: np.ndarray
    leaf_planes: np.ndarray | None = None
    fast: object = None
    gpu: object = None

    @property
    def has_bark(self) -> bool:
        return self.n_bark > 0

    @property
    def has_leaves(self) -> bool:
        return self.n_leaf > 0


def build_scene(trunk: Mesh | None, leaves: Mesh | None, device: str = "cpu") -> AOScene:
    """One Embree scene holding bark triangles first, then leaf triangles.

    Parameters
    ----------
    trunk, leaves : Mesh or None
    device : str
        "cpu", or "gpu" to also upload a BVH of the triangles (:mod:`~vegbake.bake.ao.gpu`).

    Returns
    -------
    AOScene
    """
    verts, faces, offset, counts = [], [], 0, []
    for mesh in (trunk, leaves):
        if mesh is None or mesh.n_faces == 0:
            counts.append(0)
            continue
        verts.append(np.asarray(mesh.positions, dtype=np.float32).reshape(-1, 3))
        faces.append(np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3) + offset)
        offset += len(verts[-1])
        counts.append(len(faces[-1]))
    v = np.ascontiguousarray(np.concatenate(verts) if verts else np.zeros((0, 3)), dtype=np.float32)
    f = np.ascontiguousarray(np.concatenate(faces) if faces else np.zeros((0, 3)), dtype=np.int32)
    embree = fast = gpu = None
    if len(f) and device == "gpu":
        from .gpu import gpu_scene

        gpu = gpu_scene(v, f)
    if len(f) and backend() == "embree3":
        fast = new_scene(v, f)
    if len(f):
        import embreex.mesh_construction as emc
        import embreex.rtcore_scene as rtcs

        embree = rtcs.EmbreeScene()
        emc.TriangleMesh(embree, v, f)
    tri = v[f[counts[0]:]].astype(np.float64)  # (n_leaf, 3, 3)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    planes = np.concatenate([n, np.einsum("ij,ij->i", n, tri[:, 0])[:, None]], axis=1)
    return AOScene(embree, counts[0], counts[1], v, f, planes, fast, gpu)


def hit_distance(scene: AOScene, prim: np.ndarray, origins: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Distance along each ray to the plane of the leaf triangle it hit.

    Parameters
    ----------
    scene : AOScene
    prim : (r,) int
        Hit primitive of each ray, a leaf (``>= scene.n_bark``).
    origins, dirs : (r, 3) float32

    Returns
    -------
    (r,) float32
        ``t`` with ``origin + t dir`` on the triangle's plane (the hit point,
        since Embree reported the ray inside the triangle).
    """
    plane = np.take(scene.leaf_planes, np.asarray(prim) - scene.n_bark, axis=0)  # (r, 4)
    n = plane[:, :3]
    num = plane[:, 3] - np.einsum("ij,ij->i", n, origins.astype(np.float64))
    den = np.einsum("ij,ij->i", n, dirs.astype(np.float64))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = num / den
    return np.where(np.isfinite(t), np.maximum(t, 0.0), 0.0).astype(np.float32)
