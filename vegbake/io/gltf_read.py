"""glTF/GLB input: every mesh instance of the scene, in world space, as loader parts.

Decoding is :mod:`vegbake.io.gltf_data` (sparse, normalized, quantized, meshopt, strips
and fans) and :mod:`vegbake.io.gltf_draco` (``KHR_draco_mesh_compression``, DracoPy).  Each primitive of each mesh instance becomes one :class:`~vegbake.io.source.Part`
named after its node (the mesh name is an alias) with its material's name.  Positions are
multiplied by the node's world matrix, normals by its inverse transpose, and a mirroring
node (negative determinant) flips the winding so faces stay front facing.

Morph targets (with the default weights), skins (in the pose of the joints' nodes, the
skinned node's own transform ignored) and ``EXT_mesh_gpu_instancing`` (one copy of the
geometry per instance) are applied (:mod:`vegbake.io.gltf_scene`); primitives compressed
by an extension vegbake does not decode (``EXT_draco_mesh_compression``) are refused by name.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InvalidMeshError
from .gltf_data import GEOMETRY_EXTENSIONS, GltfData, triangles_from_mode
from .gltf_draco import DRACO, draco_primitive, is_draco
from .gltf_scene import (INSTANCING, apply_morph, apply_skin, instance_matrices, morph_weights,
                         node_worlds)
from .source import STAGE, Part, Source, stack

__all__ = ["read_gltf", "HONOURED_EXTENSIONS"]

#: Required extensions the loader can honour: geometry decoding, and the ones that only
#: touch materials, textures, lights or vegbake's own data (the loader reads geometry).
HONOURED_EXTENSIONS = (*GEOMETRY_EXTENSIONS, INSTANCING, DRACO, "KHR_materials_*",
                       "KHR_texture_basisu",
                       "KHR_texture_transform",  # kept on the output's textures
                       "EXT_texture_webp", "EXT_texture_avif", "KHR_lights_punctual",
                       "VEGBAKE_*")


def read_gltf(path: Path, allow_outside: bool | None = None) -> Source:
    """Read a .gltf/.glb into a :class:`Source` (positions in the scene's world frame).

    ``allow_outside``: read external buffers outside the file's folder
    (``--allow-outside-resources``, :mod:`vegbake.io.resources`)."""
    name = str(path)
    doc = GltfData.open(path, stage=STAGE, allow_outside=allow_outside)
    doc.refuse_required(HONOURED_EXTENSIONS)
    materials = doc.json.get("materials", []) if isinstance(doc.json.get("materials"), list) else []
    pos, uv, nrm, parts, objects, corners = [], [], [], [], [], []
    n_pos = n_uv = n_nrm = 0
    skipped = 0
    worlds = None
    for inst in doc.mesh_instances():
        node = doc.json["nodes"][inst.node]
        mesh = doc.json["meshes"][inst.mesh]
        prims = mesh.get("primitives", [])
        mesh_name = str(mesh.get("name") or "")
        if inst.name not in objects:
            objects.append(inst.name)
        instances = instance_matrices(doc, inst.node)
        skinned = node.get("skin") is not None
        if skinned and instances is not None:
            raise InvalidMeshError(f"node {inst.node} is a skinned mesh with {INSTANCING}, "
                                   "which vegbake does not read", stage=STAGE, path=name,
                                   fix="apply the skin (or the instances) before exporting")
        if skinned and worlds is None:
            worlds = node_worlds(doc)
        # the node's world matrix, once per instance; a skinned mesh ignores it (spec 3.7.3)
        mats = [np.eye(4)] if skinned else \
            [inst.matrix] if instances is None else list(inst.matrix @ instances)
        for k, prim in enumerate(prims):
            attrs = prim.get("attributes") or {}
            mode = prim.get("mode", 4)
            if "POSITION" not in attrs or mode not in (4, 5, 6):
                skipped += 1  # points, lines, or nothing to draw
                continue
            where = f"mesh {mesh_name or inst.mesh} primitive {k}"
            if is_draco(prim):
                data, idx = draco_primitive(doc, prim)
                if "POSITION" not in data:
                    raise InvalidMeshError(f"{where}: the Draco data has no POSITION",
                                           stage=STAGE, path=name, fix="re-export the file")
                get = data.get
            else:
                _refuse_unread(doc, prim, where)
                get = lambda key: (doc.accessor(attrs[key], as_float=True)  # noqa: E731
                                   if attrs.get(key) is not None else None)
                idx = None
            v = get("POSITION")
            if v.shape[1] != 3:
                raise InvalidMeshError(f"mesh {mesh_name or inst.mesh} POSITION is not VEC3",
                                       stage=STAGE, path=name, fix="re-export the file")
            tri = triangles_from_mode(doc.indices(prim, len(v)) if idx is None else idx, mode)
            normals = get("NORMAL")
            if normals is not None and normals.shape != v.shape:
                normals = None
            tex = get("TEXCOORD_0")
            if tex is not None:
                tex = tex[:, :2] if tex.shape == (len(v), 2) else None
            if prim.get("targets"):
                weights = morph_weights(doc, node, mesh, len(prim["targets"]), where)
                v, normals, tex = apply_morph(doc, prim, weights, v, normals, tex, where)
            if skinned:
                v, normals, sign = apply_skin(doc, inst.node, prim, v, normals, worlds, where)
                if sign < 0:
                    tri = tri[:, ::-1]
            local_v, local_n = v, normals
            for m in mats:
                lin = m[:3, :3]
                det = float(np.linalg.det(lin))
                v = local_v @ lin.T + m[:3, 3]
                normals = local_n
                if normals is not None and abs(det) > 0:
                    normals = normals @ np.linalg.inv(lin)  # inverse transpose, row vectors
                t = tri[:, ::-1] if det < 0 else tri  # a mirroring node keeps faces front facing
                c = np.empty((len(t), 3, 3), np.int64)
                c[..., 0] = t + n_pos
                c[..., 1] = t + n_uv if tex is not None else -1
                c[..., 2] = t + n_nrm if normals is not None else -1
                pos.append(v)
                n_pos += len(v)
                if tex is not None:
                    uv.append(tex)
                    n_uv += len(tex)
                if normals is not None:
                    nrm.append(normals)
                    n_nrm += len(normals)
                corners.append(c)
            material = ""
            mi = prim.get("material")
            if mi is not None:
                material = str(materials[mi].get("name") or "")
            aliases = tuple(a for a in (mesh_name,) if a and a != inst.name)
            parts.append(Part(inst.name, material, np.concatenate(corners), aliases))
            corners.clear()
    src = Source(stack(pos, 3), stack(uv, 2), stack(nrm, 3), parts, objects,
                 frame=np.eye(3), declared_up="Y")  # glTF 2.0 §3.4: +Y up, metres
    src.counts["skipped_geometry"] = skipped
    if materials:
        from .gltf_materials import read_gltf_materials

        src.materials = read_gltf_materials(doc, path)
    return src


#: Primitive extensions whose data replaces the accessors' (they may be empty without it);
#: KHR_draco_mesh_compression is decoded (:mod:`vegbake.io.gltf_draco`).
_PRIMITIVE_CODECS = ("EXT_draco_mesh_compression",)


def _refuse_unread(doc, prim: dict, where: str) -> None:
    """A primitive compressed by an extension vegbake does not decode, whose POSITION has no
    data of its own (an accessor without bufferView reads as zeros): one line naming it."""
    ext = prim.get("extensions") or {}
    for codec in _PRIMITIVE_CODECS:
        if codec in ext:
            acc = doc.item("accessors", prim["attributes"]["POSITION"], "accessor")
            if acc.get("bufferView") is None and acc.get("sparse") is None:
                raise InvalidMeshError(f"{where} is compressed with {codec}, which vegbake "
                                       "cannot decode", stage=STAGE, path=doc.name,
                                       fix=f"export without {codec} (vegbake reads "
                                       "EXT_meshopt_compression)")
