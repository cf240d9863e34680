"""Welded pieces cut from their grandparent: re-hung from the sibling they grow out of.

See :func:`side_of_sibling` (docs/pipeline.md, "Welded trunks", step 9).
"""

from __future__ import annotations

import numpy as np

from .welded import WeldSplit

__all__ = ["side_of_sibling", "SIDE_FOOT", "SIDE_COS", "SIDE_LENGTH", "SIDE_ALONG", "SIDE_TIP"]


#: A cut piece whose foot on its cut parent's axis lies within this many of a sibling's base
#: radii of that sibling's foot ...
SIDE_FOOT = 2.5
#: ... which it leaves at an acute angle (cosine at least this) ...
SIDE_COS = 0.3
#: ... and which it is shorter than, by at least this ratio (siblings of one whorl or node
#: are about as long as each other; a side branch is shorter than the branch it leaves) ...
SIDE_LENGTH = 0.6
#: ... while it runs across or back down the cut parent (cosine with its axis at most this:
#: it does not go the parent's way) ...
SIDE_ALONG = 0.3
#: ... at a side junction: its foot more than this many of the cut parent's base radii
#: before the parent's tip (the fork at a branch's end is the continuation vote's).
SIDE_TIP = 2.0


def side_of_sibling(sk, split: WeldSplit):
    """Hang a piece cut from G from a sibling S it grows out of, at S's base.

    A generator's side branch near the base of S starts on S's axis, inside G's tube where
    S leaves G, so the level sets cut it from G together with S.  Such a piece C is re-hung
    from S when, of C's siblings (cut from G too), S's foot on G's axis lies within
    :data:`SIDE_FOOT` of S's base radii of C's, C is shorter than :data:`SIDE_LENGTH` of S,
    leaves S's way at an acute angle (cosine of the base directions >= :data:`SIDE_COS`) and
    runs across or back down G (cosine with G's axis at its foot <= :data:`SIDE_ALONG`), and
    C's foot lies more than :data:`SIDE_TIP` of G's base radii before G's tip.  Of several
    such S, the nearest; a sibling that is itself re-hung carries none.  (The radius at a
    welded cut is the crotch's, not the branch's: "C thinner than S" is not asked; with it
    the joined ash_large trees' parents were 0.968 / 0.977 / 0.950, without 0.977 / 0.986 /
    0.964, at a 1.6-radii foot test.)

    Parameters
    ----------
    sk : Skeletons
        After :func:`.welded_skeleton.root_on_parent_axis` (point 0 of a cut piece is its foot).

    Returns
    -------
    WeldSplit
        ``cut_parent`` changed where a piece was re-hung (the same object where none was).
    """
    import dataclasses

    from scipy.spatial import cKDTree

    from .skeleton import project_on_polylines

    cp = split.cut_parent
    kids = np.nonzero(cp >= 0)[0]
    if len(kids) < 2:
        return split
    rows = np.arange(len(cp))
    foot = sk.points[:, 0]
    base = sk.points[:, 1]
    d = sk.points[rows, np.minimum(4, sk.count - 1)] - base
    d /= np.maximum(np.linalg.norm(d, axis=1), 1e-30)[:, None]
    # the cut parent's axis direction at each kid's foot
    par = np.maximum(cp, 0)
    sp, _, cum = project_on_polylines(foot, par, sk.points, sk.count, extend=False)
    seg = np.clip((cum[par] < sp[:, None]).sum(axis=1), 1, np.maximum(sk.count[par] - 1, 1))
    t = sk.points[par, seg] - sk.points[par, seg - 1]
    t /= np.maximum(np.linalg.norm(t, axis=1), 1e-30)[:, None]
    along = np.einsum("ij,ij->i", d, t)
    r0 = np.maximum(sk.radius0, 1e-12)
    pairs = cKDTree(foot[kids]).query_pairs(SIDE_FOOT * float(r0[kids].max()),
                                            output_type="ndarray")
    if not len(pairs):
        return split
    pairs = np.concatenate([pairs, pairs[:, ::-1]])
    c, s = kids[pairs[:, 0]], kids[pairs[:, 1]]
    near = np.linalg.norm(foot[c] - foot[s], axis=1) / r0[s]
    side = (along <= SIDE_ALONG) & (sk.length[par] - sp > SIDE_TIP * r0[par])
    ok = (cp[c] == cp[s]) & (near <= SIDE_FOOT) & side[c] & \
        (sk.length[c] < SIDE_LENGTH * sk.length[s]) & \
        (np.einsum("ij,ij->i", d[c], d[s]) >= SIDE_COS)
    c, s, near = c[ok], s[ok], near[ok]
    if not len(c):
        return split
    o = np.lexsort((near, c))
    first = np.r_[True, c[o][1:] != c[o][:-1]]
    c, s = c[o][first], s[o][first]
    keep = ~np.isin(s, c)
    new = cp.copy()
    new[c[keep]] = s[keep]
    return dataclasses.replace(split, cut_parent=new)
