"""The Cycles reference of issue #22: the viewer's tree, sun, sky and camera rendered by
Blender Cycles (Debian's ``blender``, headless; the scene side is ``bench/blender_glow.py``)
beside vegbake's viewer, in the same photometric units, and the figures that compare them.

What Cycles gets, from what ``vegbake build`` wrote (``vegbake.viewer.gltf.load_scene``):

* every primitive in its rest pose; leaf cards flat-shaded (each triangle its own normal,
  never a normal shared with a crossed card), bark with the file's vertex normals;
* leaves: Lambertian reflectance = the viewer's albedo map x base colour, Lambertian
  transmittance = the HL2 map at normal incidence, ``max(sum_i c_i / sqrt 3, 0)`` x the
  translucency map x its gain (what the viewer transmits for light straight through a flat
  leaf, docs/translucency.md §1, §8), front and back maps chosen by the side the ray sees;
  the alpha test at the material's cutoff; the viewer's GGX specular lobe (m, eta); the
  leaves' normal maps (front and back, the material's scale) in the viewer's tangent frame
  (the file's TANGENT or the viewer's own ``compute_tangents``, Gram-Schmidt against the flat
  face's normal), bending the diffuse and specular lobes as the viewer's ``perturb_normal``
  does (``normal_maps=False``: the flat leaves of the comparisons before §18's harness fix);
* bark: Lambertian with its albedo map; a ground disc of the ground shader's mean albedo;
* sky: the viewer's own Preetham radiance (``vegbake.viewer.sky.sky_radiance``, kcd/m^2) as
  an equirectangular world, black below the horizon; the sun a Cycles sun of the viewer's
  RGB illuminance (``sky.sun_color``, klx) and the real sun's 0.53 degrees (the units are
  checked by ``blender_glow.py --calibrate``: a white card facing a sun of strength S is
  S / pi, one under a uniform sky L is L);
* the viewer's camera (eye, axes, vertical fov) and frame size.

Cycles' leaf and sky figures are taken over the pixels wholly one surface (``cycles_ids(pure=
True)``); its leaf-pixel count over the pixels more than half leaf, as the viewer's one sample
per pixel.

The viewer is rendered with the post effects that Cycles does not have turned off (bloom,
light shafts, haze, the drawn sun disc) and the wind off (the rest pose Cycles sees).
Both frames are linear HDR in kcd/m^2; leaf and sky pixels come from each renderer's own id
image.  Cycles' brightest 10 % are ranked on one seed and averaged on another (the noise of
a pixel would otherwise pick its own bright samples and bias the top decile up).
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np

from vegbake.viewer.sky import GROUND_ALBEDO

HERE = Path(__file__).resolve().parent
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
#: ids of both renderers' id images (vegbake.viewer.render.IDS)
SKY, GROUND, BARK, LEAVES = 0, 1, 2, 3
SKY_SIZE = (2048, 1024)


def blender() -> str | None:
    return shutil.which("blender")


def _raw(folder: Path, name: str, a, dtype) -> str:
    (folder / name).write_bytes(np.ascontiguousarray(a, dtype).tobytes())
    return name


def _rgba(img) -> np.ndarray:
    img = np.asarray(img, np.float32)
    out = np.ones(img.shape[:2] + (4,), np.float32)
    out[..., :min(img.shape[2], 4)] = img[..., :4]
    return out


def transmittance_map(hl2, scale, bias, tint, gain) -> np.ndarray:
    """(h, w, 3) linear RGB transmittance at normal incidence: the HL2 coefficients
    (``hl2 * scale + bias``, (h, w, 3)) at ``l_ts = (0, 0, -1)``, clamped at 0 as the viewer's
    ``hl2_transmission``, times the translucency map ``tint`` (h, w, 3) and ``gain`` (3,)."""
    c = np.asarray(hl2, np.float64) * np.asarray(scale) + np.asarray(bias)
    t = np.maximum(c.sum(axis=-1) / math.sqrt(3.0), 0.0)
    if tint.shape[:2] != t.shape:
        raise ValueError(f"translucency map {tint.shape[:2]} and HL2 map {t.shape} differ")
    return (t[..., None] * tint[..., :3] * np.asarray(gain)).astype(np.float32)


def sky_image(sun: np.ndarray, turbidity: float, size=SKY_SIZE) -> np.ndarray:
    """(h, w, 4) float32 equirectangular world in Blender's layout (row 0 = the nadir row,
    u = 0.5 - atan2(y_b, x_b) / 2 pi with Blender's +Z up) holding the viewer's Preetham
    radiance, 0 below the horizon."""
    from vegbake.viewer import sky as skymodel

    w, h = size
    v = (np.arange(h) + 0.5) / h
    u = (np.arange(w) + 0.5) / w
    el = (v - 0.5) * math.pi
    phi = math.pi * (1.0 - 2.0 * u)
    el, phi = np.meshgrid(el, phi, indexing="ij")
    xb, yb, zb = np.cos(el) * np.cos(phi), np.cos(el) * np.sin(phi), np.sin(el)
    dirs = np.stack([xb, zb, -yb], axis=-1).reshape(-1, 3)        # to the viewer's +Y up
    out = np.zeros((h * w, 4), np.float32)
    up = dirs[:, 1] > 0
    out[up, :3] = skymodel.sky_radiance(dirs[up], sun, turbidity)
    out[:, 3] = 1.0
    return out.reshape(h, w, 4)


def export_scene(scene, camera, folder: Path, *, size, views, samples: int, seeds=(1, 2),
                 threads: int = 2, bounces: int = 8, specular: bool = True,
                 shadows: bool = True, sky_specular: bool = True, normal_maps: bool = True) -> dict:
    """Write ``folder/scene.json`` and its raw arrays for ``blender_glow.py``.

    ``views``: list of dicts with ``name``, ``sun`` (3,) towards the sun, ``sun_rgb`` (3,)
    klx, ``turbidity`` and ``translucency``.  ``shadows`` False: no object casts a shadow
    (the viewer's ``shadows=False``: every surface sees the whole sun)."""
    from vegbake.viewer.render import GROUND_RADIUS, look_at

    folder.mkdir(parents=True, exist_ok=True)
    textures, objects = {}, []

    def tex(name, img):
        img = _rgba(img)
        textures[name] = {"file": _raw(folder, name + ".f32", img, "<f4"),
                          "size": [img.shape[1], img.shape[0]]}
        return name

    for k, p in enumerate(scene.primitives):
        m = p.material
        name = f"p{k}"
        o = {"name": name,
             "positions": _raw(folder, name + "_pos.f32", p.positions, "<f4"),
             "faces": _raw(folder, name + "_faces.i32", np.asarray(p.indices).reshape(-1), "<i4"),
             "uvs": _raw(folder, name + "_uv.f32", p.uvs, "<f4")}
        base = [float(c) for c in m.base_color[:3]]
        if p.is_leaves:
            albedo = m.albedo if m.albedo is not None else np.ones((1, 1, 4), np.float32)
            back = m.back_albedo if m.back_albedo is not None else albedo[..., :3]
            mat = {"kind": "leaves", "base_rgb": base, "base_alpha": float(m.base_color[3]),
                   "cutoff": float(m.alpha_cutoff), "roughness": float(m.roughness),
                   "eta": float(m.eta), "specular": float(m.specular) if specular else 0.0,
                   "albedo": tex(name + "_albedo", albedo),
                   "back_albedo": tex(name + "_back_albedo", back)}
            if normal_maps and m.normal is not None:
                from vegbake.viewer.render import compute_tangents

                tan = p.tangents if p.tangents is not None else compute_tangents(
                    p.positions, p.normals, p.uvs, p.indices)
                o["tangents"] = _raw(folder, name + "_tan.f32", tan, "<f4")
                back_n = m.back_normal if m.back_normal is not None else m.normal
                mat["normal"] = tex(name + "_normal", np.asarray(m.normal, np.float32)[..., :3])
                mat["back_normal"] = tex(name + "_back_normal", np.asarray(back_n, np.float32)[..., :3])
                mat["normal_scale"] = float(m.normal_scale)
            for side, hl2, tint in (("", m.hl2, m.translucency),
                                    ("back_", m.back_hl2 if m.back_hl2 is not None else m.hl2,
                                     m.back_translucency if m.back_translucency is not None
                                     else m.translucency)):
                if hl2 is None:
                    t = np.zeros((1, 1, 3), np.float32)
                else:
                    tint = np.ones(hl2.shape, np.float32) if tint is None else tint
                    t = transmittance_map(hl2, m.hl2_scale, m.hl2_bias, tint,
                                          m.translucency_color)
                mat[side + "transmittance"] = tex(f"{name}_{side}trans", t)
        else:
            o["normals"] = _raw(folder, name + "_nrm.f32", p.normals, "<f4")
            mat = {"kind": "bark", "base_rgb": base}
            if m.albedo is not None:
                mat["albedo"] = tex(name + "_albedo", m.albedo)
        o["material"] = mat
        objects.append(o)
    # the viewer's ground disc (48 segments at the tree's base)
    lo, hi = scene.bounds
    c = (lo + hi) / 2
    r = max(float(np.linalg.norm(hi - lo)) * 1.5, GROUND_RADIUS)
    ang = np.linspace(0, 2 * np.pi, 49)[:-1]
    ring = np.stack([c[0] + r * np.cos(ang), np.full_like(ang, lo[1]), c[2] + r * np.sin(ang)], 1)
    verts = np.concatenate([[[c[0], lo[1], c[2]]], ring])
    faces = np.array([[0, 1 + (i + 1) % 48, 1 + i] for i in range(48)])
    objects.append({"name": "ground", "positions": _raw(folder, "ground_pos.f32", verts, "<f4"),
                    "faces": _raw(folder, "ground_faces.i32", faces.reshape(-1), "<i4"),
                    "normals": _raw(folder, "ground_nrm.f32", np.tile([0.0, 1.0, 0.0], (49, 1)),
                                    "<f4"),
                    "material": {"kind": "ground", "base_rgb": list(GROUND_ALBEDO)}})
    m = look_at(camera.eye, camera.target)
    cam = {"eye": [float(x) for x in camera.eye], "right": m[0, :3].tolist(),
           "up": m[1, :3].tolist(), "back": m[2, :3].tolist(), "fov": float(camera.fov),
           "near": max(camera.distance * 0.01, 0.01), "far": r * 3.0}
    vspec = []
    for v in views:
        sky = sky_image(np.asarray(v["sun"], float), v["turbidity"])
        vspec.append({"name": v["name"], "sun": [float(x) for x in v["sun"]],
                      "sun_rgb": [float(x) for x in v["sun_rgb"]],
                      "translucency": bool(v["translucency"]), "seeds": list(seeds),
                      "sky": {"file": _raw(folder, v["name"] + "_sky.f32", sky, "<f4"),
                              "size": [sky.shape[1], sky.shape[0]]}})
    spec = {"size": list(size), "samples": int(samples), "threads": int(threads),
            "bounces": int(bounces), "shadows": bool(shadows),
            "sky_specular": bool(sky_specular), "textures": textures, "objects": objects, "camera": cam,
            "views": vspec}
    (folder / "scene.json").write_text(json.dumps(spec, indent=1))
    return spec


def run_blender(folder: Path, *, timeout: float = 1800.0, calibrate: bool = False) -> dict:
    """Run ``blender_glow.py`` on ``folder``; returns its info.json (or calibrate.json)."""
    exe = blender()
    if exe is None:
        raise RuntimeError("Debian's blender is not on PATH (apt-get install blender)")
    cmd = [exe, "-b", "--factory-startup", "--python", str(HERE / "blender_glow.py"), "--"]
    cmd += (["--calibrate"] if calibrate else []) + [str(folder)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    out = folder / ("calibrate.json" if calibrate else "info.json")
    if proc.returncode != 0 or not out.exists():
        tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-15:])
        raise RuntimeError(f"blender_glow.py failed (exit {proc.returncode}):\n{tail}")
    info = json.loads(out.read_text())
    info["wall_seconds"] = time.perf_counter() - t0
    return info


def read_frame(folder: Path, name: str, size) -> np.ndarray:
    w, h = size
    return np.frombuffer((folder / f"{name}.f32").read_bytes(), "<f4").reshape(h, w, 4)[..., :3]


#: a Cycles pixel that is not wholly one surface (cycles_ids(pure=True))
MIXED = 255
PURE = 0.98


def cycles_ids(folder: Path, size, pure: bool = False) -> np.ndarray:
    """(h, w) uint8 ids (SKY, GROUND, BARK, LEAVES) from the emission-only render, whose
    channels are each surface's share of the pixel's samples: the surface of more than half
    of them, or with ``pure`` the surface of at least 98 % of them and MIXED elsewhere (a
    leaf's edge against the sky: Cycles' samples spread over the pixel, the viewer's one
    fragment does not)."""
    rgb = read_frame(folder, "ids", size)
    ids = np.full(rgb.shape[:2], SKY, np.uint8)
    ids[rgb[..., 0] > 0.5] = GROUND
    ids[rgb[..., 1] > 0.5] = BARK
    ids[rgb[..., 2] > 0.5] = LEAVES
    if pure:
        share = np.concatenate([1.0 - rgb.sum(axis=-1, keepdims=True), rgb], axis=-1)
        ids[share.max(axis=-1) < PURE] = MIXED
    return ids


def pixel_integral(hdr: np.ndarray, ids: np.ndarray, k: int
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A frame rendered at ``k`` x the comparison's size as Cycles measures its own: each
    pixel the mean of its ``k`` x ``k`` samples; its id the surface of most of them, and
    the surface of at least :data:`PURE` of them (:data:`MIXED` elsewhere), as
    :func:`cycles_ids` without and with ``pure``.

    Parameters
    ----------
    hdr : (k h, k w, 3) float array
    ids : (k h, k w) uint8 array of SKY, GROUND, BARK, LEAVES

    Returns
    -------
    (h, w, 3) float64 array; (h, w) uint8 array (most samples); (h, w) uint8 array (pure)
    """
    hh, ww = hdr.shape[0] // k, hdr.shape[1] // k
    mean = hdr[:hh * k, :ww * k].reshape(hh, k, ww, k, -1).astype(np.float64).mean(axis=(1, 3))
    sub = ids[:hh * k, :ww * k].reshape(hh, k, ww, k)
    share = np.stack([(sub == s).mean(axis=(1, 3)) for s in (SKY, GROUND, BARK, LEAVES)], -1)
    major = np.array([SKY, GROUND, BARK, LEAVES], np.uint8)[share.argmax(axis=-1)]
    pure = np.where(share.max(axis=-1) < PURE, np.uint8(MIXED), major)
    return mean, major, pure


def top_decile(y: np.ndarray, rank_by: np.ndarray | None = None) -> float:
    """Mean of the brightest 10 % of ``y`` (n,); ranked by ``rank_by`` (an independent
    estimate of the same pixels) when given."""
    order = np.argsort(y if rank_by is None else rank_by, kind="stable")
    return float(y[order[int(0.9 * len(y)):]].mean())


def figures(hdr: np.ndarray, ids: np.ndarray, hdr2: np.ndarray | None = None) -> dict:
    """Leaf and sky luminance figures of one frame ((h, w, 3) kcd/m^2, (h, w) ids); with
    ``hdr2`` (a second, independent Cycles frame) the top decile is ranked on one frame and
    averaged on the other, both ways."""
    leaf, sky = ids == LEAVES, ids == SKY
    mean = hdr if hdr2 is None else 0.5 * (hdr + hdr2)
    y = mean @ LUMINANCE
    if hdr2 is None:
        top = top_decile(y[leaf])
    else:
        y1, y2 = (hdr @ LUMINANCE)[leaf], (hdr2 @ LUMINANCE)[leaf]
        top = 0.5 * (top_decile(y1, rank_by=y2) + top_decile(y2, rank_by=y1))
    sky_med = float(np.median(y[sky])) if sky.any() else float("nan")
    return {"leaf_pixels": int(leaf.sum()), "leaf_mean": float(y[leaf].mean()),
            "leaf_rgb": mean[leaf].mean(axis=0).tolist(), "top10": top, "sky_median": sky_med,
            "leaf_over_sky": float(y[leaf].mean()) / sky_med, "top10_over_sky": top / sky_med}


def delta_e00(rgb_a, rgb_b, luminance: float = 0.18) -> float:
    """CIEDE2000 between two linear sRGB colours scaled to the same luminance (a hue and
    chroma difference, not a brightness one): colour-science's XYZ -> Lab under D65."""
    import colour

    labs = []
    for rgb in (rgb_a, rgb_b):
        rgb = np.maximum(np.asarray(rgb, float), 0.0)
        rgb = rgb * luminance / max(float(rgb @ LUMINANCE), 1e-12)
        labs.append(colour.XYZ_to_Lab(colour.sRGB_to_XYZ(rgb, apply_cctf_decoding=False)))
    return float(colour.delta_E(labs[0], labs[1], method="CIE 2000"))


def tone_map(hdr: np.ndarray, lbar: float, lmax: float, key: float | None = None) -> np.ndarray:
    """The viewer's Reinhard operator (post.wgsl fs_tonemap, no bloom) at the exposure of
    log-average ``lbar`` and white ``lmax`` (kcd/m^2): (h, w, 3) -> uint8 sRGB."""
    from vegbake.viewer.exposure import exposure_scale

    scale = float(exposure_scale(lbar, key))
    lw = hdr @ LUMINANCE
    l = lw * scale
    white = max(lmax * scale, 1e-3)
    ld = l * (1 + l / white ** 2) / (1 + l)
    rgb = np.clip(hdr * (ld / np.maximum(lw, 1e-9))[..., None], 0.0, 1.0)
    srgb = np.where(rgb <= 0.0031308, rgb * 12.92, 1.055 * rgb ** (1 / 2.4) - 0.055)
    return np.round(srgb * 255).astype(np.uint8)


def card_scene(leaf, bark, *, size: float = 2.0, height: float = 5.0):
    """A scene of one vertical leaf card facing +X (``size`` metres square, centred
    ``height`` above the origin, the whole leaf texture on it) and a tiny bark triangle
    beside it, with the materials of ``leaf`` and ``bark`` (viewer Primitives): one leaf in
    the open, nothing to shadow or light it but the sun, the sky and the ground."""
    from vegbake.viewer.gltf import Primitive, Scene

    s = size / 2
    c = np.array([0.0, height, 0.0])
    t, b = np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0])
    pos = np.array([c - s * t - s * b, c + s * t - s * b, c + s * t + s * b, c - s * t + s * b],
                   np.float32)
    card = Primitive(name="leaves", positions=pos,
                     normals=np.tile(np.float32([1, 0, 0]), (4, 1)),
                     uvs=np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32),
                     indices=np.array([0, 1, 2, 0, 2, 3], np.uint32), material=leaf.material)
    card.pivots = np.concatenate([pos, np.zeros((4, 1), np.float32)], axis=1)
    stub = Primitive(name="bark", positions=np.float32([[0, 0, 3], [0.1, 0, 3], [0, 0.1, 3]]),
                     normals=np.tile(np.float32([0, 0, 1]), (3, 1)),
                     uvs=np.zeros((3, 2), np.float32), indices=np.array([0, 1, 2], np.uint32),
                     material=bark.material)
    return Scene(primitives=[card, stub])


def bake_material(bake, like):
    """A viewer Material for a leaf bake (:class:`vegbake.bake.leaftypes.LeafBake`) as the
    exporter writes it, ``like``'s other fields kept (alpha mode, cutoff): the albedo, normal,
    HL2 (float coefficients: scale 1, bias 0), translucency maps of both sides, the
    translucency gain and the layer transmittance, the specular lobe.  For one leaf on a card
    (:func:`card_scene`) without building a tree."""
    import dataclasses

    from vegbake.bake.optics import srgb_to_linear

    im, p = bake.images, bake.params
    lin = lambda a: np.asarray(srgb_to_linear(np.asarray(a[..., :3], np.float64)), np.float32)  # noqa: E731
    gain = np.broadcast_to(np.asarray(p["translucency_gain"], np.float64), (3,))
    albedo = np.concatenate([lin(im["front_albedo"]), im["front_albedo"][..., 3:4]], -1)
    return dataclasses.replace(
        like, base_color=(1.0, 1.0, 1.0, 1.0), albedo=albedo.astype(np.float32),
        normal=im["front_normal"][..., :3], hl2=np.asarray(im["front_hl2"], np.float32),
        hl2_scale=(1.0, 1.0, 1.0), hl2_bias=(0.0, 0.0, 0.0),
        translucency=lin(im["front_translucency"]), translucency_color=tuple(float(g) for g in gain),
        back_albedo=lin(im["back_albedo"]), back_normal=im["back_normal"][..., :3],
        back_hl2=np.asarray(im["back_hl2"], np.float32), back_translucency=lin(im["back_translucency"]),
        layer_transmittance=tuple(float(np.clip(v, 0.0, 1.0)) for v in p["translucency_color_mean"]),
        roughness=float(p["roughness"]), eta=float(p["specular_ior"]))
