"""glTF content beyond plain meshes that decides where vertices are: applied, never dropped.

The loader (:mod:`vegbake.io.gltf_read`) reads each mesh instance's geometry in its rest
state, which glTF 2.0 defines with three mechanisms besides the node transform:

- **morph targets** (§3.7.2.2): ``POSITION``, ``NORMAL`` and ``TEXCOORD_0`` are displaced by
  ``sum_i w_i * target_i``, the weights being the node's ``weights``, else the mesh's, else
  zero.  Applied with those default weights (what a viewer shows before any animation).
- **skins** (§3.7.3): a skinned mesh's vertices are ``sum_k w_k * J(joint_k) * IBM(joint_k) *
  v`` with ``J`` the joint node's world matrix and ``IBM`` its inverse bind matrix; the
  skinned mesh node's own transform MUST be ignored.  Applied in the pose the file's node
  transforms give (its bind pose for files exported at rest); normals by the inverse
  transpose of each vertex's blended matrix.
- **EXT_mesh_gpu_instancing**: a node draws its mesh once per instance, with
  ``node world * T * R * S`` from the ``TRANSLATION``, ``ROTATION`` and ``SCALE`` accessors.
  Each instance becomes geometry of its own (the loader has no instances).

Combinations the specification leaves to the engine (an instanced skinned mesh) are refused
by name.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidMeshError

__all__ = ["INSTANCING", "scene_features", "instance_matrices", "morph_weights", "apply_morph",
           "node_worlds", "apply_skin", "quaternion_matrices"]

INSTANCING = "EXT_mesh_gpu_instancing"
_FIX = "re-export the file, or check it with the Khronos glTF validator"


def _bad(doc, message: str) -> InvalidMeshError:
    return InvalidMeshError(message, stage=doc.stage, path=doc.name, fix=_FIX)


def scene_features(doc) -> list[str]:
    """Which of morph targets (with a non-zero default weight), skins and GPU instancing the
    document uses, by name (for readers that do not apply them, such as the viewer)."""
    found = []
    nodes = doc.json.get("nodes", [])
    if any(n.get("skin") is not None for n in nodes):
        found.append("skins")
    if any(INSTANCING in (n.get("extensions") or {}) for n in nodes):
        found.append(INSTANCING)
    meshes = doc.json.get("meshes", [])
    for n in nodes:
        if n.get("mesh") is None:
            continue
        mesh = meshes[n["mesh"]]
        w = n.get("weights", mesh.get("weights")) or []
        if any(p.get("targets") for p in mesh.get("primitives", [])) and any(w):
            found.append("morph targets with default weights")
            break
    return found


def quaternion_matrices(q: np.ndarray) -> np.ndarray:
    """(k, 3, 3) rotation matrices of (k, 4) quaternions ``(x, y, z, w)`` (normalised first)."""
    q = np.asarray(q, np.float64)
    norm = np.linalg.norm(q, axis=1, keepdims=True)
    q = np.where(norm > 0, q / np.where(norm > 0, norm, 1.0), [0.0, 0.0, 0.0, 1.0])
    x, y, z, w = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)],
        axis=1)


def instance_matrices(doc, node_index: int) -> np.ndarray | None:
    """(k, 4, 4) local instance matrices ``T * R * S`` of a node's ``EXT_mesh_gpu_instancing``,
    or ``None`` when the node has none.

    Raises
    ------
    InvalidMeshError
        Accessors of the wrong type or differing counts.
    """
    node = doc.json["nodes"][node_index]
    ext = (node.get("extensions") or {}).get(INSTANCING)
    if ext is None:
        return None
    where = f"node {node_index} {INSTANCING}"
    if not isinstance(ext, dict) or not isinstance(ext.get("attributes"), dict):
        raise _bad(doc, f"{where} has no attributes object")
    attrs = ext["attributes"]
    want = {"TRANSLATION": 3, "ROTATION": 4, "SCALE": 3}
    values, count = {}, None
    for key, width in want.items():
        if attrs.get(key) is None:
            continue
        arr = doc.accessor(attrs[key], as_float=True)
        if arr.shape[1] != width:
            raise _bad(doc, f"{where} {key} must be VEC{width}")
        if count is not None and len(arr) != count:
            raise _bad(doc, f"{where} attributes have different counts ({count} and {len(arr)})")
        count = len(arr)
        values[key] = arr
    if count is None:
        raise _bad(doc, f"{where} has none of TRANSLATION, ROTATION, SCALE")
    m = np.zeros((count, 4, 4))
    rot = quaternion_matrices(values["ROTATION"]) if "ROTATION" in values \
        else np.broadcast_to(np.eye(3), (count, 3, 3))
    scale = values.get("SCALE", np.ones((count, 3)))
    m[:, :3, :3] = rot * scale[:, None, :]
    m[:, :3, 3] = values.get("TRANSLATION", np.zeros((count, 3)))
    m[:, 3, 3] = 1.0
    return m


def morph_weights(doc, node: dict, mesh: dict, n_targets: int, where: str) -> np.ndarray:
    """(t,) default morph weights: the node's ``weights``, else the mesh's, else zeros."""
    w = node.get("weights")
    if w is None:
        w = mesh.get("weights")
    if w is None:
        return np.zeros(n_targets)
    w = np.asarray(w, np.float64)
    if len(w) != n_targets:
        raise _bad(doc, f"{where} has {n_targets} morph targets and {len(w)} weights")
    return w


def apply_morph(doc, prim: dict, weights: np.ndarray, v, normals, tex, where: str):
    """``(v, normals, tex)`` displaced by the weighted morph targets of ``prim``.

    Parameters
    ----------
    v : (n, 3) float64
    normals : (n, 3) float64 or None
    tex : (n, 2) float64 or None
    """
    targets = prim.get("targets") or []
    for t, (target, w) in enumerate(zip(targets, weights)):
        if w == 0:
            continue
        for key, arr in (("POSITION", v), ("NORMAL", normals), ("TEXCOORD_0", tex)):
            if arr is None or target.get(key) is None:
                continue
            d = doc.accessor(target[key], as_float=True)
            if d.shape[0] != arr.shape[0] or d.shape[1] < arr.shape[1]:
                raise _bad(doc, f"{where} morph target {t} {key} has {d.shape[0]} values "
                                f"of width {d.shape[1]}, the primitive {arr.shape[0]} of "
                                f"width {arr.shape[1]}")
            arr += w * d[:, :arr.shape[1]]
    if normals is not None:
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)
    return v, normals, tex


def node_worlds(doc) -> np.ndarray:
    """(nodes, 4, 4) world matrix of every node (parents composed; the graph is a forest, as
    :meth:`GltfData.mesh_instances` checks)."""
    from .gltf_data import node_local_matrix

    nodes = doc.json.get("nodes", [])
    local = [node_local_matrix(n, doc.name) for n in nodes]
    parent = {}
    for i, n in enumerate(nodes):
        for c in n.get("children", []) or []:
            parent[c] = i
    world = [None] * len(nodes)
    for i in range(len(nodes)):
        chain, j = [], i
        while j is not None and world[j] is None and len(chain) <= len(nodes):
            chain.append(j)
            j = parent.get(j)
        m = np.eye(4) if j is None else world[j]
        for k in reversed(chain):
            m = m @ local[k]
            world[k] = m
    return np.asarray(world).reshape(len(nodes), 4, 4)


def apply_skin(doc, node_index: int, prim: dict, v, normals, worlds, where: str):
    """World-space ``(v, normals, det)`` of a skinned primitive; ``det`` is the sign of the
    mean blended matrix (a mirroring pose flips the winding).

    Parameters
    ----------
    v : (n, 3) float64
        Positions in the mesh's space (morph targets applied).
    normals : (n, 3) float64 or None
    worlds : (nodes, 4, 4)
        :func:`node_worlds`.
    """
    node = doc.json["nodes"][node_index]
    skin = doc.item("skins", node["skin"], f"node {node_index} skin")
    joints = skin.get("joints") or []
    if not joints:
        raise _bad(doc, f"{where}: skin {node['skin']} has no joints")
    if skin.get("inverseBindMatrices") is not None:
        ibm = doc.accessor(skin["inverseBindMatrices"], as_float=True)
        if ibm.shape != (len(joints), 16):
            raise _bad(doc, f"{where}: skin {node['skin']} inverseBindMatrices must be "
                            f"{len(joints)} MAT4")
        ibm = ibm.reshape(-1, 4, 4).transpose(0, 2, 1)  # column major
    else:
        ibm = np.broadcast_to(np.eye(4), (len(joints), 4, 4))
    joint_m = worlds[np.asarray(joints, np.int64)] @ ibm  # (j, 4, 4)
    attrs = prim.get("attributes") or {}
    n = len(v)
    blend = np.zeros((n, 4, 4))
    total = np.zeros(n)
    sets = 0
    while attrs.get(f"JOINTS_{sets}") is not None and attrs.get(f"WEIGHTS_{sets}") is not None:
        j = doc.accessor(attrs[f"JOINTS_{sets}"])
        w = doc.accessor(attrs[f"WEIGHTS_{sets}"], as_float=True)
        if j.shape != (n, 4) or w.shape != (n, 4) or j.dtype.kind != "u":
            raise _bad(doc, f"{where} JOINTS_{sets}/WEIGHTS_{sets} must be {n} unsigned VEC4 "
                            "and VEC4")
        j = j.astype(np.int64)
        if j.max(initial=0) >= len(joints):
            raise _bad(doc, f"{where} JOINTS_{sets} index {int(j.max())} is past the skin's "
                            f"{len(joints)} joints")
        for k in range(4):
            blend += w[:, k, None, None] * joint_m[j[:, k]]
        total += w.sum(axis=1)
        sets += 1
    if sets == 0:
        raise _bad(doc, f"{where} is skinned (node {node_index} skin) but has no "
                        "JOINTS_0/WEIGHTS_0")
    if np.any(total <= 0):
        raise _bad(doc, f"{where}: {int(np.count_nonzero(total <= 0))} skinned vertices have "
                        "no joint weight")
    blend /= total[:, None, None]
    out = np.einsum("nij,nj->ni", blend[:, :3, :3], v) + blend[:, :3, 3]
    lin = blend[:, :3, :3]
    det = np.linalg.det(lin)
    if normals is not None:
        ok = np.abs(det) > 1e-30
        nrm = normals.copy()
        nrm[ok] = np.einsum("ni,nij->nj", normals[ok], np.linalg.inv(lin[ok]))
        normals = nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-30)
    return out, normals, float(np.sign(np.mean(det)) or 1.0)
