"""Distances from points to branch capsules: skeleton segments with a radius at each end.

The one copy of this geometry: the hierarchy (``hierarchy/parents.py``) uses the signed
clearances to every candidate branch to find where a branch is embedded in another, the leaf
binding (``wind/leaves.py``) the unsigned distance to the nearest surface.

Candidates come from a k-d tree over sample points spaced along every segment (at most
``spacing`` apart), so that a long trunk segment whose midpoint is far away is still found
next to a point near its surface.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["Capsules", "segment_distance"]

_BLOCK = 4096  # points per block in Capsules.candidates
#: Signed mode: a point within this x the radius of a branch's base (along it) counts this much
#: (relative depth) deeper out, so that a branch passing through the point wins a tie.
BASE_TIE = 0.05


def segment_distance(p, a, b):
    """Distance of points to segments and the segment parameter.

    Parameters
    ----------
    p, a, b : (..., 3) float
        Points and segment ends (broadcast together).

    Returns
    -------
    dist : (...) float64
    t : (...) float64
        In [0, 1], 0 at ``a``.
    """
    d = b - a
    return _distance(p, a, d, np.maximum(np.einsum("...j,...j->...", d, d), 1e-30))


def _distance(p, a, d, l2):
    """:func:`segment_distance` from the segments' start, direction ``b - a`` and ``|d|^2``."""
    t = np.clip(np.einsum("...j,...j->...", p - a, d) / l2, 0.0, 1.0)
    r = p - (a + t[..., None] * d)
    return np.sqrt(np.einsum("...j,...j->...", r, r)), t


@dataclass(frozen=True, eq=False)
class Capsules:
    """Segments of every branch skeleton with their end radii.

    Attributes
    ----------
    a, b : (s, 3) float64
        Segment ends.
    ra, rb : (s,) float64
        Radius at ``a`` and ``b``.
    sa, sb : (s,) float64
        Arc length along the owner's skeleton at ``a`` and ``b``.
    owner : (s,) int64
        Branch of each segment.
    """

    a: np.ndarray
    b: np.ndarray
    ra: np.ndarray
    rb: np.ndarray
    sa: np.ndarray
    sb: np.ndarray
    owner: np.ndarray

    @classmethod
    def from_polylines(cls, points, cum, count, radius):
        """Capsules of padded polylines.

        Parameters
        ----------
        points : (c, k, 3) float
            Padded by repeating the last point (zero-length segments are dropped).
        cum : (c, k) float
            Arc length at each point.
        count : (c,) int or None
            Valid points per polyline (None: all).
        radius : (c, k) float
            Radius at each point.
        """
        c, k = cum.shape
        valid = np.ones((c, k - 1), bool) if count is None else \
            np.arange(k - 1)[None, :] < (np.asarray(count) - 1)[:, None]
        a = points[:, :-1]
        b = points[:, 1:]
        keep = valid & (np.linalg.norm(b - a, axis=-1) > 0)
        owner = np.broadcast_to(np.arange(c)[:, None], (c, k - 1))
        return cls(a=a[keep], b=b[keep], ra=radius[:, :-1][keep], rb=radius[:, 1:][keep],
                   sa=cum[:, :-1][keep], sb=cum[:, 1:][keep], owner=owner[keep].astype(np.int64))

    @classmethod
    def from_branches(cls, br):
        """Capsules of a :class:`vegbake.tree.Branches` (its per-point radii if it has them)."""
        if getattr(br, "skeleton_r", None) is not None:
            radius = br.skeleton_r
        else:
            u = br.skeleton_s / np.maximum(br.length, 1e-12)[:, None]
            radius = br.radius[:, None] + (br.radius_tip - br.radius)[:, None] * u
        return cls.from_polylines(br.skeleton, br.skeleton_s, None, radius)

    @cached_property
    def _d(self):
        return self.b - self.a

    @cached_property
    def _l2(self):
        return np.maximum(np.einsum("...j,...j->...", self._d, self._d), 1e-30)

    @cached_property
    def _dr(self):
        return self.rb - self.ra

    def __len__(self):
        return int(len(self.a))

    @cached_property
    def _default_index(self):  # built once: the leaf binding asks twice
        return self._build_index(None)

    def _index(self, spacing):
        return self._default_index if spacing is None else self._build_index(spacing)

    def _build_index(self, spacing):
        seglen = np.linalg.norm(self.b - self.a, axis=1)
        if spacing is None:
            spacing = float(np.median(seglen)) if len(seglen) else 1.0
        spacing = max(spacing, 1e-12)
        n = np.maximum(np.ceil(seglen / spacing).astype(np.int64), 1)
        seg = np.repeat(np.arange(len(seglen)), n)
        start = np.cumsum(n) - n
        f = (np.arange(len(seg)) - start[seg] + 0.5) / n[seg]
        pts = self.a[seg] + f[:, None] * (self.b - self.a)[seg]
        return cKDTree(pts), seg

    def candidates(self, points, k=16, spacing=None):
        """The ``k`` nearest segment samples of each point, with exact distances.

        Parameters
        ----------
        points : (n, 3) float
        k : int
        spacing : float, optional
            Sample spacing along segments (default: the median segment length).

        Returns
        -------
        seg : (n, k) int64
            Candidate segment (a segment can repeat).
        dist : (n, k) float64
            Distance to the segment's axis.
        t : (n, k) float64
            Parameter on the segment.
        radius : (n, k) float64
            Radius of the capsule at ``t``.
        """
        points = np.asarray(points, np.float64)
        out = None
        for sl, block in self._blocks(points, k, spacing):
            if out is None:
                out = [np.empty((len(points),) + b.shape[1:], b.dtype) for b in block]
            for o, b in zip(out, block):
                o[sl] = b
        return tuple(out)

    def _blocks(self, points, k, spacing):
        """:meth:`candidates` in blocks of :data:`_BLOCK` points: ``(slice, (seg, dist, t, radius))``.

        Every temporary, the k-d tree's answer included, is (block, k) sized: small enough for
        the allocator to reuse, where whole-array temporaries of ~10-40 MB each are fresh pages
        every time, which cost more than the arithmetic on this kind of machine (measured on the
        paper preset's 74k leaf edges: the distances 1.4 s first call unblocked, 0.24 s blocked;
        the k-d query and radius blocked as well, the leaf binding 0.55 s -> 0.30 s).  Each
        point's answer does not depend on the others, so the results are identical.
        """
        tree, sample_seg = self._index(spacing)
        kk = min(k, tree.n)
        n = len(points)
        for i in range(0, max(n, 1), _BLOCK):
            sl = slice(i, min(i + _BLOCK, n))
            p = points[sl]
            _, nb = tree.query(p, k=kk)
            seg = sample_seg[nb.reshape(len(p), kk)]
            dist, t = _distance(p[:, None, :], self.a[seg], self._d[seg], self._l2[seg])
            radius = self.ra[seg] + self._dr[seg] * t
            yield sl, (seg, dist, t, radius)

    def nearest_surface(self, points, k=16, spacing=None, *, signed=False):
        """The nearest capsule surface of each point.

        Parameters
        ----------
        signed : bool
            False: the nearest surface from either side, ``|distance to the axis - radius|``.
            True: a point inside capsules goes to the one it is relatively deepest in
            (smallest distance to the axis over the radius: a petiole on a twig's axis goes
            to the twig, not to the thick branch the twig's base is embedded in); a point
            outside every capsule to the nearest surface.  The returned clearance is
            ``distance to the axis - radius`` (negative inside).

        Returns
        -------
        clearance : (n,) float64
        branch : (n,) int64
        s : (n,) float64
            Arc length of the projection on that branch's skeleton.
        radius : (n,) float64
            Radius of that branch there.
        """
        return self.nearest_surfaces(points, k, spacing, signed=(signed,))[0]

    def nearest_surfaces(self, points, k=16, spacing=None, *, signed=(False, True)):
        """:meth:`nearest_surface` for each mode in ``signed``, from one candidate search.

        Returns
        -------
        list of (clearance, branch, s, radius)
            One per entry of ``signed``, each as :meth:`nearest_surface` returns it.
        """
        points = np.asarray(points, np.float64)
        n = len(points)
        out = [(np.empty(n), np.empty(n, np.int64), np.empty(n), np.empty(n)) for _ in signed]
        for sl, (seg, dist, t, radius) in self._blocks(points, k, spacing):
            rows = np.arange(len(seg))
            for mode, (clear_out, branch, s_out, r_out) in zip(signed, out):
                clear = dist - radius if mode else np.abs(dist - radius)
                if mode:
                    score = np.where(clear < 0, dist / np.maximum(radius, 1e-30) - 1.0, clear)
                    # a point as deep in a branch passing through it as in one that starts
                    # there (a fork arm's base): the one passing through (a tie otherwise
                    # settled by candidate order; Sapling douglas_fir s1 at 2 levels: 5 leaves)
                    arc = self.sa[seg] + t * (self.sb[seg] - self.sa[seg])
                    score = score + np.where((clear < 0) & (arc <= BASE_TIE * radius), BASE_TIE,
                                             0.0)
                else:
                    score = clear
                j = np.argmin(score, axis=1)  # first minimum: stable
                s = seg[rows, j]
                tt = t[rows, j]
                clear_out[sl] = clear[rows, j]
                branch[sl] = self.owner[s]
                s_out[sl] = self.sa[s] + tt * (self.sb[s] - self.sa[s])
                r_out[sl] = radius[rows, j]
        return out
