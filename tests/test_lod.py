"""LOD chains (#12): wind consistency against the numpy oracle, leaf thinning, export."""

import dataclasses

import numpy as np
import pytest

from gpu_util import requires_gpu
from lod_build import NO_BAKES, build_lod as _build
from validator import problems, validate
from vegbake.bake.stages import BakeOptions
from vegbake.examples import PRESETS, write_example
from vegbake.geometry.triangles import closest_on_triangles
from vegbake.lod import LodOptions, level_tree
from vegbake.lod.bark import twig_widths_px
from vegbake.lod.coverage import Views
from vegbake.lod.leaves import leaf_areas
from vegbake.pipeline import Context
from vegbake.viewer.gltf import load_scene
from vegbake.wind.animate import animate_bark, animate_leaves, branch_displacement, decode_noise
from vegbake.wind.params import WindParams


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    # coarse settings (half-pixel bark error, 2-pixel leaf cells) at 300, 150, 75, 37 px:
    # twigs go and leaves thin out, which the wind must survive
    return _build(tmp_path_factory.mktemp("lod"), "demo", screen_height=300.0, error_px=0.5,
                  cell_px=2.0)


@pytest.fixture(scope="module")
def demo_ratio(tmp_path_factory):
    # the targeted chain: level k keeps about 0.5**k of LOD 0, switch heights from the limits
    # (every level animated, so the wind test has motion to compare)
    return _build(tmp_path_factory.mktemp("lod_ratio"), "demo", screen_height=300.0,
                  error_px=0.5, cell_px=2.0, ratio=0.5, static_px=0.0)


@pytest.fixture(scope="module", params=["halved", "ratio"])
def chain(request):
    return request.getfixturevalue("demo" if request.param == "halved" else "demo_ratio")


def _used(prims):
    """A level's primitives cut down to the vertices their indices use, renumbered: a level
    indexes into LOD 0's vertex accessors (io/gltf_lod_share.py), and these are its own vertices in
    the order the LOD stage keeps them (sorted LOD-0 ids, trunk_source / leaf_source)."""
    out = []
    for p in prims:
        used, inv = np.unique(p.indices, return_inverse=True)
        fields = {f: getattr(p, f)[used] for f in ("positions", "normals", "uvs", "tangents",
                                                    "colors", "colors_back", "bounce", "weights", "rows",
                                                    "pivots", "curve")
                  if getattr(p, f) is not None}
        out.append(dataclasses.replace(p, indices=inv.astype(np.uint32), **fields))
    return out


def _curve(prim):
    """A viewer primitive's curve offsets as the oracle takes them, (n, 4, 3)."""
    return None if prim.curve is None else prim.curve.transpose(0, 2, 1)


def _oracle(scene_level, tree, params, t):
    """Animated (bark, leaves) positions of one level read from the file."""
    wd = tree.wind
    noise = decode_noise(wd.noise)
    bark, leaves = scene_level[0], scene_level[1]
    pb = animate_bark(bark.positions, bark.weights, bark.rows, wd.packed, noise, params, t,
                      wd.levels, _curve(bark))
    pl, _ = animate_leaves(leaves.positions, leaves.normals, leaves.weights, leaves.rows,
                           leaves.pivots, wd.packed, noise, params, t, wd.levels, _curve(leaves))
    return pb, pl


def _closest_on_triangles(a, b, c, p):
    """Closest points on triangles (a, b, c) to points p, as barycentric (n, 3).

    The point from :func:`vegbake.geometry.triangles.closest_on_triangles` (Ericson 5.1.5),
    its weights from the 2x2 normal equations of ``q - a = v ab + w ac``.
    """
    q = closest_on_triangles(p, a, b, c)
    ab, ac, aq = b - a, c - a, q - a
    d00, d01, d11 = (np.einsum("ij,ij->i", x, y) for x, y in ((ab, ab), (ab, ac), (ac, ac)))
    d20, d21 = np.einsum("ij,ij->i", aq, ab), np.einsum("ij,ij->i", aq, ac)
    with np.errstate(all="ignore"):
        den = d00 * d11 - d01 * d01
        v, w = (d11 * d20 - d01 * d21) / den, (d00 * d21 - d01 * d20) / den
    return np.nan_to_num(np.stack([1 - v - w, v, w], axis=1))


def _nearest_surface(pos0, faces0, points, face_branch, point_branch, k=48):
    """(corner vertex indices (n, 3), barycentric (n, 3)) of the nearest LOD-0 surface point
    on the point's own branch (segment): where a child's base ring touches its parent, the
    parent's surface is as near, but the vertex came from the child."""
    from scipy.spatial import cKDTree

    tri = pos0[faces0]
    cand = cKDTree(tri.mean(axis=1)).query(points, k=min(k, len(faces0)))[1]
    best_d = np.full(len(points), np.inf)
    best_f = np.zeros(len(points), np.int64)
    best_b = np.zeros((len(points), 3))
    for j in range(cand.shape[1]):
        f = cand[:, j]
        bary = _closest_on_triangles(tri[f, 0], tri[f, 1], tri[f, 2], points)
        q = np.einsum("nk,nkj->nj", bary, tri[f])
        d = np.linalg.norm(q - points, axis=1)
        d[face_branch[f] != point_branch] = np.inf
        better = d < best_d
        best_d[better], best_f[better], best_b[better] = d[better], f[better], bary[better]
    return faces0[best_f], best_b


def test_lod_vertices_move_like_lod0_surface(chain):
    """At strength 2 and several times, a LOD-k bark vertex moves like the nearest LOD-0
    surface point (barycentric blend of that triangle's motion) and a LOD-k leaf card moves
    like its LOD-0 card scaled about the moving petiole, to 1 % of the sway amplitude.
    Per-vertex wind data is read back from the written file."""
    tree, glb = chain
    scene = load_scene(glb)
    assert len(scene.lods) == 4
    wd = tree.wind
    noise = decode_noise(wd.noise)
    params = dataclasses.replace(WindParams.from_extension(wd.params), strength=2.0)
    lod0 = scene.lods[0]
    faces0 = lod0[0].indices.reshape(-1, 3).astype(np.int64)
    vb = tree.branches.vertex_branch
    face_branch = vb[faces0[:, 0]]
    for t in (0.0, 2.7, 11.3):
        b0, l0 = _oracle(lod0, tree, params, t)
        d0 = b0 - lod0[0].positions
        amplitude = np.linalg.norm(d0, axis=1).max()
        assert amplitude > 0.01 * tree.height          # the test has something to compare
        for k, level in enumerate(scene.lods[1:], start=1):
            level = _used(level)
            bk, lk = _oracle(level, tree, params, t)
            corners, bary = _nearest_surface(lod0[0].positions.astype(np.float64), faces0,
                                             level[0].positions.astype(np.float64), face_branch,
                                             vb[tree.lods[k].trunk_source])
            expect = np.einsum("nk,nkj->nj", bary, d0[corners])
            err = np.linalg.norm(bk - level[0].positions - expect, axis=1)
            assert err.max() <= 0.01 * amplitude, (k, t, err.max() / amplitude)
            # leaves: the LOD-0 card each came from, scaled about its (moving) petiole
            lv = tree.lods[k]
            src = lv.leaf_source
            s = lv.leaf_scale[np.searchsorted(lv.leaf_ids, wd.leaf_of_vertex[src])]
            leaf0 = lod0[1]
            moved = leaf0.pivots[src, :3] + branch_displacement(
                leaf0.weights[src], leaf0.rows[src], wd.packed, noise, params, t, wd.levels,
                _curve(leaf0)[src])
            expect_l = moved + s[:, None] * (l0[src] - moved)
            err_l = np.linalg.norm(lk - expect_l, axis=1)
            assert err_l.max() <= 0.01 * amplitude, (k, t, err_l.max() / amplitude)


def test_leaf_thinning_keeps_area_and_is_nested(chain):
    tree, _ = chain
    wd = tree.wind
    n = len(wd.leaf_branch)
    a0 = leaf_areas(tree.leaves.positions, tree.leaves.faces, wd.leaf_of_vertex, n).sum()
    kept_before = np.arange(n)
    counts = []
    for lv in tree.lods[1:]:
        ids = lv.leaf_ids
        assert np.isin(ids, kept_before).all()          # a leaf once gone never returns
        kept_before = ids
        remap = np.searchsorted(ids, wd.leaf_of_vertex[lv.leaf_source])
        area = leaf_areas(lv.leaves.positions, lv.leaves.faces, remap, len(ids)).sum()
        # at most the cluster's area: the scales are calibrated down to LOD 0's coverage
        assert area <= 1.001 * a0 and area > 0.3 * a0
        counts.append(len(ids))
        # twigs narrower than half a pixel are gone unless they carry a kept card
        thin = twig_widths_px(tree.branches, tree.height, lv.switch_height) < 0.5
        carriers = np.zeros(tree.branches.n_branches, bool)
        carriers[wd.leaf_branch[ids]] = True
        needed = carriers.copy()
        for _ in range(8):                              # carriers and their ancestors
            par = tree.branches.parent[needed]
            needed[par[par >= 0]] = True
        stems = tree.branches.parent < 0
        assert not (lv.branches_kept & thin & ~needed & ~stems).any()
        assert (~lv.branches_kept & thin).any() or lv is not tree.lods[-1]
        assert lv.branches_kept[wd.leaf_branch[ids]].all()   # no floating leaves
    assert counts == sorted(counts, reverse=True) and counts[-1] < 0.7 * n
    assert tree.lods[-1].branches_kept.sum() < tree.branches.n_branches


@requires_gpu()
def test_levels_keep_coverage(demo_ratio):
    """#21 C1: every level of a thinned chain covers what LOD 0 covers (|Σα_k/Σα_0 - 1| <=
    5 %, rendered by the viewer, 4x supersampled, two azimuths) at a size where the tree is
    drawn; area-preserving scales over-filled it (demo at 120 px: +8.2 / +9.3 / +12.1 %;
    calibrated 0.1 / 1.2 / 0.6 %, measured)."""
    from vegbake.lod.measure import measure_criteria

    tree, glb = demo_ratio
    assert all(0 < lv.errors["leaf_scale_gamma"] < 1 for lv in tree.lods[1:])
    scene = load_scene(glb)
    res = measure_criteria(scene, heights={k: [120.0] for k in (1, 2, 3)}, supersample=4)
    for r in res:
        assert r["c1"] <= 0.05, (r["level"], r["c1"])
        assert r["floor"]["c1"] <= 0.01                   # the wind's own change is smaller


def test_level_triangles_fall(demo):
    tree, _ = demo
    tris = [lv.triangles for lv in tree.lods]
    assert all(a > b for a, b in zip(tris, tris[1:]))
    # measured on demo: 0.504 (14 763 of 29 284; 0.431 on the demo before its retune, under
    # 0.6): the bound keeps that 1.39x margin
    assert tris[-1] < 0.7 * tris[0]
    for lv in tree.lods[1:]:
        assert lv.errors["bark_px"] <= 0.5 + 1e-6


def test_ratio_chain_meets_targets_and_switches_where_the_metric_allows(demo_ratio):
    """``ratio=0.5``: level k keeps at most 0.5**k of LOD 0's leaf cards and fewer triangles
    than the level before (a real saving); its switch height is the largest (at most the
    finer level's) at which the predicted bark and leaf-cluster errors meet their limits,
    so one of them is at its limit, or the finer level's height binds, or twigs had to go
    (the switch moved out until the triangle target was met)."""
    tree, _ = demo_ratio
    n = len(tree.wind.leaf_branch)
    tris = [lv.triangles for lv in tree.lods]
    assert tris[1] <= 0.75 * tris[0] and all(a > b for a, b in zip(tris, tris[1:])), tris
    heights = [lv.switch_height for lv in tree.lods]
    assert heights[0] == 300.0 and all(a >= b > 0 for a, b in zip(heights, heights[1:]))
    assert heights[1] < 300.0                         # not a fixed halving: from the metric
    for k, lv in enumerate(tree.lods[1:], start=1):
        assert len(lv.leaf_ids) <= round(0.5 ** k * n), (k, len(lv.leaf_ids))
        e = lv.errors
        assert e["bark_px"] <= 0.5 + 1e-6 and e["leaf_cell_px"] <= 2.0 + 1e-6, e
        bound = min(heights[k - 1], 0.5 * tree.height / max(e["bark_m"], 1e-30),
                    2.0 * tree.height / max(e["leaf_cell_m"], 1e-30))
        assert lv.switch_height <= bound * (1 + 1e-9)
        at_limit = max(e["bark_px"] / 0.5, e["leaf_cell_px"] / 2.0) > 0.99
        assert at_limit or lv.switch_height == heights[k - 1] or (~lv.branches_kept).any()


@requires_gpu()
def test_image_error_at_switch_distance(tmp_path):
    """Default settings: LOD k against LOD 0, rendered by the bundled viewer at the same time,
    camera and exposure at LOD k's switch distance (4x supersampled): RMSE over the tree's
    pixels <= 1.75/255 (the 2/255 criterion with the margin demo has), and CIEDE2000 below a
    just-noticeable difference on average."""
    from vegbake.lod.measure import measure_levels

    tree, glb = _build(tmp_path, "demo", screen_height=300.0,
                       bake=BakeOptions(leaf_size=64, ao_rays=8, bark_size=64))
    tris = [lv.triangles for lv in tree.lods]
    assert all(a > b for a, b in zip(tris, tris[1:]))
    results = measure_levels(load_scene(glb), time=2.0, supersample=4)
    assert [r["level"] for r in results] == [1, 2, 3]
    # measured on demo (levels 1-3 at 150, 75, 37.5 px): tree pixels 4918, 1394, 387; RMSE
    # 0.69, 1.28, 1.38 /255; ΔE00 mean 0.03, 0.08, 0.13.  The bounds keep the margins they had
    # on the demo before its retune (min 255 px under 100; worst 1.58/255 under 2/255):
    # 2.55x and 1.27x.  The ΔE00 bound is the just-noticeable difference itself.
    for r in results:
        assert r["tree_pixels"] > 150
        assert r["rmse"] <= 1.75 / 255, r
        assert r["delta_e_mean"] < 1.0, r


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_lod_chain_validates_on_every_preset(tmp_path, preset):
    bake = BakeOptions(ao=True, hl2=False, bark_size=0, ao_rays=4) if preset == "small" else NO_BAKES
    tree, glb = _build(tmp_path, preset, levels=3, bake=bake)
    # and the budget at 200 px with the coarse settings (it chooses the number of levels)
    budget, glb_b = _build(tmp_path / "budget", preset, levels=1, bake=bake, budget=True,
                           screen_height=200.0, error_px=0.5, cell_px=1.0)
    assert len(budget.lods) >= 2
    for report in validate(glb, glb_b):
        assert report["issues"]["numErrors"] == 0 and not problems(report), problems(report)
    scene = load_scene(glb)
    assert len(scene.lods) == 3
    for k, level in enumerate(scene.lods):
        assert len(level) == len(scene.lods[0])
        for p in level:
            assert p.weights is not None and p.rows is not None   # wind attributes
            if preset == "small":
                assert p.colors is not None                      # AO carried
    assert scene.lod_heights == [lv.switch_height for lv in tree.lods]
    from vegbake.cli.inspect import inspect_file

    info = inspect_file(glb)["lods"]
    assert [lv["triangles"] for lv in info] == [lv.triangles for lv in tree.lods]


def test_lod_build_is_byte_identical(tmp_path):
    a = _build(tmp_path / "a", "small", levels=3, error_px=0.5, cell_px=1.0)[1].read_bytes()
    b = _build(tmp_path / "b", "small", levels=3, error_px=0.5, cell_px=1.0)[1].read_bytes()
    assert a == b


def test_viewer_key_freezes_levels():
    from vegbake.viewer.app import ViewerState, apply_key
    from vegbake.wind.params import WindParams

    p = WindParams().resolved(5.0)
    s = ViewerState(params=p, original=p, lods=3)
    seen = []
    for _ in range(4):
        apply_key(s, "k")
        seen.append(s.frozen)
    assert seen == [0, 1, 2, None]
    assert "LOD auto" in s.messages[-1]


@requires_gpu()
def test_viewer_draws_the_level_the_distance_selects(demo, tmp_path):
    """The window code path on an offscreen canvas: zooming out switches to coarser levels,
    k freezes one, and the label over the frame names the level."""
    from rendercanvas.offscreen import RenderCanvas

    from vegbake.viewer.app import run_window, screen_pixels
    from vegbake.viewer.render import RenderOptions

    _, glb = demo
    scene = load_scene(glb)
    canvas, renderer, state = run_window(
        scene, RenderOptions(width=64, height=48, shadow_size=256), title="lod",
        config_out=tmp_path / "w.toml", canvas_class=RenderCanvas)
    cam = renderer.camera
    shown = []
    for pixels in (400.0, 100.0, 20.0):
        cam.distance *= screen_pixels(scene, cam, 48) / pixels
        img = np.asarray(canvas.draw())
        shown.append(state.shown)
    assert shown == [0, 1, 3]          # levels drawn up to 300, 150, 75, 37.5 px
    # the label box (dark, with white text) sits in the top left corner
    corner = img[8:20, 8:40, :3].astype(int)
    assert corner.max() > 200 and corner.min() < 60
    canvas.submit_event({"event_type": "key_down", "key": "k", "modifiers": ()})
    canvas._process_events()
    canvas.draw()
    assert state.frozen == 0 and state.shown == 0


def test_lods_and_budget_on_eztree(eztree_built, tmp_path):
    """Every ez-tree tree (a generator we did not write): a 4-level chain at 300 px with
    falling triangle counts, LOD 0's coverage kept and validator-clean files; the budget gives
    sane choices with their predicted errors."""
    from vegbake.io.gltf_write import write_glb_bytes
    from vegbake.lod import lod_stage
    from vegbake.lod.budget import plan_budget

    paths = []
    for name, (_, tree, _, _) in sorted(eztree_built.items()):
        ctx = Context(verbosity=0)
        # the coverage calibration (1-2 s a level) on one seed of each preset, for time (in
        # both chains: the targeted chain calibrating all 48 trees was 24 of the test's 57 s)
        calibrate = name.endswith("_s1")
        out = lod_stage(tree, LodOptions(levels=4, screen_height=300.0, error_px=0.5, method="halving",
                                         cell_px=1.0, coverage=calibrate), ctx)
        tris = [lv.triangles for lv in out.lods]
        assert all(a >= b for a, b in zip(tris, tris[1:])) and tris[-1] < tris[0], (name, tris)
        wd = out.wind
        if out.leaves is not None and out.leaves.n_faces:
            a0 = leaf_areas(out.leaves.positions, out.leaves.faces, wd.leaf_of_vertex,
                            len(wd.leaf_branch)).sum()
            lv = out.lods[-1]
            remap = np.searchsorted(lv.leaf_ids, wd.leaf_of_vertex[lv.leaf_source])
            a = leaf_areas(lv.leaves.positions, lv.leaves.faces, remap, len(lv.leaf_ids)).sum()
            # the scales are calibrated down from the clusters' area to LOD 0's coverage
            assert 0.3 * a0 < a <= 1.001 * a0, name
            if calibrate and lv.errors["leaf_scale_gamma"] < 1:
                views = Views((np.minimum(out.trunk.positions.min(0), out.leaves.positions.min(0)),
                               np.maximum(out.trunk.positions.max(0), out.leaves.positions.max(0))),
                              128)
                c0 = views.covered([(out.trunk.positions, out.trunk.faces, None, None),
                                    (out.leaves.positions, out.leaves.faces, None, None)])
                c = views.covered([(lv.trunk.positions, lv.trunk.faces, None, None),
                                   (lv.leaves.positions, lv.leaves.faces, None, None)])
                assert c == pytest.approx(c0, rel=0.05), name
        for lv in out.lods[1:]:
            if lv.animated:
                assert (wd.weights[lv.trunk_source] == level_tree(out, lv).wind.weights).all()
            else:     # its largest sway at its switch height is under static_px: no wind data
                assert level_tree(out, lv).wind is None
        plan = plan_budget(tree, 300.0)
        assert 16 <= plan["bark_size"] <= 1024 and 8 <= plan["ao_rays"] <= 128, (name, plan)
        assert plan["predicted"]["bark_texel_px"] <= 0.5 + 1e-9
        if "leaf_size" in plan:
            assert plan["predicted"]["leaf_texel_px"] <= 0.5 + 1e-9
        p = tmp_path / f"{name}.glb"
        p.write_bytes(write_glb_bytes(out))
        paths.append(p)
        # the targeted chain: about half the triangles per level, switch from the metric
        rt = lod_stage(tree, LodOptions(levels=3, screen_height=300.0, error_px=0.5, method="halving",
                                        cell_px=1.0, ratio=0.5, coverage=calibrate), ctx)
        tris = [lv.triangles for lv in rt.lods]
        assert tris[0] > tris[1] > tris[2], (name, tris)
        if rt.leaves is not None and rt.leaves.n_faces:
            n = len(rt.wind.leaf_branch)
            assert [len(lv.leaf_ids) <= round(0.5 ** k * n)
                    for k, lv in enumerate(rt.lods)] == [True] * 3, name
        assert all(a >= b for a, b in zip([lv.switch_height for lv in rt.lods],
                                          [lv.switch_height for lv in rt.lods][1:]))
        p = tmp_path / f"{name}_ratio.glb"
        p.write_bytes(write_glb_bytes(rt))
        paths.append(p)
    assert len(paths) >= 32
    for report in validate(*paths[::3]):
        assert report["issues"]["numErrors"] == 0 and not problems(report), problems(report)


def test_screen_height_budget_cli(tmp_path):
    """``--screen-height`` through the CLI: a small tree on screen gets small textures, few AO
    rays and static far levels; ``--json`` reports choices and predicted errors; a given
    ``--leaf-size`` is kept."""
    import json
    import subprocess
    import sys

    obj = tmp_path / "small.obj"
    write_example(obj, preset="small", seed=0)
    reports = {}
    for px, extra in ((600.0, []), (100.0, []), (100.0, ["--leaf-size", "64"])):
        out = tmp_path / f"s{px:g}{len(extra)}.glb"
        run = subprocess.run([sys.executable, "-m", "vegbake", "build", str(obj), "-o", str(out),
                              "--screen-height", str(px), "--lod-chain", "halving",
                              "--no-translucency" if extra else "--json",
                              *(["--json"] if extra else []), *extra, "-q"],
                             capture_output=True, text=True, check=True)
        reports[(px, bool(extra))] = json.loads(run.stdout)
    big, small = reports[(600.0, False)], reports[(100.0, False)]
    b, s = big["counts"]["budget"], small["counts"]["budget"]
    assert s["leaf_size"] < b["leaf_size"] and s["bark_size"] <= b["bark_size"]
    assert s["ao_rays"] <= b["ao_rays"]
    assert b["levels"] > s["levels"] >= 2                # halving down to 32 px
    for r in (big, small):
        # a planned level that saves under 5 % of the triangles is left out, and said so
        written = [lv["switchHeightPx"] for lv in r.get("lods", [])]
        dropped = r["counts"]["lod_dropped_switch_heights"]
        assert len(written[1:]) + len(dropped) == r["counts"]["budget"]["levels"] - 1
        tris = [lv["triangles"] for lv in r.get("lods", [])]
        assert all(b2 <= 0.95 * a2 for a2, b2 in zip(tris, tris[1:]))
        for lv in r.get("lods", []):
            assert set(lv["predictedErrorPx"]) >= {"bark_px", "leaf_cell_px", "sway_px"}
        assert all(v <= 0.5 + 1e-9 for k, v in r["counts"]["budget"]["predicted"].items()
                   if k.endswith("texel_px"))
    for lv in small.get("lods", []) + big.get("lods", []):
        assert lv["animated"] == (lv["predictedErrorPx"]["sway_px"] >= 0.5)
    kept = reports[(100.0, True)]["counts"]["budget"]
    assert "leaf_size" not in kept["chosen"]


def test_levels_index_into_lod0_vertices(demo):
    """#21 size: a level's primitives use LOD 0's vertex accessors with their own indices
    (the leaves' POSITION is LOD 0's with the scaled cards' corners moved), so the chain costs
    its indices and one position array, not a copy of every attribute."""
    import json
    import struct

    tree, glb = demo
    data = glb.read_bytes()
    doc = json.loads(data[20:20 + struct.unpack_from("<I", data, 12)[0]])
    base = doc["meshes"][0]["primitives"]
    for mesh in doc["meshes"][1:4]:
        for p, b in zip(mesh["primitives"], base):
            same = {k for k, v in p["attributes"].items() if b["attributes"].get(k) == v}
            assert same >= set(p["attributes"]) - {"POSITION"}, mesh["name"]
        bark, leaves = mesh["primitives"]
        assert bark["attributes"]["POSITION"] == base[0]["attributes"]["POSITION"]
        acc = doc["accessors"][leaves["attributes"]["POSITION"]]
        assert acc["count"] == doc["accessors"][base[1]["attributes"]["POSITION"]]["count"]
    scene = load_scene(glb)
    for k, lv in enumerate(tree.lods[1:], start=1):
        bark, leaves = _used(scene.lods[k])
        np.testing.assert_array_equal(bark.positions, lv.trunk.positions.astype(np.float32))
        np.testing.assert_array_equal(leaves.positions, lv.leaves.positions.astype(np.float32))
        np.testing.assert_array_equal(bark.indices.reshape(-1, 3), lv.trunk.faces)


def test_static_level_has_no_wind_attributes(tmp_path):
    """A level whose sway is under the static threshold is written without wind attributes
    (here forced with a huge threshold) and the viewer reads it as a static mesh."""
    tree, glb = _build(tmp_path, "small", levels=2, static_px=1e9)
    assert tree.lods[0].animated and not tree.lods[1].animated
    scene = load_scene(glb)
    assert all(p.weights is not None for p in scene.lods[0])
    assert all(p.weights is None and p.rows is None for p in scene.lods[1])
    # the static level's leaves (no pivots, primitive named "leaves") are still drawn as
    # leaves: alpha-tested, double sided, translucent (#21: the name test missed "leaves")
    bark, leaves = scene.lods[1]
    assert leaves.pivots is None and leaves.is_leaves and not bark.is_leaves
    report = validate(glb)[0]
    assert report["issues"]["numErrors"] == 0 and not problems(report)


def test_twig_leaves_keep_drops_bark_only(tmp_path):
    """``twig_leaves="keep"``: sub-pixel twigs go but every leaf stays (cells too small to
    thin), each with its own LOD-0 wind data."""
    tree, glb = _build(tmp_path, "small", levels=3, error_px=0.5, cell_px=1e-3,
                       twig_leaves="keep", screen_height=300.0)
    n = len(tree.wind.leaf_branch)
    last = tree.lods[-1]
    assert len(last.leaf_ids) == n
    assert last.branches_kept.sum() < tree.branches.n_branches
    assert not last.branches_kept[tree.wind.leaf_branch].all()   # leaves of dropped twigs stay
    scene = load_scene(glb)
    leaves = _used(scene.lods[-1])[1]
    np.testing.assert_array_equal(leaves.weights, scene.lods[0][1].weights[last.leaf_source])




def test_the_criteria_decode_srgb_by_table_bit_for_bit():
    """lod/measure.py decodes 8-bit sRGB through a 256-entry table (the per-pixel formula
    cost a cold chain's measurement ~2 % of its time): every code, and a frame box filtered
    and encoded again, are the formula's bits."""
    from vegbake.lod import measure

    def formula(img):
        x = img[..., :3].astype(np.float64) / 255.0
        return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)

    codes = np.arange(256, dtype=np.uint8).reshape(16, 16, 1).repeat(4, axis=2)
    assert np.array_equal(measure._linear8(codes), formula(codes))
    img = np.random.default_rng(3).integers(0, 256, (183, 177, 4), dtype=np.uint8)
    lin = formula(img)[:180, :176].reshape(45, 4, 44, 4, 3).mean(axis=(1, 3))
    srgb = np.where(lin <= 0.0031308, lin * 12.92, 1.055 * lin ** (1 / 2.4) - 0.055)
    assert np.array_equal(measure._downsample(img, 4), np.round(np.clip(srgb, 0, 1) * 255) / 255)
    assert measure._decode_lut()[[0, 10, 11, 255]].tolist() == pytest.approx(
        [0.0, 10 / 255 / 12.92, ((11 / 255 + 0.055) / 1.055) ** 2.4, 1.0], abs=0)
