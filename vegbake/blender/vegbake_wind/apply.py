"""Put the wind on imported vegbake trees: the data objects, the leaf flag, the modifier."""

from __future__ import annotations

import os

import bpy
import numpy as np

from .glbdata import WindData, base_name
from .graph import build_group

__all__ = ["apply_wind", "wind_objects", "set_inputs", "MODIFIER"]

MODIFIER = "vegbake wind"


def wind_objects(objects):
    """The mesh objects among ``objects`` that carry vegbake's wind attributes."""
    return [o for o in objects if o.type == "MESH" and "_VEGBAKE_WIND_ROWS" in o.data.attributes]


def _points(name, n, attr, values, data_type):
    """A mesh of ``n`` loose vertices with one point attribute: a lookup table for Sample Index."""
    me = bpy.data.meshes.new(name)
    me.vertices.add(n)
    a = me.attributes.new(attr, data_type, "POINT")
    key = "color" if data_type == "FLOAT_COLOR" else "vector"
    a.data.foreach_set(key, np.ascontiguousarray(values, np.float32).reshape(-1))
    me.update()
    obj = bpy.data.objects.new(name, me)
    obj.hide_viewport = obj.hide_render = True
    return obj


def _leaf_flag(obj, data: WindData):
    """Point attribute ``vegbake_leaf`` (1.0 on leaf vertices), from the faces' materials."""
    me = obj.data
    leaf_slots = [i for i, m in enumerate(me.materials)
                  if m is not None and base_name(m.name) in data.leaf_materials
                  and base_name(m.name) not in data.bark_materials]
    n = len(me.vertices)
    flag = np.zeros(n, np.float32)
    if leaf_slots and len(me.polygons):
        mat = np.zeros(len(me.polygons), np.int32)
        me.polygons.foreach_get("material_index", mat)
        starts = np.zeros(len(me.polygons), np.int32)
        totals = np.zeros(len(me.polygons), np.int32)
        me.polygons.foreach_get("loop_start", starts)
        me.polygons.foreach_get("loop_total", totals)
        verts = np.zeros(len(me.loops), np.int32)
        me.loops.foreach_get("vertex_index", verts)
        face_leaf = np.isin(mat, leaf_slots)
        corner_leaf = np.repeat(face_leaf, totals)
        order = np.repeat(starts, totals) + (np.arange(totals.sum()) - np.repeat(np.cumsum(totals) - totals, totals))
        flag[verts[order[corner_leaf]]] = 1.0
    elif "_VEGBAKE_LEAF_PIVOT" in me.attributes:
        # no material told the leaves apart: a vertex with a pivot is a leaf's
        piv = np.zeros(4 * n, np.float32)
        me.attributes["_VEGBAKE_LEAF_PIVOT"].data.foreach_get("color", piv)
        flag = (np.abs(piv.reshape(n, 4)).max(axis=1) > 0).astype(np.float32)
    if "vegbake_leaf" in me.attributes:
        me.attributes.remove(me.attributes["vegbake_leaf"])
    me.attributes.new("vegbake_leaf", "FLOAT", "POINT").data.foreach_set("value", flag)
    return int(flag.sum())


def apply_wind(objects, data: WindData, strength=None, direction=None):
    """Add the "vegbake wind" Geometry Nodes modifier to every wind mesh in ``objects``.

    Parameters
    ----------
    objects : iterable of bpy.types.Object
    data : WindData
        The file the objects were imported from (:func:`glbdata.read_wind`).
    strength, direction : float, optional
        Modifier values; default the file's.

    Returns
    -------
    list of bpy.types.Object
        The objects that got the modifier.
    """
    targets = wind_objects(objects)
    if not targets:
        return []
    stem = os.path.splitext(os.path.basename(data.path))[0]
    table = _points(f"{stem} vegbake branch table", len(data.packed), "packed", data.packed, "FLOAT_COLOR")
    noise = _points(f"{stem} vegbake noise", len(data.noise), "noise", data.noise, "FLOAT_VECTOR")
    group = build_group(f"{stem} vegbake wind", data, table, noise)
    ids = {item.name: item.identifier for item in group.interface.items_tree
           if getattr(item, "in_out", None) == "INPUT" and item.socket_type != "NodeSocketGeometry"}
    for obj in targets:
        _leaf_flag(obj, data)
        old = obj.modifiers.get(MODIFIER)
        if old is not None:
            obj.modifiers.remove(old)
        mod = obj.modifiers.new(MODIFIER, "NODES")
        mod.node_group = group
        if strength is not None:
            mod[ids["Strength"]] = float(strength)
        if direction is not None:
            mod[ids["Direction"]] = float(direction)
        obj["vegbake_glb"] = data.path
    return targets


def set_inputs(obj, **values):
    """Set the wind modifier's inputs by name (``Strength``, ``Direction``, ``Time Offset``)."""
    mod = obj.modifiers[MODIFIER]
    ids = {item.name: item.identifier for item in mod.node_group.interface.items_tree
           if getattr(item, "in_out", None) == "INPUT"}
    names = {"strength": "Strength", "direction": "Direction", "time_offset": "Time Offset"}
    for key, value in values.items():
        mod[ids[names.get(key, key)]] = float(value)
    obj.data.update()
