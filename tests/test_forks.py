"""Forks (splits) and roots: synthetic trees with known answers (issue 20, items 1 and 3).

Each case is a trunk and arms built ring by ring (``ring_tube``) so that the arms' first rings
coincide with each other the way generators write them:

* a **pinch**: two arms whose first rings are rotated copies (Sapling's trunk splits), sharing
  only the two vertices that happen to coincide;
* a **fold**: two arms that start with one common ring and bend apart (a V once welded);
* a **shared ring**: the parent ends at the fork and both arms start on its last ring (three
  tubes on one ring: edges of four faces);
* **floating branches**: a tube in the air touching nothing, and two touching only each other.
"""

import numpy as np
import pytest

from vegbake.hierarchy.forks import split_pinches
from vegbake.hierarchy.segment import components, weld
from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
from vegbake.pipeline import Context
from vegbake.tree import Mesh, Tree


def ring_tube(centres, radii, normals, sides=8, ref=(0.0, 0.0, 1.0)):
    """An open tube with a UV seam through rings at ``centres`` in planes normal to ``normals``.

    Angle 0 of every ring is ``ref`` made perpendicular to the ring's normal, so two rings with
    the same centre, radius and normal have the same vertices.  Returns (positions, faces).
    """
    c = np.asarray(centres, float)
    n = np.asarray(normals, float)
    n = n / np.linalg.norm(n, axis=1)[:, None]
    ref = np.asarray(ref, float)
    u = ref[None] - (n @ ref)[:, None] * n
    u /= np.linalg.norm(u, axis=1)[:, None]
    v = np.cross(n, u)
    ang = np.linspace(0, 2 * np.pi, sides + 1)
    r = np.asarray(radii, float)[:, None, None]
    pos = c[:, None] + r * (np.cos(ang)[None, :, None] * u[:, None] + np.sin(ang)[None, :, None]
                            * v[:, None])
    k = len(c)
    idx = np.arange(k * (sides + 1)).reshape(k, sides + 1)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    cc, d = idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    return pos.reshape(-1, 3), np.concatenate([np.stack([a, b, cc], 1), np.stack([a, cc, d], 1)])


def straight(start, direction, length, r0, r1, rings=6):
    d = np.asarray(direction, float)
    d /= np.linalg.norm(d)
    t = np.linspace(0, 1, rings)
    return (np.asarray(start, float) + np.outer(t * length, d), r0 + (r1 - r0) * t,
            np.repeat(d[None], rings, 0))


def curved(start, d0, d1, length, r0, r1, rings=8):
    """Rings along an arc whose tangent turns from ``d0`` to ``d1``."""
    d0 = np.asarray(d0, float) / np.linalg.norm(d0)
    d1 = np.asarray(d1, float) / np.linalg.norm(d1)
    t = np.linspace(0, 1, rings)
    tang = (1 - t)[:, None] * d0 + t[:, None] * d1
    tang /= np.linalg.norm(tang, axis=1)[:, None]
    step = length / (rings - 1)
    c = np.asarray(start, float) + np.concatenate([np.zeros((1, 3)), np.cumsum(
        0.5 * (tang[1:] + tang[:-1]) * step, axis=0)])
    return c, r0 + (r1 - r0) * t, tang


def tree_of(parts):
    pos, fac, off = [], [], 0
    for p, f in parts:
        pos.append(p)
        fac.append(f + off)
        off += len(p)
    pos = np.concatenate(pos)
    faces = np.concatenate(fac).astype(np.int64)
    mesh = Mesh(positions=pos, normals=np.zeros_like(pos), uvs=np.zeros((len(pos), 2)),
                faces=faces, name="trunk")
    return Tree(source="synthetic", trunk=mesh), [len(f) for _, f in parts]


def link(tree):
    ctx = Context(verbosity=0)
    out = hierarchy(tree, HierarchyOptions(), ctx)
    return out.branches, ctx, out


def part_of_branch(br, tree, n_faces):
    """Branch of each input part (by its first face) and whether every part is one branch."""
    face_b = br.vertex_branch[tree.trunk.faces[:, 0]]
    starts = np.cumsum([0] + n_faces[:-1])
    owner = [np.unique(face_b[s:s + n]) for s, n in zip(starts, n_faces)]
    return [int(o[0]) for o in owner], all(len(o) == 1 for o in owner)


def rotate_y(p, angle, about):
    c, s = np.cos(angle), np.sin(angle)
    m = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return (p - about) @ m.T + about


def test_pinched_arms_are_two_branches_on_the_trunk():
    """Arm B is arm A turned 180 degrees about the trunk axis: their first rings share two
    vertices; welded, the arms were one V spanning the fork and a second stem."""
    trunk = ring_tube(*straight([0, 0, 0], [0, 1, 0], 4.0, 0.2, 0.1, rings=9), sides=8)
    fork = np.array([0.0, 2.0, 0.0])
    a = ring_tube(*straight(fork, [np.sin(0.6), np.cos(0.6), 0], 1.5, 0.1, 0.05), sides=6,
                  ref=(0, 0, 1))
    b = (rotate_y(a[0], np.pi, fork), a[1])
    tree, nf = tree_of([trunk, a, b])
    # the weld alone joins the arms at two vertices
    size = float(np.linalg.norm(np.ptp(tree.trunk.positions, axis=0)))
    wid = weld(tree.trunk.positions, 1e-6 * size)
    n_before, _ = components(wid, tree.trunk.faces)
    assert n_before == 2
    assert components(split_pinches(wid, tree.trunk.faces), tree.trunk.faces)[0] == 3
    br, ctx, _ = link(tree)
    which, pure = part_of_branch(br, tree, nf)
    assert pure and len(set(which)) == 3
    t, arm_a, arm_b = which
    assert br.parent[t] == -1 and br.parent[arm_a] == t and br.parent[arm_b] == t
    assert ctx.counts["roots"] == 1
    # each arm's base is at the fork, not at a twig tip
    for arm in (arm_a, arm_b):
        assert np.linalg.norm(br.base[arm] - fork) < 0.05


def test_folded_arms_are_cut_at_the_fold():
    """Two arms start with one common ring (tangent to the trunk) and bend apart: welded they
    are one tube that folds back on itself at that ring."""
    trunk = ring_tube(*straight([0, 0, 0], [0, 1, 0], 3.0, 0.2, 0.12, rings=7))
    fork = np.array([0.0, 2.2, 0.0])
    a = ring_tube(*curved(fork, [0, 1, 0], [0.8, 0.6, 0], 1.4, 0.1, 0.04))
    b = ring_tube(*curved(fork, [0, 1, 0], [-0.8, 0.6, 0], 1.2, 0.1, 0.04))
    tree, nf = tree_of([trunk, a, b])
    br, ctx, _ = link(tree)
    which, pure = part_of_branch(br, tree, nf)
    assert pure and len(set(which)) == 3, which
    t, arm_a, arm_b = which
    assert br.parent[arm_a] == t and br.parent[arm_b] == t
    assert ctx.counts["roots"] == 1 and ctx.counts["forks_cut"] == 1
    for arm in (arm_a, arm_b):
        assert np.linalg.norm(br.base[arm] - fork) < 0.05


def test_arms_on_the_parents_last_ring():
    """The parent ends at the fork; both arms start on its last ring (edges of four faces)."""
    c, r, n = straight([0, 0, 0], [0, 1, 0], 2.0, 0.2, 0.12, rings=5)
    trunk = ring_tube(c, r, n)
    fork = c[-1]
    a = ring_tube(*curved(fork, [0, 1, 0], [0.7, 0.7, 0], 1.5, 0.12, 0.05))
    b = ring_tube(*curved(fork, [0, 1, 0], [-0.7, 0.7, 0], 1.3, 0.12, 0.05))
    tree, nf = tree_of([trunk, a, b])
    br, ctx, _ = link(tree)
    which, pure = part_of_branch(br, tree, nf)
    assert pure and len(set(which)) == 3, which
    t, arm_a, arm_b = which
    # both arms hang from the trunk; at most one of them continues it
    assert br.parent[arm_a] == t and br.parent[arm_b] == t
    assert ctx.counts["roots"] == 1
    assert int(br.continuation[[arm_a, arm_b]].sum()) <= 1


def test_siblings_half_a_millimetre_apart_hang_from_their_parent():
    """Twigs that start 0.5 mm apart along a bough, each inside the other's base."""
    trunk = ring_tube(*straight([0, 0, 0], [0, 1, 0], 3.0, 0.15, 0.08, rings=7))
    bough = ring_tube(*straight([0, 1.5, 0], [1, 0.3, 0], 1.5, 0.03, 0.02, rings=7))
    on = np.array([0, 1.5, 0]) + 0.6 * np.array([1, 0.3, 0]) / np.linalg.norm([1, 0.3, 0])
    step = 0.0005 * np.array([1, 0.3, 0]) / np.linalg.norm([1, 0.3, 0])
    parts = [trunk, bough]
    for i, d in enumerate(([0.3, 1, 0.2], [0.2, 1, -0.3], [0.4, 0.9, 0.5])):
        parts.append(ring_tube(*straight(on + i * step, d, 0.4, 0.004, 0.002, rings=5)))
    tree, nf = tree_of(parts)
    br, _, _ = link(tree)
    which, pure = part_of_branch(br, tree, nf)
    assert pure
    for k in which[2:]:
        assert br.parent[k] == which[1]


def test_a_floating_branch_is_an_orphan_not_a_stem():
    trunk = ring_tube(*straight([0, 0, 0], [0, 1, 0], 3.0, 0.15, 0.08, rings=7))
    side = ring_tube(*straight([0, 1.0, 0], [1, 0.4, 0], 1.2, 0.05, 0.02))
    floating = ring_tube(*straight([1.5, 2.5, 0.4], [0.2, 1, 0], 0.6, 0.03, 0.01))
    # each end of the pair inside the other: a contact cycle no stem reaches (it was a
    # second stem at 3.1 m up: the only edge into the cycle was the virtual root's)
    pair_a = ring_tube(*straight([-1.5, 2.0, 0.0], [0, 1, 0], 0.5, 0.03, 0.03))
    pair_b = ring_tube(*straight([-1.5, 2.48, 0.0], [-1, 0, 0], 0.4, 0.03, 0.02))
    tree, nf = tree_of([trunk, side, floating, pair_a, pair_b])
    br, ctx, out = link(tree)
    which, pure = part_of_branch(br, tree, nf)
    assert pure
    assert ctx.counts["roots"] == 1 and br.parent[which[0]] == -1
    assert (br.parent[which[1:]] >= 0).all()
    # the branch touching nothing and the pair touching only each other: reported with their
    # positions (one of the pair hangs from the other)
    orphans = out.meta["uncertain"]["orphans"]
    at = np.array([o["at"] for o in orphans])
    assert len(orphans) == 2
    assert np.min(np.linalg.norm(at - [1.5, 2.5, 0.4], axis=1)) < 0.05
    assert br.parent[which[4]] == which[3] or br.parent[which[3]] == which[4]


def test_arms_leaving_one_point_hang_from_the_branch_through_it():
    """Three arms leave one point on a bough's axis (a Sapling fork ring), written before the
    bough: each arm's base is as deep in the others' bases as in the bough."""
    trunk = ring_tube(*straight([0, 0, 0], [0, 1, 0], 3.0, 0.15, 0.08, rings=7))
    d = np.array([1, 0.3, 0]) / np.linalg.norm([1, 0.3, 0])
    bough = ring_tube(*straight([0, 1.5, 0], d, 1.5, 0.04, 0.02, rings=7))
    fork = np.array([0, 1.5, 0]) + 0.75 * d  # a ring centre of the bough
    arms = [ring_tube(*straight(fork, a, 0.5, 0.02, 0.01, rings=5), sides=6, ref=r)
            for a, r in (([0.5, 1, 0.3], (1, 0, 0)), ([1, 0.2, -0.6], (0, 1, 0)),
                         ([0.6, 0.4, 0.8], (0, 0, 1)))]
    tree, nf = tree_of([trunk] + arms + [bough])
    br, _, _ = link(tree)
    which, pure = part_of_branch(br, tree, nf)
    assert pure and len(set(which)) == 5
    for k in which[1:4]:
        assert br.parent[k] == which[4], (which, br.parent[which])


@pytest.mark.parametrize("seam", [False, True])
def test_no_pinch_in_a_tube_with_a_seam_or_split_faces(seam):
    """A UV seam, or every face written on its own, is joined along welded edges: one fan."""
    p, f = ring_tube(*straight([0, 0, 0], [0, 1, 0], 2.0, 0.2, 0.1))
    if seam:  # every triangle its own three vertices
        p, f = p[f].reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3)
    wid = weld(p, 1e-7)
    assert split_pinches(wid, f) is wid
