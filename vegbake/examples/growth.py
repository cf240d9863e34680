"""The example generator: stems, side branches with collision checks, leaves, and the ground
truth beside the mesh (the geometry rules are in the package docstring)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ..tree import Mesh, Tree
from .branches import (RETRIES, _Batch, _centre_lines, _collisions, _concat, _perpendicular,
                       _sample, _tubes, _uniform)
from .foliage import _leaves
from .presets import STAGE, LevelSpec, StemSpec, _preset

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
#: The golden angle, radians: azimuth step between consecutive side branches.
GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))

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
