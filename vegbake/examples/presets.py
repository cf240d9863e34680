"""The example presets: recipes for :func:`vegbake.examples.generate` (stems, side-branch
levels, leaves)."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import OptionsError

STAGE = "example"

# --------------------------------------------------------------------------- presets


@dataclass(frozen=True)
class StemSpec:
    """The stems (level 0).

    Attributes
    ----------
    count : (int, int)
        Number of stems, inclusive range.
    height : (float, float)
        Arc length of a stem (all its chained segments), metres.
    radius : (float, float)
        Base radius, metres.
    taper : float
        Tip radius over base radius, over the whole stem.
    chain : (int, int)
        Segments per stem: 1 is a single tube, more is a chain of continuations.
    sides, rings : int
        Ring vertices (before the seam duplicate) and rings per segment.
    tilt : (float, float)
        Degrees from vertical; several stems lean away from their common centre.
    spread : float
        Several stems: their bases lie within this radius of the origin, metres.
    bend : float
        Gravitropism: direction change towards +Y over the length (negative droops).
    wiggle : float
        Amplitude of the smooth random deviation of the direction.
    """

    count: tuple[int, int] = (1, 1)
    height: tuple[float, float] = (6.0, 7.0)
    radius: tuple[float, float] = (0.18, 0.22)
    taper: float = 0.25
    chain: tuple[int, int] = (1, 1)
    sides: int = 12
    rings: int = 10
    tilt: tuple[float, float] = (0.0, 4.0)
    spread: float = 0.0
    bend: float = 0.05
    wiggle: float = 0.04


@dataclass(frozen=True)
class LevelSpec:
    """Side branches of one level, grown on the branches of the level above.

    Attributes
    ----------
    per_parent : (int, int)
        Children per parent branch, inclusive range (with ``whorl``: whorls per parent).
    attach : (float, float)
        Range of attachment, as fractions of the parent's length (clipped to
        [ATTACH_MIN, ATTACH_MAX]); children are stratified over it.
    angle : (float, float)
        Degrees from the parent's axis at the attachment (within ANGLE_RANGE).
    length : (float, float)
        Length as a fraction of the parent's length (of the whole stem for a chained stem).
    radius : (float, float)
        Base radius as a fraction of the parent's radius at the attachment.
    taper : float
        Tip radius over base radius.
    sides, rings : int
    bend, wiggle : float
        As in :class:`StemSpec`.
    shape : float
        Crown shape: the length is multiplied by ``1 - shape * h``, h the attachment's
        fraction of the whole (chained) parent, so upper branches are shorter.
    whorl : int
        0: one child at each attachment, azimuths stepping by the golden angle.
        n > 0: whorls of n children at the same attachment, evenly spread around.
    """

    per_parent: tuple[int, int]
    attach: tuple[float, float]
    angle: tuple[float, float]
    length: tuple[float, float]
    radius: tuple[float, float]
    taper: float = 0.4
    sides: int = 6
    rings: int = 5
    bend: float = 0.1
    wiggle: float = 0.05
    shape: float = 0.0
    whorl: int = 0


@dataclass(frozen=True)
class LeafSpec:
    """Leaves on the twigs.

    Attributes
    ----------
    levels : tuple of int
        Branch levels that carry leaves (the deepest one or two).
    per_branch : (int, int)
        Leaves per branch (crossed: pairs per branch), inclusive range.
    attach : (float, float)
        Range of petiole positions as fractions of the twig's length.
    size : (float, float)
        Leaf length and width, metres (length along the leaf, from the petiole).
    angle : (float, float)
        Degrees between the leaf and the twig's outward radial direction, towards the tip.
    droop : float
        How much the leaf direction is pulled down (-Y).
    crossed : bool
        Each position gets two quads crossing at 90 degrees about the leaf axis, sharing
        the petiole midpoint (needle sprays); each quad is its own leaf.
    """

    levels: tuple[int, ...]
    per_branch: tuple[int, int]
    attach: tuple[float, float] = (0.3, 1.0)
    size: tuple[float, float] = (0.08, 0.05)
    angle: tuple[float, float] = (25.0, 60.0)
    droop: float = 0.3
    crossed: bool = False


@dataclass(frozen=True)
class Preset:
    """A named recipe for an example tree."""

    name: str
    description: str
    stem: StemSpec
    levels: tuple[LevelSpec, ...]
    leaves: LeafSpec


#: preset name -> recipe.
PRESETS: dict[str, Preset] = {
    "small": Preset(
        name="small",
        description="a fast 3-level sapling for tests (~30 branches, ~200 leaves)",
        stem=StemSpec(height=(2.6, 3.0), radius=(0.05, 0.06), taper=0.15, sides=12, rings=8),
        levels=(
            LevelSpec(per_parent=(5, 6), attach=(0.3, 0.92), angle=(40, 60), length=(0.4, 0.5),
                      radius=(0.35, 0.45), taper=0.35, sides=8, rings=6, bend=0.15, shape=0.3),
            LevelSpec(per_parent=(4, 5), attach=(0.2, 0.85), angle=(35, 60), length=(0.35, 0.45),
                      radius=(0.35, 0.45), taper=0.4, sides=5, rings=5, bend=0.1),
        ),
        leaves=LeafSpec(levels=(2,), per_branch=(8, 9), size=(0.09, 0.05)),
    ),
    "bush": Preset(
        name="bush",
        description="4 stems rising from the ground near each other, 3 levels",
        stem=StemSpec(count=(3, 5), height=(1.4, 1.9), radius=(0.025, 0.035), taper=0.15,
                      sides=12, rings=8, tilt=(8.0, 18.0), spread=0.22, bend=0.1),
        levels=(
            LevelSpec(per_parent=(5, 7), attach=(0.25, 0.92), angle=(35, 55), length=(0.35, 0.45),
                      radius=(0.35, 0.45), taper=0.35, sides=6, rings=6, bend=0.1, shape=0.2),
            LevelSpec(per_parent=(3, 5), attach=(0.2, 0.85), angle=(35, 60), length=(0.35, 0.5),
                      radius=(0.35, 0.45), taper=0.4, sides=4, rings=5, bend=0.05),
        ),
        leaves=LeafSpec(levels=(1, 2), per_branch=(7, 9), size=(0.07, 0.04)),
    ),
    "conifer": Preset(
        name="conifer",
        description="a straight chained stem with whorls of drooping branches and needle sprays",
        stem=StemSpec(height=(7.0, 8.0), radius=(0.13, 0.16), taper=0.08, chain=(3, 5),
                      sides=14, rings=8, tilt=(0.0, 1.0), bend=0.0, wiggle=0.01),
        levels=(
            LevelSpec(per_parent=(2, 2), whorl=5, attach=(0.15, 0.85), angle=(62, 72),
                      length=(0.27, 0.31), radius=(0.25, 0.3), taper=0.3, sides=8, rings=7,
                      bend=-0.45, wiggle=0.03, shape=0.85),
            LevelSpec(per_parent=(4, 6), attach=(0.2, 0.88), angle=(45, 65), length=(0.25, 0.35),
                      radius=(0.35, 0.45), taper=0.4, sides=5, rings=5, bend=-0.2),
        ),
        leaves=LeafSpec(levels=(1, 2), per_branch=(6, 8), attach=(0.3, 1.0), size=(0.11, 0.045),
                        angle=(35, 55), droop=0.15, crossed=True),
    ),
    "demo": Preset(
        name="demo",
        description="a mid-size 4-level tree with a full crown (~550 branches, ~3500 leaves) "
                    "for make demo",
        stem=StemSpec(height=(4.5, 5.0), radius=(0.11, 0.13), taper=0.12, chain=(2, 2),
                      sides=14, rings=8),
        levels=(
            LevelSpec(per_parent=(20, 20), attach=(0.35, 0.92), angle=(40, 60), length=(0.36, 0.44),
                      radius=(0.35, 0.42), taper=0.3, sides=8, rings=8, bend=0.15, shape=0.5),
            LevelSpec(per_parent=(6, 7), attach=(0.15, 0.88), angle=(35, 60), length=(0.35, 0.45),
                      radius=(0.35, 0.45), taper=0.35, sides=6, rings=6, bend=0.05),
            LevelSpec(per_parent=(3, 4), attach=(0.2, 0.85), angle=(35, 60), length=(0.3, 0.4),
                      radius=(0.35, 0.45), taper=0.4, sides=4, rings=5, bend=0.0),
        ),
        leaves=LeafSpec(levels=(3,), per_branch=(8, 9), size=(0.13, 0.075)),
    ),
    "paper": Preset(
        name="paper",
        description="the paper's model size: ~2000 branches, 4 levels, ~70k trunk triangles, "
                    "~12k leaves",
        stem=StemSpec(height=(8.0, 9.0), radius=(0.24, 0.27), taper=0.1, chain=(2, 2),
                      sides=16, rings=12),
        levels=(
            LevelSpec(per_parent=(36, 36), attach=(0.3, 0.92), angle=(40, 60), length=(0.25, 0.31),
                      radius=(0.3, 0.38), taper=0.3, sides=10, rings=10, bend=0.15, shape=0.35),
            LevelSpec(per_parent=(8, 9), attach=(0.15, 0.88), angle=(35, 60), length=(0.35, 0.45),
                      radius=(0.33, 0.42), taper=0.35, sides=6, rings=5, bend=0.05),
            LevelSpec(per_parent=(6, 7), attach=(0.15, 0.88), angle=(35, 60), length=(0.3, 0.4),
                      radius=(0.35, 0.45), taper=0.4, sides=4, rings=5, bend=0.0),
        ),
        leaves=LeafSpec(levels=(3,), per_branch=(7, 8), size=(0.11, 0.06)),
    ),
}


def _preset(name: str) -> Preset:
    if name not in PRESETS:
        raise OptionsError(
            f"preset {name!r} is invalid, it must be one of {', '.join(sorted(PRESETS))}",
            stage=STAGE)
    return PRESETS[name]
