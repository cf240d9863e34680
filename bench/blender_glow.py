"""Run inside Blender: the Cycles reference frames of issue #22 (leaves, sun and sky in
photometric units), written by ``bench/glow_reference.py``.

    blender -b --factory-startup --python bench/blender_glow.py -- DIR

``DIR/scene.json`` lists the objects (raw little-endian arrays beside it, because
Blender's Python has no numpy: positions/normals/uvs float32, faces int32; textures
float32 RGBA, row 0 first, which Blender stores as its bottom row, so glTF's uv needs no
flip), the camera (eye, right/up/back axes, vertical fov), the frame size and the views
(sun direction and RGB illuminance, the sky's equirectangular image, whether the leaves
transmit).  Units are the viewer's: sky radiance in kcd/m^2 and sun illuminance in klx
(a Cycles sun of strength S gives a white Lambertian surface facing it radiance S / pi,
a background of value L is radiance L; ``calibrate`` checks both).

Per view, DIR/<view>_<seed>.f32 gets the linear RGBA frame (row 0 at the top) and
DIR/ids.f32 one render of emission-only materials (ground red, bark green, leaves blue,
sky black) at the beauty frames' samples, so each channel is that surface's share of the
pixel's samples.  The pixel filter is set to 0.01 px, but Cycles' samples still spread over
the pixel: at a leaf's edge a one-sample id render said "leaf" where the beauty frames held
about a third of the sky (docs/translucency.md §14); glow_reference.cycles_ids keeps apart
the pixels that are wholly one surface.
DIR/info.json gets the render times.

    blender -b --factory-startup --python bench/blender_glow.py -- --calibrate DIR

renders a white card facing a sun of strength 10 under a black sky, and an upward white
card under a uniform sky of radiance 2, into DIR/calibrate.json.
"""

import json
import math
import sys
import time
from array import array
from pathlib import Path

import bpy
from mathutils import Matrix, Vector

argv = sys.argv[sys.argv.index("--") + 1:]
CALIBRATE = argv[0] == "--calibrate"
folder = Path(argv[-1])
bpy.ops.wm.read_factory_settings(use_empty=True)      # no default cube, lamp or camera


def to_blender(v):
    """glTF / viewer (+Y up) to Blender (+Z up): (x, y, z) -> (x, -z, y)."""
    return Vector((v[0], -v[2], v[1]))


def read(name, code):
    a = array(code)
    a.frombytes((folder / name).read_bytes())
    return a


def image(name, spec):
    w, h = spec["size"]
    img = bpy.data.images.new(name, w, h, alpha=True, float_buffer=True)
    img.colorspace_settings.name = "Non-Color"
    img.pixels.foreach_set(read(spec["file"], "f"))
    img.pack()
    return img


def mesh_object(name, spec):
    pos, faces = read(spec["positions"], "f"), read(spec["faces"], "i")
    n_vert, n_face = len(pos) // 3, len(faces) // 3
    conv = array("f", [0.0]) * len(pos)          # to Blender's axes
    conv[0::3], conv[1::3], conv[2::3] = pos[0::3], array("f", [-z for z in pos[2::3]]), pos[1::3]
    me = bpy.data.meshes.new(name)
    me.vertices.add(n_vert)
    me.vertices.foreach_set("co", conv)
    me.loops.add(len(faces))
    me.loops.foreach_set("vertex_index", faces)
    me.polygons.add(n_face)
    me.polygons.foreach_set("loop_start", array("i", range(0, len(faces), 3)))
    me.polygons.foreach_set("loop_total", array("i", [3]) * n_face)
    me.update(calc_edges=True)
    if spec.get("uvs"):
        uv = read(spec["uvs"], "f")
        loop_uv = array("f", [0.0]) * (2 * len(faces))
        for k in (0, 1):
            src = uv[k::2]
            loop_uv[k::2] = array("f", [src[i] for i in faces])
        me.uv_layers.new(name="UV").data.foreach_set("uv", loop_uv)
    if spec.get("normals"):               # smooth, with the file's vertex normals
        nrm = read(spec["normals"], "f")
        me.polygons.foreach_set("use_smooth", [True] * n_face)
        me.use_auto_smooth = True
        me.normals_split_custom_set_from_vertices(
            [(nrm[3 * i], -nrm[3 * i + 2], nrm[3 * i + 1]) for i in range(n_vert)])
    else:                                 # flat: each face its own normal (leaf cards)
        me.polygons.foreach_set("use_smooth", [False] * n_face)
    if spec.get("tangents"):              # the viewer's (n, 4) tangents, per corner, Blender's axes
        tan = read(spec["tangents"], "f")
        vec = array("f", [0.0]) * (3 * len(faces))
        vec[0::3] = array("f", [tan[4 * i] for i in faces])
        vec[1::3] = array("f", [-tan[4 * i + 2] for i in faces])
        vec[2::3] = array("f", [tan[4 * i + 1] for i in faces])
        me.attributes.new("vb_tangent", "FLOAT_VECTOR", "CORNER").data.foreach_set("vector", vec)
        me.attributes.new("vb_tangent_w", "FLOAT", "CORNER").data.foreach_set(
            "value", array("f", [tan[4 * i + 3] for i in faces]))
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    return obj


class Nodes:
    def __init__(self, mat):
        mat.use_nodes = True
        self.tree = mat.node_tree
        self.tree.nodes.clear()
        self.out = self.new("ShaderNodeOutputMaterial")

    def new(self, kind, **inputs):
        n = self.tree.nodes.new(kind)
        for k, v in inputs.items():
            self.link(v, n.inputs[k]) if hasattr(v, "is_output") or isinstance(v, tuple) \
                else setattr(n.inputs[k], "default_value", v)
        return n

    def link(self, a, b):
        if isinstance(a, tuple):          # (node, output name)
            a = a[0].outputs[a[1]]
        self.tree.links.new(a, b)


def texture(nodes, uv, img):
    t = nodes.new("ShaderNodeTexImage")
    t.image = img
    t.interpolation = "Linear"
    nodes.link((uv, "UV"), t.inputs["Vector"])
    return t


def by_side(nodes, front, back):
    """The front texture on front faces, the back one where the ray sees the back."""
    geo = nodes.new("ShaderNodeNewGeometry")
    mix = nodes.new("ShaderNodeMixRGB")
    nodes.link((geo, "Backfacing"), mix.inputs["Fac"])
    nodes.link((front, "Color"), mix.inputs["Color1"])
    nodes.link((back, "Color"), mix.inputs["Color2"])
    return mix


def scaled(nodes, color_out, rgb):
    m = nodes.new("ShaderNodeMixRGB")
    m.blend_type = "MULTIPLY"
    m.inputs["Fac"].default_value = 1.0
    nodes.link(color_out, m.inputs["Color1"])
    m.inputs["Color2"].default_value = (*rgb, 1.0)
    return m


def vmath(nodes, op, a, b=None, scale=None):
    """A Vector Math node: ``op`` of the sockets (or constant vectors) ``a`` and ``b``."""
    n = nodes.new("ShaderNodeVectorMath")
    n.operation = op
    for k, v in ((0, a), (1, b)):
        if v is None:
            continue
        if isinstance(v, (list, tuple)) and not isinstance(v[0], bpy.types.Node):
            n.inputs[k].default_value = v
        else:
            nodes.link(v, n.inputs[k])
    if scale is not None:
        nodes.link(scale, n.inputs["Scale"]) if not isinstance(scale, float) \
            else setattr(n.inputs["Scale"], "default_value", scale)
    return n


def mapped_normal(nodes, uv, spec, images):
    """The viewer's ``perturb_normal`` on the side the ray sees: the front or back normal map's
    texel m (m.xy times the material's scale) in the frame t (the viewer's tangent, Gram-Schmidt
    against the shading normal N, which Cycles turns towards the ray on a back face),
    b = cross(N, t) sign(w) side, N: normalize(m.x t + m.y b + m.z N)."""
    geo = nodes.new("ShaderNodeNewGeometry")
    texel = by_side(nodes, texture(nodes, uv, images[spec["normal"]]),
                    texture(nodes, uv, images[spec["back_normal"]]))
    k = spec.get("normal_scale", 1.0)
    m = vmath(nodes, "MULTIPLY_ADD", (texel, "Color"), (2.0 * k, 2.0 * k, 2.0))
    m.inputs[2].default_value = (-k, -k, -1.0)
    mx = nodes.new("ShaderNodeSeparateXYZ")
    nodes.link((m, "Vector"), mx.inputs[0])
    n = (geo, "Normal")
    tan = nodes.new("ShaderNodeAttribute")
    tan.attribute_name = "vb_tangent"
    tw = nodes.new("ShaderNodeAttribute")
    tw.attribute_name = "vb_tangent_w"
    d = vmath(nodes, "DOT_PRODUCT", n, (tan, "Vector"))
    t = vmath(nodes, "NORMALIZE", (vmath(nodes, "SUBTRACT", (tan, "Vector"),
                                         (vmath(nodes, "SCALE", n, scale=(d, "Value")), "Vector")),
                                   "Vector"))
    sign = nodes.new("ShaderNodeMath")      # sign(w) * (1 - 2 backfacing)
    sign.operation = "SIGN"
    nodes.link((tw, "Fac"), sign.inputs[0])
    side = nodes.new("ShaderNodeMath")
    side.operation = "MULTIPLY_ADD"
    nodes.link((geo, "Backfacing"), side.inputs[0])
    side.inputs[1].default_value = -2.0
    side.inputs[2].default_value = 1.0
    s = nodes.new("ShaderNodeMath")
    s.operation = "MULTIPLY"
    nodes.link((sign, "Value"), s.inputs[0])
    nodes.link((side, "Value"), s.inputs[1])
    b = vmath(nodes, "SCALE", (vmath(nodes, "CROSS_PRODUCT", n, (t, "Vector")), "Vector"), scale=(s, "Value"))
    parts = [vmath(nodes, "SCALE", (t, "Vector"), scale=(mx, "X")),
             vmath(nodes, "SCALE", (b, "Vector"), scale=(mx, "Y")),
             vmath(nodes, "SCALE", n, scale=(mx, "Z"))]
    total = vmath(nodes, "ADD", (vmath(nodes, "ADD", (parts[0], "Vector"), (parts[1], "Vector")), "Vector"),
                  (parts[2], "Vector"))
    return vmath(nodes, "NORMALIZE", (total, "Vector"))


def leaf_material(name, spec, images, translucent, ids=None):
    mat = bpy.data.materials.new(name)
    nodes = Nodes(mat)
    uv = nodes.new("ShaderNodeUVMap")
    uv.uv_map = "UV"
    front = texture(nodes, uv, images[spec["albedo"]])
    # cut-out: alpha * base alpha >= cutoff, as the viewer's alpha test
    cut = nodes.new("ShaderNodeMath")
    cut.operation = "MULTIPLY"
    nodes.link((front, "Alpha"), cut.inputs[0])
    cut.inputs[1].default_value = spec["base_alpha"]
    keep = nodes.new("ShaderNodeMath")
    keep.operation = "GREATER_THAN"
    nodes.link((cut, "Value"), keep.inputs[0])
    keep.inputs[1].default_value = spec["cutoff"] - 1e-6
    hole = nodes.new("ShaderNodeBsdfTransparent")
    mix = nodes.new("ShaderNodeMixShader")
    nodes.link((keep, "Value"), mix.inputs["Fac"])
    nodes.link((hole, "BSDF"), mix.inputs[1])
    nodes.link((mix, "Shader"), nodes.out.inputs["Surface"])
    if ids is not None:
        e = nodes.new("ShaderNodeEmission", Strength=1.0)
        e.inputs["Color"].default_value = (*ids, 1.0)
        nodes.link((e, "Emission"), mix.inputs[2])
        return mat
    back = texture(nodes, uv, images[spec["back_albedo"]])
    albedo = scaled(nodes, by_side(nodes, front, back).outputs["Color"], spec["base_rgb"])
    diffuse = nodes.new("ShaderNodeBsdfDiffuse")
    nodes.link((albedo, "Color"), diffuse.inputs["Color"])
    bent = mapped_normal(nodes, uv, spec, images) if spec.get("normal") else None
    if bent is not None:
        nodes.link((bent, "Vector"), diffuse.inputs["Normal"])
    shader = diffuse.outputs["BSDF"]
    if translucent:
        tf = texture(nodes, uv, images[spec["transmittance"]])
        tb = texture(nodes, uv, images[spec["back_transmittance"]])
        trans = nodes.new("ShaderNodeBsdfTranslucent")
        nodes.link((by_side(nodes, tf, tb), "Color"), trans.inputs["Color"])
        add = nodes.new("ShaderNodeAddShader")
        nodes.link(shader, add.inputs[0])
        nodes.link((trans, "BSDF"), add.inputs[1])
        shader = add.outputs["Shader"]
    if spec.get("specular", 0.0) > 0.0:
        # the viewer's Beckmann-like lobe: a Principled BSDF with a black base (no diffuse of
        # its own), roughness sqrt(m) (Cycles' alpha = roughness^2), F0 of the index eta
        # (Principled's specular = F0 / 0.08) and its per-microfacet Fresnel; it reflects
        # the sky as well as the sun
        f0 = ((spec["eta"] - 1.0) / (spec["eta"] + 1.0)) ** 2
        gl = nodes.new("ShaderNodeBsdfPrincipled", Roughness=math.sqrt(spec["roughness"]),
                       Specular=spec["specular"] * f0 / 0.08, Metallic=0.0)
        gl.inputs["Base Color"].default_value = (0.0, 0.0, 0.0, 1.0)
        gl.distribution = "GGX"
        if bent is not None:
            nodes.link((bent, "Vector"), gl.inputs["Normal"])
        add = nodes.new("ShaderNodeAddShader")
        nodes.link(shader, add.inputs[0])
        nodes.link((gl, "BSDF"), add.inputs[1])
        shader = add.outputs["Shader"]
    nodes.link(shader, mix.inputs[2])
    return mat


def diffuse_material(name, spec, images, ids=None):
    mat = bpy.data.materials.new(name)
    nodes = Nodes(mat)
    if ids is not None:
        e = nodes.new("ShaderNodeEmission", Strength=1.0)
        e.inputs["Color"].default_value = (*ids, 1.0)
        nodes.link((e, "Emission"), nodes.out.inputs["Surface"])
        return mat
    d = nodes.new("ShaderNodeBsdfDiffuse")
    if spec.get("albedo"):
        uv = nodes.new("ShaderNodeUVMap")
        uv.uv_map = "UV"
        t = texture(nodes, uv, images[spec["albedo"]])
        nodes.link((scaled(nodes, t.outputs["Color"], spec["base_rgb"]), "Color"),
                   d.inputs["Color"])
    else:
        d.inputs["Color"].default_value = (*spec["base_rgb"], 1.0)
    nodes.link((d, "BSDF"), nodes.out.inputs["Surface"])
    return mat


def world_with(img=None, uniform=None, glossy=True):
    """The sky; ``glossy`` False hides it from glossy rays (the specular lobe then reflects the
    sun alone, as the viewer's does: tests/test_glow_cycles.py's grazing glint)."""
    world = bpy.data.worlds.new("sky")
    world.use_nodes = True
    nt = world.node_tree
    nt.nodes.clear()
    bg = nt.nodes.new("ShaderNodeBackground")
    out = nt.nodes.new("ShaderNodeOutputWorld")
    nt.links.new(bg.outputs["Background"], out.inputs["Surface"])
    bg.inputs["Strength"].default_value = 1.0
    if not glossy:
        path = nt.nodes.new("ShaderNodeLightPath")
        hide = nt.nodes.new("ShaderNodeMath")
        hide.operation = "SUBTRACT"
        hide.inputs[0].default_value = 1.0
        nt.links.new(path.outputs["Is Glossy Ray"], hide.inputs[1])
        nt.links.new(hide.outputs["Value"], bg.inputs["Strength"])
    if img is not None:
        env = nt.nodes.new("ShaderNodeTexEnvironment")
        env.image = img
        env.interpolation = "Linear"
        env.projection = "EQUIRECTANGULAR"
        nt.links.new(env.outputs["Color"], bg.inputs["Color"])
    else:
        bg.inputs["Color"].default_value = (uniform, uniform, uniform, 1.0)
    world.cycles.sampling_method = "MANUAL"
    world.cycles.sample_map_resolution = 1024
    return world


def sun_object(direction, rgb):
    light = bpy.data.lights.new("sun", "SUN")
    peak = max(rgb)
    light.energy = peak
    light.color = [c / peak for c in rgb] if peak > 0 else (1, 1, 1)
    light.angle = math.radians(0.53)             # the real sun's diameter
    obj = bpy.data.objects.new("sun", light)
    obj.rotation_euler = to_blender(direction).to_track_quat("Z", "Y").to_euler()
    if hasattr(obj, "visible_camera"):
        obj.visible_camera = False               # as the viewer with sun_disc off
    bpy.context.scene.collection.objects.link(obj)
    return obj


def settings(scene, width, height, samples, seed, threads, bounces):
    scene.render.engine = "CYCLES"
    c = scene.cycles
    c.device = "CPU"
    c.samples = samples
    c.seed = seed
    c.use_adaptive_sampling = False
    c.use_denoising = False
    c.filter_width = 0.01
    c.max_bounces = bounces
    c.diffuse_bounces = bounces
    c.glossy_bounces = min(bounces, 2)
    c.transmission_bounces = bounces
    c.transparent_max_bounces = 128
    c.volume_bounces = 0
    c.caustics_reflective = c.caustics_refractive = False
    c.sample_clamp_direct = 0.0
    c.sample_clamp_indirect = 0.0
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x = scene.render.pixel_aspect_y = 1.0
    scene.render.threads_mode = "FIXED"
    scene.render.threads = threads
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    scene.view_settings.exposure = 0.0
    scene.view_settings.gamma = 1.0
    s = scene.render.image_settings
    s.file_format = "OPEN_EXR"
    s.color_depth = "32"
    s.exr_codec = "ZIP"
    s.color_mode = "RGBA"


def render_to(scene, name):
    """Render, read the EXR back (linear) and write DIR/name.f32, row 0 at the top."""
    path = folder / f"{name}.exr"
    scene.render.filepath = str(path)
    t0 = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    seconds = time.perf_counter() - t0
    img = bpy.data.images.load(str(path))
    img.colorspace_settings.name = "Non-Color"
    w, h = img.size
    px = array("f", [0.0]) * (w * h * 4)
    img.pixels.foreach_get(px)
    rows = [px[4 * w * r: 4 * w * (r + 1)] for r in range(h - 1, -1, -1)]
    out = array("f")
    for r in rows:
        out.extend(r)
    (folder / f"{name}.f32").write_bytes(out.tobytes())
    bpy.data.images.remove(img)
    path.unlink()
    return seconds


def camera_object(spec):
    cam = bpy.data.cameras.new("camera")
    cam.type = "PERSP"
    cam.sensor_fit = "VERTICAL"
    cam.angle_y = math.radians(spec["fov"])
    cam.clip_start = spec["near"]
    cam.clip_end = spec["far"]
    obj = bpy.data.objects.new("camera", cam)
    x, y, z, e = (to_blender(spec[k]) for k in ("right", "up", "back", "eye"))
    obj.matrix_world = Matrix(((x[0], y[0], z[0], e[0]), (x[1], y[1], z[1], e[1]),
                               (x[2], y[2], z[2], e[2]), (0, 0, 0, 1)))
    bpy.context.scene.collection.objects.link(obj)
    bpy.context.scene.camera = obj
    return obj


def calibrate():
    """A white card facing a sun of strength 10 (no sky), an upward one under sky 2."""
    folder.mkdir(parents=True, exist_ok=True)
    scene = bpy.context.scene
    settings(scene, 16, 16, 64, 0, 2, 4)
    mat = diffuse_material("white", {"base_rgb": (1.0, 1.0, 1.0)}, {})
    bpy.ops.mesh.primitive_plane_add(size=20.0)
    card = bpy.context.active_object
    card.data.materials.append(mat)
    camera_object({"fov": 10.0, "near": 0.01, "far": 100.0, "right": (1, 0, 0),
                   "up": (0, 0, -1), "back": (0, 1, 0), "eye": (0, 5, 0)})   # looking down
    out = {}
    scene.world = world_with(uniform=0.0)
    sun = sun_object((0.0, 1.0, 0.0), (10.0, 10.0, 10.0))
    render_to(scene, "cal_sun")
    bpy.data.objects.remove(sun)
    scene.world = world_with(uniform=2.0)
    render_to(scene, "cal_sky")
    for k in ("cal_sun", "cal_sky"):
        px = read(f"{k}.f32", "f")
        out[k] = sum(px[0::4]) / (len(px) // 4)
    out["version"] = bpy.app.version_string
    (folder / "calibrate.json").write_text(json.dumps(out))


def main():
    spec = json.loads((folder / "scene.json").read_text())
    scene = bpy.context.scene
    w, h = spec["size"]
    settings(scene, w, h, spec["samples"], 0, spec["threads"], spec["bounces"])
    images = {k: image(k, v) for k, v in spec["textures"].items()}
    objs = []
    for o in spec["objects"]:
        obj = mesh_object(o["name"], o)
        if not spec.get("shadows", True):
            obj.visible_shadow = False           # the viewer's shadows off
        objs.append((obj, o))
    camera_object(spec["camera"])
    info = {"version": bpy.app.version_string, "seconds": {}}
    id_colors = {"leaves": (0, 0, 1), "bark": (0, 1, 0), "ground": (1, 0, 0)}
    # the id render: emission only, at the beauty's samples (each channel: a surface's share)
    for obj, o in objs:
        m = o["material"]
        obj.data.materials.clear()
        obj.data.materials.append(
            leaf_material(o["name"] + "_id", m, images, False, ids=id_colors["leaves"])
            if m["kind"] == "leaves" else
            diffuse_material(o["name"] + "_id", m, images, ids=id_colors[m["kind"]]))
    scene.world = world_with(uniform=0.0)
    scene.cycles.samples = spec["samples"]
    info["seconds"]["ids"] = render_to(scene, "ids")
    mats = {}
    for obj, o in objs:
        m = o["material"]
        for trans in (True, False):
            mats[o["name"], trans] = (leaf_material(f"{o['name']}_{trans}", m, images, trans)
                                      if m["kind"] == "leaves" else
                                      diffuse_material(o["name"], m, images))
    for view in spec["views"]:
        scene.world = world_with(img=image(view["name"] + "_sky", view["sky"]),
                                 glossy=spec.get("sky_specular", True))
        sun = sun_object(view["sun"], view["sun_rgb"])
        for obj, o in objs:
            obj.data.materials.clear()
            obj.data.materials.append(mats[o["name"], view["translucency"]])
        for seed in view["seeds"]:
            scene.cycles.seed = seed
            info["seconds"][f"{view['name']}_{seed}"] = render_to(scene, f"{view['name']}_{seed}")
        bpy.data.objects.remove(sun)
    (folder / "info.json").write_text(json.dumps(info))


calibrate() if CALIBRATE else main()
