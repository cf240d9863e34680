"""Reading a material's texture files: the bytes as they are, checked, and decoded on demand.

:func:`load_image` reads one image a material names and checks it (it exists and is a
regular file, its bytes are an image format vegbake knows, it decodes to the end, it is at
most :data:`~vegbake.materials.MAX_TEXTURE_SIDE` on a side).  What goes wrong is returned as
one line naming the material, the statement, the file and the problem; the caller adds which
fallback it took and prints it (or, with ``--strict-textures``, stops).

:func:`decode` gives an image's pixels as float32 in [0, 1] (Pillow: JPEG, PNG with palette
and ``tRNS``, WebP, TGA, BMP), for the leaf estimate, the bump-to-normal conversion and the
roughness packing; the export writes the original bytes.
"""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..materials import MAX_TEXTURE_SIDE, ImageSource, Material, mime_of
from .source import STAGE

__all__ = ["load_image", "decode", "image_from_bytes", "looks_like_normal_map", "resolve",
           "TextureProblem", "pack_metallic_roughness", "finish_pbr"]


class TextureProblem(InputError):
    """A texture a material names cannot be used (``--strict-textures`` makes it an error)."""


def resolve(name: str, *, base, root, referrer, what: str, percent: bool = False):
    """The path a material's file name points at (None for a remote URI), confined to the
    model's folder by :func:`vegbake.io.resources.resolve_resource` (``--allow-outside-resources``
    reaches it through :func:`~vegbake.io.resources.allowing_outside`, which the loader sets)."""
    from .resources import resolve_resource

    return resolve_resource(name, base=base, root=root, referrer=referrer, what=what,
                            percent=percent)


def _decode_pil(data: bytes):
    from PIL import Image

    with Image.open(io.BytesIO(data)) as im:
        im.load()  # raises on a truncated file
        if im.mode == "P":
            im = im.convert("RGBA" if ("transparency" in im.info) else "RGB")
        elif im.mode in ("LA", "La", "PA"):
            im = im.convert("LA")
        elif im.mode in ("I;16", "I;16B", "I;16L", "I"):
            arr = np.asarray(im, np.float64)
            return (arr / (65535.0 if arr.max() > 255 else 255.0)).astype(np.float32)[..., None]
        elif im.mode not in ("L", "RGB", "RGBA"):
            im = im.convert("RGBA" if "A" in im.mode else "RGB")
        arr = np.asarray(im)
    a = arr.astype(np.float32) / np.float32(255.0)
    return a[..., None] if a.ndim == 2 else a


def image_from_bytes(data: bytes, name: str, path=None, *, what: str = "texture"):
    """An :class:`ImageSource` of encoded bytes, checked; ``(image, None)`` or ``(None, problem)``.

    ``problem`` is a short phrase ("is not an image", "is truncated or corrupt (...)", "is
    20000x20000, larger than 16384 on a side").
    """
    from PIL import Image

    import warnings

    mime = mime_of(data)
    if not data:
        return None, "is empty"
    if mime is None:
        return None, "is not an image (unknown file signature)"
    # Pillow's decompression-bomb guard (178 M pixels) would refuse a legal 16384^2 texture
    # and hide the size of a larger one: vegbake's own limit is checked from the header
    Image.MAX_IMAGE_PIXELS = MAX_TEXTURE_SIDE * MAX_TEXTURE_SIDE
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(data)) as im:
                w, h = im.size
    except Image.DecompressionBombError:
        return None, f"is larger than {MAX_TEXTURE_SIDE}x{MAX_TEXTURE_SIDE} pixels"
    except Exception as exc:  # Pillow raises many types for bad headers
        return None, f"is not a readable image ({' '.join(str(exc).split())[:80]})"
    if w > MAX_TEXTURE_SIDE or h > MAX_TEXTURE_SIDE:
        return None, f"is {w}x{h}, larger than {MAX_TEXTURE_SIDE} on a side"
    try:  # decoded to the end (a truncated file raises) and dropped: pixels only on demand
        with Image.open(io.BytesIO(data)) as im:
            im.load()
    except Exception as exc:
        return None, f"is truncated or corrupt ({' '.join(str(exc).split())[:80]})"
    img = ImageSource(data=data, mime=mime, name=name, path=None if path is None else str(path),
                      width=int(w), height=int(h))
    return img, None


def load_image(path, *, what: str):
    """Read and check the image file ``path``; ``(ImageSource, None)`` or ``(None, line)``.

    ``what`` names the use ("material 'bark' map_Kd"); the line is
    ``"material 'bark' map_Kd bark.jpg: file not found"``.
    """
    from .source import read_bytes

    p = Path(path)
    label = f"{what} {p}"
    if not os.path.lexists(p):
        return None, f"{label}: file not found"
    try:
        data = read_bytes(p, stage=STAGE)
    except InputError as exc:
        return None, f"{label}: {exc.message}"
    img, problem = image_from_bytes(data, p.name, p)
    if problem:
        return None, f"{label}: {problem}"
    return img, None


def decode(image: ImageSource) -> np.ndarray:
    """The pixels of ``image`` as (H, W, C) float32 in [0, 1], C in 1..4, as stored (sRGB
    colour stays sRGB-encoded, alpha straight)."""
    pixels = getattr(image, "_pixels", None)
    if pixels is None:
        pixels = _decode_pil(image.data)
        object.__setattr__(image, "_pixels", pixels)
    return pixels


def looks_like_normal_map(pixels: np.ndarray) -> bool:
    """Whether an image holds tangent-space normals (a bluish map whose R and G sit at 0.5
    on average and whose decoded vectors are about unit length), not a grey height map."""
    if pixels.ndim != 3 or pixels.shape[-1] < 3:
        return False
    rgb = pixels[..., :3].reshape(-1, 3).astype(np.float64)
    if len(rgb) > 65536:
        rgb = rgb[:: len(rgb) // 65536]
    m = rgb.mean(axis=0)
    n = rgb * 2.0 - 1.0
    length = np.sqrt((n * n).sum(axis=1))
    return bool(abs(m[0] - 0.5) < 0.12 and abs(m[1] - 0.5) < 0.12 and m[2] > 0.7
                and abs(float(np.median(length)) - 1.0) < 0.2)


def pack_metallic_roughness(roughness, metallic):
    """One glTF metallic-roughness texture (lossless PNG: G roughness, B metallic, from each
    map's first channel; a missing map is 1) of two :class:`TextureRef` (either may be None).

    The maps must have the same size; the texture takes the transform and sampler of the
    roughness map (else the metallic one).
    """
    from ..materials import TextureRef
    from .images import encode_png

    refs = [r for r in (roughness, metallic) if r is not None]
    px = [decode(r.image) for r in refs]
    h, w = px[0].shape[:2]
    if any(p.shape[:2] != (h, w) for p in px):
        raise ValueError("roughness and metallic maps differ in size")
    out = np.zeros((h, w, 3), np.float32)
    out[..., 0] = 1.0
    out[..., 1] = decode(roughness.image)[..., 0] if roughness is not None else 1.0
    out[..., 2] = decode(metallic.image)[..., 0] if metallic is not None else 1.0
    names = "+".join(r.image.name for r in refs)
    img = ImageSource(data=encode_png(out), mime="image/png", name=f"metallic_roughness({names})",
                      width=int(w), height=int(h))
    first = refs[0]
    return TextureRef(image=img, tex_coord=first.tex_coord, transform=first.transform,
                      sampler=first.sampler, provenance="converted",
                      note=f"packed from {names} (G roughness, B metallic), lossless")


def finish_pbr(material: Material) -> Material:
    """Turn lone ``roughness`` / ``metallic`` maps into glTF's ``metallic_roughness``.

    A roughness map of a material that is not metallic (``metallic_factor == 0`` and no
    metallic map) becomes ``metallic_roughness`` with its bytes unchanged: glTF reads
    roughness from G (a grey map's G is its value) and metallic = factor x B = 0.  Otherwise
    both maps are packed into one lossless PNG (G roughness from the map's first channel, B
    metallic; a missing map is 1 so the factor alone sets it), ``provenance="converted"``.
    Readers call this once all slots are filled (MTL, FBX); glTF has the packed map already.
    """
    if material.metallic_roughness is not None or (material.roughness is None
                                                   and material.metallic is None):
        return material
    if material.metallic is None and material.metallic_factor == 0.0:
        return material.replace(metallic_roughness=material.roughness, roughness=None)
    return material.replace(metallic_roughness=pack_metallic_roughness(material.roughness,
                                                                       material.metallic),
                            roughness=None, metallic=None)
