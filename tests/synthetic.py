"""Small trees built in code for unit tests (tubes with split UV seams, quads)."""

from __future__ import annotations

import numpy as np

from vegbake.tree import Mesh, Tree


def tube(start, direction, length, r0, r1, sides=8, rings=6, bend=0.0):
    """An open tube with a split seam (sides + 1 vertices per ring), like exporters write.

    Returns positions (n,3), normals (n,3), uvs (n,2), faces (m,3).
    """
    start = np.asarray(start, float)
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    ref = np.array([0, 1.0, 0]) if abs(d[1]) < 0.9 else np.array([1.0, 0, 0])
    e1 = np.cross(d, ref)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    v = np.linspace(0, 1, rings)
    centre = start + np.outer(v * length, d) + np.outer(bend * length * v**2, e1)
    tang = np.gradient(centre, axis=0)
    tang /= np.linalg.norm(tang, axis=1)[:, None]
    r = r0 + (r1 - r0) * v
    ang = np.linspace(0, 2 * np.pi, sides + 1)
    u = ang / (2 * np.pi)
    a1 = np.cross(tang, e2)
    a1 /= np.linalg.norm(a1, axis=1)[:, None]
    a2 = np.cross(tang, a1)
    radial = (np.cos(ang)[None, :, None] * a1[:, None, :] + np.sin(ang)[None, :, None] * a2[:, None, :])
    pos = centre[:, None, :] + r[:, None, None] * radial
    nrm = radial
    uv = np.stack(np.broadcast_arrays(u[None, :], v[:, None]), axis=-1)
    idx = np.arange(rings * (sides + 1)).reshape(rings, sides + 1)
    a = idx[:-1, :-1].ravel()
    b = idx[:-1, 1:].ravel()
    c = idx[1:, 1:].ravel()
    dd = idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, dd], 1)])
    return pos.reshape(-1, 3), nrm.reshape(-1, 3), uv.reshape(-1, 2), faces


def merge(parts):
    pos, nrm, uv, fac = [], [], [], []
    off = 0
    for p, n, u, f in parts:
        pos.append(p); nrm.append(n); uv.append(u); fac.append(f + off)
        off += len(p)
    return (np.concatenate(pos), np.concatenate(nrm), np.concatenate(uv),
            np.concatenate(fac).astype(np.int64))


def quad(petiole, direction, width, length, normal):
    """A leaf quad whose short bottom edge midpoint is ``petiole``."""
    p = np.asarray(petiole, float)
    d = np.asarray(direction, float); d /= np.linalg.norm(d)
    n = np.asarray(normal, float); n -= d * (n @ d); n /= np.linalg.norm(n)
    s = np.cross(d, n)
    pos = np.array([p - s * width / 2, p + s * width / 2, p + s * width / 2 + d * length,
                    p - s * width / 2 + d * length])
    nrm = np.repeat(n[None], 4, 0)
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    return pos, nrm, uv, faces


def simple_tree(continuation=False):
    """Stem (possibly a 2-segment chain) with two side branches, one twig and two leaves.

    Returns (Tree, truth) with truth = {"parent": [...], "level": [...]} in the order
    stem, [stem2], side A, side B, twig (by decreasing radius).
    """
    parts = []
    if continuation:
        parts.append(tube([0, 0, 0], [0, 1, 0], 2.0, 0.20, 0.16, sides=12, rings=5))
        parts.append(tube([0, 2.0, 0], [0, 1, 0], 2.0, 0.155, 0.10, sides=12, rings=5))
    else:
        parts.append(tube([0, 0, 0], [0, 1, 0], 4.0, 0.20, 0.10, sides=12, rings=9))
    # side branch A at y=1.2 pointing +x, base pushed into the stem
    parts.append(tube([0.12, 1.2, 0], [1, 0.6, 0], 1.5, 0.08, 0.03, sides=8, rings=6, bend=0.1))
    # side branch B at y=2.6 pointing -z
    parts.append(tube([0, 2.6, -0.10], [0, 0.5, -1], 1.2, 0.06, 0.02, sides=8, rings=6))
    # twig on A at ~60% of its length
    a_dir = np.array([1, 0.6, 0]) / np.linalg.norm([1, 0.6, 0])
    pa = np.array([0.12, 1.2, 0]) + a_dir * 0.9 + np.array([0, 0, 0.04])
    parts.append(tube(pa, [0.3, 0.4, 1.0], 0.5, 0.025, 0.01, sides=6, rings=4))
    trunk = merge(parts)
    tw_dir = np.array([0.3, 0.4, 1.0]) / np.linalg.norm([0.3, 0.4, 1.0])
    tip = pa + tw_dir * 0.45
    leaves = merge([quad(tip + np.array([0, 0.012, 0]), [0, 1, 0.2], 0.05, 0.1, [1, 0, 0]),
                    quad(tip + np.array([0.011, 0, 0]), [1, 0.2, 0.1], 0.05, 0.1, [0, 1, 0])])
    tree = Tree(source="synthetic", trunk=Mesh(*trunk, name="Trunk", material="bark"),
                leaves=Mesh(*leaves, name="Leaves", material="leaf"))
    if continuation:
        truth = {"parent": [-1, 0, 0, 1, 2], "level": [0, 0, 1, 1, 2],
                 "continuation": [False, True, False, False, False]}
    else:
        truth = {"parent": [-1, 0, 0, 1], "level": [0, 1, 1, 2],
                 "continuation": [False, False, False, False]}
    return tree, truth


def long_branch(path, rings: int, sides: int, capped: bool = False) -> int:
    """One curved tube of ``rings`` rings x ``sides`` sides written as an OBJ (object ``Trunk``),
    open or with both ends capped by a centre vertex: a long skeleton and many vertices, for the
    memory tests and bench/bench_memory.py.  Returns its vertex count."""
    t = np.linspace(0, 1, rings)
    c = np.stack([2.0 * t ** 2, 10 * t, np.zeros_like(t)], 1)
    tan = np.gradient(c, axis=0)
    tan /= np.linalg.norm(tan, axis=1)[:, None]
    u = np.cross(tan, [0, 0, 1.0])
    u /= np.linalg.norm(u, axis=1)[:, None]
    w = np.cross(tan, u)
    r = 0.3 * (1 - 0.7 * t)
    a = 2 * np.pi * np.arange(sides) / sides
    v = (c[:, None] + r[:, None, None] * (np.cos(a)[None, :, None] * u[:, None]
                                          + np.sin(a)[None, :, None] * w[:, None])).reshape(-1, 3)
    i = np.arange(rings - 1)[:, None] * sides
    k = np.arange(sides)[None]
    a0, b0 = i + k, i + (k + 1) % sides
    f = [np.stack([a0, b0, b0 + sides], -1).reshape(-1, 3),
         np.stack([a0, b0 + sides, a0 + sides], -1).reshape(-1, 3)]
    if capped:
        n, k = len(v), np.arange(sides)
        v = np.concatenate([v, c[:1], c[-1:]])
        f += [np.stack([np.full(sides, n), (k + 1) % sides, k], 1),
              np.stack([np.full(sides, n + 1), (rings - 1) * sides + k,
                        (rings - 1) * sides + (k + 1) % sides], 1)]
    with open(path, "w") as fh:
        fh.write("o Trunk\n")
        np.savetxt(fh, v, fmt="v %.6f %.6f %.6f")
        np.savetxt(fh, np.concatenate(f) + 1, fmt="f %d %d %d")
    return len(v)
