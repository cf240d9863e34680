"""What a frame of the viewer depends on besides the scene and the camera: the options and
the render targets' formats."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import OptionsError

__all__ = ["RenderOptions", "WIND_PATHS", "IDS"]

WIND_PATHS = ("compute", "vertex")
HDR_FORMAT = "rgba16float"
DEPTH_FORMAT = "depth32float"
LDR_FORMAT = "rgba8unorm"
ID_FORMAT = "r8uint"
LAYER_FORMAT = "rgba16float"
LAYER_SLICES = 8
#: The leaves' first and last light depth per texel (deep opacity maps' depth map): the light
#: depth over the leaves' range u = (z - z0) / (z1 - z0) in r and -u in g, and the first
#: leaf's far depth over its texel in b (the first-leaf test, docs/translucency.md s22),
#: min-blended.
FRONT_FORMAT = "rgba16float"
#: Values of the id target (``Renderer.ids``): what each pixel shows.
IDS = {"sky": 0, "ground": 1, "bark": 2, "leaves": 3}
GROUND_RADIUS = 20000.0          # metres: far enough for the haze to hide its edge
SUN_DISC_RADIUS = 0.5            # degrees (the true sun's is 0.27: drawn larger to read on screen)
SUN_DISC_GAIN = 20.0             # disc radiance = sun irradiance x gain (tone-mapped to white)
SHAFT_STRENGTH = 0.2             # light shafts added to the HDR frame: strength x shafts.wgsl


@dataclass(frozen=True)
class RenderOptions:
    """Everything a frame depends on besides the scene and the camera."""

    width: int = 1024
    height: int = 768
    time: float = 0.0
    sun_elevation: float = 30.0       # degrees
    sun_azimuth: float = 200.0        # degrees about +Y (0 along +X, 90 along -Z)
    turbidity: float = 3.0
    translucency: bool = True
    shadows: bool = True
    specular: bool = True
    wind: bool = True
    wind_path: str = "compute"
    shadow_size: int = 4096
    layer_size: int = 1024            # leaf-layer map (translucent shadow), texels per side
    haze: float = 1.5e-3              # aerial-perspective extinction per metre (0: none)
    sun_disc: bool = True
    bloom: float = 0.12
    bloom_threshold: float = 1.5
    key: float | None = None          # Reinhard's a; None: automatic (exposure.auto_key)
    light_shafts: bool = True
    sky_light: bool = True            # leaves lit by the sky's irradiance facing them
    sky_transmission: bool = True     # and by the sky's light through them (translucency on;
                                      # Cycles agrees with it on, docs/translucency.md §11)
    hashed_alpha: bool = False        # distant leaves: hashed alpha test on coverage mips
                                      # (docs/translucency.md §13; fixed when the renderer is made)
    bounce: bool = True               # light scattered once between leaves (_VEGBAKE_BOUNCE;
                                      # docs/translucency.md §12)
    layer_transmission: bool = True   # the sun through leaf layers at their transmittance
                                      # (translucency on only: off, leaves are opaque to it, §21);
                                      # off: each layer blocks it (a path tracer's direct light)
    deep_layers: bool = True          # leaf-layer slices from each texel's first leaf (deep
                                      # opacity maps, docs/translucency.md §17); off: from the
                                      # crown's nearest leaf, evenly (as before)
    layer_texel_range: bool = True    # the slices share the texel's own leaves' light depth,
                                      # first to last (at least 1/16 of the crown's); off: the
                                      # crown's (deep_layers only)
    layer_growth: float = 1.0         # slice k spans [(k/8)^g, ((k+1)/8)^g] of that range
    layer_full_alpha: bool = True     # the sun's passes test leaf alpha at level 0 (each texel a
                                      # ray; docs/translucency.md s18); off: the implicit mip
    leaf_cover: bool = True           # a leaf is lit where it is the first from the sun and
                                      # behind at least one layer where a leaf is in front of
                                      # it (deep_layers only; docs/translucency.md s22)
    leaf_front_size: int = 1024       # the first-leaf map (leaf_cover's test, the slices'
                                      # start), texels per side; at least layer_size (2048:
                                      # closer to a ray cast, 1.7x the frame on lavapipe, s22)
    exposure: str = "rest"            # "rest": Lbar of the rest pose, fixed; "frame": per frame
    ground: bool = True
    strength_scale: float = 1.0
    resolve: int = 1                  # the frame is box filtered by this many pixels per side
                                      # (supersampling, as MSAA's samples): the impostor's
                                      # alpha to coverage spreads its coverage over each such
                                      # block (up to 4; impostor.wgsl); 1: its noise test

    def __post_init__(self):
        if self.wind_path not in WIND_PATHS:
            raise OptionsError(f"wind path {self.wind_path!r} is invalid, it must be one of "
                               f"{WIND_PATHS}", stage="viewer", fix="pass --wind-path compute")
        if self.exposure not in ("rest", "frame"):
            raise OptionsError(f"exposure {self.exposure!r} is invalid, it must be rest or frame",
                               stage="viewer")
        if self.width < 8 or self.height < 8 or self.width > 8192 or self.height > 8192:
            raise OptionsError(f"size {self.width}x{self.height} is invalid (8..8192)",
                               stage="viewer", fix="pass --size 1024x768")
        if self.shadow_size < 16 or self.shadow_size > 8192:
            raise OptionsError(f"shadow size {self.shadow_size} is invalid (16..8192)",
                               stage="viewer", fix="pass --shadow-size 4096")
        if self.layer_size < 16 or self.layer_size > 4096:
            raise OptionsError(f"leaf-layer map size {self.layer_size} is invalid (16..4096)",
                               stage="viewer", fix="pass --layer-size 1024")
        if not (1 <= self.resolve <= 16):
            raise OptionsError(f"resolve block {self.resolve} is invalid (1..16)",
                               stage="viewer", fix="pass resolve=4 for 4x supersampled frames")
        if not (1.0 <= self.layer_growth <= 4.0):
            raise OptionsError(f"layer growth {self.layer_growth} is invalid, it must be in "
                               f"[1, 4]", stage="viewer", fix="pass layer_growth=2")
        if not (0.0 <= self.haze < 1.0):
            raise OptionsError(f"haze {self.haze} is invalid, it must be in [0, 1) per metre",
                               stage="viewer", fix="pass --haze 0.0015")


#: The default eye height over the tree height: a person's 1.6 m eye before a 5 m tree, the
