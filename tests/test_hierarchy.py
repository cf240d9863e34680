"""Segmentation and hierarchy on trees built in code (tubes with split seams)."""

import numpy as np
import pytest

from synthetic import merge, simple_tree, tube
from vegbake.hierarchy.segment import close_pairs, components, weld
from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
from vegbake.pipeline import Context
from vegbake.tree import Mesh, Tree


def run(tree):
    ctx = Context(verbosity=0)
    return hierarchy(tree, HierarchyOptions(), ctx), ctx


@pytest.mark.parametrize("continuation", [False, True])
def test_parents_levels_continuations(continuation):
    tree, truth = simple_tree(continuation)
    out, ctx = run(tree)
    b = out.branches
    assert b.parent.tolist() == truth["parent"]
    assert b.level.tolist() == truth["level"]
    assert b.continuation.tolist() == truth["continuation"]
    # parents always precede children: no cycles by construction
    assert np.all(b.parent < np.arange(b.n_branches))
    assert ctx.warnings == {}


def test_skeleton_values():
    tree, _ = simple_tree(False)
    b = run(tree)[0].branches
    # stem: straight, 4 m, base radius 0.2 (measured over the first bin: a little tapered)
    assert b.length[0] == pytest.approx(4.0, abs=0.02)
    assert b.radius[0] == pytest.approx(0.195, abs=0.01)
    np.testing.assert_allclose(b.base[0], [0, 0, 0], atol=0.02)
    np.testing.assert_allclose(b.tip[0], [0, 4, 0], atol=0.02)
    # side branch A starts inside the stem at y = 1.2 and attaches at arc length ~1.2
    assert b.attach_s[1] == pytest.approx(1.2, abs=0.05)
    # curved branch: the skeleton follows the bend, longer than the chord
    chord = np.linalg.norm(b.tip[1] - b.base[1])
    assert b.length[1] > chord
    # vertex arc length runs from 0 at the base to the length at the tip
    vs = b.vertex_s[b.vertex_branch == 0]
    assert vs.min() == pytest.approx(0, abs=0.02) and vs.max() == pytest.approx(4.0, abs=0.02)


def test_seams_are_welded_even_when_every_triangle_is_split():
    tree, truth = simple_tree(False)
    t = tree.trunk
    f = t.faces.reshape(-1)
    flat = Mesh(t.positions[f], t.normals[f], t.uvs[f], np.arange(len(f)).reshape(-1, 3))
    out, _ = run(Tree(source="flat", trunk=flat))
    assert out.branches.n_branches == len(truth["parent"])
    assert out.branches.parent.tolist() == truth["parent"]


def test_weld_and_components_are_stable():
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 0, 0], [2, 0, 0.0]])
    np.testing.assert_array_equal(weld(p, 1e-9), [0, 1, 0, 2])
    faces = np.array([[0, 1, 3], [2, 1, 3]])
    n, lab = components(weld(p, 1e-9), faces)
    assert n == 1 and set(lab.tolist()) == {0}


@pytest.mark.parametrize("flat", [False, True])
def test_close_pairs_are_the_k_d_trees(flat):
    """The weld's x sweep finds exactly the pairs cKDTree.query_pairs finds: duplicates, pairs
    just inside and just outside the tolerance, and a mesh flat in x (the k-d tree fallback)."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(7)
    tol = 1e-5
    base = rng.normal(size=(400, 3))
    near = base + rng.normal(size=(400, 3)) * tol * rng.choice([0.0, 0.3, 0.57, 0.6, 2.0], (400, 1))
    pos = np.concatenate([base, near, base[:50]])
    if flat:
        pos[:, 0] = 0.25
    ours = {tuple(p) for p in np.sort(close_pairs(pos, tol), axis=1).tolist()}
    ref = {tuple(p) for p in np.sort(cKDTree(pos).query_pairs(tol, output_type="ndarray"),
                                     axis=1).tolist()}
    assert ours == ref and len(ref) >= 300
    assert len(close_pairs(pos[:1], tol)) == 0


def test_close_pairs_dense_in_x_goes_to_the_k_d_tree_at_once(monkeypatch):
    """A cloud whose points see many others within the window along x (as a forest of trees side
    by side in one file does, its weld tolerance growing with its width) is answered by the k-d
    tree without the sweep, with the same pairs; a sparse one keeps the sweep."""
    from scipy.spatial import cKDTree

    from vegbake.hierarchy import segment

    rng = np.random.default_rng(3)
    tol = 1e-3
    dense = np.column_stack([rng.uniform(0, 0.2, 4000), rng.uniform(0, 10, (4000, 2))])
    dense = np.concatenate([dense, dense[:300] + 0.4 * tol])
    sparse_x = dense * [100.0, 1.0, 1.0]
    assert segment._dense_in_x(np.sort(dense[:, 0]), tol)
    assert not segment._dense_in_x(np.sort(sparse_x[:, 0]), tol)
    passes = []
    real_stack = segment.np.stack

    def counting_stack(*a, **k):  # one np.stack per sweep pass
        passes.append(1)
        return real_stack(*a, **k)

    monkeypatch.setattr(segment.np, "stack", counting_stack)
    got = close_pairs(dense, tol)
    monkeypatch.setattr(segment.np, "stack", real_stack)
    assert passes == []
    ref = {tuple(p) for p in np.sort(cKDTree(dense).query_pairs(tol, output_type="ndarray"), axis=1).tolist()}
    assert {tuple(p) for p in np.sort(got, axis=1).tolist()} == ref and len(ref) >= 300
    ref_s = {tuple(p) for p in np.sort(cKDTree(sparse_x).query_pairs(tol, output_type="ndarray"), axis=1).tolist()}
    assert {tuple(p) for p in np.sort(close_pairs(sparse_x, tol), axis=1).tolist()} == ref_s


def test_bush_has_several_roots():
    parts = [tube([x, 0, z], [0.1 * x, 1, 0.1 * z], 2.0, 0.1, 0.05, sides=10, rings=6)
             for x, z in ((0, 0), (0.6, 0.1), (-0.5, 0.4))]
    parts.append(tube([0.05, 1.0, 0], [1, 0.5, 0], 0.6, 0.04, 0.015, sides=6, rings=4))
    pos, nrm, uv, fac = merge(parts)
    out, ctx = run(Tree(source="bush", trunk=Mesh(pos, nrm, uv, fac)))
    b = out.branches
    assert int((b.parent < 0).sum()) == 3
    assert b.level.tolist() == [0, 0, 0, 1]
    assert b.parent[3] in (0, 1, 2)
    # the twig sits on the stem at x = 0
    assert np.linalg.norm(b.base[b.parent[3]][[0, 2]]) < 0.05
    assert ctx.warnings == {}


def test_orphan_twig_attaches_with_a_counted_warning():
    parts = [tube([0, 0, 0], [0, 1, 0], 3.0, 0.15, 0.08, sides=10, rings=7),
             tube([0.5, 2.0, 0], [1, 0.3, 0], 0.5, 0.03, 0.01, sides=6, rings=4)]
    pos, nrm, uv, fac = merge(parts)
    out, ctx = run(Tree(source="orphan", trunk=Mesh(pos, nrm, uv, fac)))
    assert out.branches.parent.tolist() == [-1, 0]
    assert out.branches.orphans == 1
    assert sum(ctx.warnings.values()) == 1


def _detached_branch_tree(tip_gap, base_gap=0.45):
    """A trunk, a limb B (a side branch of it) and a detached branch D that touches nothing.

    D's thick base (radius 0.05) lies ``base_gap`` from the trunk's axis (the trunk's radius
    there 0.135); its thin tip (0.005) lies
    ``tip_gap`` from B's axis (B's radius there 0.0175), off B's side.  Returns the tree and
    D's tip.
    """
    limb_dir = np.array([1.0, 0.6, 0.0]) / np.linalg.norm([1.0, 0.6, 0.0])
    on_limb = np.array([0.0, 1.5, 0.0]) + 1.5 * limb_dir
    base = np.array([base_gap, 2.6, 0.0])
    tip = on_limb + [0.0, 0.0, tip_gap]
    parts = [tube([0, 0, 0], [0, 1, 0], 4.0, 0.2, 0.1, sides=12, rings=9),
             tube([0, 1.5, 0], limb_dir, 2.0, 0.04, 0.01, sides=8, rings=6),
             tube(base, tip - base, np.linalg.norm(tip - base), 0.05, 0.005, sides=8, rings=6)]
    pos, nrm, uv, fac = merge(parts)
    return Tree(source="detached", trunk=Mesh(pos, nrm, uv, fac)), tip


def _detached(out):
    """The branches, the orphan (D) and the one stem (the trunk)."""
    b = out.branches
    assert b.orphan.sum() == 1 and (b.parent < 0).sum() == 1
    return b, int(np.nonzero(b.orphan)[0][0]), int(np.nonzero(b.parent < 0)[0][0])


def test_orphan_hangs_from_its_thick_end_when_its_tip_is_only_a_little_nearer():
    # trellis_s41563 welded: a detached branch's tip was 2.04 base radii nearer a wrong
    # branch than its base was to its parent, and it hung from its tip, upside down.  Here
    # the tip is 0.35 from the limb's axis, the base 0.45 from the trunk's: 2 base radii
    # nearer, under the 4 (parents.ORPHAN_TIP_RADII) a tip must win by
    tree, _ = _detached_branch_tree(0.35)
    out, ctx = run(tree)
    b, d, trunk = _detached(out)
    assert b.n_branches == 3 and b.orphans == 1 and sum(ctx.warnings.values()) == 1
    assert b.parent[d] == trunk                      # before: the limb (by the tip)
    np.testing.assert_allclose(b.base[d], [0.45, 2.6, 0.0], atol=0.03)  # before: the tip
    assert b.radius[d] == pytest.approx(0.05, rel=0.15)
    assert b.radius_tip[d] < 0.5 * b.radius[d]
    assert b.level.tolist() == [0, 1, 1]


def test_orphan_hangs_from_its_tip_where_the_tip_is_clearly_nearer_or_touching():
    # tip 0.08 from the limb's axis (off its surface: not a contact), 7.4 base radii nearer
    # than the base is to the trunk's; a tip within one base radius of the limb's axis (0.04,
    # 0.0225 off its surface) touches it: it wins though only 3.4 base radii nearer (bush_3_s2
    # welded: twig pieces whose tip is their true base)
    for gap, base_gap in ((0.08, 0.45), (0.04, 0.21)):
        tree, tip = _detached_branch_tree(gap, base_gap)
        out, _ = run(tree)
        b, d, trunk = _detached(out)
        assert b.orphans == 1
        assert b.parent[d] != trunk and b.parent[b.parent[d]] == trunk  # the limb
        np.testing.assert_allclose(b.base[d], tip, atol=0.03)
        assert b.radius[d] < 0.5 * b.radius_tip[d]


def test_coincident_chain_junction_welds_into_one_branch():
    # a continuation whose first ring coincides with the previous tip ring is joined by
    # the weld: one logical branch, which is how a continuation is treated anyway
    a = tube([0, 0, 0], [0, 1, 0], 2.0, 0.2, 0.15, sides=10, rings=5)
    b = tube([0, 2.0, 0], [0, 1, 0], 2.0, 0.15, 0.1, sides=10, rings=5)
    pos, nrm, uv, fac = merge([a, b])
    out, _ = run(Tree(source="chain", trunk=Mesh(pos, nrm, uv, fac)))
    assert out.branches.n_branches == 1
    assert out.branches.length[0] == pytest.approx(4.0, abs=0.03)


def test_flipped_branch_orientation():
    # a side branch written tip-first must still have its base on the stem
    s = tube([0, 0, 0], [0, 1, 0], 3.0, 0.15, 0.08, sides=10, rings=7)
    c = list(tube([0.1, 1.5, 0], [1, 0.2, 0], 1.0, 0.05, 0.02, sides=6, rings=5))
    c[3] = c[3][::-1].copy()  # reversed face order, same geometry
    n_ring = 7
    order = np.arange(len(c[0])).reshape(5, n_ring)[::-1].reshape(-1)
    inv = np.argsort(order)
    c = [c[0][order], c[1][order], c[2][order], inv[c[3]]]
    pos, nrm, uv, fac = merge([s, tuple(c)])
    out, _ = run(Tree(source="flip", trunk=Mesh(pos, nrm, uv, fac)))
    b = out.branches
    assert b.parent.tolist() == [-1, 0]
    assert b.base[1][0] < 0.15 and b.tip[1][0] > 0.9


def test_a_welded_trunk_is_one_branch_with_a_warning():
    big = tube([0, 0, 0], [0, 1, 0], 3.0, 0.2, 0.1, sides=40, rings=40)
    out, ctx = run(Tree(source="welded.obj", trunk=Mesh(*big)))
    assert out.branches.n_branches == 1 and out.branches.parent.tolist() == [-1]
    (stage, msg), = ctx.warnings
    assert stage == "segment" and "one connected segment" in msg and "welded.obj" in msg
    small = tube([0, 0, 0], [0, 1, 0], 3.0, 0.2, 0.1, sides=8, rings=6)
    assert run(Tree(source="stick", trunk=Mesh(*small)))[1].warnings == {}


def test_arborescence_is_the_minimum_on_random_graphs():
    """Chu-Liu/Edmonds against brute force over every parent choice (small random graphs)."""
    import itertools

    from vegbake.hierarchy.arborescence import edmonds as _edmonds

    rng = np.random.default_rng(7)
    for _ in range(60):
        n = int(rng.integers(2, 6))
        par, child = [], []
        for v in range(n):
            par.append(-1)
            child.append(v)  # every node can hang from the root
            for u in range(n):
                if u != v and rng.random() < 0.7:
                    par.append(u)
                    child.append(v)
        par, child = np.array(par), np.array(child)
        cost = np.round(rng.random(len(par)) * 4, 1)  # ties happen
        cost[par < 0] += 2.0
        out = _edmonds(n, par, child, cost)
        assert (child[out] == np.arange(n)).all()
        parent = par[out]
        for v in range(n):  # every node reaches the root: no cycles
            seen, u = 0, v
            while u >= 0 and seen <= n:
                u, seen = parent[u], seen + 1
            assert u < 0
        best = np.inf
        options = [np.nonzero(child == v)[0] for v in range(n)]
        for pick in itertools.product(*options):
            p = par[list(pick)]
            ok = True
            for v in range(n):
                seen, u = 0, v
                while u >= 0 and seen <= n:
                    u, seen = p[u], seen + 1
                ok &= u < 0
            if ok:
                best = min(best, cost[list(pick)].sum())
        assert cost[out].sum() == pytest.approx(best)


@pytest.mark.parametrize("kept", [1, 2])
def test_rings_collapsed_by_the_weld_still_make_a_ring_skeleton(kept):
    """ez-tree's thinnest twigs: inner rings thinner than the weld tolerance weld into one or
    two vertices, and their centres zigzag.  The skeleton still runs through every ring
    centre (the generator's own centre line), not a smoothed binned polyline."""
    rings, sides = 11, 3
    pos, nrm, uv, faces = tube([0, 0, 0], [0, 1, 0], 1.0, 0.02, 0.02, sides=sides, rings=rings)
    p = pos.reshape(rings, sides + 1, 3).copy()
    centre = p[:, :sides].mean(axis=1)
    zig = 0.04 * np.where(np.arange(rings) % 2, 1.0, -1.0)
    centre[:, 0] += zig
    p += zig[:, None, None] * np.array([1.0, 0, 0])
    # rings 3..8 collapse: all (or all but one) of their vertices on one point
    for i in range(3, rings - 2):
        p[i, :] = centre[i]
        if kept == 2:
            p[i, [0, sides]] = centre[i] + [0, 0, 0.01]          # with its seam twin
    tree = Tree(source="zigzag", trunk=Mesh(p.reshape(-1, 3), nrm, uv, faces))
    b = run(tree)[0].branches
    assert b.n_branches == 1
    cen = np.where(np.arange(rings)[:, None] < 3, p[:, :sides].mean(axis=1), centre)
    if kept == 2:
        cen[3:rings - 2] = 0.5 * (centre[3:rings - 2] + p[3:rings - 2, 0])
    truth = np.linalg.norm(np.diff(cen, axis=0), axis=1).sum()
    assert b.length[0] == pytest.approx(truth, rel=1e-6)
    assert b.length[0] > 1.05                  # the zigzag is longer than the chord
