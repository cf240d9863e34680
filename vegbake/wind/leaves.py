"""Bind leaves to the trunk at their petiole (paper §5.3).

A leaf is a connected component of the (position-welded) leaves mesh: a quad,
crossed quads or a card.  Its petiole is the midpoint of the leaf's edge nearest
the trunk *surface* (for a quad hanging from a twig: its bottom edge).  In a dense
crown a leaf's tip often rests on another twig as well; where several edges of one
leaf come within 10% of the leaf's size of the nearest one, the edge lowest in the
leaf texture (largest glTF v: generators draw the leaf with its stalk at the bottom
of the image) wins.  Distances to the surface are measured to the branch capsules
(skeleton segments with the radius measured at each skeleton point,
``vegbake.geometry.capsules``), which stays right on coarse twigs whose vertices are far
apart.  The leaf is bound to the capsule the petiole is deepest in (signed distance: a
petiole inside a twig, as ez-tree places them on the twig's axis, goes to that twig and not
to a neighbour whose surface happens to be nearer), at the petiole's projection on that
branch's skeleton, and adopts the weights and rows a trunk vertex there would have: the
nearest trunk vertex, made exact.
"""

from __future__ import annotations

import numpy as np

from ..geometry.capsules import Capsules
from ..hierarchy.segment import components, weld
from ..tree import Branches

__all__ = ["bind_leaves", "TOUCH"]

#: An edge within this fraction of the leaf's size of a branch surface touches it.
TOUCH = 0.1
#: On a welded trunk a petiole buried in a branch hangs from the child its leaf lies against
#: when it is within this many of the branch's radii of the child's axis (:func:`_at_child_base`).
CHILD_BASE_REACH = 2.0


def _stalk_corner(leaf, n_leaf, leaf_uv, wid=None):
    """(l,) the vertex of each leaf lowest in its texture (largest glTF v) when it is the only
    one there (a stalk drawn as a corner), else -1; all -1 without UVs.  With ``wid`` (the
    leaves' weld ids), several lowest vertices that weld to one point count as one (blades
    sharing one stalk: Sapling's japanese_maple writes five hexagons on one point, and two
    leaves of neighbouring twigs can share theirs)."""
    out = np.full(n_leaf, -1, np.int64)
    if leaf_uv is None or not len(leaf):
        return out
    v = np.round(leaf_uv[:, 1], 6)
    vmax = np.full(n_leaf, -np.inf)
    np.maximum.at(vmax, leaf, v)
    low = v >= vmax[leaf]
    idx = np.nonzero(low)[0]
    if wid is None:
        cnt = np.bincount(leaf[low], minlength=n_leaf)
    else:  # distinct welded points among each leaf's lowest vertices
        pair = np.unique(leaf[idx] * (int(wid.max()) + 1) + wid[idx])
        cnt = np.bincount(pair // (int(wid.max()) + 1), minlength=n_leaf)
    out[leaf[idx]] = idx
    out[cnt != 1] = -1
    return out


def bind_leaves(leaf_pos, leaf_faces, br: Branches, *, weld_tol: float, rng, leaf_uv=None,
                trunk=None):
    """Leaf components, petiole pivots and the branch point each leaf binds to.

    Parameters
    ----------
    leaf_pos : (n, 3) float
    leaf_faces : (m, 3) int
    br : Branches
    weld_tol : float
        Absolute weld distance for leaf connectivity.
    rng : numpy.random.Generator
        For the per-leaf phases.
    leaf_uv : (n, 2) float, optional
        TEXCOORD_0 (glTF convention), to break ties between touching edges.
    trunk : Mesh, optional
        The trunk surface: on a welded trunk (``br.weld_dist`` set) a petiole outside every
        capsule binds to the piece whose surface is nearest (:func:`_on_welded_surface`).

    Returns
    -------
    leaf_of_vertex : (n,) int64
    pivot : (l, 3) float64
        Petiole point per leaf.
    branch : (l,) int64
        Branch each leaf is bound to.
    s : (l,) float64
        Arc length of the petiole's projection on that branch.
    phase : (l,) float64
        Per-leaf phase in [0, 1).
    clearance : (l,) float64
        Petiole distance to the branch surface.
    """
    wid = weld(leaf_pos, weld_tol)
    n_leaf, leaf = components(wid, leaf_faces)
    edges = np.concatenate([leaf_faces[:, [0, 1]], leaf_faces[:, [1, 2]], leaf_faces[:, [2, 0]]])
    mid = 0.5 * (leaf_pos[edges[:, 0]] + leaf_pos[edges[:, 1]])
    caps = Capsules.from_branches(br)
    # an edge shared by two triangles (a quad's diagonal) has one midpoint: query it once;
    # the petiole is one of these midpoints, so its signed binding comes from the same search
    pair = np.sort(edges, axis=1)
    _, once, again = np.unique(pair[:, 0] * len(leaf_pos) + pair[:, 1], return_index=True,
                               return_inverse=True)
    again = again.reshape(-1)
    near, inside = caps.nearest_surfaces(mid[once], signed=(False, True))
    d = near[0][again]
    owner = leaf[edges[:, 0]]
    bmin = np.full((n_leaf, 3), np.inf)
    bmax = np.full((n_leaf, 3), -np.inf)
    for i in range(3):
        np.minimum.at(bmin[:, i], leaf, leaf_pos[:, i])
        np.maximum.at(bmax[:, i], leaf, leaf_pos[:, i])
    size = np.linalg.norm(bmax - bmin, axis=1)
    dmin = np.full(n_leaf, np.inf)
    np.minimum.at(dmin, owner, d)
    touching = d <= dmin[owner] + TOUCH * size[owner]
    if leaf_uv is None:
        v = np.zeros(len(d))
    else:
        v = 0.5 * (leaf_uv[edges[:, 0], 1] + leaf_uv[edges[:, 1], 1])
    # per leaf: among the touching edges the lowest in the texture, then the nearest
    order = np.lexsort((np.arange(len(d)), d, -np.round(v, 6), ~touching, owner))
    first = np.r_[True, owner[order][1:] != owner[order][:-1]]
    best = np.full(n_leaf, -1, np.int64)
    best[owner[order][first]] = order[first]
    pivot = mid[best]
    clearance, branch, s, _ = (x[again[best]] for x in inside)
    # a leaf whose stalk is a corner (Sapling's hexagonal leaves start at one vertex on the
    # twig's axis, at the bottom of the leaf image) has no edge midpoint on the twig's axis:
    # when the leaf has one lowest vertex in the texture and it is inside a branch, that
    # vertex is the petiole.  (Any corner deepest in a branch was tried: a leaf tip resting on
    # another twig, 16 of the bush preset's 1074 leaves; only where no midpoint was inside a
    # branch: Sapling douglas_fir s1 at 2 levels 98.4 % of leaves right, 99.4 % so.)
    vbest = _stalk_corner(leaf, n_leaf, leaf_uv, wid)
    cand = np.nonzero(vbest >= 0)[0]
    if len(cand):
        vc, vb, vs, _ = caps.nearest_surface(leaf_pos[vbest[cand]], signed=True)
        # inside, or on the axis where a twig's tube closes to a point (Sapling's closed tips:
        # douglas_fir hangs a leaf on every twig's tip point, radius 0 there)
        inner = vc <= weld_tol
        k = cand[inner]
        if len(k):
            pivot = pivot.copy()
            pivot[k] = leaf_pos[vbest[k]]
            clearance, branch, s = clearance.copy(), branch.copy(), s.copy()
            clearance[k], branch[k], s[k] = vc[inner], vb[inner], vs[inner]
    if trunk is not None and br.weld_dist is not None and len(trunk.faces):
        centre = np.stack([np.bincount(leaf, weights=leaf_pos[:, i], minlength=n_leaf)
                           for i in range(3)], axis=1) / np.maximum(
                               np.bincount(leaf, minlength=n_leaf), 1)[:, None]
        branch, s = _at_child_base(pivot, centre, branch, s, clearance, br, caps)
        branch, s, clearance = _on_welded_surface(pivot, branch, s, clearance, br, trunk)
    clearance = np.maximum(clearance, 0.0)
    phase = rng.random(n_leaf)
    return leaf, pivot, branch, s, phase, clearance


def _project(pivot, b, br: Branches):
    """Distance of each point to branch ``b``'s skeleton, the radius and arc length there.

    Returns
    -------
    dist, radius, s : (q,) float64
    """
    from ..geometry.capsules import segment_distance

    pts = br.skeleton[b]                                           # (q, k, 3)
    dist, t = segment_distance(pivot[:, None, :], pts[:, :-1], pts[:, 1:])
    j = np.argmin(dist, axis=1)
    r = np.arange(len(b))
    tj = t[r, j]
    cum = br.skeleton_s[b]
    if br.skeleton_r is not None:
        rad = br.skeleton_r[b]
    else:                                   # as Capsules.from_branches: linear in arc length
        rad = br.radius[b, None] + (br.radius_tip - br.radius)[b, None] * (
            cum / np.maximum(br.length[b], 1e-12)[:, None])
    return (dist[r, j], rad[r, j] + tj * (rad[r, j + 1] - rad[r, j]),
            cum[r, j] + tj * (cum[r, j + 1] - cum[r, j]))


def _at_child_base(pivot, centre, branch, s, clearance, br: Branches, caps):
    """Rebind the petioles buried in a branch beside a child's base to that child.

    Generators start a twig on its parent's axis and grow leaves from its first ring (ez-tree
    Pine's limbs and Ash's twigs), so a petiole can lie inside the parent's tube, on the
    twig's axis.  A separate twig's capsule starts there; a welded piece's skeleton starts
    where its own level sets, followed back, meet the parent's axis, which on ez-tree Pine
    Small missed the generator's start by 8 cm beside a 3 cm limb: the petiole, a tenth of
    the trunk's radius from its axis, stayed deepest in the trunk.  The leaf says which
    branch it grows from: a petiole inside its branch's capsule whose leaf (the mean of its
    vertices) lies nearest a child of that branch (the signed capsule distance), within
    :data:`CHILD_BASE_REACH` of the branch's radii of the child's axis, hangs from the child
    (measured on ez-tree Ash Small seeds 1 and 2, Pine Small seed 1: the petioles this moved
    to a wrong child were 9.8-42 radii from its axis, those it moved right 0.05-1.9).

    Returns
    -------
    branch, s : (l,) arrays
    """
    inside = np.nonzero(clearance <= 0)[0]
    if not len(inside):
        return branch, s
    _, near, _, _ = caps.nearest_surface(centre[inside], signed=True)
    kid = br.parent[near] == branch[inside]
    i, c = inside[kid], near[kid]
    if not len(i):
        return branch, s
    d_c, _, s_c = _project(pivot[i], c, br)
    _, r_p, _ = _project(pivot[i], branch[i], br)
    ok = d_c <= CHILD_BASE_REACH * r_p
    branch, s = branch.copy(), s.copy()
    branch[i[ok]] = c[ok]
    s[i[ok]] = s_c[ok]
    return branch, s


def _on_welded_surface(pivot, branch, s, clearance, br: Branches, trunk):
    """Rebind the petioles outside every capsule to the piece of the nearest trunk triangle.

    A welded piece's skeleton comes from level sets that leave its parent slanted, so near
    its base it can run a few radii off the twig's own axis (ash_small_s1: 0.25 m beside a
    0.06 m twig), and a petiole on that axis then lies in no capsule and went to the thick
    parent's surface.  The cut surface itself says which piece the petiole is on: the piece
    of the nearest triangle (a triangle on a cut spans two pieces: the child's, below); the
    arc length is the petiole's projection on that piece's skeleton, the clearance its
    distance from the surface.

    Returns
    -------
    branch, s, clearance : (l,) arrays
    """
    from ..geometry.triangles import nearest_triangle

    out = np.nonzero(clearance > 0)[0]
    if not len(out):
        return branch, s, clearance
    d, f, q = nearest_triangle(pivot[out], trunk.positions, trunk.faces, k=16)
    corners = trunk.faces[f]                                       # (o, 3)
    cd = np.linalg.norm(trunk.positions[corners] - q[:, None, :], axis=-1)
    # a triangle on a cut spans the parent's and the child's pieces: it is the child's base
    # (the cut runs along the parent's surface), so the deepest corner's piece, then the
    # corner nearest the closest point (the nearest corner alone: oak_small leaves 0.69, 0.87 so)
    vbc = br.vertex_branch[corners]
    near_rank = np.argsort(np.argsort(-cd, axis=1, kind="stable"), axis=1, kind="stable")
    piece = vbc[np.arange(len(out)), np.argmax(br.level[vbc] * 4 + near_rank, axis=1)]
    move = np.nonzero(piece != branch[out])[0]
    if not len(move):
        return branch, s, clearance
    i, b = out[move], piece[move]
    branch, s, clearance = branch.copy(), s.copy(), clearance.copy()
    branch[i] = b
    s[i] = _project(pivot[i], b, br)[2]
    clearance[i] = d[move]
    return branch, s, clearance
