"""Blender round trip of a vegbake glb, run by Blender's Python (PyPI bpy 4.2 or `blender -b -P`).

    python roundtrip.py IN.glb OUT.json [EXPORT.glb] [--lod-addon]

Imports IN.glb with Blender's glTF importer, writes every wind attribute of every imported
mesh as Blender holds it (point domain, glTF's axes restored) to OUT.json, and with EXPORT.glb
exports the scene again with custom attributes on. tests/test_blender.py compares the JSON with
the file vegbake wrote. ``--lod-addon`` enables vegbake/blender/vegbake_lod.py (MSFT_lod levels
hidden in their own collections) before the import; every object's collections, visibility and
``vegbake_lod_level`` are in the JSON.
"""

import json
import os
import sys

import bpy


def main(argv):
    addon = "--lod-addon" in argv
    argv = [a for a in argv if a != "--lod-addon"]
    src, out = argv[0], argv[1]
    if bpy.app.version < (4, 0, 0):
        # Debian's Blender 3.4 importer still uses np.bool, which Debian's numpy 1.24 removed
        import numpy

        if not hasattr(numpy, "bool"):
            numpy.bool = bool
    export = argv[2] if len(argv) > 2 else None
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if addon:
        import addon_utils

        here = os.path.dirname(os.path.abspath(__file__))
        sys.path.insert(0, os.path.join(here, "..", "..", "vegbake", "blender"))
        addon_utils.enable("vegbake_lod", default_set=True)
    bpy.ops.import_scene.gltf(filepath=src)
    meshes = {}
    for obj in bpy.context.scene.objects:
        if obj.type != "MESH":
            continue
        me = obj.data
        n = len(me.vertices)
        co = [0.0] * (3 * n)
        me.vertices.foreach_get("co", co)
        # Blender is Z-up: glTF (x, y, z) was imported as (x, -z, y)
        pos = [[co[3 * i], co[3 * i + 2], -co[3 * i + 1]] for i in range(n)]
        attrs = {}
        for a in me.attributes:
            if not a.name.startswith("_VEGBAKE"):
                continue
            width = {"FLOAT_COLOR": 4, "BYTE_COLOR": 4, "FLOAT_VECTOR": 3, "FLOAT2": 2,
                     "FLOAT": 1, "INT": 1, "QUATERNION": 4}.get(a.data_type, 0)
            key = "color" if a.data_type in ("FLOAT_COLOR", "BYTE_COLOR") else "value"
            if a.data_type == "QUATERNION":
                key = "value"
            vals = [0.0] * (width * len(a.data))
            a.data.foreach_get(key, vals)
            attrs[a.name] = {"domain": a.domain, "type": a.data_type, "count": len(a.data),
                             "values": vals}
        mats = [m.name for m in me.materials if m]
        meshes[obj.name] = {"vertices": n, "positions": pos, "attributes": attrs, "materials": mats,
                            "collections": [c.name for c in obj.users_collection],
                            "visible": bool(obj.visible_get()),
                            "hide_render": bool(obj.hide_render
                                                or any(c.hide_render for c in obj.users_collection)),
                            "lod_level": obj.get("vegbake_lod_level"),
                            "switch_height_px": obj.get("vegbake_switch_height_px")}
    result = {"blender": bpy.app.version_string, "meshes": meshes}
    if export:
        bpy.ops.export_scene.gltf(filepath=export, export_format="GLB", export_attributes=True,
                                  export_yup=True)
        result["exported"] = export
    with open(out, "w") as fh:
        json.dump(result, fh)


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(args)
    # bpy 4.2 as a module can crash in its own teardown at interpreter exit (SIGSEGV after
    # everything was written): leave without it.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)
