"""Welded Sapling trees: the curves skinned into one connected mesh by Blender's Skin modifier.

    blender -b --factory-startup --python tools/sapling/skin.py -- OUTDIR \
        [--preset NAME ...] [--seeds 0,1] [--levels N]

For every preset and seed it makes the tree as ``generate.py`` does, then one skeleton mesh of
the tree: a vertex at every evaluated point of every spline (the ring centres of the separate
tree), edges along each spline, and each child's first point joined to its parent (a split's or
a continuation's first point *is* the parent's point there and is shared; a side branch's
first point gets an edge to the parent's nearest point).  A Skin modifier (radius per vertex:
the curve's radius there, the trunk's first point its root) is applied: one connected,
closed, quad mesh with hulls at the junctions, as a user who skins a Sapling tree gets.

The JSON (``NAME_sSEED[_lN]_skin.json``) holds the skeleton the skin was made from
(``skeleton``: points, radii, edges, the spline of every edge and every spline's point ids) and
the separate tree's parents, kinds, attachments and leaves (``generate.py``); the truth per
triangle and ring is carried over from the skeleton by ``tests/sapling_skin.py`` (Debian's
Blender has no numpy).

Writes ``NAME_sSEED[_lN]_skin.obj`` (objects ``trunk`` and ``leaves``), the JSON and
``index.json``.  Deterministic (Sapling seeds ``random`` from the preset's seed).
"""

import importlib.util
import json
import os
import sys

import bpy  # noqa: F401  (Blender only)

HERE = os.path.dirname(os.path.abspath(__file__))
_spec = importlib.util.spec_from_file_location("sapling_generate", os.path.join(HERE, "generate.py"))
gen = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(gen)


def _points_and_radii(spline, res_u):
    """Evaluated points of a Bezier spline (as ``generate._evaluated_points`` counts them) and
    the radius at each (linear between the control points, as Blender's bevel uses it)."""
    pts = spline.bezier_points
    out, rad = [], []
    for a, b in zip(pts[:-1], pts[1:]):
        straight = a.handle_right_type == "VECTOR" and b.handle_left_type == "VECTOR"
        steps = 1 if straight else res_u
        for j in range(steps):
            t = j / steps
            out.append(_bez(a.co, a.handle_right, b.handle_left, b.co, t))
            rad.append(a.radius + (b.radius - a.radius) * t)
    out.append(tuple(pts[-1].co))
    rad.append(pts[-1].radius)
    return out, rad


def _bez(p0, p1, p2, p3, t):
    u = 1.0 - t
    return tuple(u ** 3 * p0[k] + 3 * u * u * t * p1[k] + 3 * u * t * t * p2[k] + t ** 3 * p3[k]
                 for k in range(3))


def _dist(p, q):
    return sum((p[k] - q[k]) ** 2 for k in range(3)) ** 0.5


def skeleton(truth, splines, res_u):
    """Skeleton vertices, radii, edges, each spline's vertex ids (one per evaluated point) and
    the spline of every edge (an edge joining a child to its parent: the child's)."""
    verts, radii, edges, ids, edge_k = [], [], [], [], []
    for k, sp in enumerate(splines):
        p, r = _points_and_radii(sp, res_u)
        rec = truth["branches"][k]
        assert len(p) == rec["rings"], (k, len(p), rec["rings"])
        own = []
        par = rec["parent"]
        for i in range(len(p)):
            if i == 0 and par >= 0:
                d = [_dist(verts[j], p[0]) for j in ids[par]]
                j = min(range(len(d)), key=d.__getitem__)
                if d[j] <= 1e-6 * max(r[0], 1e-3):  # a split's or continuation's first point
                    own.append(ids[par][j])
                    continue
                verts.append(tuple(p[0]))
                radii.append(r[0])
                own.append(len(verts) - 1)
                edges.append((ids[par][j], own[-1]))
                edge_k.append(k)
                continue
            verts.append(tuple(p[i]))
            radii.append(r[i])
            own.append(len(verts) - 1)
            if i > 0:
                edges.append((own[-2], own[-1]))
                edge_k.append(k)
        ids.append(own)
    return verts, radii, edges, ids, edge_k


def skin_mesh(verts, radii, edges):
    """Apply a Skin modifier to the skeleton: positions and triangles."""
    me = bpy.data.meshes.new("skel")
    me.from_pydata([tuple(v) for v in verts], edges, [])
    ob = bpy.data.objects.new("skel", me)
    bpy.context.scene.collection.objects.link(ob)
    mod = ob.modifiers.new("Skin", "SKIN")
    mod.use_smooth_shade = True
    data = me.skin_vertices[0].data
    for i, r in enumerate(radii):
        data[i].radius = (float(r), float(r))
        data[i].use_root = i == 0
    v, f = gen._mesh_of(ob)
    tris = gen._tris(f)
    vr = gen._round(v)
    return v, [t for t in tris if len(set(t)) == 3 and gen._area2(vr, t) > 1e-24]


def main():
    out, presets, seeds, levels = gen._args()
    os.makedirs(out, exist_ok=True)
    import addon_utils

    addon_utils.enable(gen.ADDON, default_set=True)
    utils = importlib.import_module(gen.ADDON + ".utils")
    pdir = os.path.join(gen._addon_dir(), "presets")
    names = presets or sorted(p[:-3] for p in os.listdir(pdir) if p.endswith(".py"))
    index = []
    for name in names:
        settings = gen._preset(os.path.join(pdir, name + ".py"))
        for seed in (seeds if seeds is not None else [settings.get("seed", 0), 1]):
            try:
                s, rec = gen.make_tree(utils, settings, seed, levels)
            except ValueError as err:  # Sapling's own willow preset is in an older format
                print(f"sapling: {name}: skipped, Sapling cannot load the preset ({err})", flush=True)
                break
            truth, _, _, lv, lf, luv = gen.tree_truth(s, rec, name, seed)
            cu = bpy.data.objects["tree"].data
            verts, radii, edges, ids, seg_k = skeleton(truth, list(cu.splines), cu.resolution_u)
            sv, st = skin_mesh(verts, radii, edges)
            stem = f"{name}_s{seed}" + ("" if levels is None else f"_l{levels}") + "_skin"
            gen._write_obj(os.path.join(out, stem + ".obj"), sv, st, lv, lf, luv)
            r6 = lambda x: round(float(x), 6)  # noqa: E731
            out_truth = {
                "generator": "sapling+skin", "blender": bpy.app.version_string, "preset": name,
                "seed": seed, "levels": s["levels"], "n_trunk_vertices": len(sv),
                "n_trunk_faces": len(st), "n_leaf_faces": truth["n_leaf_faces"],
                "skeleton": {"points": [[r6(c) for c in v] for v in verts],
                             "radii": [r6(x) for x in radii], "edges": edges, "edge_spline": seg_k,
                             "spline_points": ids},
                "branches": [{k: b[k] for k in ("spline", "parent", "kind", "attach",
                                                "radius_base")} for b in truth["branches"]],
                "leaf_branch": truth["leaf_branch"], "leaf_faces": truth["leaf_faces"],
            }
            tmp = os.path.join(out, stem + ".json.tmp")
            with open(tmp, "w") as fh:
                json.dump(out_truth, fh, separators=(",", ":"), sort_keys=True)
            os.replace(tmp, os.path.join(out, stem + ".json"))
            index.append({"name": stem, "preset": name, "seed": seed, "levels": s["levels"],
                          "obj": stem + ".obj", "truth": stem + ".json",
                          "branches": len(truth["branches"]), "trunk_faces": len(st)})
            print(f"sapling skin: {stem}: {len(truth['branches'])} splines, {len(st)} trunk "
                  f"triangles, one mesh", flush=True)
    with open(os.path.join(out, "index.json"), "w") as fh:
        json.dump(index, fh, indent=1)


if __name__ == "__main__":
    main()
