"""Wavefront MTL materials into :class:`vegbake.materials.Material`.

Statements read (case-insensitive; docs/format.md, "Materials"):

===========================  ==================================================================
``newmtl NAME``              starts a material
``Kd r g b``                 base colour factor (sRGB, as three.js's MTLLoader reads it)
``d a`` / ``Tr t``           alpha factor (``Tr`` is ``1 - d``)
``Pr r`` / ``Pm m``          roughness, metallic factors (PBR extension of MTL)
``Ns e``                     without ``Pr``: roughness ``1 - sqrt(e / 1000)`` (Blender's rule)
``Ks r g b``                 ``KHR_materials_specular``: F0 = Ks (sRGB, as three.js reads it),
                             so ``specularColorFactor = Ks / 0.04``; ``Ks 0 0 0`` is
                             ``specularFactor 0`` (no highlight)
``map_Kd``                   base colour texture
``map_d``                    opacity texture (a separate cutout)
``norm``                     normal map
``map_Bump`` / ``bump``      normal map when the image is one (Blender writes normal maps
                             here), else a height map turned into a generated normal map
``map_Pr`` / ``map_Ns``      roughness map
``map_Pm``                   metallic map
``map_Ka`` / ``map_ao``      ambient occlusion (R channel)
===========================  ==================================================================

Map options: ``-s u v w`` and ``-o u v w`` become ``KHR_texture_transform`` (``scale``, and the
``offset`` in glTF's v-down convention: ``1 - s_v - o_v``), ``-bm`` the normal scale, ``-clamp
on`` a CLAMP_TO_EDGE sampler, ``-imfchan`` the opacity channel; other options are skipped with
their arguments.  The file name is the rest of the line (names with spaces work).
"""

from __future__ import annotations

import math
from pathlib import Path

from ..materials import Material, TextureRef
from .resources import SideFileTooLarge
from .textures import finish_pbr, load_image, resolve

__all__ = ["read_mtl", "MAP_SLOTS"]

#: MTL map statement -> material slot.
MAP_SLOTS = {"map_kd": "base_color", "map_d": "opacity", "norm": "normal", "map_bump": "bump",
             "bump": "bump", "map_pr": "roughness", "map_ns": "roughness", "map_pm": "metallic",
             "map_ka": "occlusion", "map_ao": "occlusion"}
#: Options and how many arguments they take (-o/-s/-t take 1 to 3 numbers).
_OPTION_ARGS = {"-blendu": 1, "-blendv": 1, "-boost": 1, "-mm": 2, "-texres": 1, "-clamp": 1,
                "-bm": 1, "-imfchan": 1, "-type": 1, "-cc": 1, "-o": 3, "-s": 3, "-t": 3}
CLAMP_TO_EDGE = 33071
LINEAR = 9729
LINEAR_MIPMAP_LINEAR = 9987


def _srgb_to_linear(c: float) -> float:
    c = min(max(float(c), 0.0), 1.0)
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def _is_number(t: str) -> bool:
    try:
        float(t)
        return True
    except ValueError:
        return False


def parse_map_options(rest: str):
    """``(options dict, file name)`` of the rest of a map statement."""
    tokens = rest.split()
    opts: dict = {}
    i = 0
    while i < len(tokens) and tokens[i].startswith("-") and tokens[i].lower() in _OPTION_ARGS:
        key = tokens[i].lower()
        n = _OPTION_ARGS[key]
        args = []
        i += 1
        if key in ("-o", "-s", "-t"):
            while i < len(tokens) and len(args) < n and _is_number(tokens[i]):
                args.append(float(tokens[i]))
                i += 1
        else:
            args = tokens[i:i + n]
            i += n
        opts[key] = args
    # the file name is what is left, spaces included
    if i >= len(tokens):
        return opts, ""
    head = " ".join(tokens[:i])
    name = rest.strip()[len(head):].strip() if head else rest.strip()
    return opts, name


def _transform(opts) -> dict | None:
    s = list(opts.get("-s") or [])
    o = list(opts.get("-o") or [])
    su, sv = (s + [1.0, 1.0])[:2] if s else (1.0, 1.0)
    if len(s) == 1:
        sv = su
    ou, ov = (o + [0.0, 0.0])[:2] if o else (0.0, 0.0)
    if (su, sv, ou, ov) == (1.0, 1.0, 0.0, 0.0):
        return None
    off_v = 1.0 - sv - ov  # OBJ's v is up from the bottom, glTF's down from the top
    off_v = off_v - math.floor(off_v) if abs(off_v) >= 1 else off_v
    return {"offset": [ou, off_v], "scale": [su, sv]}


def _sampler(opts) -> dict | None:
    clamp = [a.lower() for a in opts.get("-clamp") or []]
    if clamp and clamp[0] == "on":
        return {"magFilter": LINEAR, "minFilter": LINEAR_MIPMAP_LINEAR, "wrapS": CLAMP_TO_EDGE,
                "wrapT": CLAMP_TO_EDGE}
    return None


def read_mtl(paths, *, root, referrer) -> dict:
    """The materials defined by ``paths`` (later files win), ``{name: Material}``.

    Each texture is read and checked (:func:`vegbake.io.textures.load_image`); one that
    cannot be used is left out and its line goes to ``Material.problems``.  The MTL statements
    and their map files go to ``Material.files``.  A material statement with the wrong number
    of values is skipped, as MTL readers do.
    """
    out: dict = {}
    for mtl in paths:
        mtl = Path(mtl)
        try:
            from .resources import read_side_file

            text = read_side_file(mtl, referrer=referrer).decode("utf-8", "replace")
        except SideFileTooLarge:
            raise  # too large to be a material library: refused by name
        except OSError:
            continue
        current = None
        fields: dict = {}

        def flush():
            if current is not None:
                out[current] = _material(current, fields, mtl, root, referrer)

        for raw in text.splitlines():
            line = raw.split("#", 1)[0].strip() if not raw.lstrip().lower().startswith("map") \
                else raw.strip()
            if not line:
                continue
            parts = line.split(None, 1)
            key = parts[0].lower()
            rest = parts[1] if len(parts) > 1 else ""
            if key == "newmtl":
                flush()
                current = " ".join(rest.split())
                fields = {}
            elif current is not None:
                fields.setdefault(key, rest)
                if key in MAP_SLOTS:
                    fields[key] = rest
                    fields["@" + key] = parts[0]  # the statement as the file spells it
        flush()
    return out


def _floats(text, n):
    try:
        vals = [float(t) for t in text.split()[:n]]
    except ValueError:
        return None
    return vals if len(vals) >= 1 and all(math.isfinite(v) for v in vals) else None


def _material(name, fields, mtl: Path, root, referrer) -> Material:
    kd = _floats(fields.get("kd", ""), 3)
    alpha = 1.0
    d = _floats(fields.get("d", ""), 1)
    tr = _floats(fields.get("tr", ""), 1)
    if d is not None:
        alpha = min(max(d[0], 0.0), 1.0)
    elif tr is not None:
        alpha = min(max(1.0 - tr[0], 0.0), 1.0)
    if kd is not None and len(kd) == 1:
        kd = kd * 3
    rgb = [_srgb_to_linear(c) for c in kd] if kd is not None and len(kd) >= 3 else [1.0, 1.0, 1.0]
    pr = _floats(fields.get("pr", ""), 1)
    pm = _floats(fields.get("pm", ""), 1)
    ns = _floats(fields.get("ns", ""), 1)
    if pr is not None:
        rough = min(max(pr[0], 0.0), 1.0)
    elif ns is not None:
        rough = 1.0 - math.sqrt(min(max(ns[0], 0.0), 1000.0) / 1000.0)
    else:
        rough = 1.0
    metal = min(max(pm[0], 0.0), 1.0) if pm is not None else 0.0
    ks = _floats(fields.get("ks", ""), 3)
    spec = {}
    if ks is not None:
        ks = (ks * 3)[:3] if len(ks) == 1 else ks[:3]
        f0 = [_srgb_to_linear(c) for c in ks]  # sRGB, as three.js's MTLLoader reads it
        if max(f0) <= 0.0:
            spec = {"specular_factor": 0.0}  # Ks 0 0 0: no highlight
        else:
            spec = {"specular_factor": 1.0,
                    "specular_color_factor": tuple(round(c / 0.04, 6) for c in f0)}
    kw = {"name": name, "source": "mtl", "base_color_factor": tuple(rgb + [alpha]),
          "roughness_factor": rough, "metallic_factor": metal,
          "alpha_mode": "BLEND" if alpha < 1.0 else "OPAQUE", **spec}
    problems, files = [], [str(mtl)]
    for key, slot in MAP_SLOTS.items():
        if key not in fields:
            continue
        opts, fname = parse_map_options(fields[key])
        what = f"material {name!r} {fields.get('@' + key, key)}"
        if not fname:
            problems.append(f"{what}: names no file")
            continue
        try:
            path = resolve(fname, base=mtl.parent, root=root, referrer=mtl, what=what)
        except OSError as exc:  # outside the model's folder: the confinement's own error
            raise exc
        if path is None:
            problems.append(f"{what} {fname}: not a local file")
            continue
        files.append(str(path))
        img, problem = load_image(path, what=what)
        if problem:
            problems.append(problem)
            continue
        ref = TextureRef(image=img, transform=_transform(opts), sampler=_sampler(opts))
        if slot == "bump":
            kw["_bump"] = (ref, float((opts.get("-bm") or [1.0])[0]))
            continue
        if slot == "normal" and opts.get("-bm"):
            kw["normal_scale"] = float(opts["-bm"][0])
        if slot == "opacity":
            chan = (opts.get("-imfchan") or [""])[0].lower()
            kw["opacity_channel"] = "a" if chan in ("", "m") and img.mime == "image/png" else "r"
        if slot in kw:
            continue
        kw[slot] = ref
    bump = kw.pop("_bump", None)
    if bump is not None and "normal" not in kw:
        from .textures import decode, looks_like_normal_map

        ref, bm = bump
        if looks_like_normal_map(decode(ref.image)):
            kw["normal"] = ref
            kw["normal_scale"] = bm
        else:
            kw["normal"] = _bump_to_normal(ref, bm)
    return finish_pbr(Material(**kw, files=tuple(dict.fromkeys(files)),
                               problems=tuple(problems)))


def _bump_to_normal(ref: TextureRef, strength: float) -> TextureRef:
    """A grey bump (height) map as a generated tangent-space normal map (lossless PNG).

    Height 0..1 (times ``-bm``) is taken to span 1/64 of the texture's width: the slope of a
    full-range step over one texel of a 1024 map is then 16, a bump map's usual relief.
    """
    import numpy as np

    from ..bake.hl2 import encode_normals, normals_from_height
    from ..materials import ImageSource
    from .images import encode_png
    from .textures import decode

    px = decode(ref.image)
    h = px[..., :3].mean(axis=-1) if px.shape[-1] >= 3 else px[..., 0]
    w = px.shape[1]
    height = h.astype(np.float64) * strength * (w / 64.0)
    n = encode_normals(normals_from_height(height, 1.0))
    png = encode_png(n)
    img = ImageSource(data=png, mime="image/png", name=Path(ref.image.name).stem + "_normal.png",
                      width=int(w), height=int(px.shape[0]))
    return TextureRef(image=img, tex_coord=ref.tex_coord, transform=ref.transform,
                      sampler=ref.sampler, provenance="converted",
                      note=f"normal map from the bump (height) map {ref.image.name}")
