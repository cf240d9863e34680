"""The options of the build stages, in one light module: what ``vegbake build``'s flags fill,
what :class:`vegbake.BuildJob` holds and what a ``vegbake batch`` driver needs to read the
stamps, without importing the stages themselves (scipy, the mesh code: about 0.35 s).

Each class is re-exported by its stage's module (``vegbake.io.load.LoadOptions``,
``vegbake.hierarchy.parents.HierarchyOptions``, ``vegbake.wind.stage.WindOptions``,
``vegbake.lod.chain.LodOptions``); :class:`vegbake.bake.stages.BakeOptions` already lives in a
light module.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .errors import OptionsError
from .wind.params import WindParams

__all__ = ["LoadOptions", "HierarchyOptions", "WindOptions", "LodOptions"]

#: The LOD options' errors name this stage.
LOD_STAGE = "lod"


@dataclass(frozen=True)
class LoadOptions:
    """Options of the load stage.

    Attributes
    ----------
    trunk : str or None
        Exact (case-insensitive) object or material name of the trunk; ``None`` picks
        objects whose name or material contains a :data:`TRUNK_KEYWORDS` word.
    leaves : str or None
        Same for the leaves (:data:`LEAF_KEYWORDS`).  Leaves are optional.
    up_axis : str
        ``"auto"`` (default): the axis the file declares (glTF: +Y; FBX: its GlobalSettings),
        else the one the geometry shows (:func:`vegbake.io.axes.detect_up`).  A signed axis
        (``"Y"``, ``"Z"``, ``"X"``, ``"-Y"``, ``"-Z"``, ``"-X"``) names the up axis of the
        file's own coordinates and wins over the declaration (``Z``:
        ``(x, y, z) -> (x, z, -y)``, :data:`vegbake.io.axes.ROTATIONS`).  Where the chosen
        axis disagrees with the geometry's, a warning names the fix.
    scale : float
        Multiplies positions, after the file's own unit (FBX ``UnitScaleFactor``).
    strict_textures : bool
        A texture a material names that cannot be used (missing, truncated, not an image,
        larger than 16384 on a side) is an error instead of a warning with a fallback.
    allow_outside_resources : bool
        Read and list side files (``.mtl``, textures, glTF buffers and images) outside the
        model's folder (``--allow-outside-resources``; refused otherwise,
        :mod:`vegbake.io.resources`).
    keep_leaf_normals : bool
        Keep leaf vertex normals that lie more than 45 degrees off their card's plane
        (``--keep-leaf-normals``); by default they become the card's own
        (:mod:`vegbake.geometry.cards`).
    """

    trunk: str | None = None
    leaves: str | None = None
    up_axis: str = "auto"
    scale: float = 1.0
    strict_textures: bool = False
    allow_outside_resources: bool = False
    keep_leaf_normals: bool = False

@dataclass(frozen=True)
class HierarchyOptions:
    """Options of the segment/hierarchy stages.

    Attributes
    ----------
    weld_tolerance : float
        Weld distance as a fraction of the trunk's bounding-box diagonal.
    contact : float
        Contact tolerance as a multiple of the child's radius.
    continuation_angle : float
        Degrees; a child at its parent's tip within this angle is a continuation.
    neighbours : int
        Candidate segment samples per end in the k-d tree query.
    ambiguity : float
        A second candidate parent whose contact cost (depth over radius) is within this of
        the chosen one makes the choice ambiguous (reported, not changed).
    """

    weld_tolerance: float = 1e-6
    contact: float = 1.0
    continuation_angle: float = 35.0
    neighbours: int = 48
    ambiguity: float = 0.1


#: Cost of attaching a branch whose ends touch no other branch (an orphan) to its nearest.

@dataclass(frozen=True)
class WindOptions:
    """Options of the wind stage.

    Attributes
    ----------
    noise_size : int
        Side of the tiling noise texture in texels.
    beta : float
        Spectral exponent of the noise (paper: 2).
    params : WindParams
        Default artist parameters written into the extension.
    limit_stretch : bool
        Lower each level's *default* amplitude where its curved branches would otherwise
        stretch by more than :data:`vegbake.wind.stiffness.STRETCH_TARGET` at strength 3
        (:func:`vegbake.wind.stiffness.limit_amplitudes`).
    curve_offsets : {"auto", "on", "off"}
        Write the curve offsets: ``auto`` only where the bend needs them, i.e. where without
        them some branch, or a piece of one between two skeleton points, would stretch by more
        than ``STRETCH_TARGET`` at strength 3 at the amplitudes written (docs/wind.md, "Curved
        branches"); ``on`` always, ``off`` never (the straight-rod bend, smaller files).
    """

    noise_size: int = 128
    beta: float = 2.0
    params: WindParams = field(default_factory=WindParams)
    limit_stretch: bool = True
    curve_offsets: str = "auto"

@dataclass(frozen=True)
class LodOptions:
    """Options of the LOD stage.

    Attributes
    ----------
    levels : int
        Number of levels including LOD 0 (1 = no chain).
    screen_height : float
        Tree height on screen, pixels, at the closest view (LOD 0's switch height).
    viewport_height : float
        Viewport height, pixels, used for ``MSFT_screencoverage`` (a fraction of it).
    ratio : float
        Level k targets ``ratio ** k`` of LOD 0's bark triangles and leaf cards.
    leaf_ratio : float, optional
        The leaf cards' ratio when it differs (None: ``ratio``; 1 keeps every card).
    error_px : float
        Largest bark deviation a level may show at its switch height, pixels (the
        calibrated limit that places the switch: docs/lod.md).
    twig_px : float
        Twigs narrower than this at the switch height are dropped.
    cell_px : float
        Largest leaf cluster side a level may show at its switch height, pixels.
    static_px : float
        A level whose largest sway is below this at its switch height is not animated.
    impostor : bool
        Add a last level, an octahedral impostor with rendered atlases (lod/impostor.py),
        drawn from half the coarsest level's switch height down (the measured chain
        always ends in one).
    twig_leaves : str
        ``"drop"``: a dropped twig takes its leaves (a twig that carries a cluster's kept
        card stays); ``"keep"``: sub-pixel twigs go and their leaves stay where they are.
    coverage : bool
        Calibrate each level's leaf-card scales so that its projected coverage equals LOD
        0's (lod/coverage.py); False: area-preserving scales (the crown over-fills).
    method : str
        Without ``ratio``: ``"measured"`` (the default chain: mesh levels at 55 %, 30 %, ...
        of LOD 0's triangles, bark first (lod/targets.py), the last level the impostor, every
        switch height the largest at which the level passes C1-C4, lod/measured.py) or
        ``"halving"`` (switch heights ``screen_height / 2**k``, geometry from the error
        limits: the chain before #21).
    budget : bool
        ``screen_height`` was given: texture sizes, AO rays and the number of levels follow
        from it (lod/budget.py), except the options named in ``fixed``.
    fixed : tuple of str
        Options the user set (``leaf_size``, ``bark_size``, ``ao_rays``, ``levels``).
    """

    levels: int = 1
    screen_height: float = 1080.0
    ratio: float | None = None
    leaf_ratio: float | None = None
    viewport_height: float = 1080.0
    error_px: float = 0.01
    twig_px: float = 0.5
    cell_px: float = 0.05
    static_px: float = 0.5
    budget: bool = False
    fixed: tuple = ()
    twig_leaves: str = "drop"
    impostor: bool = False
    coverage: bool = True
    method: str = "measured"

    def __post_init__(self):
        if self.method not in ("measured", "halving"):
            raise OptionsError(f"--lod-chain must be measured or halving, got {self.method!r}",
                               stage=LOD_STAGE, fix="pass --lod-chain measured")
        if not 1 <= int(self.levels) <= 8:
            raise OptionsError(f"--lods must be 1..8, got {self.levels}", stage=LOD_STAGE,
                               fix="pass --lods 4")
        if not self.screen_height > 0:
            raise OptionsError(f"--screen-height must be > 0, got {self.screen_height}",
                               stage=LOD_STAGE, fix="pass --screen-height 300")
        if self.twig_leaves not in ("drop", "keep"):
            raise OptionsError(f"--twig-leaves must be drop or keep, got {self.twig_leaves!r}",
                               stage=LOD_STAGE, fix="pass --twig-leaves drop")
        for name in ("ratio", "leaf_ratio"):
            v = getattr(self, name)
            if v is not None and not 0 < v <= 1:
                raise OptionsError(f"--lod-ratio must be in (0, 1], got {v}", stage=LOD_STAGE,
                                   fix="pass --lod-ratio 0.5")
        for name, flag in (("error_px", "--lod-error"), ("cell_px", "--lod-cell"),
                           ("twig_px", "--lod-twig"),
                           ("viewport_height", "--viewport-height")):
            v = getattr(self, name)
            if not (v > 0 and v < float("inf")):
                raise OptionsError(f"{flag} must be a positive number, got {v}", stage=LOD_STAGE,
                                   fix=f"pass {flag} 1")
