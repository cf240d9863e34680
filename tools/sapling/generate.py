"""Sapling Tree Gen trees with the generator's own ground truth (run inside Blender).

    blender -b --factory-startup --python tools/sapling/generate.py -- OUTDIR \
        [--preset NAME ...] [--seeds 0,1] [--levels N]

For every preset (Sapling's own, shipped with Blender's ``add_curve_sapling`` add-on) and seed it
writes ``NAME_sSEED.obj`` (``NAME_sSEED_lN.obj`` with ``--levels N``, which caps the preset's
branching levels: smaller trees) (objects ``trunk`` and ``leaves``, triangles) and ``NAME_sSEED.json``
(the truth), and ``index.json`` listing them.

Truth (same vocabulary as the ez-tree corpus, ``tests/corpus.py``): one record per Bezier
spline, in the order Sapling created them:

* ``parent``: the spline it grows from (-1 for the trunk), from Sapling's own bookkeeping (the
  ``boneSSS.PPP`` name of the child point a spline is sprouted from, or of the point a split
  leaves);
* ``kind``: ``root``, ``lateral`` (sprouted from a point along the parent), ``split`` (a fork:
  the parent spline goes on as one arm, this spline leaves the same point as another arm) or
  ``continuation`` (sprouted at the parent's tip, on in its direction);
* ``rings``/``sections``/``vert_start``: the tube's evaluated points (rings) and the vertices
  per ring, so ring ``i``'s vertices are ``vert_start + i * sections + arange(sections)``;
* ``face_start``/``face_end``: its triangles in the OBJ's trunk;
* ``attach``: ring coordinate ``i + alpha`` on the parent's rings of the point it leaves from;
* ``leaf_face_start``/``leaf_face_end`` are not contiguous in Sapling (leaves are written in the
  order of the child points), so ``leaf_branch`` gives the spline of every leaf and
  ``leaf_faces`` the triangles per leaf.

Deterministic: Sapling seeds Python's ``random`` from the preset's ``seed``; the OBJ is written
with fixed formatting.
"""

import ast
import json
import os
import sys
from collections import deque

import bpy  # noqa: F401  (Blender only)

ADDON = "add_curve_sapling"


def _args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    out, presets, seeds, levels = None, [], None, None
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == "--preset":
            presets.append(argv[i + 1]); i += 2
        elif a == "--seeds":
            seeds = [int(s) for s in argv[i + 1].split(",")]; i += 2
        elif a == "--levels":
            levels = int(argv[i + 1]); i += 2
        else:
            out = a; i += 1
    if out is None:
        sys.exit("usage: blender -b --python generate.py -- OUTDIR [--preset NAME] [--seeds 0,1]")
    return out, presets, seeds, levels


def _addon_dir():
    import addon_utils

    for mod in addon_utils.modules():
        if mod.__name__ == ADDON:
            return os.path.dirname(mod.__file__)
    raise SystemExit(f"Blender has no {ADDON} add-on")


def _preset(path):
    with open(path) as fh:
        for line in fh:
            if line.strip() and not line.startswith("#"):
                return ast.literal_eval(line)
    raise SystemExit(f"{path}: no preset")


class _Recorder:
    """Captures Sapling's bookkeeping that ``utils.addTree`` keeps in locals."""

    def __init__(self, utils):
        self.utils = utils
        self.bones = None
        self.child_points = []
        self.leaf_calls = []
        orig_prune, orig_leaf = utils.perform_pruning, utils.genLeafMesh
        rec = self

        def perform_pruning(*a, **k):
            # positional: (baseSize, baseSplits, childP, ...); splineToBone is the 29th
            rec.child_points.append(a[2])
            out = orig_prune(*a, **k)
            rec.bones = out[1]
            return out

        def gen_leaf(*a, **k):
            verts, faces, normal, rot = orig_leaf(*a, **k)
            rec.leaf_calls.append((a[4], len(faces)))
            return verts, faces, normal, rot

        utils.perform_pruning = perform_pruning
        utils.genLeafMesh = gen_leaf
        self._orig = (orig_prune, orig_leaf)

    def restore(self):
        self.utils.perform_pruning, self.utils.genLeafMesh = self._orig


def _clear():
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob, do_unlink=True)
    for coll in (bpy.data.curves, bpy.data.meshes, bpy.data.armatures):
        for x in list(coll):
            coll.remove(x)


def _parent_of(bone):
    """Spline index from a Sapling bone name ``boneSSS.PPP``."""
    return int(bone[4:bone.rindex(".")])


def _mesh_of(ob, uv=False):
    dg = bpy.context.evaluated_depsgraph_get()
    me = bpy.data.meshes.new_from_object(ob.evaluated_get(dg))
    v = [tuple(x.co) for x in me.vertices]
    f = [tuple(p.vertices) for p in me.polygons]
    uvs = None
    if uv and me.uv_layers:
        data = me.uv_layers.active.data
        uvs = [(0.0, 0.0)] * len(v)
        for loop in me.loops:  # one UV per leaf vertex (a leaf has no seams)
            uvs[loop.vertex_index] = tuple(data[loop.index].uv)
    bpy.data.meshes.remove(me)
    return (v, f, uvs) if uv else (v, f)


def _tris(polys):
    out = []
    for p in polys:
        for j in range(1, len(p) - 1):
            out.append((p[0], p[j], p[j + 1]))
    return out


def _area2(v, t):
    a, b, c = v[t[0]], v[t[1]], v[t[2]]
    u = (b[0] - a[0], b[1] - a[1], b[2] - a[2])
    w = (c[0] - a[0], c[1] - a[1], c[2] - a[2])
    x = (u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0])
    return x[0] * x[0] + x[1] * x[1] + x[2] * x[2]


def _write_obj(path, trunk_v, trunk_f, leaf_v, leaf_f, leaf_uv=None):
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="ascii", newline="\n") as fh:
        fh.write("# Sapling Tree Gen (Blender add_curve_sapling), tools/sapling/generate.py\n")
        fh.write("o trunk\n")
        for x in trunk_v:  # Blender is Z-up; OBJ (and vegbake) Y-up: (x, z, -y)
            fh.write(f"v {x[0]:.6f} {x[2]:.6f} {-x[1]:.6f}\n")
        for t in trunk_f:
            fh.write(f"f {t[0] + 1} {t[1] + 1} {t[2] + 1}\n")
        fh.write("o leaves\n")
        off = len(trunk_v)
        for x in leaf_v:
            fh.write(f"v {x[0]:.6f} {x[2]:.6f} {-x[1]:.6f}\n")
        if leaf_uv is not None:  # Sapling's leafUV: the stalk at v = 0 (bottom of the image)
            for u in leaf_uv:
                fh.write(f"vt {u[0]:.6f} {u[1]:.6f}\n")
            for t in leaf_f:
                a, b, c = t[0] + 1, t[1] + 1, t[2] + 1
                fh.write(f"f {a + off}/{a} {b + off}/{b} {c + off}/{c}\n")
        else:
            for t in leaf_f:
                fh.write(f"f {t[0] + off + 1} {t[1] + off + 1} {t[2] + off + 1}\n")
    os.replace(tmp, path)


def _round(v):
    # what the OBJ holds, so degenerate triangles are judged on the written positions
    return [tuple(round(c, 6) for c in x) for x in v]


def _evaluated_points(spline, res_u):
    """Evaluated points of a Bezier spline (its rings): ``res_u`` per segment, one for a segment
    whose two inner handles are both VECTOR (Blender draws it straight), plus the last point."""
    pts = spline.bezier_points
    if len(pts) < 2:
        return 0
    n = 1
    for a, b in zip(pts[:-1], pts[1:]):
        n += 1 if (a.handle_right_type == "VECTOR" and b.handle_left_type == "VECTOR") else res_u
    return n


def _attach(child_first, parent_rings):
    """Ring coordinate on the parent's ring centres nearest the child's first ring centre."""
    best, arg = None, 0.0
    for i in range(len(parent_rings) - 1):
        a, b = parent_rings[i], parent_rings[i + 1]
        d = [b[k] - a[k] for k in range(3)]
        l2 = sum(x * x for x in d) or 1e-30
        t = max(0.0, min(1.0, sum((child_first[k] - a[k]) * d[k] for k in range(3)) / l2))
        q = [a[k] + t * d[k] - child_first[k] for k in range(3)]
        dist = sum(x * x for x in q)
        if best is None or dist < best:
            best, arg = dist, i + t
    return arg


def make_tree(utils, settings, seed, levels):
    _clear()
    s = dict(settings)
    s["seed"] = seed
    s["bend"] = 0.0
    s["showLeaves"] = True
    s["leaves"] = s["leaves"] or 10
    if s["leafShape"] not in ("hex", "rect"):
        s["leafShape"] = "hex"
    s["useArm"] = False
    s["makeMesh"] = False
    s["bevel"] = True
    if levels is not None:
        s["levels"] = min(s["levels"], levels)
    s.pop("leafDupliObj", None)
    rec = _Recorder(utils)
    try:
        bpy.ops.curve.tree_add(do_update=True, **s)
    finally:
        rec.restore()
    return s, rec


def tree_truth(settings, rec, name, seed):
    cu_ob = bpy.data.objects["tree"]
    cu = cu_ob.data
    bones = list(rec.bones)
    splines = list(cu.splines)
    assert len(bones) == len(splines), (len(bones), len(splines))
    res_u = cu.resolution_u
    trunk_v, trunk_polys = _mesh_of(cu_ob)
    # vertices come spline by spline, ring by ring (Blender's curve-to-mesh order)
    n_rings = [_evaluated_points(sp, res_u) for sp in splines]
    total_rings = sum(n_rings)
    assert len(trunk_v) % total_rings == 0, (len(trunk_v), total_rings)
    sections = len(trunk_v) // total_rings
    ring_start = [0]
    for r in n_rings:
        ring_start.append(ring_start[-1] + r)
    tv = _round(trunk_v)
    spline_of_vertex = []
    for k, r in enumerate(n_rings):
        spline_of_vertex += [k] * (r * sections)
    tris = [t for t in _tris(trunk_polys) if len(set(t)) == 3 and _area2(tv, t) > 1e-24]
    tris.sort(key=lambda t: spline_of_vertex[t[0]])  # stable: Blender's order within a spline
    face_of = [spline_of_vertex[t[0]] for t in tris]
    assert all(spline_of_vertex[t[0]] == spline_of_vertex[t[1]] == spline_of_vertex[t[2]]
               for t in tris)
    centres = []
    for k, r in enumerate(n_rings):
        rows = []
        for i in range(r):
            v0 = (ring_start[k] + i) * sections
            pts = trunk_v[v0:v0 + sections]
            rows.append(tuple(sum(p[c] for p in pts) / sections for c in range(3)))
        centres.append(rows)
    for k, sp in enumerate(splines):  # the layout is right: ring 0 sits on the first point
        if n_rings[k]:
            p0 = sp.bezier_points[0].co
            assert sum((centres[k][0][c] - p0[c]) ** 2 for c in range(3)) ** 0.5 \
                <= 1e-3 * (sp.bezier_points[0].radius + 1e-3), (k, centres[k][0], tuple(p0))
    recs = []
    f0 = 0
    for k, sp in enumerate(splines):
        b = bones[k]
        if k == 0 or b == "" or isinstance(b, str):
            parent, kind = -1, "root"
        else:
            parent = _parent_of(b[0])
            if len(b) > 2 and b[2]:
                kind = "split"
            elif b[1]:
                kind = "continuation"
            else:
                kind = "lateral"
        nf = sum(1 for x in face_of if x == k)
        rec_k = {
            "spline": k, "parent": parent, "kind": kind,
            "rings": n_rings[k], "sections": sections,
            "vert_start": ring_start[k] * sections,
            "face_start": f0, "face_end": f0 + nf,
            "radius_base": float(sp.bezier_points[0].radius),
            "attach": None if parent < 0 else _attach(centres[k][0], centres[parent]),
        }
        f0 += nf
        recs.append(rec_k)
    # leaves: one call of genLeafMesh per leaf, at the child point it was sprouted from
    leaf_ob = bpy.data.objects.get("leaves")
    leaf_v, leaf_polys, leaf_uv = _mesh_of(leaf_ob, uv=True) if leaf_ob is not None \
        else ([], [], None)
    owner = {}
    for cps in rec.child_points:
        for cp in cps:
            owner[id(cp.co)] = _parent_of(cp.parBone)
    leaf_branch, leaf_tris = [], []
    poly_i = 0
    for loc, nf in rec.leaf_calls:
        leaf_branch.append(owner[id(loc)])
        ntri = 0
        for p in leaf_polys[poly_i:poly_i + nf]:
            ntri += len(p) - 2
        poly_i += nf
        leaf_tris.append(ntri)
    assert poly_i == len(leaf_polys), (poly_i, len(leaf_polys))
    lt = _tris(leaf_polys)
    truth = {
        "generator": "sapling", "blender": bpy.app.version_string, "preset": name, "seed": seed,
        "levels": settings["levels"], "resolution_u": res_u,
        "n_trunk_vertices": len(trunk_v), "n_trunk_faces": len(tris),
        "n_leaf_faces": len(lt), "branches": recs, "leaf_branch": leaf_branch,
        "leaf_faces": leaf_tris,
    }
    return truth, trunk_v, tris, leaf_v, lt, leaf_uv


def main():
    out, presets, seeds, levels = _args()
    os.makedirs(out, exist_ok=True)
    import addon_utils

    addon_utils.enable(ADDON, default_set=True)
    import importlib

    utils = importlib.import_module(ADDON + ".utils")
    pdir = os.path.join(_addon_dir(), "presets")
    names = presets or sorted(p[:-3] for p in os.listdir(pdir) if p.endswith(".py"))
    index = []
    for name in names:
        settings = _preset(os.path.join(pdir, name + ".py"))
        for seed in (seeds if seeds is not None else [settings.get("seed", 0), 1]):
            try:
                s, rec = make_tree(utils, settings, seed, levels)
            except ValueError as err:  # Sapling's own willow preset is in an older format
                print(f"sapling: {name}: skipped, Sapling cannot load the preset ({err})", flush=True)
                break
            truth, tv, tf, lv, lf, luv = tree_truth(s, rec, name, seed)
            stem = f"{name}_s{seed}" + ("" if levels is None else f"_l{levels}")
            _write_obj(os.path.join(out, stem + ".obj"), tv, tf, lv, lf, luv)
            tmp = os.path.join(out, stem + ".json.tmp")
            with open(tmp, "w") as fh:
                json.dump(truth, fh, indent=0, sort_keys=True)
            os.replace(tmp, os.path.join(out, stem + ".json"))
            index.append({"name": stem, "preset": name, "seed": seed, "levels": s["levels"],
                          "obj": stem + ".obj",
                          "truth": stem + ".json", "branches": len(truth["branches"]),
                          "trunk_faces": truth["n_trunk_faces"]})
            print(f"sapling: {stem}: {len(truth['branches'])} splines, "
                  f"{truth['n_trunk_faces']} trunk triangles, {len(truth['leaf_branch'])} leaves",
                  flush=True)
    with open(os.path.join(out, "index.json"), "w") as fh:
        json.dump(index, fh, indent=1)


if __name__ == "__main__":
    main()
