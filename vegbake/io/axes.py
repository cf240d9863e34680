"""Up axes: the rotations that bring a signed axis to +Y, and the up axis a tree's geometry shows.

A file's coordinates are turned to vegbake's frame (right handed, +Y up, docs/conventions.md)
by one proper rotation per signed up axis (:data:`ROTATIONS`; ``Z`` is Blender's and 3ds Max's
Z-up, ``(x, y, z) -> (x, z, -y)``).  :func:`detect_up` finds the axis the tree itself points
along, from the stem to the crown:

- with leaves: the **crown** is the leaves' centroid; the **stem base** is the centroid of the
  trunk vertices with the largest product of their distances to the nearest leaf and to the
  crown (the bottom of the stem: leaves hang off twigs, and twigs end at the crown's rim and
  top, so a twig is near a leaf and the stem's middle is near the crown).  Up is the signed axis
  nearest the direction base -> crown.
- one mesh holding both (a PLY): its connected pieces of at most :data:`CARD_VERTICES`
  vertices are the leaf cards, the rest the trunk, then as with leaves.
- without leaves: the vertical is the axis the trunk's area-weighted normals least point
  along (the stem and most limbs are tubes standing up: their normals are horizontal), and
  its sign puts the base at the end nearer the thickest trunk (the diameter at a vertex is
  the distance along its inward normal to the tube's other wall, cast with Embree; the stem
  tapers from its base).

Measured on the ez-tree corpus and the example presets: docs/pipeline.md ("Up axis").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ROTATIONS", "AXIS_NAMES", "UpGuess", "detect_up", "rotate", "apply_frame",
           "axis_of_vector",
           "AGREE_COS"]

#: Signed axis name -> (3, 3) proper rotation taking that axis to +Y (row-vector use:
#: ``p @ R.T``).
ROTATIONS = {
    "Y": np.eye(3),
    "Z": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),     # (x, y, z) -> (x, z, -y)
    "-Z": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),    # (x, y, z) -> (x, -z, y)
    "X": np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]]),     # (x, y, z) -> (-y, x, z)
    "-X": np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]]),    # (x, y, z) -> (y, -x, z)
    "-Y": np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]]),   # (x, y, z) -> (x, -y, -z)
}
#: Signed axis names in a fixed order.
AXIS_NAMES = ("Y", "Z", "X", "-Y", "-Z", "-X")
_VECTORS = {"X": (1, 0, 0), "Y": (0, 1, 0), "Z": (0, 0, 1),
            "-X": (-1, 0, 0), "-Y": (0, -1, 0), "-Z": (0, 0, -1)}
#: A detected direction within this cosine of an axis is evident enough to warn about.
AGREE_COS = 0.5
#: Points used at most from each mesh (every k-th: deterministic).
_MAX_POINTS = 20000


@dataclass(frozen=True)
class UpGuess:
    """The up axis the geometry shows.

    Attributes
    ----------
    axis : str
        Signed axis name (``"Y"``, ``"-Z"`` ...) nearest the evident up direction.
    cosine : float
        Cosine between that axis and the evident direction (1: exactly along it).
    direction : (3,) float64
        Unit vector of the evident up direction.
    method : str
        ``"leaves"`` (stem base to crown) or ``"trunk"`` (normals and root ring).
    """

    axis: str
    cosine: float
    direction: np.ndarray
    method: str

    @property
    def evident(self) -> bool:
        return self.cosine >= AGREE_COS


def rotate(v: np.ndarray, axis: str) -> np.ndarray:
    """(n, 3) vectors turned so that ``axis`` becomes +Y (unchanged for ``"Y"``)."""
    if axis == "Y":
        return v
    return apply_frame(v, ROTATIONS[axis])


def apply_frame(v: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """(n, 3) row vectors times ``frame.T``; a signed permutation (every axis frame) is applied
    by moving and negating columns, so values stay exact (no ``-0.0 + 0.0`` sums)."""
    if v.size == 0:
        return v
    frame = np.asarray(frame, np.float64)
    cols = np.argmax(np.abs(frame), axis=1)
    signs = frame[np.arange(3), cols]
    if np.array_equal(np.abs(frame), np.eye(3)[cols]) and len(set(cols.tolist())) == 3:
        return np.stack([v[:, c] if s > 0 else -v[:, c] for c, s in zip(cols, signs)], axis=1)
    return v @ frame.T


def axis_of_vector(d: np.ndarray) -> tuple[str, float]:
    """The signed axis nearest the unit vector ``d`` and the cosine to it."""
    k = int(np.argmax(np.abs(d)))
    name = "XYZ"[k]
    if d[k] < 0:
        name = "-" + name
    return name, float(abs(d[k]))


def _every(points: np.ndarray, limit: int = _MAX_POINTS) -> np.ndarray:
    step = max(1, -(-len(points) // limit))
    return points[::step]


def detect_up(trunk_positions: np.ndarray, trunk_faces: np.ndarray,
              leaf_positions: np.ndarray | None = None) -> UpGuess:
    """The up axis a tree's geometry shows (see the module text for the method).

    Parameters
    ----------
    trunk_positions : (n, 3) float64
    trunk_faces : (t, 3) int64
    leaf_positions : (m, 3) float64, optional

    Returns
    -------
    UpGuess
    """
    if leaf_positions is not None and len(leaf_positions) >= 3:
        return _from_plants(trunk_positions, trunk_faces, leaf_positions)
    split = _split_cards(trunk_positions, trunk_faces)
    if split is not None:  # one mesh of tubes and leaf cards (a PLY): cards are the leaves
        return _from_leaves(*split)
    return _from_trunk(trunk_positions, trunk_faces)


#: A plant holding at least this share of the trunk's vertices votes on the up axis ...
PLANT_SHARE = 0.05
#: ... when there are at least this many such plants.
MIN_PLANTS = 2
#: Overlapping piece pairs examined at most (more: one plant).
_MAX_PAIRS = 20_000_000


def plants(positions: np.ndarray, faces: np.ndarray | None) -> np.ndarray | None:
    """Plant of every trunk vertex, (n,) int64, or None for one plant.

    The trunk's connected pieces (shared vertices), joined where their bounding boxes overlap
    (a branch written as a tube of its own starts inside its parent).  None unless at least
    :data:`MIN_PLANTS` plants hold :data:`PLANT_SHARE` of the vertices or more: a tree with a
    few stray twigs is one plant; a row or a group of copies standing apart is several."""
    if faces is None or len(faces) == 0 or len(positions) < 2:
        return None
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(positions)
    f = np.asarray(faces, np.int64)
    a = np.concatenate([f[:, 0], f[:, 1]])
    b = np.concatenate([f[:, 1], f[:, 2]])
    m, piece = connected_components(coo_matrix((np.ones(len(a), np.int8), (a, b)),
                                               shape=(n, n)), directed=False)
    lo = np.full((m, 3), np.inf)
    hi = np.full((m, 3), -np.inf)
    for k in range(3):
        np.minimum.at(lo[:, k], piece, positions[:, k])
        np.maximum.at(hi[:, k], piece, positions[:, k])
    # sweep along x: the pieces whose x-range starts inside another's, then y and z
    order = np.argsort(lo[:, 0], kind="stable")
    lo, hi = lo[order], hi[order]
    end = np.searchsorted(lo[:, 0], hi[:, 0], side="right")
    count = np.maximum(end - np.arange(1, m + 1), 0)
    if int(count.sum()) > _MAX_PAIRS:
        return None
    i = np.repeat(np.arange(m), count)
    j = i + 1 + (np.arange(len(i)) - np.repeat(np.cumsum(count) - count, count))
    ok = np.all((lo[j, 1:] <= hi[i, 1:]) & (lo[i, 1:] <= hi[j, 1:]), axis=1)
    _, lab = connected_components(coo_matrix((np.ones(int(ok.sum()), np.int8),
                                              (i[ok], j[ok])), shape=(m, m)), directed=False)
    rank = np.empty(m, np.int64)
    rank[order] = np.arange(m)
    plant = lab[rank[piece]]
    size = np.bincount(plant)
    if int((size >= PLANT_SHARE * n).sum()) < MIN_PLANTS:
        return None
    return plant


def _from_plants(trunk: np.ndarray, faces: np.ndarray | None, leaves: np.ndarray) -> UpGuess:
    """:func:`_from_leaves` per plant (:func:`plants`), the directions of the plants that hold
    :data:`PLANT_SHARE` of the trunk or more averaged by their vertex counts; one plant:
    :func:`_from_leaves` of the whole."""
    plant = plants(trunk, faces)
    if plant is None:
        return _from_leaves(trunk, leaves)
    from scipy.spatial import cKDTree

    pick = np.arange(0, len(trunk), max(1, -(-len(trunk) // _MAX_POINTS)))
    _, near = cKDTree(trunk[pick]).query(leaves)
    leaf_plant = plant[pick][near]
    size = np.bincount(plant)
    total = np.zeros(3)
    for p in np.nonzero(size >= PLANT_SHARE * len(trunk))[0]:
        own = leaves[leaf_plant == p]
        if len(own) >= 3:
            total += size[p] * _from_leaves(trunk[plant == p], own).direction
    guess = _stem_to_crown(total)
    return _from_leaves(trunk, leaves) if guess is None else guess


#: A connected piece with at most this many vertices is a leaf card (ez-tree's and our
#: presets' leaves have 4; a tube has rings of 3+ vertices times 2+ rings, usually far more).
CARD_VERTICES = 8


def _split_cards(positions: np.ndarray, faces: np.ndarray):
    """(tube vertices, card vertices) of a mesh that holds both, or None.

    Pieces are connected by shared vertices; cards are pieces of at most
    :data:`CARD_VERTICES` vertices.  None unless there are at least 20 cards and they hold
    under 80 % of the vertices (a mesh of only small pieces has no tubes to go by)."""
    if faces is None or len(faces) < 40:
        return None
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(positions)
    a = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2]])
    b = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0]])
    graph = coo_matrix((np.ones(len(a), np.int8), (a, b)), shape=(n, n))
    count, label = connected_components(graph, directed=False)
    size = np.bincount(label, minlength=count)
    used = np.zeros(n, bool)
    used[faces.reshape(-1)] = True
    card = (size[label] <= CARD_VERTICES) & used
    tube = ~card & used
    n_cards = int(np.count_nonzero((size <= CARD_VERTICES) & (np.bincount(label[used],
                                                                          minlength=count) > 0)))
    if n_cards < 20 or not np.any(tube) or card.sum() >= 0.8 * used.sum():
        return None
    return positions[tube], positions[card]


def _from_leaves(trunk: np.ndarray, leaves: np.ndarray) -> UpGuess:
    from scipy.spatial import cKDTree

    leaf_pts = _every(leaves)
    trunk_pts = _every(trunk)
    crown = leaf_pts.mean(axis=0)
    dist, _ = cKDTree(leaf_pts).query(trunk_pts)
    # far from every leaf (not a twig) and far from the crown's centre (not the stem's
    # middle inside a dense crown): the bottom of the stem
    score = dist * np.linalg.norm(trunk_pts - crown, axis=1)
    far = score >= 0.9 * float(score.max())
    base = trunk_pts[far].mean(axis=0)
    guess = _stem_to_crown(crown - base)
    return _from_trunk(trunk, None) if guess is None else guess


def _stem_to_crown(d: np.ndarray) -> UpGuess | None:
    """The ``"leaves"`` guess along ``d`` (3,), of any length; None for a zero vector."""
    n = float(np.linalg.norm(d))
    if not n > 0:
        return None
    d = d / n
    name, cos = axis_of_vector(d)
    return UpGuess(name, cos, d, "leaves")


def _thickness(trunk: np.ndarray, faces: np.ndarray | None):
    """(points, diameter) of up to 20000 trunk vertices: the distance from each along its
    inward normal (area weighted) to the tube's other wall, by Embree; None without faces or
    Embree, or when no ray hits."""
    if faces is None or len(faces) == 0:
        return None
    try:
        import embreex.mesh_construction as emc
        import embreex.rtcore_scene as rtcs
    except ImportError:  # pragma: no cover - a dependency of the package
        return None
    p = trunk[faces]
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    acc = np.zeros_like(trunk)
    for j in range(3):
        for c in range(3):
            acc[:, c] += np.bincount(faces[:, j], weights=fn[:, c], minlength=len(trunk))
    length = np.linalg.norm(acc, axis=1)
    ok = np.flatnonzero(length > 0)
    ok = ok[::max(1, -(-len(ok) // _MAX_POINTS))]
    if len(ok) == 0:
        return None
    normal = acc[ok] / length[ok, None]
    diag = float(np.linalg.norm(np.ptp(trunk, axis=0)))
    scene = rtcs.EmbreeScene()
    emc.TriangleMesh(scene, np.ascontiguousarray(trunk, np.float32),
                     np.ascontiguousarray(faces, np.int32))
    origins = np.ascontiguousarray(trunk[ok] - normal * (1e-5 * diag), np.float32)
    res = scene.run(origins, np.ascontiguousarray(-normal, np.float32),
                    dists=np.full(len(ok), diag, np.float32), output=1)
    hit = np.asarray(res["geomID"]) >= 0
    if np.count_nonzero(hit) < 20:
        return None
    return trunk[ok][hit], np.asarray(res["tfar"], np.float64)[hit]


def _from_trunk(trunk: np.ndarray, faces: np.ndarray | None) -> UpGuess:
    if faces is not None and len(faces):
        p = trunk[faces]
        fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])  # length = 2 * area
        area = np.linalg.norm(fn, axis=1)
        ok = area > 0
        unit = fn[ok] / area[ok, None]
        along = (area[ok, None] * unit ** 2).sum(axis=0)  # area-weighted sum of n_k^2
        order = np.argsort(along, kind="stable")
        k = int(order[0])
        # evident when the least axis is well below the next (tubes standing up); a flat
        # or isotropic mesh has two alike and no evident vertical
        cos = float(np.clip(1.0 - along[k] / max(float(along[order[1]]), 1e-300), 0.0, 1.0))
    else:
        k = int(np.argmax(np.ptp(trunk, axis=0)))
        cos = 0.0
    t = trunk[:, k]
    lo, hi = float(t.min()), float(t.max())
    thick = _thickness(trunk, faces)
    if thick is not None:
        # the stem is thickest at its base, twigs thin at the top: compare the median
        # diameter in the lowest and highest 15 % of the height
        pts, dia = thick
        q = pts[:, k]
        low, high = dia[q <= lo + 0.15 * (hi - lo)], dia[q >= hi - 0.15 * (hi - lo)]
        a = float(np.median(low)) if len(low) else 0.0
        b = float(np.median(high)) if len(high) else 0.0
        sign = 1.0 if a >= b else -1.0
    else:
        slab = 0.01 * (hi - lo)
        others = [j for j in range(3) if j != k]

        def spread(mask):
            q = trunk[mask][:, others]
            return float(np.sqrt(((q - q.mean(axis=0)) ** 2).sum(axis=1).mean())) if len(q) else 0.0

        sign = 1.0 if spread(t <= lo + slab) >= spread(t >= hi - slab) else -1.0
    d = np.zeros(3)
    d[k] = sign
    name, _ = axis_of_vector(d)
    return UpGuess(name, cos, d, "trunk")
