"""Hostile input II (issue #18), files and paths: no lost files, no reads outside the input,
depfiles make can read, memory linear in the input, names at the file system's limits.

Every test here failed before its fix (the case it is named after).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from clirun import run_cli
from gltf_make import Doc, box

FAST = ["--no-ao", "--no-hl2", "-q"]
ROOT = Path(__file__).resolve().parents[1]


def tube_obj(extra_head: str = "", rings: int = 6, sides: int = 8) -> str:
    """A tapered trunk with one branch and one leaf quad (a real, segmentable tree)."""
    lines, n = [extra_head] if extra_head else [], 0

    def tube(base, axis, length, radius, name, mat):
        nonlocal n
        lines.append(f"o {name}")
        lines.append(f"usemtl {mat}")
        axis = np.asarray(axis, float) / np.linalg.norm(axis)
        u = np.cross(axis, [0, 0, 1.0] if abs(axis[2]) < 0.9 else [1.0, 0, 0])
        u /= np.linalg.norm(u)
        w = np.cross(axis, u)
        for i in range(rings):
            r = radius * (1 - 0.6 * i / (rings - 1))
            c = np.asarray(base) + axis * length * i / (rings - 1)
            for k in range(sides):
                a = 2 * np.pi * k / sides
                lines.append("v %.9g %.9g %.9g" % tuple(c + r * (np.cos(a) * u + np.sin(a) * w)))
        for i in range(rings - 1):
            for k in range(sides):
                a, b = n + i * sides + k + 1, n + i * sides + (k + 1) % sides + 1
                lines.append(f"f {a} {b} {b + sides}")
                lines.append(f"f {a} {b + sides} {a + sides}")
        n += rings * sides

    tube([0, 0, 0], [0, 1, 0], 3.0, 0.15, "Trunk", "bark")
    tube([0, 1.5, 0], [1, 1, 0], 1.2, 0.05, "Branch1", "bark")
    lines += ["o Leaves", "usemtl leaf",
              *("v %.9g %.9g %.9g" % p for p in ((0.8, 2.3, 0), (1.0, 2.3, 0), (1.0, 2.5, 0),
                                                 (0.8, 2.5, 0)))]
    lines.append(f"f {n + 1} {n + 2} {n + 3} {n + 4}")
    return "\n".join(lines) + "\n"


def snapshot(d: Path) -> dict:
    out = {}
    for p in sorted(d.rglob("*")):
        if p.is_symlink():
            out[str(p)] = ("link", os.readlink(p))
        elif p.is_file():
            out[str(p)] = p.read_bytes()
        else:
            out[str(p)] = "dir" if p.is_dir() else "special"
    return out


def one_error(code, se, *words):
    """Exit 2, exactly one ``vegbake: error:`` line holding every word."""
    lines = [ln for ln in se.splitlines() if ln.strip()]
    assert code == 2, (code, se)
    assert len(lines) == 1 and lines[0].startswith("vegbake: error: "), se
    assert "Traceback" not in se
    for w in words:
        assert w.lower() in se.lower(), (w, se)
    return lines[0]


# =========================================================================== security

SECRET = b"root:x:0:0:the private file's bytes\n"


@pytest.fixture
def model_dir(tmp_path):
    """``tmp/model/`` holds the model; ``tmp/secret.*`` lies outside its folder."""
    d = tmp_path / "model"
    d.mkdir()
    for name in ("secret.png", "secret.mtl", "secret.bin", "secret.npy"):
        (tmp_path / name).write_bytes(SECRET)
    return d


def _mtl_case(d: Path, map_line: str, mtl_name="t.mtl"):
    (d / mtl_name).write_text(f"newmtl bark\nKd 0.5 0.4 0.3\n{map_line}\nnewmtl leaf\nKd 0 1 0\n")
    (d / "t.obj").write_text(tube_obj(f"mtllib {mtl_name}"))


def _build(d: Path, *extra, out="o.glb"):
    return run_cli(["build", str(d / "t.obj"), "-o", str(d / out), "--depfile",
                    str(d / (out + ".d")), *FAST, *extra])


@pytest.mark.parametrize("map_line, shown", [
    ("map_Kd ../secret.png", "../secret.png"),
    ("map_Kd {abs}", "secret.png"),
    ("map_Kd -bm 1 ../../{up}/secret.png", "secret.png"),
    ("map_Kd ../../etc/shadow", "../../etc/shadow"),
    ("map_Kd /etc/passwd", "/etc/passwd"),
    ("map_Kd file:///etc/passwd", "file:///etc/passwd"),
])
def test_mtl_texture_outside_the_model_folder_is_refused(model_dir, map_line, shown):
    d = model_dir
    up = d.parent.name
    line = map_line.format(abs=d.parent / "secret.png", up=up)
    _mtl_case(d, line)
    before = snapshot(d.parent)
    code, _, se = _build(d)
    one_error(code, se, "t.mtl", "material 'bark'", "map_Kd", shown, "--allow-outside-resources")
    assert snapshot(d.parent) == before  # no output, no depfile, no temporary


def test_mtllib_outside_the_model_folder_is_refused(model_dir):
    d = model_dir
    (d / "t.obj").write_text(tube_obj("mtllib ../secret.mtl"))
    code, _, se = _build(d)
    one_error(code, se, "t.obj", "mtllib", "../secret.mtl")
    assert not (d / "o.glb").exists()


def test_symlink_leading_out_of_the_model_folder_is_refused(model_dir):
    d = model_dir
    os.symlink(d.parent / "secret.png", d / "bark.png")  # a link inside, its target outside
    _mtl_case(d, "map_Kd bark.png")
    code, _, se = _build(d)
    one_error(code, se, "material 'bark'", "bark.png", "outside")
    # a link whose target is inside the folder is fine
    (d / "real.png").write_bytes(b"png")
    os.unlink(d / "bark.png")
    os.symlink("real.png", d / "bark.png")
    code, _, se = _build(d)
    assert code == 0, se


def test_allow_outside_resources_reads_them_and_says_so_in_the_stamp(model_dir):
    d = model_dir
    _mtl_case(d, "map_Kd ../secret.png")
    code, _, se = _build(d, "--allow-outside-resources")
    assert code == 0, se
    import hashlib

    from vegbake.stamp import read_stamp

    stamp = read_stamp(d / "o.glb")
    assert {"path": "../secret.png", "sha256": hashlib.sha256(SECRET).hexdigest()} in \
        stamp["inputs"]
    assert stamp["options"]["load"]["allow_outside_resources"] is True
    assert "../secret.png" in (d / "o.glb.d").read_text()
    code, so, se = run_cli(["stale", str(d / "o.glb")])
    assert code == 0, (so, se)  # the stamp's own flag re-derives the same inputs


def test_resources_inside_the_folder_are_listed_and_the_flag_leaves_no_trace(model_dir):
    d = model_dir
    (d / "tex").mkdir()
    (d / "tex" / "bark.png").write_bytes(b"bark")
    _mtl_case(d, "map_Kd tex/bark.png")
    code, _, se = _build(d)
    assert code == 0, se
    from vegbake.stamp import read_stamp

    stamp = read_stamp(d / "o.glb")
    assert [e["path"] for e in stamp["inputs"]] == ["t.obj", "t.mtl", "tex/bark.png"]
    assert "allow_outside_resources" not in stamp["options"]["load"]


def _gltf_with(d: Path, *, buffer_uri="t.bin", image_uri=None):
    doc = Doc()
    v, f = box((0.2, 3.0, 0.2), (0, 1.5, 0))
    mat = doc.material("bark")
    doc.node("Trunk", doc.mesh("T", [{"attributes": {"POSITION": doc.accessor(v, minmax=True)},
                                      "indices": doc.accessor(f.reshape(-1)), "material": mat}]))
    if image_uri is not None:
        doc.json["images"] = [{"uri": image_uri}]
        doc.json["textures"] = [{"source": 0}]
        doc.json["materials"][mat]["pbrMetallicRoughness"] = {"baseColorTexture": {"index": 0}}
    doc._align()
    doc.json["buffers"] = [{"byteLength": len(doc.bin), "uri": buffer_uri}]
    (d / "t.bin").write_bytes(bytes(doc.bin))
    (d / "t.gltf").write_text(json.dumps(doc.json))
    return bytes(doc.bin)


@pytest.mark.parametrize("uri, words", [
    ("file:///etc/passwd", ("material 'bark' image 0", "file:///etc/passwd")),
    ("/etc/passwd", ("material 'bark' image 0", "/etc/passwd")),
    ("..%2Fsecret.png", ("image 0", "..%2Fsecret.png")),
    ("../secret.png", ("image 0", "../secret.png")),
])
def test_gltf_image_outside_the_model_folder_is_refused(model_dir, uri, words):
    d = model_dir
    _gltf_with(d, image_uri=uri)
    before = snapshot(d.parent)
    code, _, se = run_cli(["build", str(d / "t.gltf"), "-o", str(d / "o.glb"), "--depfile",
                           str(d / "o.d"), *FAST])
    one_error(code, se, "t.gltf", *words, "--allow-outside-resources")
    assert snapshot(d.parent) == before


def test_gltf_buffer_outside_the_model_folder_is_not_read(model_dir):
    d = model_dir
    data = _gltf_with(d, buffer_uri="../outside.bin")
    (d.parent / "outside.bin").write_bytes(data)
    code, _, se = run_cli(["build", str(d / "t.gltf"), "-o", str(d / "o.glb"), *FAST])
    one_error(code, se, "buffer 0", "../outside.bin")
    # the reader itself refuses it too (view, inspect, check read through it)
    from vegbake.errors import InputError
    from vegbake.io.gltf_data import GltfData

    g = GltfData.open(d / "t.gltf")
    with pytest.raises(InputError, match="outside"):
        g.buffer(0)
    assert GltfData.open(d / "t.gltf", allow_outside=True).buffer(0) == data
    code, _, se = run_cli(["build", str(d / "t.gltf"), "-o", str(d / "o.glb"), *FAST,
                           "--allow-outside-resources"])
    assert code == 0, se


def test_leaf_set_file_outside_its_folder_is_refused(model_dir, tmp_path):
    d = model_dir
    (d / "t.obj").write_text(tube_obj())
    ls = tmp_path / "ls"
    assert run_cli(["leaf", "make", str(ls), "--size", "16", "-q"])[0] == 0
    m = json.loads((ls / "leaf.json").read_text())
    shutil.copy(ls / m["files"]["thickness"]["npy"], tmp_path / "secret.npy")  # a valid map
    m["files"]["thickness"]["npy"] = "../secret.npy"
    (ls / "leaf.json").write_text(json.dumps(m))
    code, _, se = run_cli(["build", str(d / "t.obj"), "-o", str(d / "o.glb"), "--leaf", str(ls),
                           "--no-ao", "-q"])
    one_error(code, se, "leaf.json", "thickness", "../secret.npy")
    # a plain name (which the manifest check allows) that is a link leading out of the set
    m["files"]["thickness"]["npy"] = "thickness.npy"
    (ls / "leaf.json").write_text(json.dumps(m))
    os.unlink(ls / "thickness.npy")
    os.symlink(tmp_path / "secret.npy", ls / "thickness.npy")
    code, _, se = run_cli(["build", str(d / "t.obj"), "-o", str(d / "o.glb"), "--leaf", str(ls),
                           "--no-ao", "-q"])
    one_error(code, se, "leaf.json", "thickness", "outside")
    assert not (d / "o.glb").exists()


def test_stale_does_not_hash_a_resource_that_now_points_outside(model_dir):
    d = model_dir
    _mtl_case(d, "map_Kd bark.png")
    (d / "bark.png").write_bytes(b"png")
    assert _build(d)[0] == 0
    _mtl_case(d, "map_Kd ../secret.png")
    code, so, se = run_cli(["stale", str(d / "o.glb")])
    assert code == 1 and "outside" in (so + se), (so, se)


def test_mtllib_naming_a_huge_file_is_refused_by_name(model_dir):
    d = model_dir
    big = d / "t.mtl"
    with open(big, "wb") as fh:  # sparse: 3 GB of size, nothing on disk
        fh.truncate(3 << 30)
    (d / "t.obj").write_text(tube_obj("mtllib t.mtl"))
    t0 = time.perf_counter()
    code, _, se = _build(d)
    line = one_error(code, se, str(big), "3072 MiB", "material library", "mtllib")
    assert time.perf_counter() - t0 < 30, "read the whole file"
    assert not (d / "o.glb").exists(), line


# =========================================================================== output paths

@pytest.fixture
def tree_dir(tmp_path):
    (tmp_path / "t.obj").write_text(tube_obj())
    return tmp_path


@pytest.mark.parametrize("fmt, dep", [
    ("glb", "o.glb"), ("gltf", "o.gltf"), ("gltf", "o.bin"), ("glb", "./sub/../o.glb"),
    ("glb", "link.d"), ("gltf", "hard.bin"),
])
def test_depfile_equal_to_an_output_is_refused_before_building(tree_dir, fmt, dep, monkeypatch):
    d = tree_dir
    (d / "sub").mkdir()
    os.symlink("o." + fmt, d / "link.d")  # a link to the output-to-be
    monkeypatch.chdir(d)
    args = ["build", "t.obj", "-o", f"o.{fmt}", *FAST]
    assert run_cli(args)[0] == 0  # a previous build of this output
    if dep == "hard.bin":
        os.link(d / "o.bin", d / "hard.bin")
    before = snapshot(d)
    import vegbake.run as build_mod  # where vegbake.build (job.run_job) finds build_tree

    called = []
    monkeypatch.setattr(build_mod, "build_tree", lambda *a, **k: called.append(1))
    code, _, se = run_cli([*args, "--depfile", dep])
    one_error(code, se, "--depfile", "same file")
    assert not called, "the build ran before the check"
    assert snapshot(d) == before


def test_output_name_of_254_bytes_builds_and_255_plus_is_refused_first(tree_dir, monkeypatch):
    d = tree_dir
    monkeypatch.chdir(d)
    name = "t" * 250 + ".glb"  # 254 bytes: legal on every common file system
    code, _, se = run_cli(["build", "t.obj", "-o", name, *FAST])
    assert code == 0, se
    assert (d / name).is_file() and not [p for p in d.iterdir() if p.name.endswith(".tmp")]
    gltf = "g" * 250 + ".gltf"  # 255 bytes, its .bin 254 and a depfile of 257
    import vegbake.run as build_mod  # where vegbake.build (job.run_job) finds build_tree

    called = []
    real = build_mod.build_tree
    monkeypatch.setattr(build_mod, "build_tree", lambda *a, **k: called.append(1) or real(*a, **k))
    code, _, se = run_cli(["build", "t.obj", "-o", gltf, "--depfile", gltf + ".d", *FAST])
    one_error(code, se, "bytes", "longer than the 255", "shorter")
    assert not called
    code, _, se = run_cli(["build", "t.obj", "-o", gltf, *FAST])
    assert code == 0, se
    assert (d / gltf).is_file() and (d / ("g" * 250 + ".bin")).is_file()


def test_temporary_names_stay_short():
    from vegbake.io.files import temp_glob, temp_prefix

    assert temp_prefix(Path("out/o.glb")) == ".o.glb."
    long = "é" * 127  # 254 bytes
    p = temp_prefix(Path(long))
    assert len(p.encode()) < 60 and p.startswith(".é")
    assert temp_prefix(Path(long)) == p and temp_prefix(Path(long[:-1] + "x")) != p
    assert temp_glob(Path("a[1].glb")) == ".a[[]1].glb.*.tmp"


_WRITER = r"""
import os, sys, time
from pathlib import Path
import vegbake.io.files as files
out, src, go = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
real = os.replace
def replace(a, b):
    real(a, b)
    if str(b).endswith(".bin") and sys.argv[4] == "slow":
        # between this writer's .bin and .gltf renames: wait until the other writer is done
        # (or has been kept out for 4 s by the lock)
        deadline = time.monotonic() + 8
        while not go.exists() and time.monotonic() < deadline:
            time.sleep(0.01)
files.os.replace = replace
files.atomic_write_files({out: (src / "o.gltf").read_bytes(), out.with_suffix(".bin"):
                          (src / "o.bin").read_bytes()})
"""


def test_two_writers_of_one_gltf_never_mix_their_files(tree_dir):
    """Two processes write one .gltf + .bin: what lands is one writer's pair (the directory
    lock of vegbake.io.files), whatever the timing (the slow writer stops between its .bin
    and its .gltf renames until the fast one has finished or was kept waiting)."""
    d = tree_dir
    refs = {}
    for seed in (1, 2):
        ref = d / f"ref{seed}"
        code, _, se = run_cli(["build", str(d / "t.obj"), "-o", str(ref / "o.gltf"), "--seed",
                               str(seed), *FAST])
        assert code == 0, se
        refs[seed] = ((ref / "o.gltf").read_bytes(), (ref / "o.bin").read_bytes())
    assert refs[1][1] != refs[2][1]
    out, go = d / "out" / "o.gltf", d / "go"
    out.parent.mkdir()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    slow = subprocess.Popen([sys.executable, "-c", _WRITER, str(out), str(d / "ref1"), str(go),
                             "slow"], env=env)
    deadline = time.monotonic() + 60
    while not out.with_suffix(".bin").exists():  # the slow writer is between its renames
        assert slow.poll() is None and time.monotonic() < deadline
        time.sleep(0.01)
    fast = subprocess.Popen([sys.executable, "-c", _WRITER, str(out), str(d / "ref2"), str(go),
                             "fast"], env=env)
    try:
        fast.wait(timeout=4)
    except subprocess.TimeoutExpired:
        pass  # kept out by the lock
    go.write_text("go")
    assert slow.wait(timeout=60) == 0 and fast.wait(timeout=60) == 0
    got = (out.read_bytes(), out.with_suffix(".bin").read_bytes())
    assert got in (refs[1], refs[2]), "the .gltf of one writer with the .bin of the other"
    assert sorted(p.name for p in out.parent.iterdir()) == ["o.bin", "o.gltf"]


# =========================================================================== depfiles

MAKE_NAMES = ["a b", "c#d", "e$f", "g:h", "50% off", "k\\l", "m\\ n", "p*q", "r[1]", "~s,t&u"]


@pytest.mark.skipif(shutil.which("make") is None, reason="GNU make is not installed")
def test_depfile_names_with_make_specials_are_read_right_by_make(tmp_path):
    """Every name of MAKE_NAMES as an input (textures) and in the output's name: GNU make
    reads the depfile back to exactly those files (up to date after the build, out of date
    when any one is touched, still working when one is deleted)."""
    d = tmp_path
    (d / "tex").mkdir()
    maps = []
    for i, name in enumerate(MAKE_NAMES):
        (d / "tex" / f"{name}.png").write_bytes(b"png %d" % i)
        maps.append(f"map_Kd tex/{name}.png")
    (d / "t.mtl").write_text("newmtl bark\n" + "\n".join(maps) + "\nnewmtl leaf\n")
    (d / "t.obj").write_text(tube_obj("mtllib t.mtl"))
    out = "o:u t#1$x[2]~.glb"
    args = ["build", "t.obj", "-o", out, "--depfile", "o.d", *FAST]
    env = dict(os.environ, PYTHONPATH=str(ROOT))

    def vegbake(*a):
        return subprocess.run([sys.executable, "-m", "vegbake", *a], cwd=d, env=env,
                              capture_output=True, text=True)

    r = vegbake(*args)
    assert r.returncode == 0, r.stderr
    r = vegbake(*args)  # its own depfile is recognised: no --force needed
    assert r.returncode == 0, r.stderr
    # the recipe is not vegbake: make only has to tell what is out of date
    (d / "Makefile").write_text("include o.d\n%.glb:\n\t@true\n")

    def make_q():
        return subprocess.run(["make", "-q", out], cwd=d, capture_output=True, text=True)

    now = time.time()

    def remake(i):
        os.utime(d / out, (now + 1000 * (2 * i + 3),) * 2)

    assert make_q().returncode == 0, ((d / "o.d").read_text(), make_q().stderr)
    for i, name in enumerate(["t.obj", "t.mtl", *(f"tex/{n}.png" for n in MAKE_NAMES)]):
        os.utime(d / name, (now + 1000 * (2 * i + 2),) * 2)
        assert make_q().returncode == 1, name  # this input is newer: out of date
        remake(i)
        assert make_q().returncode == 0, name
    os.unlink(d / "tex" / "50% off.png")  # deleted input: rebuild, not "No rule to make"
    r = subprocess.run(["make", "-n", out], cwd=d, capture_output=True, text=True)
    assert r.returncode == 0 and "No rule" not in r.stderr, r.stderr


@pytest.mark.parametrize("name, what", [("a;b", "';'"), ("tree (1)", "'('"), ("a=b", "'='")])
def test_depfile_names_make_cannot_represent_are_refused_first(tmp_path, name, what):
    d = tmp_path
    (d / f"{name}.mtl").write_text("newmtl bark\n")
    (d / "t.obj").write_text(tube_obj(f"mtllib {name}.mtl"))
    before = snapshot(d)
    code, _, se = run_cli(["build", str(d / "t.obj"), "-o", str(d / "o.glb"), "--depfile",
                           str(d / "o.d"), *FAST])
    one_error(code, se, "depfile", what, "rename")
    assert snapshot(d) == before
    code, _, se = run_cli(["build", str(d / "t.obj"), "-o", str(d / "o.glb"), *FAST])
    assert code == 0, se  # without --depfile the name is fine


@pytest.mark.parametrize("name, what", [("o\nx.glb", "newline"), ("50%.glb", "pattern rule")])
def test_depfile_output_name_make_cannot_represent_is_refused(tmp_path, name, what):
    d = tmp_path
    (d / "t.obj").write_text(tube_obj())
    code, _, se = run_cli(["build", str(d / "t.obj"), "-o", str(d / name), "--depfile",
                           str(d / "o.d"), *FAST])
    one_error(code, se, "depfile", what)
    assert sorted(p.name for p in d.iterdir()) == ["t.obj"]


# =========================================================================== shaders

@pytest.mark.parametrize("target", ["vulkan", "webgl"])
def test_shaders_refuse_to_overwrite_a_users_file(tmp_path, target):
    out = tmp_path / "engine"
    out.mkdir()
    code, _, se = run_cli(["shaders", str(out), "--target", target, "-q"])
    assert code == 0, se
    names = sorted(p.name for p in out.iterdir())
    code, _, se = run_cli(["shaders", str(out), "--target", target, "-q"])  # its own: replaced
    assert code == 0, se
    mine = names[0]
    (out / mine).write_text("// my own shader, edited by hand\n")
    before = snapshot(out)
    code, _, se = run_cli(["shaders", str(out), "--target", target, "-q"])
    one_error(code, se, mine, "not written by vegbake", "--force")
    assert snapshot(out) == before  # nothing written, not even the other files
    code, _, se = run_cli(["shaders", str(out), "--target", target, "-q", "--force"])
    assert code == 0, se
    assert "my own shader" not in (out / mine).read_text()
    assert sorted(p.name for p in out.iterdir()) == names


def test_shaders_refuse_a_users_shaders_json(tmp_path):
    out = tmp_path / "engine"
    out.mkdir()
    (out / "shaders.json").write_text('{"my": "settings"}\n')
    code, _, se = run_cli(["shaders", str(out), "-q"])
    one_error(code, se, "shaders.json", "--force")
    assert sorted(p.name for p in out.iterdir()) == ["shaders.json"]


# =========================================================================== leaf make

_LEAF_INTERRUPTED = r"""
import os, signal, sys
import vegbake.io.images as images
real, calls = images.encode_png, []
def encode_png(*a, **k):
    calls.append(1)
    if len(calls) == int(sys.argv[2]):  # in the middle of writing the set
        os.kill(os.getpid(), getattr(signal, sys.argv[3]))
    return real(*a, **k)
images.encode_png = encode_png
from vegbake.cli import main
main(["leaf", "make", sys.argv[1], "--size", "32", "-q"])
"""


def _leaf_files(d: Path) -> list:
    return sorted(p.name for p in d.iterdir()) if d.exists() else []


@pytest.mark.parametrize("sig, nth", [("SIGINT", 4), ("SIGTERM", 7)])
@pytest.mark.parametrize("existing", [False, True])
def test_interrupted_leaf_make_leaves_no_partial_set(tmp_path, sig, nth, existing):
    out = tmp_path / "leaves"
    if existing:  # a previous set and a file of the user's beside it stay as they were
        assert run_cli(["leaf", "make", str(out), "--size", "16", "-q", "--seed", "3"])[0] == 0
        (out / "notes.txt").write_text("mine")
    before = snapshot(tmp_path)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-c", _LEAF_INTERRUPTED, str(out), str(nth), sig],
                       env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 128 + getattr(signal, sig), r.stderr
    assert "Traceback" not in r.stderr
    assert snapshot(tmp_path) == before, "a partial set or a temporary folder was left"
    code, _, se = run_cli(["leaf", "make", str(out), "--size", "32", "-q"])  # no --force
    assert code == 0, se
    manifest = json.loads((out / "leaf.json").read_text())
    listed = {v[k] for v in manifest["files"].values() for k in ("png", "npy") if k in v}
    assert listed | {"leaf.json"} <= set(_leaf_files(out))
    assert len(listed) == 12 and manifest["size"] == 32
    assert not [p for p in tmp_path.rglob("*") if p.name.startswith(".leafset.")]


# =========================================================================== memory

def test_wind_memory_is_linear_in_the_vertices_of_a_long_branch(tmp_path):
    """A 90 000-vertex branch with a 300-point skeleton: the wind stage (and the check's
    surface groups) allocate at most ~1 kB a vertex.  The (vertices x skeleton) arrays of
    wind/curve.py and metrics._surface_groups took 720 MB at 200 000 x 400 (29 GiB at a
    million triangles), here 5x the limit."""
    import tracemalloc

    from vegbake.hierarchy.stage import HierarchyOptions, hierarchy
    from vegbake.io.load import load_tree
    from vegbake.metrics import surface_displacement
    from vegbake.pipeline import Context
    from vegbake.wind.stage import WindOptions, wind

    from synthetic import long_branch

    n = long_branch(tmp_path / "long.obj", 300, 300)
    ctx = Context()
    tree = hierarchy(load_tree(tmp_path / "long.obj", ctx=ctx), HierarchyOptions(), ctx)
    assert tree.branches.skeleton_s.shape[1] >= 300
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        tree = wind(tree, WindOptions(curve_offsets="on"), ctx)
        peak_wind = tracemalloc.get_traced_memory()[1] - base
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        disp = np.zeros((n, 3))
        surface_displacement(tree, disp, tree.branches.vertex_branch, tree.branches.vertex_s)
        peak_check = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    assert peak_wind < 1000 * n, f"wind stage peak {peak_wind / 1e6:.0f} MB for {n} vertices"
    assert peak_check < 1000 * n, f"surface groups peak {peak_check / 1e6:.0f} MB"


def test_skeleton_segment_in_blocks_is_the_direct_lookup(monkeypatch):
    import vegbake.wind.weights as wmod

    rng = np.random.default_rng(4)
    sk = np.sort(rng.uniform(0, 5, (7, 13)), axis=1)
    sk[:, 0] = 0
    sk[3, 9:] = sk[3, 8]  # a padded row
    branch = rng.integers(0, 7, 1000)
    s = rng.uniform(-0.5, 5.5, 1000)
    direct = wmod.skeleton_segment(sk[branch], s)
    monkeypatch.setattr(wmod, "_SEGMENT_BLOCK", 40)  # many blocks
    for got, want in zip(wmod.skeleton_segment(sk, s, branch), direct):
        assert got.dtype == want.dtype and np.array_equal(got, want)


def test_loader_embeds_no_texture_from_outside_the_model_folder(model_dir):
    """The loader's own material reader (textures go into the output) keeps to the folder
    too, whoever calls it; with the option it reads the texture."""
    from PIL import Image

    from vegbake.io.load import LoadOptions, load_tree
    from vegbake.io.resources import OutsideResource

    d = model_dir
    Image.new("RGB", (4, 4), (200, 10, 10)).save(d.parent / "private.png")
    _mtl_case(d, "map_Kd ../private.png")
    with pytest.raises(OutsideResource, match="private.png"):
        load_tree(d / "t.obj")
    tree = load_tree(d / "t.obj", LoadOptions(allow_outside_resources=True))
    used = [m for m in (tree.materials or {}).values() if getattr(m, "base_color", None)] \
        if isinstance(tree.materials, dict) else \
        [m for m in (tree.materials or []) if getattr(m, "base_color", None)]
    assert used and used[0].base_color.image.data == (d.parent / "private.png").read_bytes()


def test_gltf_loader_embeds_no_image_from_outside_the_model_folder(model_dir):
    from PIL import Image

    from vegbake.io.load import LoadOptions, load_tree
    from vegbake.io.resources import OutsideResource

    d = model_dir
    Image.new("RGB", (4, 4), (10, 200, 10)).save(d.parent / "private.png")
    _gltf_with(d, image_uri="../private.png")
    with pytest.raises(OutsideResource, match="private.png"):
        load_tree(d / "t.gltf")
    load_tree(d / "t.gltf", LoadOptions(allow_outside_resources=True))  # reads it


def test_stale_does_not_follow_a_gltf_outputs_buffer_out_of_its_folder(tree_dir):
    d = tree_dir
    assert run_cli(["build", str(d / "t.obj"), "-o", str(d / "o.gltf"), *FAST])[0] == 0
    doc = json.loads((d / "o.gltf").read_text())
    doc["buffers"][0]["uri"] = "/etc/passwd"
    (d / "o.gltf").write_text(json.dumps(doc))
    code, so, se = run_cli(["stale", str(d / "o.gltf")])
    assert code == 1 and "outside its folder" in so + se, (so, se)
