"""Write the tree document as glTF 2.0 (GLB by default, or .gltf + .bin).

Layout (docs/format.md is the specification):

* one node "tree" with one mesh of two primitives, ``bark`` and ``leaves``;
* standard attributes POSITION, NORMAL, TEXCOORD_0 (+ TANGENT on leaves, COLOR_0 when
  AO was baked) and the vendor attributes ``_VEGBAKE_WIND_WEIGHTS``,
  ``_VEGBAKE_WIND_ROWS``, ``_VEGBAKE_WIND_CURVE_X/Y/Z`` (the curve offsets),
  ``_VEGBAKE_LEAF_PIVOT`` (leaves), ``_VEGBAKE_AO_BACK`` (leaves), all VEC4 (one width: Blender's importer crashes on mixed widths).  By default weights and
  rows are FLOAT (the encoding that survives Blender 4.2's importer exactly); ``compact=True``
  stores them as normalised UNSIGNED_SHORT / UNSIGNED_SHORT for engines that load the file
  directly (docs/format.md, "Encodings");
* the root extension ``VEGBAKE_wind`` with the branch table (an accessor of exact floats in
  a 2D RGBA32F layout at most 1024 texels wide, and a 16-bit power-of-two texture), the noise
  texture (plus, by default, its decoded values as an RGBA32F accessor) and the default
  parameters.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path


from .. import __version__
from ..tree import Tree
from .materials import bark_material, leaf_material
from .export_memo import memoized, png
from .gltf_builder import (CLAMP, ELEMENT_ARRAY_BUFFER, EXTENSION, EXTENSION_VERSION,
                           LEAF_EXTENSION, NEAREST, RECORDS_PER_ROW, REPEAT, UNSIGNED_INT,
                           UNSIGNED_SHORT, _Builder)
from .gltf_accessors import (_color_accessor, _curve_accessors, _curve_scale, _mesh_tangents,
                             _noise_accessor, _padded_table, _rows_accessor, _uv_accessor,
                             _weights_accessor, branch_layout, branch_texture)

__all__ = ["gltf_document", "write_glb_bytes", "write_gltf_files", "EXTENSION",
           "LEAF_EXTENSION", "RECORDS_PER_ROW", "branch_texture", "branch_layout"]

def _uncertain(tree: Tree) -> dict:
    """Where the hierarchy and leaf binding were unsure: rest positions, for ``inspect``."""
    u = tree.meta.get("uncertain") or {}

    def at(key):
        return [[round(float(x), 6) for x in e["at"]] for e in u.get(key, [])]

    return {"ambiguousParents": at("ambiguous_parents"), "orphans": at("orphans"),
            "farLeaves": at("far_leaves")}


def gltf_document(tree: Tree, *, bin_uri: str | None = None, compact: bool = False):
    """Build the glTF JSON dict and the binary buffer (bytes); see :func:`_document`."""
    doc, blob = _document(tree, bin_uri=bin_uri, compact=compact)
    return doc, bytes(blob)


def _document(tree: Tree, *, bin_uri: str | None = None, compact: bool = False):
    """The document of ``tree``: one level, or with ``tree.lods`` the chain (io/gltf_lod.py
    adds the levels the LOD stage made to LOD 0's document)."""
    if getattr(tree, "lods", ()):
        from .gltf_lod import chain_document

        return chain_document(tree, lambda t: _level0_document(t, bin_uri=bin_uri,
                                                               compact=compact))
    return _level0_document(tree, bin_uri=bin_uri, compact=compact)[:2]


def _level0_document(tree: Tree, *, bin_uri: str | None = None, compact: bool = False):
    """Build the glTF JSON dict and the binary buffer (the builder's bytearray).

    Parameters
    ----------
    tree : Tree
        After the wind stage (bakes optional).
    bin_uri : str, optional
        URI of an external .bin (``None`` for GLB).
    compact : bool
        Weights as normalised UNSIGNED_SHORT, rows as UNSIGNED_SHORT and no float copy of
        the noise (smaller; Blender 4.2's importer destroys these rows).  Default: FLOAT
        weights and rows, which every DCC importer keeps.

    Returns
    -------
    doc : dict
    blob : bytearray
    keys : list of (str, int or None)
        Per primitive, its kind (``"bark"``, ``"leaves"``) and :attr:`Tree.materials` index
        (None: the procedural material).
    """
    b = _Builder()
    wd = tree.wind
    ao = tree.ao
    leaf = tree.leaf
    prims = []
    keys = []
    materials = []
    ext_used = [EXTENSION]

    def standard(mesh, extra):
        attrs = {"POSITION": b.accessor(mesh.positions, "VEC3", minmax=True),
                 "NORMAL": b.accessor(mesh.normals, "VEC3"),
                 "TEXCOORD_0": _uv_accessor(b, mesh.uvs)}
        attrs.update(extra)
        return attrs

    # bark: one primitive per kept bark material (sharing the vertices), else one
    kept = tuple(tree.materials)
    bark_extra = {}
    trunk = tree.trunk
    bark_mats = [i for i, m in enumerate(kept) if m.kind == "bark"]
    leaf_mats = [i for i, m in enumerate(kept) if m.kind == "leaves"]
    if _needs_tangents(tree, kept, bark_mats):  # normal-mapped: give the tangent space
        bark_extra["TANGENT"] = b.accessor(_mesh_tangents(trunk), "VEC4")
    if ao is not None:
        bark_extra["COLOR_0"] = _color_accessor(b, ao.trunk)
    if wd is not None:
        bark_extra["_VEGBAKE_WIND_WEIGHTS"] = _weights_accessor(b, wd.weights, compact)
        bark_extra["_VEGBAKE_WIND_ROWS"] = _rows_accessor(b, wd.rows, compact)
        if wd.curve is not None:
            bark_extra.update(_curve_accessors(b, wd.curve, _curve_scale(wd), compact))
    pp2_uv = tree.meta.get("pp2_uv")  # --pp2: the element's texel (vegbake/io/pp2.py)
    if pp2_uv is not None:
        bark_extra["TEXCOORD_1"] = b.accessor(pp2_uv["bark"], "VEC2")
    big = trunk.n_vertices > 65535
    bark_attrs = standard(trunk, bark_extra)
    mat_index = {}  # Tree.materials index -> glTF material index
    bark_prims = []
    for k, faces in _faces_by_material(trunk, bark_mats):
        idx = b.accessor(faces.reshape(-1), "SCALAR", target=ELEMENT_ARRAY_BUFFER,
                         ctype=UNSIGNED_INT if big else UNSIGNED_SHORT)
        if ("bark", k) not in mat_index:
            mat, used = bark_material(tree, b, kept[k] if k is not None else None)
            materials.append(mat)
            ext_used += [u for u in used if u not in ext_used]
            mat_index["bark", k] = len(materials) - 1
        bark_prims.append(len(prims))
        keys.append(("bark", k))
        prims.append({"attributes": bark_attrs, "indices": idx, "material": mat_index["bark", k],
                      "mode": 4})
    leaves = tree.leaves
    leaf_prims = []
    if leaves is not None and leaves.n_faces:
        extra = {"TANGENT": b.accessor(_mesh_tangents(leaves), "VEC4")}
        if ao is not None:
            extra["COLOR_0"] = _color_accessor(b, ao.leaves_front)
            extra["_VEGBAKE_AO_BACK"] = _color_accessor(b, ao.leaves_back)
            if ao.leaves_bounce is not None:
                extra["_VEGBAKE_BOUNCE"] = _color_accessor(b, ao.leaves_bounce)
        if wd is not None:
            extra["_VEGBAKE_WIND_WEIGHTS"] = _weights_accessor(b, wd.leaf_weights, compact)
            extra["_VEGBAKE_WIND_ROWS"] = _rows_accessor(b, wd.leaf_rows, compact)
            extra["_VEGBAKE_LEAF_PIVOT"] = b.accessor(wd.leaf_pivot, "VEC4")
            if wd.leaf_curve is not None:
                extra.update(_curve_accessors(b, wd.leaf_curve, _curve_scale(wd), compact))
        if pp2_uv is not None and pp2_uv["leaves"] is not None:
            extra["TEXCOORD_1"] = b.accessor(pp2_uv["leaves"], "VEC2")
        leaf_attrs = standard(leaves, extra)
        big = leaves.n_vertices > 65535
        bakes = tuple(getattr(tree, "leaf_bakes", ()) or ())
        for k, faces in _faces_by_material(leaves, leaf_mats):
            leaf_idx = b.accessor(faces.reshape(-1), "SCALAR", target=ELEMENT_ARRAY_BUFFER,
                                  ctype=UNSIGNED_INT if big else UNSIGNED_SHORT)
            if ("leaves", k) not in mat_index:
                if k is None:
                    mat_leaf, used = leaf_material(tree, b)
                else:
                    j = leaf_mats.index(k)
                    bake = bakes[j] if j < len(bakes) else None
                    mat_leaf, used = leaf_material(tree, b, kept[k], bake)
                materials.append(mat_leaf)
                ext_used += [u for u in used if u not in ext_used]
                mat_index["leaves", k] = len(materials) - 1
            leaf_prims.append(len(prims))
            keys.append(("leaves", k))
            prims.append({"attributes": leaf_attrs, "indices": leaf_idx,
                          "material": mat_index["leaves", k], "mode": 4})
    doc = {
        "asset": _asset(tree),
        "scene": 0,
        "scenes": [{"name": "tree", "nodes": [0]}],
        "nodes": [{"name": "tree", "mesh": 0}],
        "meshes": [{"name": "tree", "primitives": prims}],
        "materials": materials,
    }
    if wd is not None:
        table_acc = b.accessor(_padded_table(wd.table), "VEC4", target=None)
        per_row, tex_rows = branch_layout(len(wd.table))
        img, scale, offset = memoized(branch_texture, wd.table)
        nearest_clamp = b.sampler(NEAREST, NEAREST, CLAMP)
        nearest_repeat = b.sampler(NEAREST, NEAREST, REPEAT)
        branch_tex = b.texture(png(img), "vegbake_branch_table", nearest_clamp)
        noise_tex = b.texture(png(wd.noise), "vegbake_wind_noise", nearest_repeat)
        br = tree.branches
        doc["extensions"] = {EXTENSION: {
            "version": EXTENSION_VERSION,
            "levels": int(wd.levels),
            "rows": int(len(wd.table)),
            "branches": int(br.n_branches),
            "branchesPerLevel": [int((br.level == k).sum()) for k in range(int(br.level.max()) + 1)],
            "height": float(tree.height),
            "branchTable": table_acc,
            "branchTableLayout": {"width": 4 * per_row, "height": tex_rows,
                                  "recordsPerRow": per_row},
            "branchTexture": {"index": branch_tex, "recordsPerRow": per_row,
                              "texelsPerRecord": 4,
                              "scale": [float(x) for x in scale],
                              "offset": [float(x) for x in offset]},
            "noiseTexture": {"index": noise_tex, "size": int(wd.noise.shape[0]), "channels": 3,
                             **({} if compact else {"values": _noise_accessor(b, wd.noise)})},
            "attributes": {"weights": "_VEGBAKE_WIND_WEIGHTS", "rows": "_VEGBAKE_WIND_ROWS",
                           "leafPivot": "_VEGBAKE_LEAF_PIVOT",
                           **({"curve": [f"_VEGBAKE_WIND_CURVE_{c}" for c in "XYZ"]}
                              if wd.curve is not None else {}),
                           **({"ao": "COLOR_0", "aoBack": "_VEGBAKE_AO_BACK"} if ao is not None else {}),
                           **({"bounce": "_VEGBAKE_BOUNCE"} if ao is not None and ao.leaves_bounce is not None
                              else {})},
            "primitives": _primitive_refs(bark_prims, leaf_prims),
            # only a --compact file stores the offsets as codes of C / curveScale; a FLOAT file
            # holds metres (glTF-Transform's quantize then stores those as normalised codes)
            **({"curveScale": [float(x) for x in _curve_scale(wd)]}
               if wd.curve is not None and compact else {}),
            **({"stretch": dict(wd.stretch)} if wd.stretch is not None else {}),
            "maxDisplacement": _max_displacement(tree, bool(leaf_prims)),
            "parameters": wd.params,
            "uncertain": _uncertain(tree),
        }}
    doc["extensionsUsed"] = ext_used
    if "EXT_texture_webp" in ext_used:  # a WebP input kept as it is has no PNG fallback
        doc["extensionsRequired"] = ["EXT_texture_webp"]
    for key, items in (("accessors", b.accessors), ("bufferViews", b.views),
                       ("samplers", b.samplers), ("images", b.images), ("textures", b.textures)):
        if items:
            doc[key] = items
    while len(b.blob) % 4:
        b.blob.append(0)
    buf = {"byteLength": len(b.blob)}
    if bin_uri:
        buf["uri"] = bin_uri
    doc["buffers"] = [buf]
    return doc, b.blob, keys


def _needs_tangents(tree: Tree, kept, bark_mats) -> bool:
    """Bark TANGENT: the procedural bark's normal map, or a kept bark material's own."""
    if bark_mats:
        return any(kept[i].normal is not None for i in bark_mats)
    return tree.meta.get("bark_textures") is not None


def _faces_by_material(mesh, mats):
    """``[(Tree.materials index or None, faces)]``: one entry per kept material of the mesh
    that has faces, in ``mats`` order; ``[(None, all faces)]`` when none is kept.  A mesh
    without ``face_material`` (a LOD level) takes the first kept material."""
    if not mats:
        return [(None, mesh.faces)]
    fm = getattr(mesh, "face_material", None)
    if fm is None:
        return [(mats[0], mesh.faces)]
    out = [(k, mesh.faces[fm == k]) for k in mats]
    return [(k, f) for k, f in out if len(f)]


def _primitive_refs(bark, leaves) -> dict:
    """The extension's ``primitives``: the first bark and leaf primitive, and every one
    (``barkAll``, ``leavesAll``) when a kind has several materials."""
    out = {"bark": [0, bark[0]]}
    if leaves:
        out["leaves"] = [0, leaves[0]]
    if len(bark) > 1:
        out["barkAll"] = [[0, i] for i in bark]
    if len(leaves) > 1:
        out["leavesAll"] = [[0, i] for i in leaves]
    return out


def _asset(tree: Tree) -> dict:
    """The asset object; the build stamp (vegbake/stamp.py) goes in its extras."""
    asset = {"version": "2.0", "generator": f"vegbake {__version__}"}
    if tree.meta.get("build_stamp") is not None:
        asset["extras"] = {"vegbake_build": tree.meta["build_stamp"]}
    return asset


def _max_displacement(tree: Tree, leaves: bool) -> dict:
    """Each primitive's largest wind displacement at strength 1 (metres, an exact bound for
    the default parameters): an engine grows the rest bounding box by strength x this."""
    return dict(memoized(_wind_bound, tree.wind, tree.leaves.positions if leaves else None))


def _wind_bound(wd, leaf_positions) -> dict:
    from ..wind.params import WindParams
    from ..wind.stage import max_displacement

    bark, leaf = max_displacement(wd, WindParams.from_extension(wd.params), leaf_positions)
    return {"bark": bark, **({"leaves": leaf} if leaf_positions is not None else {})}


def write_glb_bytes(tree: Tree, *, compact: bool = False) -> bytes:
    """The whole GLB container as bytes."""
    doc, blob = _document(tree, compact=compact)  # the builder's buffer: copied once, here
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    total = 12 + 8 + len(js) + 8 + len(blob)
    return b"".join([struct.pack("<4sII", b"glTF", 2, total), struct.pack("<I4s", len(js), b"JSON"),
                     js, struct.pack("<I4s", len(blob), b"BIN\x00"), blob])


def write_gltf_files(tree: Tree, path: Path, *, compact: bool = False) -> dict[Path, bytes]:
    """``.gltf`` JSON and ``.bin`` as ``{path: bytes}`` (the caller writes them atomically)."""
    path = Path(path)
    bin_path = path.with_suffix(".bin")
    doc, blob = gltf_document(tree, bin_uri=bin_path.name, compact=compact)
    return {path: json.dumps(doc, indent=1).encode() + b"\n", bin_path: blob}
