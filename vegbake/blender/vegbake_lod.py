"""Blender add-on: a vegbake ``--lods`` file imports with LOD 0 shown and each coarser level
hidden in its own collection.

Blender's glTF importer (4.2) knows no ``MSFT_lod``: it imports the level nodes, which are in
no glTF scene, as visible objects on top of LOD 0.  With this add-on enabled, the importer's
user-extension hook (``glTF2ImportUserExtension``) moves the object of every node listed in a
node's ``MSFT_lod.ids`` into a collection ``<tree> LOD k`` hidden in the viewport and in
renders, and records ``vegbake_lod_level`` (k) and ``vegbake_switch_height_px`` on it.

Install: Edit > Preferences > Add-ons > Install from disk (this file, in the vegbake package
at ``vegbake/blender/vegbake_lod.py``), enable "vegbake LOD".  Without the add-on, run
``organize_lods(nodes, object_of, scene)`` yourself, or hide the ``tree_lodK`` objects by hand.
tools/blender/roundtrip.py enables it with ``--lod-addon``; ``vegbake blender`` (make_blend.py)
calls ``organize_lods`` on the file's JSON nodes.
"""

bl_info = {
    "name": "vegbake LOD (MSFT_lod on glTF import)",
    "author": "vegbake",
    "version": (1, 0, 0),
    "blender": (4, 2, 0),
    "location": "File > Import > glTF 2.0",
    "description": "Hides the coarser levels of an MSFT_lod chain in their own collections",
    "category": "Import-Export",
}

import bpy  # noqa: E402


def _levels(node):
    ext = (getattr(node, "extensions", None) or {}).get("MSFT_lod") or {}
    return [int(i) for i in ext.get("ids", [])]


def _heights(node):
    extras = getattr(node, "extras", None) or {}
    info = (extras.get("vegbake_lod") or {}).get("levels") or []
    return [float(x.get("switchHeightPx", 0.0)) for x in info]


def organize_lods(nodes, object_of, scene):
    """Move the objects of every ``MSFT_lod`` level (k >= 1) into hidden collections.

    Parameters
    ----------
    nodes : list
        The glTF nodes (importer objects or JSON dicts turned into attribute access).
    object_of : callable
        Node index -> the Blender object imported for it (or None).
    scene : bpy.types.Scene

    Returns
    -------
    list of (object name, level)
    """
    moved = []
    for i, node in enumerate(nodes or []):
        ids = _levels(node)
        root = object_of(i)
        if not ids or root is None:
            continue
        heights = _heights(node)
        for k, nid in enumerate(ids, start=1):
            obj = object_of(nid)
            if obj is None:
                continue
            coll = bpy.data.collections.new(f"{root.name} LOD {k}")
            scene.collection.children.link(coll)
            for c in list(obj.users_collection):
                c.objects.unlink(obj)
            coll.objects.link(obj)
            coll.hide_viewport = True
            coll.hide_render = True
            obj["vegbake_lod_level"] = k
            if k < len(heights):
                obj["vegbake_switch_height_px"] = heights[k]
            moved.append((obj.name, k))
        root["vegbake_lod_level"] = 0
    return moved


class glTF2ImportUserExtension:
    """The importer's hook: runs once the scene's nodes exist."""

    def __init__(self):
        self.extensions = []

    def gather_import_scene_after_nodes_hook(self, gltf_scene, blender_scene, gltf):
        def object_of(i):
            vnode = gltf.vnodes.get(i) if hasattr(gltf.vnodes, "get") else gltf.vnodes[i]
            return getattr(vnode, "blender_object", None) if vnode is not None else None

        organize_lods(gltf.data.nodes, object_of, blender_scene)


def register():
    pass


def unregister():
    pass
