"""Run by Blender's Python (bpy 4.2 as a module, or ``blender -b -P``): import a vegbake glb,
add the wind modifier (the vegbake_wind add-on's code), save a .blend.

    python make_blend.py IN.glb OUT.blend [STRENGTH DIRECTION]

``vegbake blender`` runs this and renames OUT into place; a problem is one line on stderr
and exit 2.  The last stdout line is ``VEGBAKE_RESULT {json}``.
"""

import json
import os
import sys
import time


def _leave(code):
    sys.stdout.flush()
    sys.stderr.flush()
    # bpy 4.2 as a module can crash in its own teardown at interpreter exit: leave without it
    os._exit(code)


def main(argv):
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import bpy
    from types import SimpleNamespace

    from vegbake_lod import organize_lods
    from vegbake_wind.apply import apply_wind
    from vegbake_wind.glbdata import WindFileError, read_wind

    src, out = argv[0], argv[1]
    strength = float(argv[2]) if len(argv) > 2 and argv[2] != "-" else None
    direction = float(argv[3]) if len(argv) > 3 and argv[3] != "-" else None
    t0 = time.perf_counter()
    try:
        data = read_wind(src)
    except WindFileError as exc:
        print(str(exc), file=sys.stderr)
        _leave(2)
    if bpy.app.version < (4, 2, 0):
        print(f"{src}: Blender {bpy.app.version_string} imports no custom glTF attributes; "
              "use Blender 4.2 or later (VEGBAKE_BPY or `make bpy`)", file=sys.stderr)
        _leave(2)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=os.path.abspath(src))
    t_import = time.perf_counter() - t0
    done = apply_wind(list(bpy.context.scene.objects), data, strength, direction)
    if not done:
        print(f"{src}: Blender's importer kept no vegbake wind attributes; rebuild the file "
              "with vegbake build (default encoding)", file=sys.stderr)
        _leave(2)
    scene = bpy.context.scene
    # MSFT_lod levels 1..k into hidden collections, as the vegbake_lod add-on does at import
    nodes = [SimpleNamespace(extensions=n.get("extensions"), extras=n.get("extras"),
                             name=n.get("name")) for n in data.nodes]
    hidden = organize_lods(nodes, lambda i: bpy.data.objects.get(nodes[i].name or "")
                           if 0 <= i < len(nodes) else None, scene)
    scene.frame_start, scene.frame_end = 1, max(scene.frame_end, 250)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(out), compress=False, check_existing=False)
    print("VEGBAKE_RESULT " + json.dumps({
        "objects": [o.name for o in done], "vertices": sum(len(o.data.vertices) for o in done),
        "leaf_vertices": int(sum(sum(1 for v in o.data.attributes["vegbake_leaf"].data if v.value > 0)
                                 for o in done)),
        "lod_levels_hidden": len(hidden),
        "nodes": sum(len(g.nodes) for g in bpy.data.node_groups),
        "import_s": round(t_import, 3), "total_s": round(time.perf_counter() - t0, 3),
        "blender": bpy.app.version_string}))
    _leave(0)


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(args)
