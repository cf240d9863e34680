"""Evaluate the vegbake wind in Blender at given frames, run by Blender 4.2's Python.

    python wind_eval.py CASES.json OUT.npz

CASES.json: {"blend": path or null, "glb": path or null, "addon": folder holding
vegbake_wind/, "zip": the add-on zip (optional: installed with Blender's own add-on installer,
into BLENDER_USER_SCRIPTS, instead of importing it from "addon"), "bad": a file that is not a
vegbake glb (optional: the operator's error path on a tree imported without the add-on), "cases": [{"frame": f, "strength": s, "direction": deg, "time_offset": o}]}.

With "blend": opens the .blend ``vegbake blender`` wrote and evaluates its tree.  With "glb":
a fresh scene, the add-on enabled, the glb imported by Blender's importer, the tree selected
and ``bpy.ops.vegbake.add_wind()`` run, as an artist would.  For every case the modifier
inputs are set, the frame is set and the depsgraph evaluated; OUT.npz gets, per source
(``blend_i`` / ``addon_i``), the evaluated vertex positions in glTF axes (x, z, -y), plus
``fps`` (frames per second) and the rest positions; for the .blend also the evaluated
corner normals (``blend_i_normals``, glTF axes) and each corner's vertex (``corner_vertex``).  tests/test_blender_wind.py compares them
with the numpy oracle.  One process for both, since importing bpy is the slow part.
"""

import json
import os
import sys
import time

import numpy as np


def _positions(obj, depsgraph):
    ev = obj.evaluated_get(depsgraph)
    me = ev.data
    co = np.zeros(3 * len(me.vertices), np.float64)
    me.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    return np.stack([co[:, 0], co[:, 2], -co[:, 1]], axis=1)


def _corner_normals(obj, depsgraph):
    """(corner normals in glTF axes, each corner's vertex) of the evaluated mesh."""
    me = obj.evaluated_get(depsgraph).data
    cn = np.zeros(3 * len(me.loops))
    me.corner_normals.foreach_get("vector", cn)
    vi = np.zeros(len(me.loops), np.int64)
    me.loops.foreach_get("vertex_index", vi)
    cn = cn.reshape(-1, 3)
    return np.stack([cn[:, 0], cn[:, 2], -cn[:, 1]], axis=1), vi


def _evaluate(bpy, set_inputs, obj, cases, tag, out, normals=False):
    scene = bpy.context.scene
    t0 = time.perf_counter()
    for i, case in enumerate(cases):
        set_inputs(obj, strength=case["strength"], direction=case["direction"],
                   time_offset=case.get("time_offset", 0.0))
        scene.frame_set(int(case["frame"]))
        out[f"{tag}_{i}"] = _positions(obj, bpy.context.evaluated_depsgraph_get())
    out[f"{tag}_seconds"] = np.array(time.perf_counter() - t0)
    if normals:   # after the timing: Blender's shading normals of the moved mesh
        for i, case in enumerate(cases):
            set_inputs(obj, strength=case["strength"], direction=case["direction"],
                       time_offset=case.get("time_offset", 0.0))
            scene.frame_set(int(case["frame"]))
            out[f"{tag}_{i}_normals"], out["corner_vertex"] = _corner_normals(
                obj, bpy.context.evaluated_depsgraph_get())


def main(argv):
    spec = json.load(open(argv[0]))
    import bpy
    import addon_utils

    if spec.get("zip"):
        bpy.ops.preferences.addon_install(filepath=spec["zip"], overwrite=True)
    else:
        sys.path.insert(0, spec["addon"])
    from vegbake_wind.apply import MODIFIER, set_inputs, wind_objects

    out = {}
    if spec.get("blend"):
        bpy.ops.wm.open_mainfile(filepath=spec["blend"])
        objs = [o for o in bpy.context.scene.objects if MODIFIER in o.modifiers]
        (obj,) = [o for o in objs if not o.get("vegbake_lod_level")]
        # MSFT_lod levels: each swaying too, hidden in the viewport and in renders
        levels = [o for o in objs if o.get("vegbake_lod_level")]
        out["lod_levels"] = np.array([[int(o["vegbake_lod_level"]), int(o.visible_get()),
                                       int(any(c.hide_render for c in o.users_collection))]
                                      for o in levels], np.int64).reshape(-1, 3)
        mod = obj.modifiers[MODIFIER]
        ids = {i.name: i.identifier for i in mod.node_group.interface.items_tree
               if getattr(i, "in_out", None) == "INPUT" and i.socket_type == "NodeSocketFloat"}
        out["saved_inputs"] = np.array([mod[ids["Strength"]], mod[ids["Direction"]]])
        scene = bpy.context.scene
        out["fps"] = np.array(scene.render.fps / scene.render.fps_base)
        me = obj.data
        co = np.zeros(3 * len(me.vertices))
        me.vertices.foreach_get("co", co)
        out["rest_blend"] = co.reshape(-1, 3)
        _evaluate(bpy, set_inputs, obj, spec["cases"], "blend", out, normals=True)
    if spec.get("glb") and spec.get("bad"):
        # imported without the add-on (no hook, nothing remembered): the operator is given the
        # file, first a wrong one (an error, no modifier), then the glb
        bpy.ops.wm.read_factory_settings(use_empty=True)
        bpy.ops.import_scene.gltf(filepath=spec["glb"])
        (obj,) = wind_objects(bpy.context.scene.objects)
        out["unremembered"] = np.array(obj.get("vegbake_glb") is None)
        addon_utils.enable("vegbake_wind", default_set=True)
        for o in bpy.context.scene.objects:
            o.select_set(o == obj)
        bpy.context.view_layer.objects.active = obj
        try:
            bad = str(sorted(bpy.ops.vegbake.add_wind(filepath=spec["bad"])))
        except RuntimeError as exc:      # an operator's ERROR report raises in bpy.ops
            bad = "RuntimeError: " + str(exc)
        out["bad_result"] = np.array(bad)
        out["bad_modifier"] = np.array(MODIFIER in obj.modifiers)
        out["picked_result"] = np.array(str(sorted(bpy.ops.vegbake.add_wind(filepath=spec["glb"]))))
        _evaluate(bpy, set_inputs, obj, spec["cases"][:1], "picked", out)
    if spec.get("glb"):
        bpy.ops.wm.read_factory_settings(use_empty=True)
        mod = addon_utils.enable("vegbake_wind", default_set=True)
        out["addon_file"] = np.array(str(getattr(mod, "__file__", "")))
        bpy.ops.import_scene.gltf(filepath=spec["glb"])
        (obj,) = wind_objects(bpy.context.scene.objects)
        out["remembered"] = np.array(obj.get("vegbake_glb") == spec["glb"])
        for o in bpy.context.scene.objects:
            o.select_set(o == obj)
        bpy.context.view_layer.objects.active = obj
        result = bpy.ops.vegbake.add_wind()
        out["operator"] = np.array(str(sorted(result)))
        scene = bpy.context.scene
        out["fps_addon"] = np.array(scene.render.fps / scene.render.fps_base)
        _evaluate(bpy, set_inputs, obj, spec["cases"], "addon", out)
    np.savez(argv[1], **out)


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:]
    main(args)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)   # bpy 4.2 as a module can crash in its own teardown at interpreter exit
