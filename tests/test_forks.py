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
    assert ctx.counts["roots"] == 1 and ctx.counts["stems"] == 1  # --json's counts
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


# --- vegbake check: a floating root, a torn weld and a ring left behind (known answers) ---

def _built(parts, tmp_path, name="tree.glb", change=None):
    """Segment, link, bake the wind of ``parts`` (a tree_of list), optionally change the tree
    (``change(tree) -> tree``), export without bakes; returns (path, tree)."""
    from vegbake.cli.build import export_tree
    from vegbake.wind.stage import WindOptions, wind

    tree, _ = tree_of(parts)
    ctx = Context(verbosity=0)
    tree = wind(hierarchy(tree, HierarchyOptions(), ctx), WindOptions(noise_size=32), ctx)
    if change is not None:
        tree = change(tree)
    out = tmp_path / name
    export_tree(tree, out, "glb", Context(verbosity=0))
    return out, tree


def _small_tree():
    trunk = ring_tube(*straight([0, 0, 0], [0, 1, 0], 4.0, 0.2, 0.08, rings=9))
    side = ring_tube(*straight([0, 2.0, 0], [1, 0.5, 0], 1.6, 0.08, 0.03, rings=7))
    twig = ring_tube(*straight([0.6, 2.3, 0], [0.2, 1, 0.3], 0.6, 0.02, 0.01, rings=5))
    return [trunk, side, twig]


def _run(*args):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", "vegbake", *map(str, args)],
                          capture_output=True, text=True)


def test_check_passes_the_small_tree_and_counts_its_stem(tmp_path):
    from vegbake.check import check_file

    out, tree = _built(_small_tree(), tmp_path)
    rep = check_file(out)
    assert rep["ok"], rep
    assert rep["roots"]["stems"] == 1 and rep["roots"]["floating"] == 0
    assert rep["edges"]["worst"] < 0.05 and rep["welds"]["ok"]
    from vegbake.cli.inspect import inspect_file

    assert inspect_file(out)["wind"]["stems"] == 1
    assert set(rep["junctions"]) == {"lateral"}
    assert rep["junctions"]["lateral"]["count"] == 2


def test_check_catches_a_floating_root(tmp_path):
    """The side branch made a stem of its own (what the fused fork was): its base is 2 m above
    the ground, so check finds it, says where, and exits 1."""
    import dataclasses
    import json

    from vegbake.check import check_file
    from vegbake.wind.stage import WindOptions, wind

    def float_side(tree):
        br = tree.branches
        side = int(np.argmax(np.where(br.parent == 0, br.length, -1)))
        par = br.parent.copy()
        par[side] = -1
        level = br.level.copy()
        for b in range(br.n_branches):  # parents come first
            level[b] = 0 if par[b] < 0 else level[par[b]] + (0 if br.continuation[b] else 1)
        fl = dataclasses.replace(br, parent=par, level=level,
                                 attach_s=np.where(par < 0, 0.0, br.attach_s))
        return wind(tree.replace(branches=fl, wind=None), WindOptions(noise_size=32),
                    Context(verbosity=0))

    out, tree = _built(_small_tree(), tmp_path, "floating.glb", float_side)
    rep = check_file(out)
    assert not rep["ok"] and not rep["roots"]["ok"]
    assert rep["roots"]["stems"] == 2 and rep["roots"]["floating"] == 1
    fl = [r for r in rep["roots"]["list"] if r["floating"]][0]
    assert np.allclose(fl["at"], [0.0, 2.0, 0.0], atol=0.05)
    assert fl["height"] == pytest.approx(2.0, abs=0.05)
    from vegbake.cli.inspect import inspect_file

    assert inspect_file(out)["wind"]["stems"] == 2
    r = _run("check", out, "--json")
    assert r.returncode == 1 and json.loads(r.stdout)["roots"]["floating"] == 1
    r = _run("check", out)
    assert r.returncode == 1 and "FLOATING ROOT" in r.stdout


def test_check_catches_a_torn_weld(tmp_path):
    """A stem written as two tubes on one shared ring (welded: one branch).  Halving the sway
    of the upper tube's vertices tears the weld open at y = 2: no edge shows it (the copies of
    the ring are separate vertices), the weld gap does."""
    from vegbake.check import check_file

    lower = ring_tube(*straight([0, 0, 0], [0, 1, 0], 2.0, 0.2, 0.14, rings=5))
    upper = ring_tube(*straight([0, 2.0, 0], [0, 1, 0], 2.0, 0.14, 0.08, rings=5))
    side = ring_tube(*straight([0, 1.0, 0], [1, 0.5, 0], 1.2, 0.06, 0.03, rings=6))
    n_low = len(lower[0])

    def tear(tree):
        import dataclasses

        w = tree.wind.weights.copy()
        upper_v = np.arange(n_low, n_low + len(upper[0]))
        w[upper_v, 0] *= 0.5
        return tree.replace(wind=dataclasses.replace(tree.wind, weights=w))

    good, tree = _built([lower, upper, side], tmp_path, "welded.glb")
    assert tree.branches.n_branches == 2  # the ring is welded: one stem
    ok = check_file(good)
    assert ok["ok"] and ok["welds"]["count"] >= 9 and ok["welds"]["worst"] < 1e-6
    bad, _ = _built([lower, upper, side], tmp_path, "torn.glb", tear)
    rep = check_file(bad)
    assert not rep["ok"] and not rep["welds"]["ok"]
    assert rep["welds"]["worst"] > 1e-3
    assert rep["welds"]["where"][1] == pytest.approx(2.0, abs=1e-6)
    assert rep["edges"]["ok"]  # no edge crosses the torn ring
    assert _run("check", bad).returncode == 1


def test_check_catches_a_ring_left_behind(tmp_path):
    """One ring of the trunk keeps still while its neighbours sway: the edges to it change
    length by 7.0 % (measured), over the 5 % limit; the centre line stretches by 1.45 %
    (0.63 % before the cross-sections turned with the tangent, a8aba8e: the still ring no longer
    turns with its neighbours), far under its 5 % limit, so only the edges show it."""
    from vegbake.check import check_file

    parts = _small_tree()
    sides = 9  # ring_tube's default 8 sides + the seam vertex
    ring = np.arange(7 * sides, 8 * sides)  # ring 7 of 9 of the trunk, y = 3.5

    def still(tree):
        import dataclasses

        w = tree.wind.weights.copy()
        w[ring] = 0.0
        return tree.replace(wind=dataclasses.replace(tree.wind, weights=w))

    bad, tree = _built(parts, tmp_path, "still.glb", still)
    assert np.allclose(tree.trunk.positions[ring, 1], 3.5)
    rep = check_file(bad)
    assert not rep["edges"]["ok"] and rep["edges"]["worst"] > 0.06
    assert rep["stretch"]["ok"] and rep["stretch"]["worst"] < 0.02
    assert abs(rep["edges"]["where"][1] - 3.5) <= 0.5
    assert _run("check", bad).returncode == 1
