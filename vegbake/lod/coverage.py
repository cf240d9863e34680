"""Projected coverage of a tree, rasterised in numpy, and the leaf scale that keeps it.

Area-preserving card scaling (one card per cluster, scaled to the cluster's leaf area)
over-fills a crown: the cards of a cluster overlap each other on screen, the one scaled
card does not, so a level covers more of the sky than LOD 0 (measured +19 / +33 / +53 % on
ez-tree's oak_large at 50 / 25 / 12.5 % of the cards).  What an engine shows is the union
of the cards, so each level's scales are calibrated against it: the kept cards' scales are
``scale ** gamma`` with one ``gamma`` in [0, 1] per level (1: the cluster's area, 0: the
card's own size), bisected until the level's union coverage from ``AZIMUTHS`` equals LOD
0's.  Coverage is the number of pixel centres inside a triangle (and, with the leaf
texture's alpha, where the texel is opaque: alpha MASK at 0.5), in orthographic views of
``resolution`` pixels up the tree (docs/lod.md, "Coverage").
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Views", "calibrate_gamma", "view_basis", "AZIMUTHS", "ELEVATION"]

#: View azimuths (degrees): a double-sided crown looks the same from the opposite side.
AZIMUTHS = (0.0, 60.0, 120.0)
#: View elevation (degrees): the measurement's cameras look nearly level.
ELEVATION = 8.0
_CHUNK = 1 << 22


def view_basis(azimuth: float, elevation: float = ELEVATION) -> np.ndarray:
    """(2, 3) rows: the image's right and up axes for a camera at ``azimuth``, ``elevation``."""
    a, e = math.radians(azimuth), math.radians(elevation)
    d = np.array([math.cos(e) * math.cos(a), math.sin(e), -math.cos(e) * math.sin(a)])
    right = np.cross(d, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, d)
    return np.stack([right, up])


def _raster(grid: np.ndarray, tri: np.ndarray, uv=None, alpha=None) -> None:
    """Mark the pixels of ``grid`` (h, w) bool whose centres lie in a triangle.

    ``tri`` (m, 3, 2) pixel coordinates; ``uv`` (m, 3, 2) and ``alpha`` (H, W) bool: only
    where the interpolated texel is opaque.  Triangles are bucketed by their bounding box
    (a power of two per axis) and each bucket tested in one vectorised pass."""
    h, w = grid.shape
    tri = np.asarray(tri, np.float64)
    lo = np.floor(tri.min(axis=1) - 0.5).astype(np.int64)
    ext = np.ceil(tri.max(axis=1) - 0.5).astype(np.int64) - lo + 1
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    bits = np.ceil(np.log2(np.maximum(ext, 1))).astype(np.int64)
    key = np.where(np.abs(area) > 1e-12, bits[:, 0] * 64 + bits[:, 1], -1)
    inv_area = 1.0 / np.where(np.abs(area) > 1e-12, area, 1.0)
    for k in np.unique(key[key >= 0]):
        sx, sy = 1 << int(k // 64), 1 << int(k % 64)
        sel = np.where(key == k)[0]
        off = np.stack(np.meshgrid(np.arange(sx), np.arange(sy), indexing="xy"), -1).reshape(-1, 2)
        per = max(1, _CHUNK // len(off))
        for i0 in range(0, len(sel), per):
            t = sel[i0:i0 + per]
            px = lo[t][:, None, :] + off[None]                      # (n, sx*sy, 2)
            p = (px + 0.5).astype(np.float32)
            ta, tb, tc = (x[t][:, None].astype(np.float32) for x in (a, b, c))
            inv = inv_area[t][:, None].astype(np.float32)

            def edge(u, v):
                return ((v[..., 0] - u[..., 0]) * (p[..., 1] - u[..., 1])
                        - (v[..., 1] - u[..., 1]) * (p[..., 0] - u[..., 0])) * inv

            wa = edge(tb, tc)
            wb = edge(tc, ta)
            inside = (wa >= 0) & (wb >= 0) & (wa + wb <= 1)
            inside &= (px[..., 0] >= 0) & (px[..., 0] < w) & (px[..., 1] >= 0) & (px[..., 1] < h)
            ti, ci = np.nonzero(inside)
            if alpha is not None and uv is not None and len(ti):
                q = uv[t[ti]]
                ra, rb = wa[ti, ci][:, None], wb[ti, ci][:, None]
                st = ra * q[:, 0] + rb * q[:, 1] + (1.0 - ra - rb) * q[:, 2]
                ah, aw = alpha.shape
                iu = np.clip((st[:, 0] * aw).astype(np.int64), 0, aw - 1)
                iv = np.clip((st[:, 1] * ah).astype(np.int64), 0, ah - 1)
                opaque = alpha[iv, iu]
                ti, ci = ti[opaque], ci[opaque]
            hit = px[ti, ci]
            grid[hit[:, 1], hit[:, 0]] = True


class Views:
    """Orthographic views from ``azimuths`` framing ``frame`` = (lo (3,), hi (3,)) with
    ``resolution`` pixels up the frame (LOD 0's bounds, so every level is framed alike)."""

    def __init__(self, frame, resolution: int = 256, azimuths=AZIMUTHS):
        lo, hi = (np.asarray(x, np.float64) for x in frame)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])])
        self.views = []
        for az in azimuths:
            basis = view_basis(az)
            cp = corners @ basis.T
            c0, c1 = cp.min(axis=0), cp.max(axis=0)
            px = resolution / max(float(c1[1] - c0[1]), 1e-12)
            shape = (int(math.ceil((c1[1] - c0[1]) * px)) + 2,
                     int(math.ceil((c1[0] - c0[0]) * px)) + 2)
            self.views.append((basis, c0, px, shape))

    def grids(self, parts, base=None) -> list:
        """Per view, the (h, w) bool coverage of the union of ``parts`` (over ``base``'s).

        ``parts``: list of (positions (n, 3), faces (m, 3), uvs (n, 2) or None,
        alpha (H, W) bool or None)."""
        out = []
        for i, (basis, c0, px, shape) in enumerate(self.views):
            grid = np.zeros(shape, bool) if base is None else base[i].copy()
            for pos, faces, uv, alpha in parts:
                f = np.asarray(faces, np.int64)
                if not len(f):
                    continue
                q = (np.asarray(pos, np.float64) @ basis.T - c0) * px + 1.0
                q[:, 1] = shape[0] - q[:, 1]
                tri_uv = None if uv is None else np.asarray(uv, np.float64)[f]
                _raster(grid, q[f], tri_uv, alpha)
            out.append(grid)
        return out

    def covered(self, parts, base=None) -> int:
        """Covered pixels summed over the views."""
        return int(sum(int(g.sum()) for g in self.grids(parts, base)))


def calibrate_gamma(target: float, covered, *, steps: int = 5, tol: float = 0.002) -> float:
    """The ``gamma`` in [0, 1] whose ``covered(gamma)`` (total coverage, rising with gamma)
    meets ``target``: 1 when even area-preserving scales do not over-fill, 0 when the cards'
    own sizes already do, else the Illinois (regula falsi) root within ``tol`` of the
    target or after ``steps`` steps."""
    hi_c = covered(1.0)
    if hi_c <= target:
        return 1.0
    lo_c = covered(0.0)
    if lo_c >= target:
        return 0.0
    lo, hi = 0.0, 1.0
    fl, fh = lo_c - target, hi_c - target
    side = 0
    g = 1.0
    for _ in range(steps):
        g = (lo * fh - hi * fl) / (fh - fl)
        f = covered(g) - target
        if abs(f) <= tol * target:
            break
        if f > 0:
            hi, fh = g, f
            if side == 1:
                fl /= 2
            side = 1
        else:
            lo, fl = g, f
            if side == -1:
                fh /= 2
            side = -1
    return float(g)
