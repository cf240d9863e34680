"""The shape of a glTF document, checked once when it is opened (every command reads through it).

glTF 2.0's JSON schema gives each property a type: an array of objects, an index (an integer
into another array), a number list of fixed length, a string.  A hostile file puts a string
or a list where an object belongs, a string where an index belongs, or an index past its
array; read naively that is an ``AttributeError``, a ``TypeError`` or an ``IndexError`` deep
in the loader or the viewer.  :func:`check_document` walks every property vegbake or the
viewer reads (and the scene graph's references) and raises :class:`GltfShapeError` with the
JSON path of the first one that does not have its schema type::

    meshes[0].primitives[1].attributes.POSITION is '3', an accessor index must be an
    integer 0..11

Ranges of bytes (an accessor past its bufferView, a bufferView past its buffer) are checked
here too where they need only the JSON; the data itself is checked when it is read
(:mod:`vegbake.io.gltf_data`).
"""

from __future__ import annotations

import math

__all__ = ["GltfShapeError", "check_document", "ARRAYS", "MAX_ACCESSOR_VALUES"]

#: Most values (count x components) one accessor may hold: a sparse accessor without a
#: bufferView allocates them all, so a hostile count would exhaust memory (1 GiB as float64).
MAX_ACCESSOR_VALUES = 1 << 27

#: Top-level arrays of objects (glTF 2.0 §5.17).
ARRAYS = ("accessors", "animations", "buffers", "bufferViews", "cameras", "images",
          "materials", "meshes", "nodes", "samplers", "scenes", "skins", "textures")
_COMPONENT_SIZE = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


class GltfShapeError(ValueError):
    """A property without its schema type (the message names its JSON path)."""


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


class _Walker:
    def __init__(self, doc: dict):
        self.doc = doc
        self.n = {}

    def fail(self, path, value, what):
        raise GltfShapeError(f"{path} is {_show(value)}, {what}")

    def obj(self, value, path) -> dict:
        if not isinstance(value, dict):
            self.fail(path, value, "it must be a JSON object")
        return value

    def opt_obj(self, parent: dict, key, path) -> dict:
        v = parent.get(key)
        return {} if v is None else self.obj(v, f"{path}.{key}")

    def arr(self, value, path) -> list:
        if not isinstance(value, list):
            self.fail(path, value, "it must be a JSON array")
        return value

    def index(self, parent: dict, key, target: str, path, required=False):
        v = parent.get(key)
        if v is None:
            if required:
                raise GltfShapeError(f"{path}.{key} is missing (a {target} index)")
            return None
        return self.index_value(v, target, f"{path}.{key}")

    def index_value(self, v, target: str, path):
        n = self.n.get(target, 0)
        if not _is_int(v) or not 0 <= v < n:
            what = f"{_singular(target)} index"
            art = "an" if what[0] in "aeiou" else "a"
            if _is_int(v):
                self.fail(path, v, f"out of range: the file has {n} {target}")
            self.fail(path, v, f"{art} {what} must be an integer 0..{n - 1}" if n else
                      f"there is no {target} array for {art} {what} to point into")
        return v

    def int_(self, parent: dict, key, path, lo=0, hi=None, required=False):
        v = parent.get(key)
        if v is None:
            if required:
                raise GltfShapeError(f"{path}.{key} is missing")
            return None
        if not _is_int(v) or v < lo or (hi is not None and v > hi):
            rng = f"{lo}..{hi}" if hi is not None else f">= {lo}"
            self.fail(f"{path}.{key}", v, f"it must be an integer {rng}")
        return v

    def numbers(self, parent: dict, key, path, n=None):
        v = parent.get(key)
        if v is None:
            return None
        ok = isinstance(v, list) and (n is None or len(v) == n) and all(_is_num(x) for x in v)
        if not ok:
            count = f"{n} " if n is not None else ""
            self.fail(f"{path}.{key}", v, f"it must be an array of {count}finite numbers")
        return v

    def string(self, parent: dict, key, path, choices=None):
        v = parent.get(key)
        if v is None:
            return None
        if not isinstance(v, str) or (choices is not None and v not in choices):
            what = f"one of {', '.join(choices)}" if choices else "a string"
            self.fail(f"{path}.{key}", v, f"it must be {what}")
        return v


def _singular(name: str) -> str:
    return {"accessors": "accessor", "bufferViews": "bufferView", "buffers": "buffer",
            "meshes": "mesh", "nodes": "node", "materials": "material", "textures": "texture",
            "images": "image", "samplers": "sampler", "scenes": "scene", "skins": "skin",
            "cameras": "camera", "animations": "animation"}.get(name, name)


def check_document(doc: dict) -> None:
    """Raise :class:`GltfShapeError` at the first property without its glTF 2.0 schema type.

    Parameters
    ----------
    doc : dict
        The parsed glTF JSON.
    """
    w = _Walker(doc)
    asset = doc.get("asset")
    if asset is not None:
        w.obj(asset, "asset")
        if asset.get("version") is not None and not isinstance(asset["version"], str):
            w.fail("asset.version", asset["version"], "it must be a string such as '2.0'")
    arrays = {}
    for key in ARRAYS:
        items = w.arr(doc.get(key, []), key)
        for i, item in enumerate(items):
            w.obj(item, f"{key}[{i}]")
        arrays[key] = items
        w.n[key] = len(items)
    for key in ("extensionsUsed", "extensionsRequired"):
        items = w.arr(doc.get(key, []), key)
        for i, e in enumerate(items):
            if not isinstance(e, str):
                w.fail(f"{key}[{i}]", e, "an extension name must be a string")
    w.opt_obj(doc, "extensions", "")
    w.index(doc, "scene", "scenes", "")

    for i, buf in enumerate(arrays["buffers"]):
        p = f"buffers[{i}]"
        w.int_(buf, "byteLength", p, lo=0, required=True)
        w.string(buf, "uri", p)
        _extensions(w, buf, p)
    for i, bv in enumerate(arrays["bufferViews"]):
        p = f"bufferViews[{i}]"
        b = w.index(bv, "buffer", "buffers", p, required=True)
        off = w.int_(bv, "byteOffset", p) or 0
        length = w.int_(bv, "byteLength", p, lo=1, required=True)
        w.int_(bv, "byteStride", p, lo=4, hi=252)
        ext = _extensions(w, bv, p)
        if "EXT_meshopt_compression" in ext:
            m = w.obj(ext["EXT_meshopt_compression"], f"{p}.extensions.EXT_meshopt_compression")
            q = f"{p}.extensions.EXT_meshopt_compression"
            mb = w.index(m, "buffer", "buffers", q, required=True)
            moff = w.int_(m, "byteOffset", q) or 0
            mlen = w.int_(m, "byteLength", q, lo=0, required=True)
            _within(arrays["buffers"][mb], moff, mlen, q)
        else:
            _within(arrays["buffers"][b], off, length, p)
    for i, acc in enumerate(arrays["accessors"]):
        _accessor(w, acc, f"accessors[{i}]", arrays)
    for i, mesh in enumerate(arrays["meshes"]):
        p = f"meshes[{i}]"
        prims = w.arr(mesh.get("primitives", []), f"{p}.primitives")
        w.numbers(mesh, "weights", p)
        for k, prim in enumerate(prims):
            _primitive(w, w.obj(prim, f"{p}.primitives[{k}]"), f"{p}.primitives[{k}]")
    for i, node in enumerate(arrays["nodes"]):
        p = f"nodes[{i}]"
        for c, child in enumerate(w.arr(node.get("children", []), f"{p}.children")):
            w.index_value(child, "nodes", f"{p}.children[{c}]")
        for key, target in (("mesh", "meshes"), ("skin", "skins"), ("camera", "cameras")):
            w.index(node, key, target, p)
        w.numbers(node, "matrix", p, 16)
        w.numbers(node, "translation", p, 3)
        w.numbers(node, "rotation", p, 4)
        w.numbers(node, "scale", p, 3)
        w.numbers(node, "weights", p)
        _extensions(w, node, p)
    for i, scene in enumerate(arrays["scenes"]):
        p = f"scenes[{i}]"
        for c, n in enumerate(w.arr(scene.get("nodes", []), f"{p}.nodes")):
            w.index_value(n, "nodes", f"{p}.nodes[{c}]")
    for i, skin in enumerate(arrays["skins"]):
        p = f"skins[{i}]"
        joints = w.arr(skin.get("joints", []), f"{p}.joints")
        for c, n in enumerate(joints):
            w.index_value(n, "nodes", f"{p}.joints[{c}]")
        w.index(skin, "inverseBindMatrices", "accessors", p)
        w.index(skin, "skeleton", "nodes", p)
    for i, mat in enumerate(arrays["materials"]):
        _material(w, mat, f"materials[{i}]")
    for i, tex in enumerate(arrays["textures"]):
        p = f"textures[{i}]"
        w.index(tex, "source", "images", p)
        w.index(tex, "sampler", "samplers", p)
        _extensions(w, tex, p)
    for i, img in enumerate(arrays["images"]):
        p = f"images[{i}]"
        w.index(img, "bufferView", "bufferViews", p)
        w.string(img, "uri", p)
        w.string(img, "mimeType", p)


def _extensions(w: _Walker, parent: dict, path) -> dict:
    return w.opt_obj(parent, "extensions", path)


def _within(buf: dict, offset: int, length: int, path) -> None:
    size = buf.get("byteLength", 0)
    if offset + length > size:
        raise GltfShapeError(f"{path} reads bytes {offset}..{offset + length} of a buffer of "
                             f"byteLength {size}")


def _accessor(w: _Walker, acc: dict, p: str, arrays: dict) -> None:
    bv = w.index(acc, "bufferView", "bufferViews", p)
    off = w.int_(acc, "byteOffset", p) or 0
    ctype = acc.get("componentType")
    if not _is_int(ctype) or ctype not in _COMPONENT_SIZE:
        w.fail(f"{p}.componentType", ctype, "it must be one of 5120, 5121, 5122, 5123, 5125, "
               "5126")
    atype = w.string(acc, "type", p, tuple(_WIDTH))
    if atype is None:
        raise GltfShapeError(f"{p}.type is missing")
    count = w.int_(acc, "count", p, lo=0, required=True)
    if acc.get("normalized") is not None and not isinstance(acc["normalized"], bool):
        w.fail(f"{p}.normalized", acc["normalized"], "it must be true or false")
    w.numbers(acc, "min", p)
    w.numbers(acc, "max", p)
    if count * _WIDTH[atype] > MAX_ACCESSOR_VALUES:
        raise GltfShapeError(f"accessor {p[10:-1]} holds {count * _WIDTH[atype]:,} values, more "
                             f"than the {MAX_ACCESSOR_VALUES:,} vegbake reads from one accessor")
    if bv is not None and count:
        view = arrays["bufferViews"][bv]
        elem = _COMPONENT_SIZE[ctype] * _WIDTH[atype]
        stride = view.get("byteStride") or elem
        need = off + stride * (count - 1) + elem
        if need > view["byteLength"]:
            raise GltfShapeError(f"{p} needs bytes 0..{need} of bufferView {bv}, whose "
                                 f"byteLength is {view['byteLength']}")
    sparse = acc.get("sparse")
    if sparse is not None:
        s = w.obj(sparse, f"{p}.sparse")
        w.int_(s, "count", f"{p}.sparse", lo=1, required=True)
        for part in ("indices", "values"):
            q = f"{p}.sparse.{part}"
            if s.get(part) is None:
                raise GltfShapeError(f"{q} is missing")
            blk = w.obj(s[part], q)
            w.index(blk, "bufferView", "bufferViews", q, required=True)
            w.int_(blk, "byteOffset", q)
            if part == "indices":
                w.int_(blk, "componentType", q, lo=5121, hi=5125, required=True)


def _primitive(w: _Walker, prim: dict, p: str) -> None:
    attrs = w.obj(prim.get("attributes", {}), f"{p}.attributes")
    for name, v in attrs.items():
        w.index_value(v, "accessors", f"{p}.attributes.{name}")
    i = w.index(prim, "indices", "accessors", p)
    if i is not None:
        acc = w.doc["accessors"][i]
        if acc.get("componentType") not in (5121, 5123, 5125) or acc.get("type") != "SCALAR":
            raise GltfShapeError(f"{p}.indices is accessor {i}, a {acc.get('type')} of "
                                 f"componentType {acc.get('componentType')}; indices must be an "
                                 "unsigned byte, short or int SCALAR")
    w.index(prim, "material", "materials", p)
    w.int_(prim, "mode", p, lo=0, hi=6)
    for t, target in enumerate(w.arr(prim.get("targets", []), f"{p}.targets")):
        target = w.obj(target, f"{p}.targets[{t}]")
        for name, v in target.items():
            w.index_value(v, "accessors", f"{p}.targets[{t}].{name}")
    _extensions(w, prim, p)


def _texture_info(w: _Walker, parent: dict, key: str, p: str) -> None:
    info = parent.get(key)
    if info is None:
        return
    info = w.obj(info, f"{p}.{key}")
    w.index(info, "index", "textures", f"{p}.{key}", required=True)
    w.int_(info, "texCoord", f"{p}.{key}")


def _material(w: _Walker, mat: dict, p: str) -> None:
    w.string(mat, "name", p)
    pbr = w.opt_obj(mat, "pbrMetallicRoughness", p)
    w.numbers(pbr, "baseColorFactor", f"{p}.pbrMetallicRoughness", 4)
    for key in ("baseColorTexture", "metallicRoughnessTexture"):
        _texture_info(w, pbr, key, f"{p}.pbrMetallicRoughness")
    for key in ("normalTexture", "occlusionTexture", "emissiveTexture"):
        _texture_info(w, mat, key, p)
    w.string(mat, "alphaMode", p, ("OPAQUE", "MASK", "BLEND"))
    if mat.get("alphaCutoff") is not None and not _is_num(mat["alphaCutoff"]):
        w.fail(f"{p}.alphaCutoff", mat["alphaCutoff"], "it must be a number")
    if mat.get("doubleSided") is not None and not isinstance(mat["doubleSided"], bool):
        w.fail(f"{p}.doubleSided", mat["doubleSided"], "it must be true or false")
    _extensions(w, mat, p)
