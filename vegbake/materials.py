"""The material model: what an input's materials hold, so the output keeps its look.

Every reader (OBJ/MTL in :mod:`vegbake.io.mtl`, glTF in :mod:`vegbake.io.gltf_materials`,
FBX) fills the same :class:`Material`; the export (:mod:`vegbake.io.materials`) writes it
back as a glTF ``pbrMetallicRoughness`` material.  A texture keeps the **source bytes** of
its image and their MIME type (:class:`ImageSource`), so a JPEG goes out as the same JPEG
bytes; a texture vegbake makes (a procedural bark, an estimated leaf normal map, a packed
roughness map) is a lossless PNG and carries ``provenance="generated"``.

How a reader fills it (docs/format.md, "Materials"):

- ``base_color_factor`` is **linear** RGBA (glTF).  MTL ``Kd`` is read as sRGB, as three.js's
  MTLLoader does, and converted; ``d`` (or ``1 - Tr``) is the alpha factor.
- ``base_color``: the colour map (MTL ``map_Kd``, glTF ``baseColorTexture``, FBX
  ``DiffuseColor``), sRGB-encoded RGB(A); its alpha, if any, is the cutout of a leaf.
- ``opacity``: a separate opacity map (MTL ``map_d``, FBX ``TransparentColor``), read from
  ``opacity_channel`` (``"a"`` when the image has alpha, else ``"r"``); glTF has none (its
  alpha is in the base colour).
- ``normal``: a tangent-space normal map (MTL ``norm``, or ``map_Bump``/``bump`` when the
  image is a normal map, FBX ``NormalMap``), glTF/OpenGL convention (green up), with
  ``normal_scale``.  A ``bump`` height map is turned into a generated normal map.
- ``metallic_roughness``: glTF's packed map (roughness in G, metallic in B).  A lone
  roughness map (MTL ``map_Pr``/``map_Ns``, FBX ``ShininessExponent``/``Roughness``) goes
  here **unchanged** when the material is not metallic (``metallic_factor == 0``: glTF then
  ignores B, and a grey map's G is its value); ``roughness`` / ``metallic`` keep single
  maps that must be packed.
- ``occlusion``: ambient occlusion (R channel), ``occlusion_strength``.
- Each :class:`TextureRef` has ``tex_coord`` (glTF ``texCoord``; vegbake writes only
  TEXCOORD_0, so another set is refused by the reader with a warning), ``transform``
  (``KHR_texture_transform``: ``offset``, ``scale``, ``rotation`` as glTF defines them; MTL
  ``-o``/``-s`` options become one) and ``sampler`` (glTF sampler dict or None: REPEAT).

``kind`` is ``"bark"`` or ``"leaves"`` once the loader has chosen the objects.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, replace

__all__ = ["ImageSource", "TextureRef", "Material", "TEXTURE_SLOTS", "MAX_TEXTURE_SIDE",
           "mime_of", "texture_report", "material_reports"]

#: The texture slots of a :class:`Material`, in report order.
TEXTURE_SLOTS = ("base_color", "opacity", "normal", "metallic_roughness", "roughness",
                 "metallic", "occlusion")
#: Largest image side accepted (a 16384 x 16384 RGBA image is 1 GiB decoded).
MAX_TEXTURE_SIDE = 16384

_MAGIC = ((b"\xff\xd8\xff", "image/jpeg"), (b"\x89PNG\r\n\x1a\n", "image/png"),
          (b"RIFF", "image/webp"), (b"GIF8", "image/gif"), (b"BM", "image/bmp"),
          (b"II*\x00", "image/tiff"), (b"MM\x00*", "image/tiff"),
          (b"\x76\x2f\x31\x01", "image/x-exr"), (b"DDS ", "image/vnd-ms.dds"),
          (b"\x00\x00\x00\x0cjP", "image/jp2"))


def mime_of(data: bytes) -> str | None:
    """The MIME type of encoded image bytes from their signature, or None."""
    for magic, mime in _MAGIC:
        if data.startswith(magic):
            if mime == "image/webp" and data[8:12] != b"WEBP":
                return None
            return mime
    if data[:1] == b"\x00" and data[1:2] == b"\x00" and data[2:3] in (b"\x02", b"\x0a"):
        return "image/x-tga"
    return None


@dataclass(frozen=True, eq=False)
class ImageSource:
    """One image as its encoded bytes.

    Attributes
    ----------
    data : bytes
        The file's bytes exactly as read (or as generated: then a PNG).
    mime : str
        ``image/jpeg``, ``image/png`` (glTF core), ``image/webp`` (``EXT_texture_webp``), or
        another type that the export re-encodes losslessly as PNG.
    name : str
        File name (or glTF image name) for reports.
    path : str or None
        The file it was read from; None when embedded (GLB buffer, data URI, FBX content)
        or generated.
    width, height : int
        Pixels (0 until decoded or checked).
    """

    data: bytes
    mime: str
    name: str = ""
    path: str | None = None
    width: int = 0
    height: int = 0

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.data).hexdigest()


@dataclass(frozen=True, eq=False)
class TextureRef:
    """A material's use of an image.

    Attributes
    ----------
    image : ImageSource
    tex_coord : int
        glTF ``texCoord`` (0: TEXCOORD_0).
    transform : dict or None
        ``KHR_texture_transform`` fields (``offset`` [2], ``scale`` [2], ``rotation``), None
        for the identity.
    sampler : dict or None
        glTF sampler (``magFilter``, ``minFilter``, ``wrapS``, ``wrapT``); None: linear
        filtering with mipmaps, REPEAT.
    provenance : str
        ``"input"`` (the file's own texture, bytes unchanged), ``"converted"`` (the input's
        pixels re-encoded losslessly: a packed roughness map, a TGA as PNG) or
        ``"generated"`` (made by vegbake: procedural, or estimated from the input).
    note : str
        How a converted or generated texture was made (for ``inspect`` and ``--json``).
    """

    image: ImageSource
    tex_coord: int = 0
    transform: dict | None = None
    sampler: dict | None = None
    provenance: str = "input"
    note: str = ""


@dataclass(frozen=True, eq=False)
class Material:
    """A material of the input (or vegbake's fallback), as the output will carry it.

    Attributes
    ----------
    name : str
        The input's material name.
    kind : str
        ``"bark"``, ``"leaves"`` or ``""`` (not yet assigned).
    source : str
        Where it came from: ``"mtl"``, ``"gltf"``, ``"fbx"``, ``"default"`` (the input named a
        material it does not define) or ``"procedural"``.
    base_color_factor : tuple of 4 float
        Linear RGBA.
    metallic_factor, roughness_factor : float
    normal_scale, occlusion_strength : float
    specular_factor : float or None
        ``KHR_materials_specular`` ``specularFactor`` (None: not given, glTF's default 1).
    specular_color_factor : tuple of 3 float or None
        Its ``specularColorFactor``, linear (F0 = 0.04 x this, so a Phong specular colour
        ``Ks`` is ``Ks / 0.04``); None: not given (1, 1, 1).
    alpha_mode : str
        ``"OPAQUE"``, ``"MASK"`` or ``"BLEND"`` as the input says (leaves are written MASK).
    alpha_cutoff : float
    double_sided : bool
    base_color, opacity, normal, metallic_roughness, roughness, metallic, occlusion : TextureRef or None
        See the module notes; :data:`TEXTURE_SLOTS`.
    opacity_channel : str
        ``"a"`` or ``"r"``: where ``opacity`` holds the coverage.
    files : tuple of str
        Every file the reader read for this material (depfile, stamp).
    problems : tuple of str
        One line per texture that could not be used (missing, truncated, not an image, too
        large) with the fallback taken; the loader prints them (``--strict-textures``: error).
    """

    name: str
    kind: str = ""
    source: str = "default"
    base_color_factor: tuple = (1.0, 1.0, 1.0, 1.0)
    metallic_factor: float = 0.0
    roughness_factor: float = 1.0
    normal_scale: float = 1.0
    occlusion_strength: float = 1.0
    specular_factor: float | None = None
    specular_color_factor: tuple | None = None
    alpha_mode: str = "OPAQUE"
    alpha_cutoff: float = 0.5
    double_sided: bool = False
    base_color: TextureRef | None = None
    opacity: TextureRef | None = None
    normal: TextureRef | None = None
    metallic_roughness: TextureRef | None = None
    roughness: TextureRef | None = None
    metallic: TextureRef | None = None
    occlusion: TextureRef | None = None
    opacity_channel: str = "a"
    files: tuple = ()
    problems: tuple = ()

    def replace(self, **changes) -> "Material":
        return replace(self, **changes)

    @property
    def has_textures(self) -> bool:
        return any(getattr(self, s) is not None for s in TEXTURE_SLOTS)

    def textures(self) -> dict:
        """``{slot: TextureRef}`` of the slots that hold one."""
        return {s: getattr(self, s) for s in TEXTURE_SLOTS if getattr(self, s) is not None}


def texture_report(material: Material) -> dict:
    """Per slot, where the texture came from: what ``inspect --json`` and ``build --json`` show.

    Returns
    -------
    dict
        ``{"name", "kind", "source", "textures": {slot: {"provenance", "image", "mime",
        "sha256", "note"}}, "problems": [...]}``.
    """
    tex = {}
    for slot, ref in material.textures().items():
        tex[slot] = {"provenance": ref.provenance, "image": ref.image.name, "mime": ref.image.mime,
                     "sha256": ref.image.sha256, **({"note": ref.note} if ref.note else {})}
    return {"name": material.name, "kind": material.kind, "source": material.source,
            "textures": tex, "problems": list(material.problems)}


def material_reports(tree) -> list:
    """Per output material, which textures came from the input and which vegbake made.

    Kept input materials report their own slots (:func:`texture_report`) and, for leaves,
    the maps estimated for the HL2 set (``normal`` unless given, ``thickness``,
    ``translucency``, ``hl2``: ``generated``).  Vegbake's fallbacks report
    ``source: "procedural"``.
    """
    out = []
    kinds = {m.kind for m in tree.materials}
    bakes = list(getattr(tree, "leaf_bakes", ()) or ())
    leaf_i = 0
    for m in tree.materials:
        rep = texture_report(m)
        if m.kind == "leaves":
            bake = bakes[leaf_i] if leaf_i < len(bakes) else None
            leaf_i += 1
            if bake is not None:
                src = m.base_color or m.opacity
                note = f"estimated from {src.image.name}" if src is not None else "procedural"
                gen = {"provenance": "generated", "note": note}
                if "normal" not in rep["textures"]:
                    rep["textures"]["normal"] = dict(gen)
                for slot in ("thickness", "translucency", "hl2"):
                    rep["textures"][slot] = dict(gen)
        out.append(rep)
    gen = {"provenance": "generated", "note": "procedural"}
    if "bark" not in kinds and tree.trunk is not None:
        tex = ({"base_color": dict(gen), "normal": dict(gen)}
               if tree.meta.get("bark_textures") is not None else {})
        out.insert(0, {"name": "bark", "kind": "bark", "source": "procedural", "textures": tex,
                       "problems": []})
    if "leaves" not in kinds and tree.leaves is not None:
        tex = ({s: dict(gen) for s in ("base_color", "normal", "thickness", "translucency", "hl2")}
               if tree.leaf is not None else {})
        out.append({"name": "leaves", "kind": "leaves", "source": "procedural", "textures": tex,
                    "problems": []})
    return out
