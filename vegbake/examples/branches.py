"""The example generator's branch batches: every branch of one level as arrays (centre
lines, ring frames, radii), their capsules and collision test, and their tube meshes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

#: Capsules of unrelated branches must stay apart by (1 + margin) x (sum of radii).
COLLISION_MARGIN = 0.2
#: How many times a colliding branch or a misplaced leaf is re-drawn before it is dropped.
RETRIES = 4

_UP = np.array([0.0, 1.0, 0.0])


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


def _concat(batches: list[_Batch], level: int) -> _Batch:
    """One batch from chain steps with equal ring layouts, in id order."""
    cat = {name: np.concatenate([getattr(b, name) for b in batches])
           for name in ("centre", "tangent", "b1", "radius", "length", "parent", "attach_s",
                        "attach_f", "cont", "s0", "chain_len", "ids")}
    ids = cat.pop("ids")
    out = _Batch(**cat, sides=batches[0].sides, level=level)
    out.ids = ids
    return out
