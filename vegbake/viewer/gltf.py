"""Read what ``vegbake build`` exported: a .glb/.gltf with bark and leaves and ``VEGBAKE_wind``.

The reader is defensive: a missing ``COLOR_0`` means no AO, a missing ``VEGBAKE_leaf`` means
no translucency, a missing ``VEGBAKE_wind`` means a static tree.  Only the file is read (the
viewer never looks at the pipeline's intermediate data).
"""


from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from .gltf_materials import _tex_index, _vec, read_material
from .gltf_reader import _Reader, decode_image
from .scene import Material, Primitive, Scene, WindExtension

__all__ = ["Material", "Primitive", "WindExtension", "Scene", "load_scene", "decode_image"]


def load_scene(path) -> Scene:
    """Read a .glb/.gltf written by ``vegbake build`` into a :class:`Scene`."""
    path = Path(path)
    r = _Reader(path)
    g = r.g
    prims = []
    by_mesh = {}
    wind_ext = (g.extensions or {}).get("VEGBAKE_wind")
    placement = _mesh_placement(r, wind_ext)
    for mesh_index, mesh in enumerate(g.meshes or []):
        for i, p in enumerate(mesh.primitives):
            a = p.attributes
            extra = {k: v for k, v in vars(a).items() if k.startswith("_") and v is not None}
            if a.POSITION is None:
                continue
            pos = r.accessor(a.POSITION).astype(np.float32)
            n = len(pos)
            nrm = r.accessor(a.NORMAL).astype(np.float32) if a.NORMAL is not None \
                else np.tile(np.float32([0, 1, 0]), (n, 1))
            uv = r.accessor(a.TEXCOORD_0).astype(np.float32) if a.TEXCOORD_0 is not None \
                else np.zeros((n, 2), np.float32)
            # unsigned SCALAR and each < n, or a one-line error (a float or out-of-range index
            # accessor was cast and drawn)
            idx = r.data.indices({"indices": p.indices}, n).astype(np.uint32)
            mat = read_material(r, p.material)
            if mat.uv_transform is not None:
                m3 = mat.uv_transform
                uv = (uv.astype(np.float64) @ m3[:2, :2].T + m3[:2, 2]).astype(np.float32)
            name = (p.extras or {}).get("name", "") if isinstance(p.extras, dict) else ""
            if not name:
                name = mat.name or (mesh.name or "") + (f"_{i}" if len(mesh.primitives) > 1 else "")
            prim = Primitive(name=name, positions=pos, normals=nrm, uvs=uv, indices=idx,
                             material=mat)
            if a.TANGENT is not None:
                prim.tangents = r.accessor(a.TANGENT).astype(np.float32)
            if a.COLOR_0 is not None:
                prim.colors = r.accessor(a.COLOR_0).astype(np.float32)[:, :3]
            if "_VEGBAKE_AO_BACK" in extra:
                prim.colors_back = r.accessor(extra["_VEGBAKE_AO_BACK"]).astype(np.float32)[:, :3]
            if "_VEGBAKE_BOUNCE" in extra:
                prim.bounce = r.accessor(extra["_VEGBAKE_BOUNCE"]).astype(np.float32)[:, :2]
            if "_VEGBAKE_WIND_WEIGHTS" in extra:
                prim.weights = _four(r.accessor(extra["_VEGBAKE_WIND_WEIGHTS"]), 0.0)
            if "_VEGBAKE_WIND_ROWS" in extra:
                rows = r.accessor(extra["_VEGBAKE_WIND_ROWS"])
                if rows.dtype == np.uint16:  # 65535 codes "no branch at this level"
                    rows = np.where(rows == 65535, -1.0, rows.astype(np.float64))
                prim.rows = _four(rows, -1.0)
            if "_VEGBAKE_LEAF_PIVOT" in extra:
                prim.pivots = _four(r.accessor(extra["_VEGBAKE_LEAF_PIVOT"]), 0.0)
            # the curve offsets are in the tree's metres (the wind's space, like its parameters),
            # which is where _place maps POSITION: they stay as stored
            if all(f"_VEGBAKE_WIND_CURVE_{c}" in extra for c in "XYZ"):
                prim.curve = np.stack([_curve_column(r, extra[f"_VEGBAKE_WIND_CURVE_{c}"],
                                                     wind_ext) for c in "XYZ"], axis=1)
            imp = (p.extensions or {}).get("VEGBAKE_impostor")
            if isinstance(imp, dict):
                from .impostor import read_impostor

                data = read_impostor(imp, r.image)
                # the quad's bands are the cards' first 2 (rows + 1) vertices: where a tool
                # re-meshed the cards (glTF-Transform's simplify, which `optimize` runs) they are
                # gone, and the cards are drawn as the fallback they are
                if len(prim.positions) == 4 * (data.rows + 1):
                    prim.impostor = data
            _place(prim, placement.get(mesh_index))
            prims.append(prim)
            by_mesh.setdefault(mesh_index, []).append(prim)
    if not prims:
        raise InputError("the file has no mesh primitives", stage="viewer", path=str(path),
                         fix="pass a .glb written by `vegbake build`")
    wind = None
    ext = (g.extensions or {}).get("VEGBAKE_wind")
    if ext:
        try:
            table = r.accessor(ext["branchTable"]).astype(np.float32).reshape(-1, 4)
            noise_info = ext["noiseTexture"]
            if isinstance(noise_info, dict) and noise_info.get("values") is not None:
                # the exact decoded values (a re-encoded PNG could have lost bits)
                size = int(noise_info["size"])
                noise = r.accessor(noise_info["values"]).astype(np.float64)
                noise = noise.reshape(size, size, -1)[..., :3]
            else:
                noise = r.image(_tex_index(noise_info) if isinstance(noise_info, dict) else noise_info)
                if noise is None:
                    raise KeyError("noiseTexture")
                noise = (noise[..., :3].astype(np.float64) * 2.0 - 1.0)
            wind = WindExtension(levels=int(ext.get("levels", 4)), rows=int(ext.get("rows", len(table) // 4)),
                                 branch_table=table, noise=noise, params=dict(ext["parameters"]),
                                 height=float(ext.get("height", 0.0)))
        except (KeyError, IndexError, TypeError) as exc:
            raise InputError(f"VEGBAKE_wind is incomplete (missing {exc})", stage="viewer",
                             path=str(path), fix="re-export with `vegbake build`") from None
    lods, heights = _lod_chain(g, by_mesh)
    if lods:
        prims = lods[0]
    return Scene(primitives=prims, wind=wind, path=str(path), lods=lods, lod_heights=heights)


def _mesh_placement(r: _Reader, wind_ext) -> dict:
    """Per mesh, the matrix from its POSITION space to the viewer's (the tree's metres).

    With ``VEGBAKE_wind`` the wind parameters are in the tree's metres: that is
    ``windSpace`` (identity when absent, as vegbake writes; glTF-Transform's quantize with
    js/gltf-transform/ sets it) for every mesh that carries wind.  A mesh without wind (a
    static level, the impostor's cards), and every mesh of a file without wind, is placed by
    its first node's world matrix; a node outside the scene (an ``MSFT_lod`` level) by its
    own matrix (glTF-Transform's quantize gave the static impostor of a measured chain its
    own node scale, which windSpace does not hold: its cards were read 8 % small).
    """
    from ..io.gltf_values import node_local_matrix

    out = {}
    for inst in r.data.mesh_instances():
        out.setdefault(inst.mesh, inst.matrix)
    for node in r.data.json.get("nodes") or []:
        if isinstance(node, dict) and isinstance(node.get("mesh"), int):
            out.setdefault(node["mesh"], node_local_matrix(node, r.data.name))
    if wind_ext:
        ws = wind_ext.get("windSpace")
        m = np.eye(4) if ws is None else np.asarray(ws, np.float64).reshape(4, 4).T
        for i, mesh in enumerate(r.g.meshes or []):
            if i not in out or any(getattr(p.attributes, "_VEGBAKE_WIND_WEIGHTS", None) is not None
                                   for p in mesh.primitives):
                out[i] = m
    return out


def _curve_column(r: _Reader, index: int, wind_ext) -> np.ndarray:
    """One ``_VEGBAKE_WIND_CURVE_*`` attribute in metres, (n, 4) float32: in a ``--compact``
    file (the extension has ``curveScale``) the normalised codes are scaled by it per level;
    otherwise the values are metres (FLOAT, or normalised by glTF-Transform's quantize)."""
    col = _four(r.accessor(index), 0.0)
    scale = (wind_ext or {}).get("curveScale")
    if r.g.accessors[index].normalized and scale is not None:
        col = col * np.asarray(_vec(scale, 4, (1, 1, 1, 1)), np.float32)[None, :]
    return col.astype(np.float32)


def _place(prim: Primitive, m) -> None:
    """Apply the affine ``m`` (4, 4) to a primitive's points and directions, in place."""
    if m is None or np.allclose(m, np.eye(4), rtol=0, atol=1e-12):
        return
    lin, off = m[:3, :3], m[:3, 3]
    prim.positions = (prim.positions @ lin.T + off).astype(np.float32)
    nrm = prim.normals @ np.linalg.inv(lin)
    prim.normals = (nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-30)).astype(np.float32)
    if prim.tangents is not None:
        t = prim.tangents[:, :3] @ lin.T
        t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-30)
        prim.tangents = np.concatenate([t, prim.tangents[:, 3:]], axis=1).astype(np.float32)
    if prim.pivots is not None:
        prim.pivots = np.concatenate([prim.pivots[:, :3] @ lin.T + off, prim.pivots[:, 3:]],
                                     axis=1).astype(np.float32)


def _lod_chain(g, by_mesh):
    """Levels of the ``MSFT_lod`` chain on the scene's first node, and their switch heights."""
    nodes = g.nodes or []
    scene = (g.scenes or [None])[g.scene or 0] if g.scenes else None
    root = scene.nodes[0] if scene is not None and scene.nodes else 0
    if root >= len(nodes):
        return [], []
    node = nodes[root]
    ext = (node.extensions or {}).get("MSFT_lod")
    if not ext or node.mesh is None:
        return [], []
    meshes = [node.mesh] + [nodes[i].mesh for i in ext.get("ids", [])
                            if i < len(nodes) and nodes[i].mesh is not None]
    lods = [by_mesh[m] for m in meshes if m in by_mesh]
    extras = node.extras if isinstance(node.extras, dict) else {}
    info = (extras.get("vegbake_lod") or {}).get("levels") or []
    if len(info) == len(lods):
        heights = [float(x["switchHeightPx"]) for x in info]
    else:  # another writer: screen coverage is a fraction of the viewport height
        cov = extras.get("MSFT_screencoverage") or []
        heights = [float("inf")] + [1080.0 * float(c) for c in cov[: len(lods) - 1]]
    return lods, heights


def _four(arr, fill):
    out = np.full((len(arr), 4), fill, np.float32)
    out[:, : arr.shape[1]] = arr[:, :4]
    return out
