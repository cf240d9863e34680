"""The points a bake casts from: one per distinct (position, hemisphere) of the tree.

Every trunk vertex and both sides of every leaf vertex is a *slot* of the
result.  Slots at one position looking into one hemisphere see the same AO, so
they share one *point* and its rays: UV-seam twins of the bark, and the back
of one leaf card lying on the front of another (leaves modelled two-sided as
two coincident cards).  Optionally the vertices of a small flat leaf card share
one point at its centre (``share_cards``); measured in docs/accuracy.md, this
costs far more accuracy than it saves on trees whose leaves overlap.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ...tree import Mesh

__all__ = ["sample_points", "BakePoints", "bake_points", "unit", "SHARE_NORMAL_COS", "CARD_RADIUS_FRACTION"]

#: Slots closer than the bias whose axes agree to this cosine share a point.
SHARE_NORMAL_COS = 0.999

#: ``share_cards``: a leaf mesh component counts as a card when every vertex is
#: within this fraction of ``max_distance`` of its centre and the card is flat.
CARD_RADIUS_FRACTION = 0.02


def unit(v: np.ndarray) -> tuple[np.ndarray, int]:
    """Unit vectors; zero or non-finite rows become +Y.  Returns (vectors, bad count)."""
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    bad = ~(np.isfinite(length) & (length > 1e-12))
    out = np.where(bad, np.array([0.0, 1.0, 0.0]), v / np.where(bad, 1.0, length))
    return out, int(bad.sum())


def sample_points(trunk: Mesh, leaves: Mesh | None, bias: float) -> tuple[np.ndarray, np.ndarray]:
    """Ray origins and hemisphere axes of every slot (one per vertex and side).

    Order: trunk vertices, leaf vertices (front), leaf vertices (back).  Origins
    are offset by ``bias`` along the side's axis, so a leaf vertex's back-side
    rays start behind its own quad and never hit it.

    Parameters
    ----------
    trunk : Mesh
    leaves : Mesh or None
    bias : float
        Metres.

    Returns
    -------
    origins : (p, 3) float64
    axes : (p, 3) float64
        Unit hemisphere axes.
    """
    as3 = lambda a: np.asarray(a, dtype=np.float64).reshape(-1, 3)  # noqa: E731
    pos = [as3(trunk.positions)]
    nrm = [unit(as3(trunk.normals))[0]]
    if leaves is not None and leaves.n_vertices:
        front = unit(as3(leaves.normals))[0]
        pos += [as3(leaves.positions), as3(leaves.positions)]
        nrm += [front, -front]
    p = np.concatenate(pos)
    n = np.concatenate(nrm)
    return p + bias * n, n


@dataclass(frozen=True, eq=False)
class BakePoints:
    """Distinct points of a bake and the slot each result comes from.

    Attributes
    ----------
    origins : (q, 3) float64
    axes : (q, 3) float64
    slot_point : (p,) int64
        The point of each slot (slot order of :func:`sample_points`).
    shared_twins : int
        Slots that share a point with an identical slot (same position and axis).
    shared_cards : int
        Leaf slots that share their card's centre point.
    """

    origins: np.ndarray
    axes: np.ndarray
    slot_point: np.ndarray
    shared_twins: int = 0
    shared_cards: int = 0


def bake_points(trunk: Mesh, leaves: Mesh | None, bias: float, *, max_distance: float = 1.0,
                share_cards: bool = False) -> BakePoints:
    """The distinct points to cast from, with the slot-to-point map.

    Parameters
    ----------
    trunk : Mesh
    leaves : Mesh or None
    bias : float
        Metres: origin offset, and the distance under which slots coincide.
    max_distance : float
        Metres (sizes the cards of ``share_cards``).
    share_cards : bool
        Let the vertices of each small flat leaf card share one point per side.

    Returns
    -------
    BakePoints
    """
    origins, axes = sample_points(trunk, leaves, bias)
    p = len(origins)
    slot = np.arange(p)
    n_trunk = trunk.n_vertices
    cards = 0
    if share_cards and leaves is not None and leaves.n_vertices and leaves.n_faces:
        origins, axes, cards = _share_cards(leaves, origins.copy(), axes.copy(), n_trunk, bias, max_distance)
    # slots at one position with one axis: one point (the lowest slot represents it)
    r = max(bias, 1e-12)
    n_leaf = (p - n_trunk) // 2
    if cards or n_leaf == 0:
        surface = origins - bias * axes
        pairs = cKDTree(surface).query_pairs(r=r, output_type="ndarray").reshape(-1, 2)
    else:
        # a leaf vertex's two slots lie at one position: search the vertex positions once and
        # expand each vertex pair to its slot pairs (front-front, back-back and across)
        vertex = np.asarray(origins[:n_trunk + n_leaf] - bias * axes[:n_trunk + n_leaf])
        vp = cKDTree(vertex).query_pairs(r=r, output_type="ndarray").reshape(-1, 2)
        back = lambda v: np.where(v >= n_trunk, v + n_leaf, -1)  # noqa: E731 (-1: a trunk vertex has one slot)
        cand = np.concatenate([np.stack([a, b], axis=1) for a, b in (
            (vp[:, 0], vp[:, 1]), (back(vp[:, 0]), back(vp[:, 1])),
            (vp[:, 0], back(vp[:, 1])), (back(vp[:, 0]), vp[:, 1]))])
        pairs = cand[(cand >= 0).all(axis=1)]
    same = (axes[pairs[:, 0]] * axes[pairs[:, 1]]).sum(axis=1) >= SHARE_NORMAL_COS
    pairs = pairs[same]
    if len(pairs):
        graph = scipy.sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(p, p))
        _, label = connected_components(graph, directed=False)
        first = np.full(label.max() + 1, p, np.int64)
        np.minimum.at(first, label, slot)
        rep = first[label]
    else:
        rep = slot
    keep, slot_point = np.unique(rep, return_inverse=True)
    twins = p - len(keep)
    return BakePoints(origins[keep], axes[keep], slot_point.astype(np.int64), twins - cards, cards)


def _share_cards(leaves: Mesh, origins, axes, n_trunk: int, bias: float, max_distance: float):
    """Move the slots of small flat leaf cards to the card centre (both sides)."""
    pos = np.asarray(leaves.positions, dtype=np.float64)
    nl = len(pos)
    f = np.asarray(leaves.faces, dtype=np.int64).reshape(-1, 3)
    graph = scipy.sparse.coo_matrix((np.ones(2 * len(f)), (np.r_[f[:, 0], f[:, 0]], np.r_[f[:, 1], f[:, 2]])),
                                    shape=(nl, nl))
    k, label = connected_components(graph, directed=False)
    count = np.bincount(label, minlength=k).astype(np.float64)
    front = axes[n_trunk:n_trunk + nl]
    centre = np.zeros((k, 3))
    np.add.at(centre, label, pos)
    centre /= count[:, None]
    normal = np.zeros((k, 3))
    np.add.at(normal, label, front)
    normal = unit(normal)[0]
    radius = np.zeros(k)
    np.maximum.at(radius, label, np.linalg.norm(pos - centre[label], axis=1))
    off_plane = np.zeros(k)
    np.maximum.at(off_plane, label, np.abs(((pos - centre[label]) * normal[label]).sum(axis=1)))
    agree = np.ones(k)
    np.minimum.at(agree, label, (front * normal[label]).sum(axis=1))
    card = (count >= 3) & (radius <= CARD_RADIUS_FRACTION * max_distance) & (off_plane <= bias) & (agree >= 0.99)
    v = np.flatnonzero(card[label])
    c, n = centre[label[v]], normal[label[v]]
    for side, base in ((1.0, n_trunk), (-1.0, n_trunk + nl)):
        origins[base + v] = c + side * bias * n
        axes[base + v] = side * n
    return origins, axes, int(2 * len(v) - 2 * card.sum())
