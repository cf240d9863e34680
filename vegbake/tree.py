"""The tree document that flows through the pipeline.

Every stage takes a :class:`Tree` and returns a new one (``dataclasses.replace``);
nothing is mutated in place.  Conventions (see ``docs/conventions.md``): glTF
frames (right handed, +Y up, metres), last axis is the vector, float64 during
processing, float32 on export.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["Mesh", "Branches", "WindData", "Tree", "MAX_LEVELS"]

#: Hierarchy levels that carry unique wind data (paper §5.1.2); deeper twigs inherit.
MAX_LEVELS = 4


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh with per-vertex attributes.

    Attributes
    ----------
    positions : (n, 3) float64
    normals : (n, 3) float64
        Unit vertex normals.
    uvs : (n, 2) float64
        TEXCOORD_0, glTF convention (v down from the image top).
    faces : (m, 3) int64
    name : str
        Object name in the source file.
    material : str
        Material name in the source file ("" if none).
    tangents : (n, 4) float64 or None
        Tangents to export as they are (a LOD level carries LOD 0's); None: from UVs.
    face_material : (m,) int64 or None
        Per face, its index in :attr:`Tree.materials` (several materials give several
        primitives that share the vertices); None: every face has the mesh's one material
        (``Tree.materials`` entry named ``material``, or vegbake's fallback).
    """

    positions: np.ndarray
    normals: np.ndarray
    uvs: np.ndarray
    faces: np.ndarray
    name: str = ""
    material: str = ""
    tangents: np.ndarray | None = None
    face_material: np.ndarray | None = None

    @property
    def n_vertices(self) -> int:
        return int(len(self.positions))

    @property
    def n_faces(self) -> int:
        return int(len(self.faces))


@dataclass(frozen=True, eq=False)
class Branches:
    """Segmented trunk: one row per branch (a connected segment of the trunk mesh).

    Branches are sorted by base diameter, largest first, so a parent always has a
    smaller index than its child (no cycles by construction).

    Attributes
    ----------
    vertex_branch : (n_trunk,) int64
        Branch of each trunk vertex.
    base, tip : (b, 3) float64
        Skeleton end points; ``base`` is where the branch attaches.
    axis : (b, 3) float64
        Unit direction from base to tip.
    length : (b,) float64
        Skeleton arc length.
    radius : (b,) float64
        Cross-section radius at the base.
    radius_tip : (b,) float64
        Cross-section radius at the tip.
    parent : (b,) int64
        Parent branch, -1 for a root (a stem).
    level : (b,) int64
        0 for stems; a side branch is its parent's level + 1, a continuation keeps
        its parent's level.
    continuation : (b,) bool
        The branch continues its parent from the parent's tip (a chained stem).
    attach_s : (b,) float64
        Arc length along the parent's skeleton where the branch attaches (0 for roots).
    vertex_s : (n_trunk,) float64
        Arc length of each trunk vertex's projection on its branch's skeleton,
        measured from the base.
    skeleton : (b, k, 3) float64
        Skeleton polyline per branch, padded by repeating the last point.
    skeleton_s : (b, k) float64
        Arc length at each skeleton point.
    orphans : int
        Twigs that touched nothing and were attached to the nearest branch.
    skeleton_r : (b, k) float64 or None
        Cross-section radius at each skeleton point.
    orphan : (b,) bool or None
        The branch touched nothing and hangs from its nearest branch.
    ambiguous : (b,) bool or None
        Another candidate parent was within tolerance of the chosen one.
    alternative : (b,) int64 or None
        The best other candidate parent (-1 if none).
    weld_dist : (n_trunk,) float64 or None
        Geodesic distance of each trunk vertex from the cut where its branch was cut from
        its parent's welded surface (inf: not near a cut; None: no welded trunk).  The wind
        stage blends the weights across the cut with it (``wind/weld_blend.py``).
    weld_parent_s : (n_trunk,) float64 or None
        For a vertex near a weld cut, its arc length on its branch's parent's skeleton
        (projected as the parent's own vertices are); NaN elsewhere.
    """

    vertex_branch: np.ndarray
    base: np.ndarray
    tip: np.ndarray
    axis: np.ndarray
    length: np.ndarray
    radius: np.ndarray
    radius_tip: np.ndarray
    parent: np.ndarray
    level: np.ndarray
    continuation: np.ndarray
    attach_s: np.ndarray
    vertex_s: np.ndarray
    skeleton: np.ndarray
    skeleton_s: np.ndarray
    orphans: int = 0
    skeleton_r: np.ndarray | None = None
    orphan: np.ndarray | None = None
    ambiguous: np.ndarray | None = None
    alternative: np.ndarray | None = None
    weld_dist: np.ndarray | None = None
    weld_parent_s: np.ndarray | None = None

    @property
    def n_branches(self) -> int:
        return int(len(self.base))

    @property
    def n_levels(self) -> int:
        return int(self.level.max()) + 1 if len(self.level) else 0


@dataclass(frozen=True, eq=False)
class WindData:
    """Per-vertex and per-branch wind data (paper §5.1.2, §5.1.3, §5.3).

    Branch "data rows" are the branches of level < 4 (deeper twigs inherit their
    level-3 ancestor's row), ordered by level, then by branch index.

    Attributes
    ----------
    levels : int
        Hierarchy levels that carry data (1..4).
    row_of_branch : (b,) int64
        Data row of each branch, -1 for deeper twigs.
    weights : (n_trunk, 4) float32
        Weight per level in [0, 1]; 0 past the vertex's own level.
    rows : (n_trunk, 4) int64
        Data row per level (the ancestor chain), -1 where the vertex has no branch
        at that level.
    leaf_weights : (n_leaf, 4) float32
    leaf_rows : (n_leaf, 4) int64
    leaf_pivot : (n_leaf, 4) float32
        Petiole point (xyz) and per-leaf phase (w) for each leaf vertex.
    leaf_branch : (n_leaves,) int64
        Branch each leaf (connected component of the leaves mesh) is bound to.
    leaf_of_vertex : (n_leaf,) int64
        Leaf component of each leaf vertex.
    phase : (r,) float32
        Per data row, in [0, 1).
    up, right : (r, 3) float32
        Orthonormal branch frame perpendicular to the axis.
    table : (r, 16) float32
        The 64-byte branch record (layout in docs/format.md).
    packed : (r, 4) float32
        The one-fetch-per-level record the shaders read.
    noise : (s, s, 3) uint16
        Tiling 1/f^2 noise; value = q / 65535 * 2 - 1.
    params : dict
        Default artist parameters (absolute units) written to the extension.
    curve : (n_trunk, 4, 3) float32 or None
        Curve offset per level (:mod:`vegbake.wind.curve`): where the centre line leaves the
        straight rod the bend assumes, plus the vertex's place in each level's cross-section;
        None for a file written without them.
    leaf_curve : (n_leaf, 4, 3) float32 or None
        The curve offsets of the twig point each leaf vertex hangs from.
    curve_scale : (4,) float64 or None
        Per level, the scale of the 16-bit steps a ``--compact`` file rounds the offsets to
        (:func:`vegbake.wind.curve.curve_scale`).
    stretch : dict or None
        The wind stage's curve check (docs/wind.md, "Curved branches"): ``strength``,
        ``target``, ``withoutCurve`` (the stretch without the offsets, with
        ``--curve-offsets auto``) and ``curveOffsets`` (whether they are written); the
        extension's ``stretch``.
    """

    levels: int
    row_of_branch: np.ndarray
    weights: np.ndarray
    rows: np.ndarray
    leaf_weights: np.ndarray
    leaf_rows: np.ndarray
    leaf_pivot: np.ndarray
    leaf_branch: np.ndarray
    leaf_of_vertex: np.ndarray
    phase: np.ndarray
    up: np.ndarray
    right: np.ndarray
    table: np.ndarray
    packed: np.ndarray
    noise: np.ndarray
    params: dict = field(default_factory=dict)
    curve: np.ndarray | None = None
    leaf_curve: np.ndarray | None = None
    curve_scale: np.ndarray | None = None
    stretch: dict | None = None


@dataclass(frozen=True, eq=False)
class Tree:
    """The document: what was loaded and everything the stages derived from it.

    Attributes
    ----------
    source : str
        Path of the input file.
    trunk : Mesh
    leaves : Mesh or None
    branches : Branches or None
        Set by the segment/hierarchy stages.
    wind : WindData or None
        Set by the wind stage.
    ao : object or None
        :class:`vegbake.bake.ao.AOResult`, set by the AO bake.
    leaf : object or None
        :class:`vegbake.bake.leafset.LeafBake` (texture set + HL2 maps), set by the HL2 bake.
    meta : dict
        Free-form facts for the report (counts, scale, up axis).
    lods : tuple
        :class:`vegbake.lod.chain.LodLevel` per level of detail, set by the LOD stage
        (empty: one level, the tree itself).
    materials : tuple of :class:`vegbake.materials.Material`
        The input's materials used by the trunk or the leaves (``kind`` says which), in the
        order their primitives are written; ``Mesh.face_material`` indexes it.  Empty: the
        input has none, vegbake's procedural bark and leaf are used.
    leaf_bakes : tuple
        One :class:`vegbake.bake.leafset.LeafBake` per leaves material of ``materials`` (in
        that order), each baked from that material's own texture; ``leaf`` is the first.
    """

    source: str
    trunk: Mesh
    leaves: Mesh | None = None
    branches: Branches | None = None
    wind: WindData | None = None
    ao: Any = None
    leaf: Any = None
    meta: dict = field(default_factory=dict)
    lods: tuple = ()
    materials: tuple = ()
    leaf_bakes: tuple = ()

    def replace(self, **changes) -> "Tree":
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    @property
    def height(self) -> float:
        """Extent along +Y of trunk and leaves, metres."""
        pts = [self.trunk.positions]
        if self.leaves is not None:
            pts.append(self.leaves.positions)
        y = np.concatenate([p[:, 1] for p in pts])
        return float(y.max() - y.min()) if len(y) else 0.0
