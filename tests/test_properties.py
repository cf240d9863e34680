"""Property tests (hypothesis) over generated trees: build succeeds cleanly or fails in one line.

Generators: random tubes (trunk and branches of random rings, sides, radii, directions),
random leaf cards, then hostile edits: NaN/inf injection, index permutations, duplicate
vertices, degenerate faces, scales 1e-6..1e6.  For every example the build either exits 0
with finite accessors (and, checked in one validator run at the end, no validator errors)
or exits 2 with exactly one ``vegbake: error:`` line and no file left.  The same seed gives
the same bytes.  Example counts are small so the file runs in seconds.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from clirun import run_cli  # noqa: E402

OK: list = []
OUTCOMES: dict = {}
_KEEP = Path(tempfile.mkdtemp(prefix="vegbake_props_"))


def tube(base, axis, length, radius, rings, sides, taper):
    """(v, 3) ring vertices and (f, 3) faces of an open tapered tube."""
    axis = np.asarray(axis, float)
    axis /= np.linalg.norm(axis)
    u = np.cross(axis, [0.0, 0.0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    w = np.cross(axis, u)
    t = np.linspace(0, 1, rings)
    a = 2 * np.pi * np.arange(sides) / sides
    r = radius * (1 - taper * t)
    v = (np.asarray(base)[None, None] + (length * t)[:, None, None] * axis
         + r[:, None, None] * (np.cos(a)[None, :, None] * u + np.sin(a)[None, :, None] * w))
    i, k = np.meshgrid(np.arange(rings - 1), np.arange(sides), indexing="ij")
    p0 = i * sides + k
    p1 = i * sides + (k + 1) % sides
    f = np.concatenate([np.stack([p0, p1, p1 + sides], -1).reshape(-1, 3),
                        np.stack([p0, p1 + sides, p0 + sides], -1).reshape(-1, 3)])
    return v.reshape(-1, 3), f


@st.composite
def trees(draw):
    """(objects, scale): [(name, vertices, faces)] of a trunk, branches and leaf cards."""
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    height = draw(st.floats(1.0, 20.0))
    rings, sides = draw(st.integers(2, 8)), draw(st.integers(3, 10))
    objects = []
    v, f = tube([0, 0, 0], [0, 1, 0], height, height * draw(st.floats(0.01, 0.08)), rings, sides,
                draw(st.floats(0.0, 0.9)))
    objects.append(["Trunk", v, f])
    for b in range(draw(st.integers(0, 5))):
        at = rng.uniform(0.2, 0.9) * height
        d = rng.normal(size=3)
        d[1] = abs(d[1]) + 0.3
        vb, fb = tube([0, at, 0], d, height * rng.uniform(0.1, 0.5), height * 0.01, 3, 6, 0.5)
        objects.append([f"Branch{b}", vb, fb])
    n_leaves = draw(st.integers(0, 12))
    if n_leaves:
        centres = rng.uniform([-0.3, 0.5, -0.3], [0.3, 1.0, 0.3], (n_leaves, 3)) * height
        s = height * 0.03
        quad = np.array([[0, 0, 0], [s, 0, 0], [s, s, 0], [0, s, 0]])
        vl = (centres[:, None] + quad[None]).reshape(-1, 3)
        q = np.arange(n_leaves)[:, None] * 4
        fl = np.concatenate([q + [0, 1, 2], q + [0, 2, 3]])
        objects.append(["Leaves", vl, fl])
    return objects


EDITS = ("none", "nan", "inf", "permute", "duplicate", "degenerate", "huge")


def apply_edit(objects, edit, rng):
    obj = objects[int(rng.integers(len(objects)))]
    v, f = obj[1].copy(), obj[2].copy()
    if edit == "nan" or edit == "inf":
        v[int(rng.integers(len(v))), int(rng.integers(3))] = np.nan if edit == "nan" else np.inf
    elif edit == "huge":
        v[int(rng.integers(len(v))), 0] = 1e39
    elif edit == "permute":
        perm = rng.permutation(len(v))
        inv = np.empty_like(perm)
        inv[perm] = np.arange(len(v))
        v, f = v[perm], inv[f]
        f = f[rng.permutation(len(f))]
    elif edit == "duplicate":
        k = max(1, len(v) // 3)
        pick = rng.choice(len(v), k, replace=False)
        dup = np.arange(len(v), len(v) + k)
        v = np.concatenate([v, v[pick]])
        remap = np.arange(len(v))
        remap[pick] = dup
        f = np.where(rng.random(f.shape) < 0.5, remap[f], f)
    elif edit == "degenerate":
        bad = np.stack([f[:, 0], f[:, 0], f[:, 1]], 1)[: max(1, len(f) // 4)]
        f = np.concatenate([f, bad, f[:2]])  # repeated corners and duplicate faces
    obj[1], obj[2] = v, f
    return objects


def write_obj(path: Path, objects):
    lines, base = [], 0
    for name, v, f in objects:
        lines.append(f"o {name}")
        lines += ["v %r %r %r" % tuple(float(x) for x in p) for p in v]
        lines += ["f %d %d %d" % tuple(int(i) + base + 1 for i in t) for t in f]
        base += len(v)
    path.write_text("\n".join(lines) + "\n")


def build(args):
    code, _, err = run_cli(args)
    return code, err


def check_outcome(d: Path, code, se, out: Path):
    from vegbake.io.gltf_data import GltfData

    if code == 0:
        assert "Traceback" not in se
        g = GltfData.open(out)
        for i in range(len(g.json["accessors"])):
            assert np.isfinite(g.accessor(i, as_float=True)).all(), i
        keep = _KEEP / f"{len(OK):03d}.glb"
        shutil.copy(out, keep)
        OK.append(keep)
    else:
        lines = [ln for ln in se.splitlines() if ln.strip()]
        assert code == 2, se
        assert len(lines) == 1 and lines[0].startswith("vegbake: error: "), se
        assert not out.exists() and not [p for p in d.iterdir() if p.suffix == ".tmp"]


@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(trees(), st.sampled_from(EDITS), st.integers(-6, 6), st.integers(0, 2 ** 16))
def test_build_succeeds_cleanly_or_fails_in_one_line(objects, edit, exponent, seed):
    rng = np.random.default_rng(seed)
    objects = apply_edit(objects, edit, rng)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        write_obj(d / "t.obj", objects)
        out = d / "t.glb"
        code, se = build(["build", str(d / "t.obj"), "-o", str(out), "--scale", f"1e{exponent}",
                          "--no-translucency", "--ao-rays", "2", "--noise-size", "8", "-q",
                          "--seed", str(seed)])
        check_outcome(d, code, se, out)
        key = "ok" if code == 0 else se.split(":")[2].strip()  # the failing stage
        OUTCOMES[(edit, key)] = OUTCOMES.get((edit, key), 0) + 1
        if edit in ("nan", "inf") or (edit == "huge" and 1e39 * 10.0 ** exponent > 1e36):
            assert code == 2  # never a silent build from non-finite or unholdable input


@settings(max_examples=3, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(trees(), st.integers(0, 1000))
def test_same_seed_same_bytes(objects, seed):
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        write_obj(d / "t.obj", objects)
        outs = []
        for k in range(2):
            out = d / f"o{k}.glb"
            code, se = build(["build", str(d / "t.obj"), "-o", str(out), "--no-translucency", "--ao-rays",
                              "2", "--noise-size", "8", "-q", "--seed", str(seed)])
            check_outcome(d, code, se, out)
            outs.append(out.read_bytes() if code == 0 else None)
        assert outs[0] == outs[1]


def test_generated_outputs_are_validator_clean():
    from validator import validate

    assert OK, "no generated build succeeded"
    print("property outcomes (edit, result): ", dict(sorted(OUTCOMES.items())))
    for rep in validate(*OK):
        assert rep["issues"]["numErrors"] == 0, (rep["file"], rep["issues"]["messages"][:3])
