"""The example generator: stems, side branches with collision checks, leaves, and the ground
truth beside the mesh (the geometry rules are in the package docstring)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ..tree import Mesh, Tree
from .presets import STAGE, LeafSpec, LevelSpec, StemSpec, _preset

#: A side branch's base ring centre is pushed into its parent by this times its base radius.
PUSH_IN = 0.5
#: Side branches attach no closer to the parent's base than this fraction of its length ...
ATTACH_MIN = 0.10
#: ... and no further than this fraction (never in the last 8 %).
ATTACH_MAX = 0.92
#: A child's base radius is below this times the parent's radius at the attachment.
MAX_RADIUS_RATIO = 0.7
#: Allowed angle between a side branch and its parent's axis, degrees.
ANGLE_RANGE = (30.0, 75.0)
#: Capsules of unrelated branches must stay apart by (1 + margin) x (sum of radii).
COLLISION_MARGIN = 0.2
#: How many times a colliding branch or a misplaced leaf is re-drawn before it is dropped.
RETRIES = 4
#: A leaf is kept when the nearest trunk vertex of another branch is this many times
#: farther from its petiole than the nearest vertex of its own twig ...
LEAF_MARGIN = 1.25
#: ... among this many nearest trunk vertices (none of its own among them: re-drawn).
LEAF_NEIGHBOURS = 16
#: The golden angle, radians: azimuth step between consecutive side branches.
GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))

_UP = np.array([0.0, 1.0, 0.0])
#: Ids given to branches being drawn, above every real id.
_TEMP_ID = 1 << 40


# --------------------------------------------------------------------------- the result


@dataclass(frozen=True, eq=False)
class ExampleTree:
    """A generated tree: trunk and leaves meshes plus the ground truth.

    Attributes
    ----------
    preset : str
    seed : int
    trunk : Mesh
        Object ``Trunk``, material ``bark``; branches in id order, each a contiguous run
        of vertices and faces.  UVs in the glTF convention.
    leaves : Mesh
        Object ``Leaves``, material ``leaf``; 4 vertices and 2 faces per leaf, in id order.
    vertex_branch : (n_trunk,) int64
        Branch id of each trunk vertex.
    leaf_branch : (n_leaves,) int64
        Twig of each leaf.
    petiole : (n_leaves, 3) float64
        Petiole midpoint of each leaf (on its twig's surface).
    truth : dict
        The ground truth (module docstring), as written to ``*.truth.json``.
    stats : dict
        How many branches (per level) and leaves were re-drawn or dropped because they
        touched something other than their parent (not written to the files).
    """

    preset: str
    seed: int
    trunk: Mesh
    leaves: Mesh
    vertex_branch: np.ndarray
    leaf_branch: np.ndarray
    petiole: np.ndarray
    truth: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)

    @property
    def n_branches(self) -> int:
        return len(self.truth["branches"])

    @property
    def n_levels(self) -> int:
        return 1 + max((b["level"] for b in self.truth["branches"]), default=-1)

    @property
    def n_leaves(self) -> int:
        return len(self.truth["leaves"])

    def counts(self) -> dict:
        """Counts for reports: branches, levels, trunk vertices/triangles, leaves."""
        return {
            "preset": self.preset,
            "seed": self.seed,
            "branches": self.n_branches,
            "levels": self.n_levels,
            "trunk_vertices": self.trunk.n_vertices,
            "trunk_triangles": self.trunk.n_faces,
            "leaves": self.n_leaves,
            "leaf_triangles": self.leaves.n_faces,
        }

    def to_tree(self) -> Tree:
        """The pipeline document, as if the OBJ had been loaded (without the file's
        6-decimal rounding); ``meta["example"]`` holds :meth:`counts`."""
        return Tree(source=f"<example {self.preset} seed {self.seed}>", trunk=self.trunk,
                    leaves=self.leaves, meta={"example": self.counts()})


# --------------------------------------------------------------------------- geometry helpers


def _normalize(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-300)


def _uniform(rng: np.random.Generator, bounds, size) -> np.ndarray:
    lo, hi = bounds
    return rng.uniform(lo, hi, size)


def _perpendicular(d: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to ``d`` (and to +Y where possible), (n, 3)."""
    ref = np.cross(d, _UP)
    n = np.linalg.norm(ref, axis=-1)
    alt = fallback - np.sum(fallback * d, axis=-1, keepdims=True) * d
    ref = np.where((n > 0.05)[:, None], ref, alt)
    return _normalize(ref)


@dataclass
class _Batch:
    """All branches of one level (or one chain step) with the same ring layout."""

    centre: np.ndarray    # (B, K, 3)
    tangent: np.ndarray   # (B, K, 3)
    b1: np.ndarray        # (B, K, 3) ring frame, perpendicular to the tangent
    radius: np.ndarray    # (B, K)
    length: np.ndarray    # (B,)
    parent: np.ndarray    # (B,) global id, -1 for stems
    attach_s: np.ndarray  # (B,) arc length along the parent
    attach_f: np.ndarray  # (B,) fraction of the parent (sorting key)
    cont: np.ndarray      # (B,) continuation flag
    s0: np.ndarray        # (B,) arc length of the base from the root of its chain
    chain_len: np.ndarray  # (B,) total length of its chain
    sides: int
    level: int
    ids: np.ndarray = None  # (B,) global ids once accepted

    def take(self, keep: np.ndarray) -> "_Batch":
        return _Batch(self.centre[keep], self.tangent[keep], self.b1[keep], self.radius[keep],
                      self.length[keep], self.parent[keep], self.attach_s[keep],
                      self.attach_f[keep], self.cont[keep], self.s0[keep], self.chain_len[keep],
                      self.sides, self.level, None if self.ids is None else self.ids[keep])

    def put(self, where: np.ndarray, other: "_Batch") -> None:
        """Overwrite rows ``where`` with ``other`` (a re-drawn subset)."""
        for name in ("centre", "tangent", "b1", "radius", "length", "parent", "attach_s",
                     "attach_f", "cont", "s0", "chain_len"):
            getattr(self, name)[where] = getattr(other, name)


def _centre_lines(base, d0, ref, length, bend, wiggle, rings, rng):
    """Curved centre lines, vectorised over branches.

    The direction at fraction u of the length is
    ``normalize(d0 + bend u Y + a1 (sin(2 pi q u + p1) - sin p1) e1 + a2 (...) e2)``,
    equal to ``d0`` at the base; the line is integrated with equal steps.

    Returns centre (B, K, 3), tangent (B, K, 3), b1 (B, K, 3).
    """
    b = len(base)
    e1 = ref
    e2 = np.cross(d0, ref)
    amp = wiggle * rng.uniform(0.5, 1.0, (b, 2))
    freq = rng.uniform(0.5, 1.2, (b, 1))
    phase = rng.uniform(0.0, 2.0 * np.pi, (b, 2))
    bend = np.broadcast_to(np.asarray(bend, float), (b,))

    def direction(u):  # u (U,) -> (B, U, 3)
        w1 = amp[:, :1] * (np.sin(2 * np.pi * freq * u + phase[:, :1]) - np.sin(phase[:, :1]))
        w2 = amp[:, 1:] * (np.sin(2 * np.pi * freq * u + phase[:, 1:]) - np.sin(phase[:, 1:]))
        d = (d0[:, None, :] + bend[:, None, None] * u[None, :, None] * _UP
             + w1[..., None] * e1[:, None, :] + w2[..., None] * e2[:, None, :])
        return _normalize(d)

    k = rings
    mids = (np.arange(k - 1) + 0.5) / (k - 1)
    seg_dir = direction(mids)                                  # (B, K-1, 3)
    step = (length / (k - 1))[:, None, None]
    walk = np.cumsum(seg_dir * step, axis=1)
    centre = np.concatenate([base[:, None, :], base[:, None, :] + walk], axis=1)
    ends = direction(np.array([0.0, 1.0]))
    inner = _normalize(seg_dir[:, :-1] + seg_dir[:, 1:])
    tangent = np.concatenate([ends[:, :1], inner, ends[:, 1:]], axis=1)
    b1 = _normalize(ref[:, None, :] - np.sum(ref[:, None, :] * tangent, axis=-1, keepdims=True)
                    * tangent)
    return centre, tangent, b1


def _sample(batch: _Batch, rows: np.ndarray, frac: np.ndarray):
    """Centre, tangent, b1, b2, radius of branches ``rows`` at fractions ``frac``."""
    k = batch.centre.shape[1]
    x = np.clip(frac, 0.0, 1.0) * (k - 1)
    i0 = np.minimum(np.floor(x).astype(np.int64), k - 2)
    w = (x - i0)[:, None]
    c = batch.centre[rows, i0] * (1 - w) + batch.centre[rows, i0 + 1] * w
    t = _normalize(batch.tangent[rows, i0] * (1 - w) + batch.tangent[rows, i0 + 1] * w)
    b1 = batch.b1[rows, i0] * (1 - w) + batch.b1[rows, i0 + 1] * w
    b1 = _normalize(b1 - np.sum(b1 * t, axis=-1, keepdims=True) * t)
    b2 = np.cross(t, b1)
    r = batch.radius[rows, i0] * (1 - w[:, 0]) + batch.radius[rows, i0 + 1] * w[:, 0]
    return c, t, b1, b2, r


# --------------------------------------------------------------------------- growth


def _stems(spec: StemSpec, rng: np.random.Generator) -> list[_Batch]:
    """Level-0 batches, one per chain step (step i holds segment i of every stem)."""
    n = int(rng.integers(spec.count[0], spec.count[1] + 1))
    segs = int(rng.integers(spec.chain[0], spec.chain[1] + 1))
    height = _uniform(rng, spec.height, n)
    r0 = _uniform(rng, spec.radius, n)
    tilt = np.radians(_uniform(rng, spec.tilt, n))
    if n > 1:
        # Bases on a small disc at golden-angle azimuths, leaning away from the centre.
        az = rng.uniform(0, 2 * np.pi) + GOLDEN_ANGLE * np.arange(n)
        rad = spec.spread * np.sqrt((np.arange(n) + 0.5) / n)
        base = np.stack([rad * np.cos(az), np.zeros(n), rad * np.sin(az)], axis=-1)
        lean = az
    else:
        base = np.zeros((1, 3))
        lean = rng.uniform(0, 2 * np.pi, n)
    d0 = np.stack([np.sin(tilt) * np.cos(lean), np.cos(tilt), np.sin(tilt) * np.sin(lean)], -1)
    spin = rng.uniform(0, 2 * np.pi, n)
    fallback = np.stack([np.cos(spin), np.zeros(n), np.sin(spin)], axis=-1)
    ref = _perpendicular(d0, fallback)
    weights = rng.uniform(0.85, 1.15, (n, segs))
    seg_len = height[:, None] * weights / weights.sum(axis=1, keepdims=True)
    starts = np.concatenate([np.zeros((n, 1)), np.cumsum(seg_len, axis=1)], axis=1)

    batches = []
    for i in range(segs):
        length = seg_len[:, i]
        centre, tangent, b1 = _centre_lines(base, d0, ref, length, spec.bend / segs,
                                            spec.wiggle, spec.rings, rng)
        s = starts[:, i, None] + length[:, None] * np.linspace(0, 1, spec.rings)[None]
        radius = r0[:, None] * (1.0 - (1.0 - spec.taper) * s / height[:, None])
        parent = (np.full(n, -1) if i == 0 else batches[-1].ids).astype(np.int64)
        batch = _Batch(centre, tangent, b1, radius, length, parent,
                       attach_s=np.zeros(n) if i == 0 else batches[-1].length.copy(),
                       attach_f=np.zeros(n) if i == 0 else np.ones(n),
                       cont=np.full(n, i > 0), s0=starts[:, i].copy(), chain_len=height.copy(),
                       sides=spec.sides, level=0)
        batch.ids = np.arange(n) + n * i
        batches.append(batch)
        # The next segment continues from this one's tip ring, its ring turned by half a
        # side so that no vertex coincides with one of this ring (welding by position must
        # not merge the segments: each is its own branch).
        base, d0 = centre[:, -1].copy(), tangent[:, -1].copy()
        half = np.pi / spec.sides
        ref = np.cos(half) * b1[:, -1] + np.sin(half) * np.cross(d0, b1[:, -1])
    return batches


def _attach_window(parent: _Batch, spec: LevelSpec):
    """Per parent: the attachment window as fractions of its own length, and its share.

    Without whorls the window is a range of the whole chain (a chained stem is one logical
    branch), so each segment takes the part that falls on it (clipped to [ATTACH_MIN,
    ATTACH_MAX]) and a share of the children in proportion; an unchained parent gets the
    window itself and a share of 1.  With whorls each segment carries its own whorls.
    """
    glo, ghi = max(spec.attach[0], ATTACH_MIN), min(spec.attach[1], ATTACH_MAX)
    if spec.whorl:
        n = len(parent.length)
        return np.full(n, glo), np.full(n, ghi), np.ones(n)
    chain, s0, length = parent.chain_len, parent.s0, parent.length
    lo = np.maximum((glo * chain - s0) / length, ATTACH_MIN)
    hi = np.minimum((ghi * chain - s0) / length, ATTACH_MAX)
    share = np.maximum(hi - lo, 0.0) * length / ((ghi - glo) * chain)
    return lo, hi, share


def _draw_children(parent: _Batch, spec: LevelSpec, rows, index, count, window, rng, level):
    """Side branches on ``parent`` rows ``rows``: child ``index`` of ``count`` on its parent,
    stratified over the attachment ``window`` (lo, hi) of each row."""
    m = len(rows)
    lo, hi = window[0][rows], window[1][rows]
    if spec.whorl:
        slot = index // spec.whorl
        slots = count // spec.whorl
        frac = lo + (hi - lo) * (slot + rng.uniform(0.3, 0.7, m)) / slots
        az = (_parent_phase(parent, rows) + slot * np.pi / spec.whorl
              + 2 * np.pi * (index % spec.whorl) / spec.whorl + rng.uniform(-0.15, 0.15, m))
    else:
        frac = lo + (hi - lo) * (index + rng.uniform(0.15, 0.85, m)) / count
        az = _parent_phase(parent, rows) + GOLDEN_ANGLE * index + rng.uniform(-0.2, 0.2, m)
    frac = np.clip(frac, ATTACH_MIN, ATTACH_MAX)
    c, t, b1, b2, r_parent = _sample(parent, rows, frac)
    radial = np.cos(az)[:, None] * b1 + np.sin(az)[:, None] * b2
    alpha = np.radians(np.clip(_uniform(rng, spec.angle, m), *ANGLE_RANGE))
    d0 = np.cos(alpha)[:, None] * t + np.sin(alpha)[:, None] * radial
    ratio = np.minimum(_uniform(rng, spec.radius, m), 0.65)
    r0 = ratio * r_parent
    base = c + (r_parent - PUSH_IN * r0)[:, None] * radial
    h = (parent.s0[rows] + frac * parent.length[rows]) / parent.chain_len[rows]
    length = _uniform(rng, spec.length, m) * parent.chain_len[rows] * (1.0 - spec.shape * h)
    length = np.maximum(length, 6.0 * r0)
    ref = _perpendicular(d0, b1)
    centre, tangent, fb1 = _centre_lines(base, d0, ref, length, spec.bend, spec.wiggle,
                                         spec.rings, rng)
    radius = r0[:, None] * (1.0 - (1.0 - spec.taper) * np.linspace(0, 1, spec.rings))[None]
    return _Batch(centre, tangent, fb1, radius, length, parent.ids[rows].copy(),
                  attach_s=frac * parent.length[rows], attach_f=frac, cont=np.zeros(m, bool),
                  s0=np.zeros(m), chain_len=length.copy(), sides=spec.sides, level=level)


def _parent_phase(parent: _Batch, rows: np.ndarray) -> np.ndarray:
    """A per-parent azimuth offset derived from the parent id (stable, no RNG state)."""
    return (parent.ids[rows] * 2.6180339887) % (2 * np.pi)


def _capsules(batches: list[_Batch]):
    """Capsule segments: p0, p1 (n, 3), radius (n,), owner id (n,), owner's parent (n,)."""
    p0, p1, rad, owner, parent = [], [], [], [], []
    for b in batches:
        k = b.centre.shape[1]
        p0.append(b.centre[:, :-1].reshape(-1, 3))
        p1.append(b.centre[:, 1:].reshape(-1, 3))
        rad.append(np.maximum(b.radius[:, :-1], b.radius[:, 1:]).ravel())
        owner.append(np.repeat(b.ids, k - 1))
        parent.append(np.repeat(b.parent, k - 1))
    if not batches:
        z = np.zeros((0, 3))
        return z, z, np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64)
    return (np.concatenate(p0), np.concatenate(p1), np.concatenate(rad),
            np.concatenate(owner), np.concatenate(parent))


def _segment_distance(p0, p1, q0, q1):
    """Closest distance between segments p0-p1 and q0-q1, vectorised, (n,)."""
    d1 = p1 - p0
    d2 = q1 - q0
    r = p0 - q0
    a = np.sum(d1 * d1, -1)
    e = np.sum(d2 * d2, -1)
    f = np.sum(d2 * r, -1)
    c = np.sum(d1 * r, -1)
    b = np.sum(d1 * d2, -1)
    denom = a * e - b * b
    ok = denom > 1e-12 * a * e
    s = np.where(ok, np.clip((b * f - c * e) / np.where(ok, denom, 1.0), 0.0, 1.0), 0.0)
    t = (b * s + f) / e
    s = np.where(t < 0, np.clip(-c / a, 0, 1), np.where(t > 1, np.clip((b - c) / a, 0, 1), s))
    t = np.clip(t, 0.0, 1.0)
    diff = p0 + d1 * s[:, None] - (q0 + d2 * t[:, None])
    return np.linalg.norm(diff, axis=-1)


def _collisions(new: _Batch, old: list[_Batch]) -> np.ndarray:
    """Rows of ``new`` whose capsules come too close to a branch other than its parent.

    A branch may touch its own parent and its own children only.  A pair of new branches
    marks the later row, a new branch against an accepted one marks the new one.  Broad
    phase: k-d trees over segment midpoints, binned by extent (factors of 2); narrow phase:
    exact segment-segment distances.  ``new.ids`` may be temporary but must not clash with
    the ids in ``old``.
    """
    np0, np1, nr, nown, npar = _capsules([new])
    op0, op1, orr, oown, opar = _capsules(old)
    nseg = len(np0)
    rows = np.concatenate([np.repeat(np.arange(len(new.length)), new.centre.shape[1] - 1),
                           np.full(len(op0), -1)])
    ap0, ap1 = np.concatenate([np0, op0]), np.concatenate([np1, op1])
    ar = np.concatenate([nr, orr])
    aown, apar = np.concatenate([nown, oown]), np.concatenate([npar, opar])
    mid = 0.5 * (ap0 + ap1)
    ext = 0.5 * np.linalg.norm(ap1 - ap0, axis=-1) + ar
    bins = np.floor(np.log2(ext / ext.min())).astype(np.int64)
    grow = 1.0 + COLLISION_MARGIN
    pair_i, pair_j = [], []
    for bi in np.unique(bins[:nseg]):
        qi = np.flatnonzero(bins[:nseg] == bi)
        tree_q = cKDTree(mid[qi])
        for bj in np.unique(bins):
            aj = np.flatnonzero(bins == bj)
            reach = grow * (ext[qi].max() + ext[aj].max())
            hits = tree_q.sparse_distance_matrix(cKDTree(mid[aj]), reach, output_type="ndarray")
            pair_i.append(qi[hits["i"]])
            pair_j.append(aj[hits["j"]])
    i = np.concatenate(pair_i)
    j = np.concatenate(pair_j)
    unrelated = ((aown[i] != aown[j]) & (apar[i] != aown[j]) & (apar[j] != aown[i]))
    i, j = i[unrelated], j[unrelated]
    dist = _segment_distance(ap0[i], ap1[i], ap0[j], ap1[j])
    hit = dist < grow * (ar[i] + ar[j])
    ri, rj = rows[i[hit]], rows[j[hit]]
    return np.unique(np.where(rj > ri, rj, ri))


def _grow_level(parent: _Batch, spec: LevelSpec, old: list[_Batch], rng: np.random.Generator,
                level: int) -> tuple[_Batch, int, int]:
    """All side branches of one level, re-drawing colliding ones; sorted, ids unset.

    Returns the batch, how many were re-drawn at least once, and how many were dropped.
    """
    lo, hi, share = _attach_window(parent, spec)
    count = rng.integers(spec.per_parent[0], spec.per_parent[1] + 1, len(parent.length))
    count = np.round(count * share).astype(np.int64)
    if spec.whorl:
        count = count * spec.whorl
    rows = np.repeat(np.arange(len(count)), count)
    index = np.arange(len(rows)) - np.repeat(np.cumsum(count) - count, count)
    count = count[rows]
    batch = _draw_children(parent, spec, rows, index, count, (lo, hi), rng, level)
    batch.ids = _TEMP_ID + np.arange(len(rows))
    bad = _collisions(batch, old)
    redrawn = len(bad)
    for _ in range(RETRIES):
        if len(bad) == 0:
            break
        batch.put(bad, _draw_children(parent, spec, rows[bad], index[bad], count[bad], (lo, hi),
                                      rng, level))
        bad = _collisions(batch, old)
    keep = np.ones(len(rows), bool)
    keep[bad] = False
    batch = batch.take(keep)
    order = np.lexsort((batch.attach_f, batch.parent))
    return batch.take(order), redrawn, len(bad)


def _tubes(batch: _Batch, vertex_start: int):
    """Vertices (positions, normals, uvs) and faces of a batch's tubes."""
    b, k = batch.radius.shape
    s = batch.sides
    j = np.arange(s + 1)
    theta = 2 * np.pi * (j % s) / s                     # the seam vertex repeats angle 0
    cos, sin = np.cos(theta), np.sin(theta)
    b2 = np.cross(batch.tangent, batch.b1)
    normal = (cos[None, None, :, None] * batch.b1[:, :, None, :]
              + sin[None, None, :, None] * b2[:, :, None, :])          # (B, K, S+1, 3)
    pos = batch.centre[:, :, None, :] + batch.radius[:, :, None, None] * normal
    circumference = 2 * np.pi * batch.radius[:, 0]
    along = batch.length[:, None] * np.linspace(0, 1, k)[None] / circumference[:, None]
    u = np.broadcast_to((j / s)[None, None, :], (b, k, s + 1))
    v = np.broadcast_to(1.0 - along[:, :, None], (b, k, s + 1))   # glTF: v = 1 - v_obj
    uv = np.stack([u, v], axis=-1)
    # Quad (ring r, vertex c) -> (r, c), (r, c+1), (r+1, c+1), (r+1, c): outward, CCW.
    r, c = np.meshgrid(np.arange(k - 1), np.arange(s), indexing="ij")
    a = r * (s + 1) + c
    quad = np.stack([a, a + 1, a + s + 2, a + s + 1], axis=-1).reshape(-1, 4)
    tri = np.concatenate([quad[:, [0, 1, 2]], quad[:, [0, 2, 3]]], axis=1).reshape(-1, 3)
    per = k * (s + 1)
    offset = vertex_start + per * np.arange(b)
    faces = tri[None] + offset[:, None, None]
    return (pos.reshape(-1, 3), normal.reshape(-1, 3), uv.reshape(-1, 2),
            faces.reshape(-1, 3), len(tri))


def _draw_leaves(twigs: _Batch, rows, index, count, spec: LeafSpec, rng):
    """Petiole points and quads (4 corners) for leaves on ``twigs`` rows."""
    m = len(rows)
    lo, hi = spec.attach
    frac = lo + (hi - lo) * (index + rng.uniform(0.1, 0.9, m)) / count
    c, t, b1, b2, r = _sample(twigs, rows, frac)
    az = rng.uniform(0, 2 * np.pi, m)
    radial = np.cos(az)[:, None] * b1 + np.sin(az)[:, None] * b2
    petiole = c + r[:, None] * radial
    beta = np.radians(_uniform(rng, spec.angle, m))
    d = np.cos(beta)[:, None] * radial + np.sin(beta)[:, None] * t - spec.droop * _UP
    d = _normalize(d)
    side = _perpendicular(d, t)
    roll = rng.uniform(-0.6, 0.6, m)
    other = np.cross(d, side)
    side = np.cos(roll)[:, None] * side + np.sin(roll)[:, None] * other
    normal = np.cross(side, d)
    flip = normal[:, 1] < 0
    side[flip] *= -1
    return petiole, d, side, frac


def _leaf_quads(petiole, d, side, spec: LeafSpec, rng):
    """Corner positions (n, 4, 3), normals (n, 4, 3) of leaf quads."""
    n = len(petiole)
    scale = rng.uniform(0.8, 1.2, n)[:, None]
    length, width = spec.size
    half = 0.5 * width * scale * side
    tip = length * scale * d
    corners = np.stack([petiole - half, petiole + half, petiole + half + tip, petiole - half + tip],
                       axis=1)
    normal = np.broadcast_to(_normalize(np.cross(side, d))[:, None, :], (n, 4, 3))
    return corners, normal


def _leaves(batches: dict, spec: LeafSpec, trunk_tree: cKDTree, vertex_branch, rng):
    """Leaves on the leaf levels; re-draw or drop any whose nearest trunk vertex is not
    on its own twig.

    Returns branch (n,), petiole (n, 3), corners (n, 4, 3), normals (n, 4, 3) and
    ``{"leaves_redrawn", "leaves_dropped"}`` (leaf positions; crossed pairs count once).
    """
    out_branch, out_pet, out_d, out_side, out_key = [], [], [], [], []
    stats = {"leaves_redrawn": 0, "leaves_dropped": 0}
    for level in spec.levels:
        twigs = batches.get(level)
        if twigs is None or len(twigs.length) == 0:
            continue
        count = rng.integers(spec.per_branch[0], spec.per_branch[1] + 1, len(twigs.length))
        rows = np.repeat(np.arange(len(count)), count)
        index = np.arange(len(rows)) - np.repeat(np.cumsum(count) - count, count)
        count = count[rows]
        pet, d, side, frac = _draw_leaves(twigs, rows, index, count, spec, rng)
        own = twigs.ids[rows]

        def misplaced(p, who):
            dist, nearest = trunk_tree.query(p, k=LEAF_NEIGHBOURS)
            own = vertex_branch[nearest] == who[:, None]
            d_own = np.where(own, dist, np.inf).min(axis=1)
            d_other = np.where(own, np.inf, dist).min(axis=1)
            return np.flatnonzero(~(LEAF_MARGIN * d_own < d_other))

        bad = misplaced(pet, own)
        stats["leaves_redrawn"] += len(bad)
        for _ in range(RETRIES):
            if len(bad) == 0:
                break
            p2, d2, s2, f2 = _draw_leaves(twigs, rows[bad], index[bad], count[bad], spec, rng)
            pet[bad], d[bad], side[bad], frac[bad] = p2, d2, s2, f2
            bad = misplaced(pet, own)
        keep = np.ones(len(rows), bool)
        keep[bad] = False
        stats["leaves_dropped"] += len(bad)
        out_branch.append(own[keep])
        out_pet.append(pet[keep])
        out_d.append(d[keep])
        out_side.append(side[keep])
        out_key.append(frac[keep])
    if not out_branch:
        z = np.zeros((0, 3))
        return np.zeros(0, np.int64), z, np.zeros((0, 4, 3)), np.zeros((0, 4, 3)), stats
    branch = np.concatenate(out_branch)
    pet = np.concatenate(out_pet)
    d = np.concatenate(out_d)
    side = np.concatenate(out_side)
    order = np.lexsort((np.concatenate(out_key), branch))
    branch, pet, d, side = branch[order], pet[order], d[order], side[order]
    if spec.crossed:
        # A second quad at 90 degrees about the leaf axis, same petiole midpoint.
        side2 = np.cross(d, side)
        side2[side2[:, 1] < 0] *= -1
        branch = np.repeat(branch, 2)
        pet = np.repeat(pet, 2, axis=0)
        d = np.repeat(d, 2, axis=0)
        side = np.stack([side, side2], axis=1).reshape(-1, 3)
    corners, normals = _leaf_quads(pet, d, side, spec, rng)
    return branch, pet, corners, normals, stats


def generate(preset: str = "small", seed: int = 0) -> ExampleTree:
    """Generate an example tree with its ground truth.

    Parameters
    ----------
    preset : str
        A key of :data:`PRESETS`.
    seed : int
        Seed of the ``numpy.random.default_rng`` that makes every random choice; the same
        preset and seed give identical arrays (and identical files).

    Returns
    -------
    ExampleTree

    Raises
    ------
    OptionsError
        Unknown preset.
    """
    spec = _preset(preset)
    rng = np.random.default_rng(seed)

    # Several stems must not touch each other: draw the set again until they do not.
    for _ in range(4 * RETRIES):
        stems = _concat(_stems(spec.stem, rng), level=0)
        if len(_collisions(stems, [])) == 0:
            break
    else:
        raise AssertionError(f"{STAGE}: preset {preset!r}: stems keep colliding")
    levels = [stems]
    next_id = len(stems.ids)
    stats = {"branches_redrawn": [0], "branches_dropped": [0]}
    for level, lspec in enumerate(spec.levels, start=1):
        batch, redrawn, dropped = _grow_level(levels[-1], lspec, levels, rng, level)
        stats["branches_redrawn"].append(redrawn)
        stats["branches_dropped"].append(dropped)
        batch.ids = next_id + np.arange(len(batch.length))
        next_id += len(batch.ids)
        levels.append(batch)

    # Trunk arrays in id order (the level-0 batch is already in id order).
    pos, nrm, uvs, faces, vb, records = [], [], [], [], [], []
    n_vert = 0
    n_face = 0
    for batch in levels:
        p, n, uv, f, per_branch = _tubes(batch, n_vert)
        per_vertex = len(p) // len(batch.ids)
        pos.append(p)
        nrm.append(n)
        uvs.append(uv)
        faces.append(f)
        vb.append(np.repeat(batch.ids, per_vertex))
        for row, bid in enumerate(batch.ids.tolist()):
            records.append({
                "id": bid,
                "parent": int(batch.parent[row]),
                "level": batch.level,
                "continuation": bool(batch.cont[row]),
                "face_start": n_face + row * per_branch,
                "face_end": n_face + (row + 1) * per_branch,
                "base": _r(batch.centre[row, 0]),
                "tip": _r(batch.centre[row, -1]),
                "base_radius": round(float(batch.radius[row, 0]), 6),
                "length": round(float(batch.length[row]), 6),
                "attach_s": round(float(batch.attach_s[row]), 6),
                "sides": batch.sides,
                "rings": int(batch.centre.shape[1]),
            })
        n_vert += len(p)
        n_face += len(f)
    trunk = Mesh(np.concatenate(pos), np.concatenate(nrm), np.concatenate(uvs),
                 np.concatenate(faces).astype(np.int64), name="Trunk", material="bark")
    vertex_branch = np.concatenate(vb).astype(np.int64)

    by_level = {b.level: b for b in levels}
    branch, petiole, corners, lnormals, leaf_stats = _leaves(
        by_level, spec.leaves, cKDTree(trunk.positions), vertex_branch, rng)
    stats.update(leaf_stats)
    n_leaves = len(branch)
    quad_uv = np.array([[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]])  # glTF: petiole v=1
    leaf_faces = (np.array([[0, 1, 2], [0, 2, 3]])[None] + 4 * np.arange(n_leaves)[:, None, None])
    leaves = Mesh(corners.reshape(-1, 3), np.ascontiguousarray(lnormals).reshape(-1, 3),
                  np.tile(quad_uv, (n_leaves, 1)), leaf_faces.reshape(-1, 3).astype(np.int64),
                  name="Leaves", material="leaf")
    truth = {
        "preset": preset,
        "seed": int(seed),
        "up": "Y",
        "branches": records,
        "leaves": [{"id": i, "branch": b, "face_start": 2 * i, "face_end": 2 * i + 2,
                    "petiole": _r(p)}
                   for i, (b, p) in enumerate(zip(branch.tolist(), petiole))],
    }
    return ExampleTree(preset=preset, seed=int(seed), trunk=trunk, leaves=leaves,
                       vertex_branch=vertex_branch, leaf_branch=branch.astype(np.int64),
                       petiole=petiole, truth=truth, stats=stats)


def _r(v) -> list:
    return [round(float(x), 6) for x in v]


def _concat(batches: list[_Batch], level: int) -> _Batch:
    """One batch from chain steps with equal ring layouts, in id order."""
    cat = {name: np.concatenate([getattr(b, name) for b in batches])
           for name in ("centre", "tangent", "b1", "radius", "length", "parent", "attach_s",
                        "attach_f", "cont", "s0", "chain_len", "ids")}
    ids = cat.pop("ids")
    out = _Batch(**cat, sides=batches[0].sides, level=level)
    out.ids = ids
    return out
