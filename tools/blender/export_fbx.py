"""Export a tree model to FBX with Blender's own FBX exporter (PyPI bpy 4.2 or `blender -b -P`).

    python export_fbx.py IN.obj|IN.glb OUT.fbx [--up Y|Z] [--unit m|cm] [--rotate DEG] [--external]

Imports IN (Blender's OBJ or glTF importer, both Y-up files), optionally turns every object
DEG degrees about the vertical axis, and writes OUT with the FBX exporter (binary FBX 7.4:
Blender 4.2 writes no ASCII). ``--up`` is the file's declared up axis (``axis_up``, with the
matching forward axis); ``--unit cm`` makes a centimetre file: the scene's unit scale becomes
0.01 and the objects are scaled by 100, so the geometry is stored in centimetres and
``UnitScaleFactor`` is 1 (a metre file stores metres with ``UnitScaleFactor`` 100:
``apply_scale_options='FBX_SCALE_UNITS'`` puts the scene's unit in the FBX unit).
Textures referenced by the materials are embedded (``path_mode='COPY'``, ``embed_textures``),
or with ``--external`` named by relative paths (``path_mode='RELATIVE'``).
tests/test_formats.py runs it.
"""

import math
import os
import sys

import bpy


def main(argv):
    src, out = argv[0], argv[1]
    up, unit, rotate, external = "Y", "m", 0.0, False
    i = 2
    while i < len(argv):
        if argv[i] == "--external":
            external = True
            i += 1
            continue
        if argv[i] == "--up":
            up = argv[i + 1].upper()
        elif argv[i] == "--unit":
            unit = argv[i + 1]
        elif argv[i] == "--rotate":
            rotate = float(argv[i + 1])
        else:
            raise SystemExit(f"export_fbx.py: unknown argument {argv[i]}")
        i += 2
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if src.lower().endswith(".obj"):
        bpy.ops.wm.obj_import(filepath=src)
    else:
        bpy.ops.import_scene.gltf(filepath=src)
    scene = bpy.context.scene
    objs = [o for o in scene.objects if o.type == "MESH"]
    factor = 100.0 if unit == "cm" else 1.0
    if unit == "cm":
        scene.unit_settings.system = "METRIC"
        scene.unit_settings.scale_length = 0.01
    for o in objs:
        o.data.shade_smooth()  # an OBJ without `s` lines imports flat: keep its normals
        # Blender is Z-up: a turn about the tree's vertical axis is one about Blender's Z
        o.rotation_mode = "XYZ"
        o.rotation_euler[2] += math.radians(rotate)
        o.scale = [s * factor for s in o.scale]
        o.location = [c * factor for c in o.location]
    forward = {"Y": "-Z", "Z": "Y"}[up]
    bpy.ops.export_scene.fbx(filepath=out, use_selection=False, object_types={"MESH"},
                             axis_up=up, axis_forward=forward, apply_unit_scale=True,
                             apply_scale_options="FBX_SCALE_UNITS", mesh_smooth_type="OFF",
                             use_mesh_modifiers=False, add_leaf_bones=False,
                             path_mode="RELATIVE" if external else "COPY",
                             embed_textures=not external, bake_anim=False)


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(args)
    # bpy 4.2 as a module can crash in its own teardown at interpreter exit: leave without it
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)
