"""Read what ``vegbake build`` exported: a .glb/.gltf with bark and leaves and ``VEGBAKE_wind``.

The reader is defensive: a missing ``COLOR_0`` means no AO, a missing ``VEGBAKE_leaf`` means
no translucency, a missing ``VEGBAKE_wind`` means a static tree.  Only the file is read (the
viewer never looks at the pipeline's intermediate data).
"""


from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from .gltf_materials import _tex_index, _vec, read_material
from .gltf_reader import _Reader, decode_image
from .scene import Material, Primitive, Scene, WindExtension

__all__ = ["Material", "Primitive", "WindExtension", "Scene", "load_scene", "decode_image"]


<<<<<<< HEAD
=======

@dataclass
class Material:
    """Shading inputs of one primitive (textures as float arrays, colour ones linear)."""

    name: str = ""
    base_color: tuple = (1.0, 1.0, 1.0, 1.0)
    albedo: np.ndarray | None = None            # (h, w, 4) linear RGB + alpha
    normal: np.ndarray | None = None            # (h, w, 3) in [0, 1]
    normal_scale: float = 1.0
    alpha_mode: str = "OPAQUE"
    alpha_cutoff: float = 0.5
    double_sided: bool = False
    # leaves only
    hl2: np.ndarray | None = None               # (h, w, 3) texel values in [0, 1]
    hl2_scale: tuple = (1.0, 1.0, 1.0)
    hl2_bias: tuple = (0.0, 0.0, 0.0)
    translucency_color: tuple = (1.0, 1.0, 1.0)
    translucency: np.ndarray | None = None      # (h, w, 3) linear
    back_albedo: np.ndarray | None = None       # (h, w, 3) linear
    back_normal: np.ndarray | None = None
    back_hl2: np.ndarray | None = None
    back_translucency: np.ndarray | None = None
    roughness: float = 0.35                     # Beckmann m
    # linear RGB transmittance of one leaf layer at normal incidence (the AO's per-layer
    # attenuation, VEGBAKE_leaf optics.translucency_color_mean); None: opaque to the sun
    layer_transmittance: tuple | None = None
    eta: float = 1.45
    specular: float = 1.0
    #: the material says it is foliage: ``VEGBAKE_leaf`` or ``KHR_materials_diffuse_transmission``
    leaf: bool = False
    #: (3, 3) ``KHR_texture_transform`` of the base colour texture (the viewer applies it to
    #: the primitive's UVs, which all of the material's maps share), None for the identity
    uv_transform: np.ndarray | None = None


@dataclass
class Primitive:
    name: str
    positions: np.ndarray                       # (n, 3) float32
    normals: np.ndarray                         # (n, 3)
    uvs: np.ndarray                             # (n, 2)
    indices: np.ndarray                         # (m,) uint32
    material: Material
    tangents: np.ndarray | None = None          # (n, 4)
    colors: np.ndarray | None = None            # (n, 3) AO, linear (front side of leaves)
    colors_back: np.ndarray | None = None       # (n, 3) AO of the leaves' back side
    weights: np.ndarray | None = None           # (n, 4)
    rows: np.ndarray | None = None              # (n, 4)
    pivots: np.ndarray | None = None            # (n, 4)
    curve: np.ndarray | None = None             # (n, 3, 4): _VEGBAKE_WIND_CURVE_X, _Y, _Z
    #: VEGBAKE_impostor (viewer/impostor.py ImpostorData): drawn as an octahedral impostor
    impostor: object | None = None

    @property
    def is_leaves(self) -> bool:
        """Foliage, by what the file says rather than a name: leaf pivots (an animated
        level), a leaf material (``VEGBAKE_leaf`` or diffuse transmission: a static level
        keeps its material), or, for other writers' files, a cut-out double-sided material
        or a name with leaf/leaves/foliage in it."""
        m = self.material
        if self.pivots is not None or m.leaf:
            return True
        if m.alpha_mode == "MASK" and m.double_sided:
            return True
        names = (self.name.lower(), m.name.lower())
        return any(w in n for n in names for w in ("leaf", "leaves", "foliage"))


@dataclass
class WindExtension:
    levels: int
    rows: int
    branch_table: np.ndarray                    # (rows * 4, 4) float32
    noise: np.ndarray                           # (S, S, 3) values in [-1, 1]
    params: dict
    height: float


@dataclass
class Scene:
    primitives: list
    wind: WindExtension | None = None
    path: str = ""
    extras: dict = field(default_factory=dict)
    #: primitives of each level of an ``MSFT_lod`` chain (finest first; empty without one)
    lods: list = field(default_factory=list)
    #: per level, the tree height on screen (pixels) up to which it is drawn
    lod_heights: list = field(default_factory=list)

    def level(self, k: int) -> "Scene":
        """This scene with level ``k`` of its LOD chain as its primitives."""
        if not self.lods:
            return self
        k = min(max(int(k), 0), len(self.lods) - 1)
        return Scene(primitives=self.lods[k], wind=self.wind, path=self.path, extras=self.extras,
                     lods=self.lods, lod_heights=self.lod_heights)

    def select_level(self, pixels: float) -> int:
        """The level drawn when the tree is ``pixels`` tall on screen."""
        k = 0
        for i, h in enumerate(self.lod_heights[1:], start=1):
            if pixels <= h:
                k = i
        return k

    @property
    def bounds(self):
        pts = np.concatenate([p.positions for p in self.primitives])
        return pts.min(axis=0), pts.max(axis=0)

    @property
    def height(self) -> float:
        if self.wind is not None and self.wind.height > 0:
            return float(self.wind.height)
        lo, hi = self.bounds
        return float(hi[1] - lo[1])


def decode_image(data: bytes, mime: str = "") -> np.ndarray:
    """PNG/JPEG bytes to (h, w, c) float32 in [0, 1] (16-bit kept at full precision)."""
    if "webp" in mime or (data[:4] == b"RIFF" and data[8:12] == b"WEBP"):
        from ..io.textures import _decode_pil  # OpenImageIO may be built without WebP

        return _decode_pil(data)
    suffix = ".jpg" if "jpeg" in mime or data[:2] == b"\xff\xd8" else ".png"
    import OpenImageIO as oiio

    fd, tmp = tempfile.mkstemp(suffix=suffix)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        # PNG alpha is unassociated, and glTF means it so: without this OIIO premultiplies
        # (the leaves' translucency texture carries a transmission factor in its alpha)
        config = oiio.ImageSpec()
        config.attribute("oiio:UnassociatedAlpha", 1)
        inp = oiio.ImageInput.open(tmp, config)
        if inp is None:
            raise InputError(f"cannot decode an embedded image ({oiio.geterror()})",
                             stage="viewer", fix="re-export the file")
        try:
            spec = inp.spec()
            fmt = spec.format
            pixels = inp.read_image(0, 0, 0, spec.nchannels, "uint16" if fmt.size() > 1 else "uint8")
        finally:
            inp.close()
        scale = 65535.0 if pixels.dtype == np.uint16 else 255.0
        return pixels.astype(np.float32).reshape(spec.height, spec.width, spec.nchannels) / scale
    finally:
        os.unlink(tmp)


def _srgb_to_linear(c):
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


class _Reader:
    def __init__(self, path: Path):
        import pygltflib

        self.path = path
        # bytes through the conforming reader (vegbake/io/gltf_data.py): the document's shape
        # (schema types, indices in range), sparse accessors, KHR_mesh_quantization,
        # EXT_meshopt_compression, bounds checks, one-line errors; first, so that pygltflib
        # below only ever sees a well-formed document
        self.data = GltfData.open(path, stage="viewer")
        from ..io.gltf_scene import scene_features

        unmodelled = scene_features(self.data)
        if unmodelled:  # the viewer draws each mesh once, at rest: it would draw these wrong
            raise InputError(f"uses {', '.join(unmodelled)}, which the viewer does not draw",
                             stage="viewer", path=str(path),
                             fix="build it with `vegbake build` (which applies them) and view "
                             "the result")
        try:
            if path.suffix.lower() == ".glb":
                self.g = pygltflib.GLTF2().load_binary(str(path))
            else:
                self.g = pygltflib.GLTF2().load(str(path))
        except FileNotFoundError:
            raise InputError("file not found", stage="viewer", path=str(path),
                             fix="check the path (run `vegbake build` first)") from None
        except Exception as exc:
            raise InputError(f"not a readable glTF ({exc})", stage="viewer", path=str(path),
                             fix="pass a .glb written by `vegbake build`") from None
        self.data.refuse_required(GEOMETRY_EXTENSIONS + ("KHR_materials_*", "KHR_texture_transform",
                                                         "EXT_texture_webp",
                                                         "VEGBAKE_*"))

    def view_bytes(self, index: int) -> bytes:
        return self.data.view(index)

    def accessor(self, index: int) -> np.ndarray:
        """Accessor values through the conforming reader (sparse, meshopt, normalized).

        Normalized integers come back as float32 in [0, 1] / [-1, 1]; other integers keep
        their dtype (rows: 65535 means "none" in UNSIGNED_SHORT)."""
        arr = self.data.accessor(index)
        if self.data.json["accessors"][index].get("normalized") and arr.dtype.kind in "iu":
            return normalized_to_float(arr).astype(np.float32)
        return arr

    def image(self, texture_index) -> np.ndarray | None:
        if texture_index is None or self.g.textures is None or texture_index >= len(self.g.textures):
            return None
        tex = self.g.textures[texture_index]
        source = tex.source
        if source is None:  # EXT_texture_webp (vegbake keeps a WebP input as it is)
            source = ((tex.extensions or {}).get("EXT_texture_webp") or {}).get("source")
        if source is None:
            return None
        img = self.g.images[source]
        if img.bufferView is not None:
            data = self.view_bytes(img.bufferView)
        elif img.uri and img.uri.startswith("data:"):
            data = base64.b64decode(img.uri.split(",", 1)[1])
        elif img.uri:
            from ..io.resources import resolve_resource
            from ..io.source import read_bytes

            target = resolve_resource(img.uri, base=self.path.parent, root=self.path.parent,
                                      referrer=self.path, what=f"image {tex.source}",
                                      percent=True, stage="viewer", flag=None)
            if target is None:  # a remote URI: not fetched
                return None
            data = read_bytes(target, stage="viewer")
        else:
            return None
        return decode_image(data, img.mimeType or "")


def _tex_index(info):
    if info is None:
        return None
    if isinstance(info, dict):
        return info.get("index")
    return getattr(info, "index", None)


def _vec(value, n, default):
    if value is None:
        return tuple(default)
    if isinstance(value, (int, float)):
        return tuple([float(value)] * n)
    v = [float(x) for x in value]
    return tuple((v + list(default))[:n])


def _uv_transform(info):
    """The 3 x 3 matrix of a textureInfo's KHR_texture_transform (T R S, as the extension
    defines it), or None."""
    ext = info.get("extensions") if isinstance(info, dict) else getattr(info, "extensions", None)
    t = (ext or {}).get("KHR_texture_transform") if isinstance(ext, dict) else None
    if not isinstance(t, dict):
        return None
    ox, oy = _vec(t.get("offset"), 2, (0.0, 0.0))
    sx, sy = _vec(t.get("scale"), 2, (1.0, 1.0))
    a = float(t.get("rotation", 0.0) or 0.0)
    c, s_ = np.cos(a), np.sin(a)
    tr = np.array([[1, 0, ox], [0, 1, oy], [0, 0, 1]], np.float64)
    rot = np.array([[c, s_, 0], [-s_, c, 0], [0, 0, 1]], np.float64)
    sc = np.diag([sx, sy, 1.0])
    return tr @ rot @ sc


def _material(r: _Reader, index) -> Material:
    if index is None:
        return Material()
    count = len(r.g.materials or [])
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < count:
        raise InputError(f"a primitive's material index {index!r} is out of range (the file has "
                         f"{count} material{'s' * (count != 1)})", stage="viewer",
                         path=str(r.path), fix="re-export the file, or check it with the "
                                               "Khronos glTF validator")
    m = r.g.materials[index]
    out = Material(name=m.name or "")
    pbr = m.pbrMetallicRoughness
    if pbr is not None:
        out.base_color = tuple(pbr.baseColorFactor or (1, 1, 1, 1))
        img = r.image(_tex_index(pbr.baseColorTexture))
        if pbr.baseColorTexture is not None:
            out.uv_transform = _uv_transform(pbr.baseColorTexture)
        if img is not None:
            rgba = np.ones(img.shape[:2] + (4,), np.float32)
            rgba[..., :3] = _srgb_to_linear(img[..., :3]) if img.shape[2] >= 3 else img[..., :1]
            if img.shape[2] in (2, 4):
                rgba[..., 3] = img[..., -1]
            out.albedo = rgba
    if m.normalTexture is not None:
        img = r.image(_tex_index(m.normalTexture))
        if img is not None:
            out.normal = img[..., :3]
        out.normal_scale = float(getattr(m.normalTexture, "scale", 1.0) or 1.0)
    out.alpha_mode = m.alphaMode or "OPAQUE"
    out.alpha_cutoff = float(m.alphaCutoff if m.alphaCutoff is not None else 0.5)
    out.double_sided = bool(m.doubleSided)
    ext = m.extensions or {}
    dt = ext.get("KHR_materials_diffuse_transmission") or {}
    out.leaf = bool(dt) or bool(ext.get("VEGBAKE_leaf"))
    if dt:
        out.translucency_color = _vec(dt.get("diffuseTransmissionColorFactor"), 3, (1, 1, 1))
        if not ext.get("VEGBAKE_leaf"):
            # without the HL2 map the factor is all we know of the intensity
            factor = float(dt.get("diffuseTransmissionFactor", 1.0))
            out.translucency_color = tuple(c * factor for c in out.translucency_color)
        img = r.image(_tex_index(dt.get("diffuseTransmissionColorTexture")))
        if img is not None:
            out.translucency = _srgb_to_linear(img[..., :3])
    leaf = ext.get("VEGBAKE_leaf") or {}
    if leaf:
        _leaf_extension(r, leaf, out)
    return out


def _hl2(r, info):
    img = r.image(_tex_index(info))
    if img is None:
        return None
    return img[..., :3] if img.shape[2] >= 3 else np.repeat(img[..., :1], 3, axis=2)


def _leaf_extension(r: _Reader, leaf: dict, out: Material):
    """``VEGBAKE_leaf``: HL2 maps (front, back), back-side textures, optical parameters."""
    out.hl2 = _hl2(r, leaf.get("hl2Texture"))
    scale = np.asarray(_vec(leaf.get("hl2Scale"), 3, (1, 1, 1)), np.float64)
    bias = np.asarray(_vec(leaf.get("hl2Bias"), 3, (0, 0, 0)), np.float64)
    decode = str(leaf.get("hl2Decode", "coefficient = (code - bias) / scale")).replace(" ", "")
    if "(code-bias)/scale" in decode:
        # the shader computes c = texel * s + b: s = 1 / scale, b = -bias / scale
        safe = np.where(scale == 0, 1.0, scale)
        out.hl2_scale = tuple(float(x) for x in 1.0 / safe)
        out.hl2_bias = tuple(float(x) for x in -bias / safe)
    else:
        out.hl2_scale = tuple(float(x) for x in scale)
        out.hl2_bias = tuple(float(x) for x in bias)
    img = r.image(_tex_index(leaf.get("translucencyTexture")))
    if img is not None:
        out.translucency = _srgb_to_linear(img[..., :3])
    back = leaf.get("back") or {}
    img = r.image(_tex_index(back.get("baseColorTexture")))
    if img is not None:
        out.back_albedo = _srgb_to_linear(img[..., :3])
    img = r.image(_tex_index(back.get("normalTexture")))
    if img is not None:
        out.back_normal = img[..., :3]
    out.back_hl2 = _hl2(r, back.get("hl2Texture"))
    img = r.image(_tex_index(back.get("translucencyTexture")))
    if img is not None:
        out.back_translucency = _srgb_to_linear(img[..., :3])
    if "translucencyColor" in leaf:
        out.translucency_color = _vec(leaf["translucencyColor"], 3, (1, 1, 1))
    optics = leaf.get("optics") or {}
    # shaded translucency (linear) = t(l) * srgb_to_linear(translucency) * translucency_gain
    gain = optics.get("translucency_gain", optics.get("translucencyGain"))
    if gain is not None:
        g = _vec(gain, 3, (1, 1, 1)) if not isinstance(gain, (list, tuple)) or len(gain) != 1 \
            else _vec(gain[0], 3, (1, 1, 1))
        out.translucency_color = tuple(a * b for a, b in zip(out.translucency_color, g))
    mean = optics.get("translucency_color_mean")
    if isinstance(mean, (list, tuple)) and len(mean) == 3:
        out.layer_transmittance = tuple(float(np.clip(v, 0.0, 1.0)) for v in mean)
    for key in ("roughness", "m", "beckmann_m"):
        if isinstance(optics.get(key), (int, float)):
            out.roughness = float(optics[key])
            break
    for key in ("specular_ior", "eta", "ior", "refractive_index"):
        if isinstance(optics.get(key), (int, float)):
            out.eta = float(optics[key])
            break


>>>>>>> 8837277 (Octahedral impostor (#21): views of LOD 0 on a 12x12 hemi-octahedral grid rendered offscreen by the bundled renderer (32-texel tiles, 4x supersampled), colour+coverage and normal+depth atlases, drawn by the viewer as one camera-facing quad blending the 3 nearest views with one parallax step (shaders/wgsl/impostor.wgsl, viewer/impostor.py); VEGBAKE_impostor on the fallback crossed cards (docs/format.md); texel colour from the tone-mapped mean of its subsamples (demo at a view's direction: surface dE00 3.3 -> 0.46, coverage within 0.3 %); rows sway as the LOD-0 bark vertex moving as the tree does at their height, static under half a pixel at the switch height; measure_criteria(viewport=) measures the crop of a real viewport; tests/test_impostor.py)
def load_scene(path) -> Scene:
    """Read a .glb/.gltf written by ``vegbake build`` into a :class:`Scene`."""
    path = Path(path)
    r = _Reader(path)
    g = r.g
    prims = []
    by_mesh = {}
    wind_ext = (g.extensions or {}).get("VEGBAKE_wind")
    placement = _mesh_placement(r, wind_ext)
    for mesh_index, mesh in enumerate(g.meshes or []):
        for i, p in enumerate(mesh.primitives):
            a = p.attributes
            extra = {k: v for k, v in vars(a).items() if k.startswith("_") and v is not None}
            if a.POSITION is None:
                continue
            pos = r.accessor(a.POSITION).astype(np.float32)
            n = len(pos)
            nrm = r.accessor(a.NORMAL).astype(np.float32) if a.NORMAL is not None \
                else np.tile(np.float32([0, 1, 0]), (n, 1))
            uv = r.accessor(a.TEXCOORD_0).astype(np.float32) if a.TEXCOORD_0 is not None \
                else np.zeros((n, 2), np.float32)
            # unsigned SCALAR and each < n, or a one-line error (a float or out-of-range index
            # accessor was cast and drawn)
            idx = r.data.indices({"indices": p.indices}, n).astype(np.uint32)
            mat = read_material(r, p.material)
            if mat.uv_transform is not None:
                m3 = mat.uv_transform
                uv = (uv.astype(np.float64) @ m3[:2, :2].T + m3[:2, 2]).astype(np.float32)
            name = (p.extras or {}).get("name", "") if isinstance(p.extras, dict) else ""
            if not name:
                name = mat.name or (mesh.name or "") + (f"_{i}" if len(mesh.primitives) > 1 else "")
            prim = Primitive(name=name, positions=pos, normals=nrm, uvs=uv, indices=idx,
                             material=mat)
            if a.TANGENT is not None:
                prim.tangents = r.accessor(a.TANGENT).astype(np.float32)
            if a.COLOR_0 is not None:
                prim.colors = r.accessor(a.COLOR_0).astype(np.float32)[:, :3]
            if "_VEGBAKE_AO_BACK" in extra:
                prim.colors_back = r.accessor(extra["_VEGBAKE_AO_BACK"]).astype(np.float32)[:, :3]
            if "_VEGBAKE_WIND_WEIGHTS" in extra:
                prim.weights = _four(r.accessor(extra["_VEGBAKE_WIND_WEIGHTS"]), 0.0)
            if "_VEGBAKE_WIND_ROWS" in extra:
                rows = r.accessor(extra["_VEGBAKE_WIND_ROWS"])
                if rows.dtype == np.uint16:  # 65535 codes "no branch at this level"
                    rows = np.where(rows == 65535, -1.0, rows.astype(np.float64))
                prim.rows = _four(rows, -1.0)
            if "_VEGBAKE_LEAF_PIVOT" in extra:
                prim.pivots = _four(r.accessor(extra["_VEGBAKE_LEAF_PIVOT"]), 0.0)
            # the curve offsets are in the tree's metres (the wind's space, like its parameters),
            # which is where _place maps POSITION: they stay as stored
            if all(f"_VEGBAKE_WIND_CURVE_{c}" in extra for c in "XYZ"):
                prim.curve = np.stack([_curve_column(r, extra[f"_VEGBAKE_WIND_CURVE_{c}"],
                                                     wind_ext) for c in "XYZ"], axis=1)
            imp = (p.extensions or {}).get("VEGBAKE_impostor")
            if isinstance(imp, dict):
                from .impostor import read_impostor

                prim.impostor = read_impostor(imp, r.image)
            _place(prim, placement.get(mesh_index))
            prims.append(prim)
            by_mesh.setdefault(mesh_index, []).append(prim)
    if not prims:
        raise InputError("the file has no mesh primitives", stage="viewer", path=str(path),
                         fix="pass a .glb written by `vegbake build`")
    wind = None
    ext = (g.extensions or {}).get("VEGBAKE_wind")
    if ext:
        try:
            table = r.accessor(ext["branchTable"]).astype(np.float32).reshape(-1, 4)
            noise_info = ext["noiseTexture"]
            if isinstance(noise_info, dict) and noise_info.get("values") is not None:
                # the exact decoded values (a re-encoded PNG could have lost bits)
                size = int(noise_info["size"])
                noise = r.accessor(noise_info["values"]).astype(np.float64)
                noise = noise.reshape(size, size, -1)[..., :3]
            else:
                noise = r.image(_tex_index(noise_info) if isinstance(noise_info, dict) else noise_info)
                if noise is None:
                    raise KeyError("noiseTexture")
                noise = (noise[..., :3].astype(np.float64) * 2.0 - 1.0)
            wind = WindExtension(levels=int(ext.get("levels", 4)), rows=int(ext.get("rows", len(table) // 4)),
                                 branch_table=table, noise=noise, params=dict(ext["parameters"]),
                                 height=float(ext.get("height", 0.0)))
        except (KeyError, IndexError, TypeError) as exc:
            raise InputError(f"VEGBAKE_wind is incomplete (missing {exc})", stage="viewer",
                             path=str(path), fix="re-export with `vegbake build`") from None
    lods, heights = _lod_chain(g, by_mesh)
    if lods:
        prims = lods[0]
    return Scene(primitives=prims, wind=wind, path=str(path), lods=lods, lod_heights=heights)


def _mesh_placement(r: _Reader, wind_ext) -> dict:
    """Per mesh, the matrix from its POSITION space to the viewer's (the tree's metres).

    With ``VEGBAKE_wind`` the wind parameters are in the tree's metres: that is
    ``windSpace`` (identity when absent, as vegbake writes; glTF-Transform's quantize with
    js/gltf-transform/ sets it). Without wind, each mesh's first node world matrix.
    """
    if wind_ext:
        ws = wind_ext.get("windSpace")
        m = np.eye(4) if ws is None else np.asarray(ws, np.float64).reshape(4, 4).T
        return {i: m for i in range(len(r.g.meshes or []))}
    out = {}
    for inst in r.data.mesh_instances():
        out.setdefault(inst.mesh, inst.matrix)
    return out


def _curve_column(r: _Reader, index: int, wind_ext) -> np.ndarray:
    """One ``_VEGBAKE_WIND_CURVE_*`` attribute in metres, (n, 4) float32: in a ``--compact``
    file (the extension has ``curveScale``) the normalised codes are scaled by it per level;
    otherwise the values are metres (FLOAT, or normalised by glTF-Transform's quantize)."""
    col = _four(r.accessor(index), 0.0)
    scale = (wind_ext or {}).get("curveScale")
    if r.g.accessors[index].normalized and scale is not None:
        col = col * np.asarray(_vec(scale, 4, (1, 1, 1, 1)), np.float32)[None, :]
    return col.astype(np.float32)


def _place(prim: Primitive, m) -> None:
    """Apply the affine ``m`` (4, 4) to a primitive's points and directions, in place."""
    if m is None or np.allclose(m, np.eye(4), rtol=0, atol=1e-12):
        return
    lin, off = m[:3, :3], m[:3, 3]
    prim.positions = (prim.positions @ lin.T + off).astype(np.float32)
    nrm = prim.normals @ np.linalg.inv(lin)
    prim.normals = (nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-30)).astype(np.float32)
    if prim.tangents is not None:
        t = prim.tangents[:, :3] @ lin.T
        t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-30)
        prim.tangents = np.concatenate([t, prim.tangents[:, 3:]], axis=1).astype(np.float32)
    if prim.pivots is not None:
        prim.pivots = np.concatenate([prim.pivots[:, :3] @ lin.T + off, prim.pivots[:, 3:]],
                                     axis=1).astype(np.float32)


def _lod_chain(g, by_mesh):
    """Levels of the ``MSFT_lod`` chain on the scene's first node, and their switch heights."""
    nodes = g.nodes or []
    scene = (g.scenes or [None])[g.scene or 0] if g.scenes else None
    root = scene.nodes[0] if scene is not None and scene.nodes else 0
    if root >= len(nodes):
        return [], []
    node = nodes[root]
    ext = (node.extensions or {}).get("MSFT_lod")
    if not ext or node.mesh is None:
        return [], []
    meshes = [node.mesh] + [nodes[i].mesh for i in ext.get("ids", [])
                            if i < len(nodes) and nodes[i].mesh is not None]
    lods = [by_mesh[m] for m in meshes if m in by_mesh]
    extras = node.extras if isinstance(node.extras, dict) else {}
    info = (extras.get("vegbake_lod") or {}).get("levels") or []
    if len(info) == len(lods):
        heights = [float(x["switchHeightPx"]) for x in info]
    else:  # another writer: screen coverage is a fraction of the viewport height
        cov = extras.get("MSFT_screencoverage") or []
        heights = [float("inf")] + [1080.0 * float(c) for c in cov[: len(lods) - 1]]
    return lods, heights


def _four(arr, fill):
    out = np.full((len(arr), 4), fill, np.float32)
    out[:, : arr.shape[1]] = arr[:, :4]
    return out
