"""``KHR_draco_mesh_compression`` primitives, decoded with DracoPy (Google's Draco decoder).

The extension (Khronos glTF extension spec) replaces a primitive's attribute and index data
with one Draco bitstream in a bufferView; its ``attributes`` map glTF attribute names to
Draco unique ids.  The primitive's accessors still give each attribute's type, component
type and ``normalized`` flag (and may have no bufferView).  Decoded integer attributes of
``normalized`` accessors are decoded as glTF 2.0 §3.11 says; float attributes come
dequantised from Draco (positions within the quantisation step the encoder chose).

Example
-------
>>> attrs, indices = draco_primitive(doc, prim)     # doctest: +SKIP
>>> attrs["POSITION"].shape                          # doctest: +SKIP
(29865, 3)
"""

from __future__ import annotations

import numpy as np

from .gltf_data import COMPONENT_DTYPES, TYPE_WIDTHS, GltfData, normalized_to_float
from .source import short

__all__ = ["DRACO", "draco_primitive", "is_draco"]

#: The extension name.
DRACO = "KHR_draco_mesh_compression"


def is_draco(prim: dict) -> bool:
    """Whether a primitive holds its data in a Draco bitstream."""
    ext = prim.get("extensions")
    return isinstance(ext, dict) and isinstance(ext.get(DRACO), dict)


def draco_primitive(doc: GltfData, prim: dict) -> tuple[dict, np.ndarray]:
    """Decode one Draco primitive.

    Parameters
    ----------
    doc : GltfData
    prim : dict
        A primitive with ``extensions.KHR_draco_mesh_compression``.

    Returns
    -------
    attrs : dict
        glTF attribute name -> (n, k) float64 (or the accessor's integers when not normalized).
    indices : (m,) int64
        The triangle corners (Draco meshes are triangle lists).

    Raises
    ------
    InvalidMeshError
        A bitstream DracoPy cannot decode, a missing attribute id, counts that disagree with
        the accessors.
    """
    try:
        import DracoPy
    except ImportError:  # pragma: no cover - a dependency of the package
        raise doc._bad("reading Draco-compressed glTF needs the DracoPy package "
                       "(pip install DracoPy)") from None
    ext = prim["extensions"][DRACO]
    view = ext.get("bufferView")
    data = doc.view(view)
    try:
        mesh = DracoPy.decode(bytes(data))
    except Exception as exc:  # DracoPy raises its own and ValueError types
        raise doc._bad(f"Draco bufferView {view} cannot be decoded ({short(exc)})") from None
    faces = getattr(mesh, "faces", None)
    if faces is None:
        raise doc._bad(f"Draco bufferView {view} holds a point cloud, not a mesh")
    indices = np.asarray(faces, np.int64).reshape(-1)
    ids = ext.get("attributes") or {}
    if not isinstance(ids, dict):
        raise doc._bad(f"{DRACO}.attributes must be an object")
    attrs_json = prim.get("attributes") or {}
    out = {}
    for name, uid in ids.items():
        if isinstance(uid, bool) or not isinstance(uid, int):
            raise doc._bad(f"{DRACO} attribute {name} id {uid!r} is not an integer")
        att = mesh.get_attribute_by_unique_id(uid)
        if att is None:
            raise doc._bad(f"Draco bufferView {view} has no attribute with id {uid} ({name})")
        values = np.asarray(att["data"])
        values = values.reshape(len(values), -1)
        acc = doc.item("accessors", attrs_json.get(name), f"{name} accessor") \
            if name in attrs_json else {}
        width = TYPE_WIDTHS.get(acc.get("type"), values.shape[1])
        if values.shape[1] != width:
            raise doc._bad(f"Draco attribute {name} has {values.shape[1]} components, its "
                           f"accessor {acc.get('type')}")
        if "count" in acc and acc["count"] != len(values):
            raise doc._bad(f"Draco attribute {name} has {len(values)} values, its accessor "
                           f"count is {acc['count']}")
        dtype = COMPONENT_DTYPES.get(acc.get("componentType"))
        if dtype is not None and dtype.kind in "iu" and acc.get("normalized"):
            values = normalized_to_float(values.astype(dtype))
        elif values.dtype.kind == "f":
            values = values.astype(np.float64)
        out[name] = values
    n = len(out["POSITION"]) if "POSITION" in out else 0
    if len(indices) and (indices.min() < 0 or indices.max() >= n):
        raise doc._bad(f"Draco bufferView {view} has indices out of range ({n} vertices)")
    return out, indices
