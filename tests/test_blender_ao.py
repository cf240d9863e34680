"""What Blender Cycles' AO bake computes (the peer harness, bench/peers.py + bench/blender_ao.py),
pinned on small scenes with a closed-form answer, beside vegbake's reference estimator.

* Both are cosine-weighted AO about the vertex normal, cut at the world's AO distance
  (a point under a square: 1 - form factor, not the solid-angle fraction).
* They differ only on rays that leave below the point's own face: Cycles skips its own
  triangle, vegbake's reference (origin moved off the surface along the normal) is blocked
  by it.  That happens where a normal leans far from its face, as on ez-tree's crossed
  leaf quads, whose normal lies in the second quad's plane: the cause of the 7.6-8.3 % floor
  of the first harness.  With each card's own normal (peers.card_normals) both agree.

One Blender run of a few tiny meshes: about 2 s.  Skipped without Debian's ``blender``.
"""

from __future__ import annotations

import shutil
import sys

import numpy as np
import pytest

from consumers import ROOT
from vegbake.bake import ao
from vegbake.tree import Mesh

sys.path.insert(0, str(ROOT / "bench"))
import peers  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("blender") is None, reason="Debian's blender is not installed")

DISTANCE = 1.25
SAMPLES = 1024


def _mesh(parts):
    p, n, f, o = [], [], [], 0
    for pos, nrm, faces in parts:
        p.append(np.asarray(pos, float))
        n.append(np.broadcast_to(np.asarray(nrm, float), (len(pos), 3)))
        f.append(np.asarray(faces) + o)
        o += len(pos)
    p = np.concatenate(p)
    return Mesh(positions=p, normals=np.concatenate(n), uvs=np.zeros((len(p), 2)), faces=np.concatenate(f))


def _fan(at, normal=(0, 0, 1), s=0.1):
    """A small horizontal fan of 4 triangles round vertex 0."""
    p = np.array([(0, 0, 0), (s, 0, 0), (0, s, 0), (-s, 0, 0), (0, -s, 0)], float) + at
    return p, normal, [(0, 1, 2), (0, 2, 3), (0, 3, 4), (0, 4, 1)]


def _square(at, a, h):
    """A square of half-size ``a`` at height ``h`` above ``at``, facing down."""
    p = np.array([(-a, -a, h), (a, -a, h), (a, a, h), (-a, a, h)], float) + at
    return p, (0, 0, -1), [(0, 2, 1), (0, 3, 2)]


def _card(at, normal):
    """A unit square card in z = 0 (2 triangles), every vertex with ``normal``."""
    p = np.array([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], float) + at
    return p, normal, [(0, 1, 2), (0, 2, 3)]


def _crossed(at, normal):
    """Two crossed unit quads (in z = 0 and x = 0.5) sharing one normal, like ez-tree's leaves."""
    p = np.array([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0),
                  (0.5, 0, -0.5), (0.5, 1, -0.5), (0.5, 1, 0.5), (0.5, 0, 0.5)], float) + at
    return p, normal, [(0, 1, 2), (0, 2, 3), (4, 5, 6), (4, 6, 7)]


def _parallel_square_ao(a, h):
    """Cosine-weighted AO under a centred parallel square (half-size a, height h): 1 - 4 F(a/h, a/h)."""
    x = a / h
    f = 2 * x / np.sqrt(1 + x * x) * np.arctan(x / np.sqrt(1 + x * x)) / (2 * np.pi)
    return 1 - 4 * f


TILT = np.radians(60)
TILTED = (0.0, -np.sin(TILT), np.cos(TILT))  # leans 60 deg from the card's +z towards -y
SCENES = {  # name: (parts, index of the vertex of interest within the first part)
    "square": [_fan((0, 0, 0)), _square((0, 0, 0), 0.5, 0.5)],
    "distance": [_fan((10, 0, 0)), _square((10, 0, 0), 3.0, 1.0)],
    "tilted": [_card((20, 0, 0), TILTED)],
    "crossed": [_crossed((30, 0, 0), (0, 0, 1))],
}


def _reference(mesh, rays=4096):
    bias = 1e-5
    scene = ao.build_scene(mesh, None)
    origins, axes = ao.sample_points(mesh, None, bias)
    v, *_ = ao.accessibility(scene, origins, axes, rays=rays, sampling="lattice", rng=np.random.default_rng(0),
                             max_distance=DISTANCE, bias=bias, transmit=np.zeros(3), mode="product")
    return v[:, 0]


@pytest.fixture(scope="module")
def baked():
    """Cycles and vegbake's reference on every scene, as given and with card normals, in one Blender run."""
    names = list(SCENES)
    meshes = [_mesh(SCENES[k]) for k in names]
    apart = [[(pos + (0, 10, 0), nrm, faces) for pos, nrm, faces in SCENES[k]] for k in ("tilted", "crossed")]
    meshes += [peers.card_normals(_mesh(parts)) for parts in apart]
    whole = _mesh([(m.positions, m.normals, m.faces) for m in meshes])
    cycles = peers.blender_bake(whole, None, SAMPLES, DISTANCE)["values"][:, 0]
    ref = _reference(whole)
    out, o = {}, 0
    for k, m in zip(names + ["tilted:cards", "crossed:cards"], meshes):
        out[k] = (cycles[o:o + m.n_vertices], ref[o:o + m.n_vertices])
        o += m.n_vertices
    return out


def test_both_are_cosine_weighted_ao_at_the_world_distance(baked):
    exact = _parallel_square_ao(0.5, 0.5)  # 0.4459; the solid-angle (uniform) fraction would be 0.667
    assert abs(exact - 0.4459) < 1e-4
    for cycles, ref in (baked["square"],):
        assert cycles[0] == pytest.approx(exact, abs=0.02)
        assert ref[0] == pytest.approx(exact, abs=0.005)
    # a square 3x wider than high at h = 1, AO distance 1.25: only the cone within 1.25 occludes,
    # cosine-weighted AO = (h / d)^2 = 0.64 (uniform: h / d = 0.8)
    cycles, ref = baked["distance"]
    assert cycles[0] == pytest.approx(0.64, abs=0.02)
    assert ref[0] == pytest.approx(0.64, abs=0.005)


def test_cycles_passes_its_own_triangle_where_the_reference_is_blocked(baked):
    # vertex 3 of the tilted card: a quarter of the cosine lobe leaves below the card, half
    # of that crosses the card itself (by the lobe's symmetry in x): reference 1 - 1/8
    cycles, ref = baked["tilted"]
    assert ref[3] == pytest.approx(0.875, abs=0.01)
    assert cycles[3] > 0.97
    # with the card's own normal the answer is one: open sky
    cycles, ref = baked["tilted:cards"]
    assert np.all(cycles > 0.99) and np.all(ref > 0.99)


def test_card_normals_make_cycles_and_the_reference_agree_on_crossed_quads(baked):
    cycles, ref = baked["crossed"]
    assert np.abs(cycles - ref).max() > 0.08  # the second quad's normal lies in its plane
    cycles, ref = baked["crossed:cards"]
    assert np.abs(cycles - ref).max() < 0.03
    assert peers.card_bend(_mesh(SCENES["crossed"]))[4:].min() > 89.9
