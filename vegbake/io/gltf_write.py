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

import numpy as np

from .. import __version__
from ..tree import Tree
from .materials import bark_material, leaf_material
from .images import encode_png
from ..geometry.tangents import vertex_tangents

__all__ = ["gltf_document", "write_glb_bytes", "write_gltf_files", "EXTENSION",
           "LEAF_EXTENSION", "RECORDS_PER_ROW", "branch_texture", "branch_layout"]

EXTENSION = "VEGBAKE_wind"
LEAF_EXTENSION = "VEGBAKE_leaf"
EXTENSION_VERSION = 1
#: Most branch records per texture row in the branch texture and table (4 texels each): rows
#: are 1024 texels wide at most, well inside the 2048 that WebGL2 guarantees.
RECORDS_PER_ROW = 256

ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963
FLOAT = 5126
UNSIGNED_BYTE = 5121
SHORT = 5122
UNSIGNED_SHORT = 5123
UNSIGNED_INT = 5125
NEAREST = 9728
LINEAR = 9729
LINEAR_MIPMAP_LINEAR = 9987
REPEAT = 10497
CLAMP = 33071
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


class _Builder:
    """Accumulates buffer views, accessors, images and textures."""

    def __init__(self):
        self.blob = bytearray()
        self.views, self.accessors, self.images, self.textures, self.samplers = [], [], [], [], []

    def view(self, data, target=None) -> int:
        """A buffer view of ``data`` (bytes, or any C-contiguous buffer: appended without a copy)."""
        data = memoryview(data).cast("B")
        while len(self.blob) % 4:
            self.blob.append(0)
        v = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if target is not None:
            v["target"] = target
        self.blob.extend(data)
        self.views.append(v)
        return len(self.views) - 1

    def accessor(self, array, kind, *, target=ARRAY_BUFFER, minmax=False, ctype=FLOAT,
                 normalized=False) -> int:
        """An accessor of ``array``; with ``normalized``, floats in [0, 1] (signed types:
        [-1, 1]) become integer codes."""
        dt = {FLOAT: np.float32, UNSIGNED_BYTE: np.uint8, SHORT: np.int16,
              UNSIGNED_SHORT: np.uint16, UNSIGNED_INT: np.uint32}[ctype]
        if normalized:
            top = np.iinfo(dt).max
            low = -1 if np.iinfo(dt).min < 0 else 0
            a = np.round(np.clip(np.asarray(array, np.float64), low, 1) * top).astype(dt)
        else:
            a = np.ascontiguousarray(array).astype(dt)
        a = np.ascontiguousarray(a)  # the view appends its buffer as it is (C order)
        acc = {"bufferView": self.view(a, target), "componentType": ctype,
               "count": int(len(a)), "type": kind}
        if normalized:
            acc["normalized"] = True
        if minmax:
            flat = a.reshape(len(a), -1)
            acc["min"] = [float(x) for x in flat.min(axis=0)]
            acc["max"] = [float(x) for x in flat.max(axis=0)]
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def sampler(self, mag, minf, wrap, wrap_t=None) -> int:
        s = {"magFilter": mag, "minFilter": minf, "wrapS": wrap,
             "wrapT": wrap if wrap_t is None else wrap_t}
        if s in self.samplers:
            return self.samplers.index(s)
        self.samplers.append(s)
        return len(self.samplers) - 1

    def texture(self, png: bytes, name: str, sampler: int) -> int:
        self.images.append({"name": name, "mimeType": "image/png",
                            "bufferView": self.view(png)})
        self.textures.append({"sampler": sampler, "source": len(self.images) - 1, "name": name})
        return len(self.textures) - 1

    def image_texture(self, data: bytes, mime: str, name: str, sampler: int, *,
                      webp: bool = False) -> int:
        """A texture of encoded image bytes as they are; one image and one texture per
        (content, sampler), however many materials use it."""
        import hashlib

        key = (hashlib.sha256(data).digest(), mime)
        cache = self.__dict__.setdefault("_images_by_content", {})
        if key not in cache:
            self.images.append({"name": name, "mimeType": mime, "bufferView": self.view(data)})
            cache[key] = len(self.images) - 1
        tkey = (cache[key], sampler)
        tcache = self.__dict__.setdefault("_textures_by_image", {})
        if tkey not in tcache:
            tex = {"sampler": sampler, "name": name}
            if webp:
                tex["extensions"] = {"EXT_texture_webp": {"source": cache[key]}}
            else:
                tex["source"] = cache[key]
            self.textures.append(tex)
            tcache[tkey] = len(self.textures) - 1
        return tcache[tkey]


def _mesh_tangents(mesh):
    """The mesh's own tangents (a LOD level keeps LOD 0's), else from UV derivatives."""
    own = getattr(mesh, "tangents", None)
    return own if own is not None else vertex_tangents(mesh.positions, mesh.normals, mesh.uvs, mesh.faces)


#: ``_VEGBAKE_WIND_ROWS`` code of "no branch at this level" when rows are UNSIGNED_SHORT.
NO_ROW = 65535


def _rows_accessor(b, rows, compact=False):
    """Rows as VEC4 FLOAT (-1 for none); with ``compact``, VEC4 UNSIGNED_SHORT (NO_ROW for -1)
    when they fit."""
    rows = np.asarray(rows)
    if compact and (rows.size == 0 or rows.max() < NO_ROW):
        return b.accessor(np.where(rows < 0, NO_ROW, rows), "VEC4", ctype=UNSIGNED_SHORT)
    return b.accessor(rows.astype(np.float32), "VEC4")


def _weights_accessor(b, w, compact=False):
    """Weights as VEC4 FLOAT; with ``compact``, normalised UNSIGNED_SHORT (the wind stage has
    already rounded them to these 16-bit steps, so both encodings hold the same values)."""
    if compact:
        return b.accessor(w, "VEC4", ctype=UNSIGNED_SHORT, normalized=True)
    return b.accessor(np.asarray(w, np.float32), "VEC4")


def _curve_accessors(b, curve, scale, compact=False):
    """Curve offsets (n, 4, 3) as three VEC4 attributes ``_VEGBAKE_WIND_CURVE_X/Y/Z``:
    component k of X, Y, Z is level k's offset (the columns of the shaders' mat3x4).  FLOAT;
    with ``compact``, normalised SHORT of ``C / curveScale`` (the wind stage has already
    rounded the offsets to these steps, so both encodings hold the same values)."""
    c = np.asarray(curve, np.float64)
    if compact:
        c = c / np.asarray(scale, np.float64)[None, :, None]
        return {f"_VEGBAKE_WIND_CURVE_{name}": b.accessor(c[:, :, j], "VEC4", ctype=SHORT,
                                                          normalized=True)
                for j, name in enumerate("XYZ")}
    return {f"_VEGBAKE_WIND_CURVE_{name}": b.accessor(
        np.ascontiguousarray(c[:, :, j].astype(np.float32)), "VEC4") for j, name in enumerate("XYZ")}


def _curve_scale(wd):
    return np.ones(4) if wd.curve_scale is None else np.asarray(wd.curve_scale, np.float64)


def _uv_accessor(b, uv):
    """TEXCOORD_0 as normalised UNSIGNED_SHORT when every UV lies in [0, 1], else FLOAT."""
    uv = np.asarray(uv)
    if uv.size and uv.min() >= 0 and uv.max() <= 1:
        return b.accessor(uv, "VEC2", ctype=UNSIGNED_SHORT, normalized=True)
    return b.accessor(uv, "VEC2")


def _color_accessor(b, rgb):
    """RGB in [0, 1] as VEC4 normalised UNSIGNED_BYTE (alpha 1): 8-bit steps are 0.4 %,
    below the AO bake's 2 % error, and VEC4 keeps vertex elements 4-byte aligned."""
    return b.accessor(_vec4(rgb, 1.0), "VEC4", ctype=UNSIGNED_BYTE, normalized=True)


def _vec4(a, fill=0.0):
    a = np.asarray(a, np.float64)
    if a.shape[1] == 4:
        return a
    out = np.full((len(a), 4), fill)
    out[:, : a.shape[1]] = a
    return out


def _pow2(n: int) -> int:
    return 1 << max(0, int(n) - 1).bit_length()


def branch_layout(rows: int) -> tuple[int, int]:
    """(records per texture row, texture rows) of the 2D branch layout of ``rows`` records.

    Both the texture width (4 texels per record) and the height are powers of two, so the
    table is a power-of-two RGBA texture at most ``4 * RECORDS_PER_ROW`` = 1024 texels wide.
    Record r, texel j sits at ``(4 (r % per_row) + j, r // per_row)``; in row-major order that
    is texel ``4 r + j``, so the 2D layout is the linear table padded with zero records.
    """
    per_row = min(_pow2(max(rows, 1)), RECORDS_PER_ROW)
    return per_row, _pow2(-(-max(rows, 1) // per_row))


def branch_texture(table: np.ndarray):
    """The 16-bit RGBA branch texture of the 64-byte records and its decode constants.

    Record r occupies texels ``(4 (r % per_row) + j, r // per_row)`` (:func:`branch_layout`),
    j = 0..3; texel j channel c holds ``table[r, 4 j + c]`` as
    ``value = code / 65535 * scale + offset`` with the per-(j, c) ``scale``/``offset``
    returned here.

    Returns
    -------
    image : (h, w, 4) uint16
        h and w powers of two.
    scale, offset : (16,) float
    """
    r = len(table)
    lo = table.min(axis=0).astype(np.float64) if r else np.zeros(16)
    hi = table.max(axis=0).astype(np.float64) if r else np.ones(16)
    scale = np.where(hi > lo, hi - lo, 1.0)
    codes = np.round((table - lo) / scale * 65535).astype(np.uint16)
    per_row, h = branch_layout(r)
    img = np.zeros((h * per_row, 16), np.uint16)
    img[:r] = codes
    img = img.reshape(h, per_row * 4, 4)
    return img, scale, lo


def _uncertain(tree: Tree) -> dict:
    """Where the hierarchy and leaf binding were unsure: rest positions, for ``inspect``."""
    u = tree.meta.get("uncertain") or {}

    def at(key):
        return [[round(float(x), 6) for x in e["at"]] for e in u.get(key, [])]

    return {"ambiguousParents": at("ambiguous_parents"), "orphans": at("orphans"),
            "farLeaves": at("far_leaves")}


def _padded_table(table: np.ndarray) -> np.ndarray:
    """The float table in its 2D layout: (h * per_row * 4, 4) float32, zero records past the end."""
    per_row, h = branch_layout(len(table))
    out = np.zeros((h * per_row, 16), np.float32)
    out[:len(table)] = table
    return out.reshape(-1, 4)


def gltf_document(tree: Tree, *, bin_uri: str | None = None, compact: bool = False):
    """Build the glTF JSON dict and the binary buffer (bytes); see :func:`_document`."""
    doc, blob = _document(tree, bin_uri=bin_uri, compact=compact)
    return doc, bytes(blob)


def _document(tree: Tree, *, bin_uri: str | None = None, compact: bool = False):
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
    blob : bytes
    """
    if getattr(tree, "lods", ()):  # a LOD chain: every level through this function
        from ..lod.export import chain_document

        return chain_document(tree, gltf_document, bin_uri=bin_uri, compact=compact)
    b = _Builder()
    wd = tree.wind
    ao = tree.ao
    leaf = tree.leaf
    prims = []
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
        prims.append({"attributes": bark_attrs, "indices": idx, "material": mat_index["bark", k],
                      "mode": 4})
    leaves = tree.leaves
    leaf_prims = []
    if leaves is not None and leaves.n_faces:
        extra = {"TANGENT": b.accessor(_mesh_tangents(leaves), "VEC4")}
        if ao is not None:
            extra["COLOR_0"] = _color_accessor(b, ao.leaves_front)
            extra["_VEGBAKE_AO_BACK"] = _color_accessor(b, ao.leaves_back)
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
        img, scale, offset = branch_texture(wd.table)
        nearest_clamp = b.sampler(NEAREST, NEAREST, CLAMP)
        nearest_repeat = b.sampler(NEAREST, NEAREST, REPEAT)
        branch_tex = b.texture(encode_png(img), "vegbake_branch_table", nearest_clamp)
        noise_tex = b.texture(encode_png(wd.noise), "vegbake_wind_noise", nearest_repeat)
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
                           **({"ao": "COLOR_0", "aoBack": "_VEGBAKE_AO_BACK"} if ao is not None else {})},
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
    return doc, b.blob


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
    from ..wind.params import WindParams
    from ..wind.stage import max_displacement

    params = WindParams.from_extension(tree.wind.params)
    bark, leaf = max_displacement(tree.wind, params,
                                  tree.leaves.positions if leaves else None)
    return {"bark": bark, **({"leaves": leaf} if leaves else {})}


def _noise_accessor(b, codes) -> int:
    """The decoded noise (``code / 65535 * 2 - 1``) as RGBA32F texels, row-major (S * S, 4),
    alpha 0: a web engine uploads it as a float texture without decoding a 16-bit PNG."""
    s = codes.shape[0]
    vals = np.zeros((s * s, 4), np.float32)
    vals[:, :3] = (codes.reshape(s * s, -1)[:, :3].astype(np.float64) / 65535.0 * 2.0 - 1.0)
    return b.accessor(vals, "VEC4", target=None)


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
