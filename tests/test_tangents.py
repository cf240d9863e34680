"""Per-vertex tangents (vegbake.geometry.tangents): the one copy the export and the viewer use."""

import numpy as np

from vegbake.geometry.tangents import vertex_tangents


def _quad(flip_v=False):
    pos = np.array([[0, 0, 0], [2, 0, 0], [2, 0, -1], [0, 0, -1]], float)  # in the xz plane
    nrm = np.tile([0.0, 1.0, 0.0], (4, 1))
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    if flip_v:
        uv[:, 1] = 1 - uv[:, 1]
    return pos, nrm, uv, np.array([[0, 1, 2], [0, 2, 3]])


def test_tangent_follows_u_and_handedness_follows_v():
    t = vertex_tangents(*_quad())
    np.testing.assert_allclose(t[:, :3], np.tile([1.0, 0, 0], (4, 1)), atol=1e-12)  # +u is +x
    # bitangent (+v) is -z and cross(n, t) = cross(+y, +x) = -z: right-handed
    np.testing.assert_array_equal(t[:, 3], 1.0)
    np.testing.assert_array_equal(vertex_tangents(*_quad(flip_v=True))[:, 3], -1.0)


def test_tangents_are_unit_and_orthogonal_to_a_tilted_normal():
    pos, nrm, uv, f = _quad()
    nrm = np.tile([0.6, 0.8, 0.0], (4, 1))
    t = vertex_tangents(pos, nrm, uv, f)
    np.testing.assert_allclose(np.linalg.norm(t[:, :3], axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", t[:, :3], nrm), 0.0, atol=1e-12)


def test_vertices_without_uv_variation_get_a_perpendicular_unit_vector():
    pos, nrm, uv, f = _quad()
    t = vertex_tangents(pos, nrm, np.zeros_like(uv), f)
    assert np.isfinite(t).all()
    np.testing.assert_allclose(np.linalg.norm(t[:, :3], axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(t[:, :3] @ [0.0, 1.0, 0.0], 0.0, atol=1e-12)


def test_the_viewer_uses_the_same_tangents():
    from vegbake.viewer.render import compute_tangents

    pos, nrm, uv, f = _quad()
    np.testing.assert_array_equal(compute_tangents(pos, nrm, uv, f.reshape(-1)),
                                  vertex_tangents(pos, nrm, uv, f).astype(np.float32))
