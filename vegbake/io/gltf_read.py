"""glTF/GLB input: every mesh instance of the scene, in world space, as loader parts.

Decoding is :mod:`vegbake.io.gltf_data` (sparse, normalized, quantized, meshopt, strips
and fans).  Each primitive of each mesh instance becomes one :class:`~vegbake.io.source.Part`
named after its node (the mesh name is an alias) with its material's name.  Positions are
multiplied by the node's world matrix, normals by its inverse transpose, and a mirroring
node (negative determinant) flips the winding so faces stay front facing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InvalidMeshError
from .gltf_data import GEOMETRY_EXTENSIONS, GltfData, triangles_from_mode
from .source import STAGE, Part, Source, stack

__all__ = ["read_gltf", "HONOURED_EXTENSIONS"]

#: Required extensions the loader can honour: geometry decoding, and the ones that only
#: touch materials, textures, lights or vegbake's own data (the loader reads geometry).
HONOURED_EXTENSIONS = (*GEOMETRY_EXTENSIONS, "KHR_materials_*", "KHR_texture_basisu",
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
    pos, uv, nrm, parts, objects = [], [], [], [], []
    n_pos = n_uv = n_nrm = 0
    skipped = 0
    for inst in doc.mesh_instances():
        mesh = doc.json["meshes"][inst.mesh]
        prims = mesh.get("primitives", [])
        if not isinstance(prims, list):
            raise InvalidMeshError(f"mesh {inst.mesh} primitives is not an array", stage=STAGE,
                                   path=name, fix="re-export the file")
        mesh_name = str(mesh.get("name") or "")
        if inst.name not in objects:
            objects.append(inst.name)
        m = inst.matrix
        lin = m[:3, :3]
        det = float(np.linalg.det(lin))
        for k, prim in enumerate(prims):
            if not isinstance(prim, dict):
                continue
            attrs = prim.get("attributes") or {}
            mode = prim.get("mode", 4)
            if "POSITION" not in attrs or mode not in (4, 5, 6):
                skipped += 1  # points, lines, or nothing to draw
                continue
            v = doc.accessor(attrs["POSITION"], as_float=True)
            if v.shape[1] != 3:
                raise InvalidMeshError(f"mesh {mesh_name or inst.mesh} POSITION is not VEC3",
                                       stage=STAGE, path=name, fix="re-export the file")
            tri = triangles_from_mode(doc.indices(prim, len(v)), mode)
            v = v @ lin.T + m[:3, 3]
            normals = None
            if attrs.get("NORMAL") is not None:
                normals = doc.accessor(attrs["NORMAL"], as_float=True)
                if normals.shape != v.shape:
                    normals = None
                elif abs(det) > 0:
                    normals = normals @ np.linalg.inv(lin)  # inverse transpose, row vectors
            tex = None
            if attrs.get("TEXCOORD_0") is not None:
                tex = doc.accessor(attrs["TEXCOORD_0"], as_float=True)
                tex = tex[:, :2] if tex.shape == (len(v), 2) else None
            if det < 0:
                tri = tri[:, ::-1]  # a mirroring node keeps the faces front facing
            material = ""
            mi = prim.get("material")
            if isinstance(mi, int) and not isinstance(mi, bool) and 0 <= mi < len(materials) \
                    and isinstance(materials[mi], dict):
                material = str(materials[mi].get("name") or "")
            c = np.empty((len(tri), 3, 3), np.int64)
            c[..., 0] = tri + n_pos
            c[..., 1] = tri + n_uv if tex is not None else -1
            c[..., 2] = tri + n_nrm if normals is not None else -1
            pos.append(v)
            n_pos += len(v)
            if tex is not None:
                uv.append(tex)
                n_uv += len(tex)
            if normals is not None:
                nrm.append(normals)
                n_nrm += len(normals)
            aliases = tuple(a for a in (mesh_name,) if a and a != inst.name)
            parts.append(Part(inst.name, material, c, aliases))
    src = Source(stack(pos, 3), stack(uv, 2), stack(nrm, 3), parts, objects)
    src.counts["skipped_geometry"] = skipped
    if materials:
        from .gltf_materials import read_gltf_materials

        src.materials = read_gltf_materials(doc, path)
    return src
