"""vegbake/geometry/triangles.py: the nearest triangle against every triangle, exactly."""

import numpy as np

from vegbake.geometry.triangles import closest_on_triangles, nearest_triangle


def _brute(points, positions, faces):
    t = positions[faces]
    q = closest_on_triangles(points[:, None, :], t[None, :, 0], t[None, :, 1], t[None, :, 2])
    d = np.linalg.norm(q - points[:, None, :], axis=-1)
    return d.min(axis=1)


def test_closest_point_regions_of_one_triangle():
    a, b, c = np.array([0.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0])
    p = np.array([[0.2, 0.2, 1.0],      # face interior
                  [-1.0, -1.0, 0.0],    # vertex a
                  [2.0, -0.5, 0.0],     # vertex b
                  [0.5, -1.0, 0.0],     # edge ab
                  [1.0, 1.0, 0.0]])     # edge bc
    q = closest_on_triangles(p, a, b, c)
    np.testing.assert_allclose(q, [[0.2, 0.2, 0], [0, 0, 0], [1, 0, 0], [0.5, 0, 0],
                                   [0.5, 0.5, 0]], atol=1e-12)


def test_nearest_triangle_is_the_exact_nearest_on_a_coarse_tube():
    # a 3-sided tube with two rings 2 m apart: long triangles whose centroids are far from
    # points beside their edges (a coarse ez-tree twig)
    ang = np.radians([0.0, 120.0, 240.0])
    ring = np.stack([0.05 * np.cos(ang), np.zeros(3), 0.05 * np.sin(ang)], 1)
    pos = np.concatenate([ring, ring + [0, 2.0, 0]])
    faces = np.array([[i, (i + 1) % 3, 3 + i] for i in range(3)]
                     + [[(i + 1) % 3, 3 + (i + 1) % 3, 3 + i] for i in range(3)])
    rng = np.random.default_rng(3)
    pts = rng.uniform([-0.2, -0.2, -0.2], [0.2, 2.2, 0.2], size=(400, 3))
    d, f, q = nearest_triangle(pts, pos, faces, k=2)
    np.testing.assert_allclose(d, _brute(pts, pos, faces), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q - pts, axis=1), d, atol=1e-12)
    assert (f >= 0).all() and (f < len(faces)).all()
