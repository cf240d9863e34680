"""Run inside Blender: Cycles AO bake of a mesh into a POINT colour attribute.

    blender -b --factory-startup --python bench/blender_ao.py -- DIR SAMPLES DISTANCE THREADS

DIR holds ``positions.f32`` and ``normals.f32`` ((n, 3) float32, raw) and
``faces.i32`` ((m, 3) int32, raw): raw files, because Blender's Python may lack
numpy.  The vertex normals become custom split normals on smooth faces, so Cycles
bakes about the same normals as vegbake.  Adaptive sampling and denoising are off,
the AO distance is set on the world.  DIR/out.f32 gets the (n, 4) baked colours
(linear: FLOAT_COLOR has no colour transform), DIR/info.json the bake time (the bake
operator alone: scene sync, BVH and sampling).

For the POINT domain Blender bakes each vertex once, at a corner of one of its
triangles; Cycles samples a cosine-weighted hemisphere about the shading normal and
skips that triangle on the way out (bench/peers.py says what that means for normals far
from their faces).
"""

import json
import sys
import time

from array import array
from pathlib import Path

import bpy

argv = sys.argv[sys.argv.index("--") + 1:]
folder, samples, distance, threads = Path(argv[0]), int(argv[1]), float(argv[2]), int(argv[3])


def read(name, code):
    a = array(code)
    a.frombytes((folder / name).read_bytes())
    return a


pos, nrm, faces = read("positions.f32", "f"), read("normals.f32", "f"), read("faces.i32", "i")
n_vert, n_face = len(pos) // 3, len(faces) // 3

bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
me = bpy.data.meshes.new("tree")
me.vertices.add(n_vert)
me.vertices.foreach_set("co", pos)
me.loops.add(len(faces))
me.loops.foreach_set("vertex_index", faces)
me.polygons.add(n_face)
me.polygons.foreach_set("loop_start", array("i", range(0, len(faces), 3)))
me.polygons.foreach_set("loop_total", array("i", [3]) * n_face)
me.update(calc_edges=True)
me.polygons.foreach_set("use_smooth", [True] * n_face)
if hasattr(me, "use_auto_smooth"):
    me.use_auto_smooth = True
me.normals_split_custom_set_from_vertices([tuple(nrm[3 * i:3 * i + 3]) for i in range(n_vert)])
obj = bpy.data.objects.new("tree", me)
scene.collection.objects.link(obj)
attr = me.color_attributes.new("AO", "FLOAT_COLOR", "POINT")
me.color_attributes.active_color = attr

scene.render.engine = "CYCLES"
scene.cycles.device = "CPU"
scene.cycles.samples = int(samples)
scene.cycles.use_adaptive_sampling = False
scene.cycles.use_denoising = False
scene.render.threads_mode = "FIXED"
scene.render.threads = int(threads)
world = bpy.data.worlds.new("world")
scene.world = world
world.light_settings.distance = float(distance)
scene.render.bake.target = "VERTEX_COLORS"
bpy.context.view_layer.objects.active = obj
obj.select_set(True)

t0, c0 = time.perf_counter(), time.process_time()
bpy.ops.object.bake(type="AO", target="VERTEX_COLORS")
seconds, cpu = time.perf_counter() - t0, time.process_time() - c0

out = array("f", [0.0]) * (4 * n_vert)
attr.data.foreach_get("color", out)
(folder / "out.f32").write_bytes(out.tobytes())
(folder / "info.json").write_text(json.dumps({"bake_seconds": seconds, "bake_cpu_seconds": cpu,
                                                    "version": bpy.app.version_string}))
