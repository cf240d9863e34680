"""The sun's visibility on a crown's leaves: vegbake's shadow against a ray cast
(docs/translucency.md §22).

    python bench/bench_glow_visibility.py TREE.glb [--option NAME=VALUE ...] [--out FILE.json]

The backlit view of bench_glow_cycles (256 x 192, ``--supersample 3 --centre``: each pixel the
sample at its centre) in direct light: specular off, no bounce, leaf layers opaque to the sun
(``layer_transmission`` off), as a path tracer's direct light with opaque leaves.  Per leaf
pixel, vegbake's visibility is its sun part (the frame less a sky-only frame) with shadows over
the same without them; the truth is a ray cast (Embree, through embreex) from the pixel's own
world position (vegbake's depth buffer, unprojected) to 8 points of the sun's 0.53-degree disc,
with each leaf card's alpha test at the hit's uv (the albedo's level 0, nearest texel), bark
opaque.  Printed: both, weighted by the unshadowed sun, over all leaf pixels and binned by the
leaf layers in front along the central sun ray (and by the gap to the first of one).
``--option`` passes RenderOptions (e.g. ``leaf_cover=0``, ``leaf_front_size=512``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import bench_glow_cycles as cmp  # noqa: E402
import glow_reference as ref  # noqa: E402

SS = 3
SIZE = (256, 192)
LUMA = np.array([0.2126, 0.7152, 0.0722])


def _readable_depth():
    """The viewer's depth target with COPY_SRC too (this bench reads it back)."""
    import wgpu
    from wgpu.backends.wgpu_native._api import GPUDevice

    make = GPUDevice.create_texture

    def create_texture(self, *a, **k):
        if k.get("format") == "depth32float":
            k["usage"] = k["usage"] | wgpu.TextureUsage.COPY_SRC
        return make(self, *a, **k)

    GPUDevice.create_texture = create_texture


def tracer(scene):
    """``count(origins (n, 3), dirs (n, 3))`` -> (layers (n,) int, bark (n,) bool, gap (n,)):
    the alpha-tested leaf hits along each ray, whether bark stops it, the distance to the first
    leaf hit (inf: none)."""
    from embreex import rtcore_scene as rs
    from embreex.mesh_construction import TriangleMesh

    verts, tris, owner, uvs, alpha, off = [], [], [], [], {}, 0
    for k, p in enumerate(scene.primitives):
        pos = np.asarray(p.positions, np.float64)
        verts.append(pos)
        tris.append(np.asarray(p.indices).reshape(-1, 3) + off)
        owner.append(np.full(len(tris[-1]), k))
        uvs.append(np.asarray(p.uvs, np.float64) if p.uvs is not None else np.zeros((len(pos), 2)))
        off += len(pos)
        if p.is_leaves:
            m = p.material
            a = np.asarray(m.albedo)[..., 3] if m.albedo is not None else np.ones((1, 1))
            alpha[k] = (a * m.base_color[3], m.alpha_cutoff)
    V, T, O, UV = (np.concatenate(x) for x in (verts, tris, owner, uvs))
    es = rs.EmbreeScene()
    TriangleMesh(es, V.astype(np.float32), T.astype(np.int32))

    def kept(prim, u, v):
        t = T[prim]
        uv = (UV[t[:, 0]] * (1 - u - v)[:, None] + UV[t[:, 1]] * u[:, None]
              + UV[t[:, 2]] * v[:, None])
        out = np.ones(len(prim), bool)
        for k, (a, cut) in alpha.items():
            s = O[prim] == k
            h, w = a.shape
            x = np.clip(np.floor((uv[s, 0] % 1.0) * w).astype(int), 0, w - 1)
            y = np.clip(np.floor((uv[s, 1] % 1.0) * h).astype(int), 0, h - 1)
            out[s] = a[y, x] >= cut
        return out

    def count(orig, d, steps=400):
        orig = orig.astype(np.float64).copy()
        n = len(orig)
        layers, bark = np.zeros(n, int), np.zeros(n, bool)
        gap, travelled, live = np.full(n, np.inf), np.zeros(n), np.arange(n)
        for _ in range(steps):
            if not len(live):
                break
            r = es.run(orig[live].astype(np.float32), d[live].astype(np.float32), output=1)
            hit = r["primID"] >= 0
            live, prim, tf = live[hit], r["primID"][hit], r["tfar"][hit]
            keep = kept(prim, r["u"][hit], r["v"][hit])
            leaf = np.isin(O[prim], list(alpha))
            travelled[live] += tf
            hits = live[keep & leaf]
            gap[hits] = np.minimum(gap[hits], travelled[hits])
            layers[hits] += 1
            bark[live[keep & ~leaf]] = True
            orig[live] += d[live] * (tf[:, None] + 1e-4)
            travelled[live] += 1e-4
            live = live[~(keep & ~leaf)]
        return layers, bark, gap

    return count


def measure(glb: Path, options: dict, sun_samples: int = 8) -> dict:
    from vegbake.viewer import sky as skymodel

    _readable_depth()
    base = {"specular": False, "bounce": False, "layer_transmission": False, **options}
    scene, r = cmp.viewer(glb, (SIZE[0] * SS, SIZE[1] * SS), **base)
    az = cmp.CAMERA_AZIMUTH + 180.0
    sun = np.asarray(skymodel.sun_direction(r.options.sun_elevation, az), float)
    y = {}
    for name, shadows in (("shadow", True), ("open", False), ("sky", True)):
        r.set_options(sun_azimuth=az, translucency=True, shadows=shadows)
        if name == "sky":
            with cmp.sky_only():
                r.set_options(sun_azimuth=az)
                hdr = r.render(hdr=True)
        else:
            hdr = r.render(hdr=True)
        y[name] = hdr[SS // 2::SS, SS // 2::SS, :3].astype(np.float64) @ LUMA
        ids = r.ids()[SS // 2::SS, SS // 2::SS]
        depth = r._read_texture(r.depth, 4, np.float32, channels=1)[SS // 2::SS, SS // 2::SS, 0]
    leaf = ids == ref.LEAVES
    # each leaf pixel's world position: the centre sample's depth through the inverse view-proj
    cam, (W, H) = r.camera, SIZE
    near = max(cam.distance * 0.01, 0.01)
    vp = cam.view_proj(W / H, (near, max(cam.distance * 10 + 2000, r.ground_radius * 1.5)))
    ii, jj = np.nonzero(leaf)
    ndc = np.stack([2 * (jj + 0.5) / W - 1, 1 - 2 * (ii + 0.5) / H, depth[leaf],
                    np.ones(len(ii))], 1) @ np.linalg.inv(vp).T
    p = ndc[:, :3] / ndc[:, 3:]
    count = tracer(scene)
    a1 = np.cross(sun, [0.0, 1.0, 0.0])
    a1 /= np.linalg.norm(a1)
    a2 = np.cross(sun, a1)
    rng, disc = np.random.default_rng(1), math.radians(0.265)
    vis = np.zeros(len(p))
    for k in range(sun_samples):
        rr, ph = disc * math.sqrt(rng.random()), 2 * math.pi * rng.random()
        d = sun if k == 0 else sun + rr * (math.cos(ph) * a1 + math.sin(ph) * a2)
        d = np.tile(d / np.linalg.norm(d), (len(p), 1))
        layers, bark, gap = count(p + d * 2e-3, d)
        if k == 0:
            layers0, bark0, gap0 = layers, bark, gap
        vis += (layers == 0) & ~bark
    vis /= sun_samples
    on, open_ = (y[k][leaf] - y["sky"][leaf] for k in ("shadow", "open"))
    res = {"tree": glb.stem, "options": options, "leaf_pixels": int(leaf.sum()),
           "vegbake": float(on.sum() / open_.sum()),
           "ray_cast": float((vis * open_).sum() / open_.sum()), "bins": []}
    res["ratio"] = res["vegbake"] / res["ray_cast"]
    print(f"{glb.stem} {options}: {leaf.sum()} leaf px, the sun's visibility vegbake "
          f"{res['vegbake']:.3f}, ray cast {res['ray_cast']:.3f}: {res['ratio']:.3f}")

    def row(label, s):
        w = open_[s]
        b = {"bin": label, "pixels": int(s.sum()), "sun_share": float(w.sum() / open_.sum()),
             "vegbake": float(on[s].sum() / w.sum()),
             "ray_cast": float((vis[s] * w).sum() / w.sum())}
        print(f"  {label:28s} {b['pixels']:5d} px  share {b['sun_share']:.3f}  vegbake "
              f"{b['vegbake']:.3f}  ray cast {b['ray_cast']:.3f}")
        res["bins"].append(b)

    for lo, hi in ((0, 0), (1, 1), (2, 2), (3, 4), (5, 10 ** 6)):
        s = (layers0 >= lo) & (layers0 <= hi) & ~bark0
        if s.any():
            row(f"{lo}-{hi} leaf layers in front" if hi > lo else f"{lo} leaf layers in front", s)
    for lo, hi in ((0, 0.15), (0.15, 0.4), (0.4, 1.0), (1.0, 3.0), (3.0, np.inf)):
        s = (layers0 == 1) & ~bark0 & (gap0 >= lo) & (gap0 < hi)
        if s.any():
            row(f"one layer, gap {lo:.2f}-{hi:.2f} m", s)
    if bark0.any():
        row("bark in front", bark0)
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("glb", type=Path)
    ap.add_argument("--option", action="append", default=[])
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    res = measure(args.glb, cmp.parse_options(args.option))
    if args.out is not None:
        args.out.write_text(json.dumps(res, indent=1) + "\n")


if __name__ == "__main__":
    main()
