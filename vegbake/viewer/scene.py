"""What the viewer draws: the scene read from a vegbake glTF (primitives, materials as
float arrays, the wind extension, the LOD chain)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Material", "Primitive", "WindExtension", "Scene"]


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
    bounce: np.ndarray | None = None            # (n, 2) leaves: inter-leaf bounce, front, back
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
    #: per primitive, 0 (finer) or 1 (coarser level) of a cross-fade (viewer/crossfade.py)
    fade_sides: list | None = None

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
