"""Issue #18, the command line's part: every hostile case that used to print a traceback, a
message naming no file or the wrong fix, or that the command line handled unlike its
peers.  Each test failed before its fix (the case list is in the issue's closing note).

Every error case checks the promise of the README: exit code 2, exactly one
``vegbake: error:`` line on stderr naming the file or option, no traceback.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from clirun import run_cli

ROOT = Path(__file__).resolve().parents[1]
FAST = ["--no-ao", "--no-translucency", "--noise-size", "16"]


def one_error(args, *words):
    """Run ``vegbake ARGS``; assert exit 2 and one error line holding every word (stage
    progress lines before it are allowed; nothing after it)."""
    code, out, err = run_cli([str(a) for a in args])
    lines = [ln for ln in err.splitlines() if ln.strip()]
    lines = lines[next((i for i, ln in enumerate(lines) if ln.startswith("vegbake:")), 0):]
    assert code == 2, (code, err)
    assert "Traceback" not in err, err
    assert len(lines) == 1 and lines[0].startswith("vegbake: error:"), err
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    from vegbake.examples import write_example

    d = tmp_path_factory.mktemp("hcli")
    obj, _ = write_example(d / "tree.obj", "small", 0)
    return obj


@pytest.fixture(scope="module")
def glb(tree):
    out = tree.parent / "tree.glb"
    code, _, err = run_cli(["build", str(tree), "-o", str(out), "-q", *FAST])
    assert code == 0, err
    return out


@pytest.fixture(scope="module")
def leafset(tmp_path_factory):
    d = tmp_path_factory.mktemp("hcli_leaf") / "ls"
    code, out, err = run_cli(["leaf", "make", str(d), "--size", "32"])
    assert code == 0, err
    return d, out + err


def _glb_parts(path: Path):
    d = path.read_bytes()
    jl = struct.unpack_from("<I", d, 12)[0]
    return json.loads(d[20:20 + jl]), d[20 + jl:]


def _glb(doc_bytes: bytes, tail: bytes = b"", *, magic=b"glTF", jlen=None) -> bytes:
    doc_bytes += b" " * (-len(doc_bytes) % 4)
    body = struct.pack("<I4s", len(doc_bytes) if jlen is None else jlen, b"JSON") + doc_bytes + tail
    return magic + struct.pack("<II", 2, 12 + len(body)) + body


# --------------------------------------------------------------------------- 1. tracebacks

def test_deep_toml_config_is_one_line(tree, tmp_path):
    cfg = tmp_path / "deep.toml"
    cfg.write_text("[wind]\nx = " + "[" * 5000 + "]" * 5000 + "\n")
    one_error(["build", tree, "-o", tmp_path / "o.glb", "--config", cfg, *FAST],
              "deep.toml", "nested too deeply")
    assert not (tmp_path / "o.glb").exists()


@pytest.mark.parametrize("where", ["leaf.json", "gltf", "glb"])
def test_deep_json_is_one_line(tree, leafset, tmp_path, where):
    deep = "[" * 100000 + "]" * 100000
    if where == "leaf.json":
        d = tmp_path / "ls"
        shutil.copytree(leafset[0], d)
        (d / "leaf.json").write_text(deep)
        one_error(["build", tree, "-o", tmp_path / "o.glb", "--leaf", d, "--no-ao"],
                  "leaf.json", "nested too deeply")
        return
    doc = ('{"asset": {"version": "2.0"}, "x": ' + deep + "}").encode()
    src = tmp_path / f"deep.{where}"
    src.write_bytes(doc if where == "gltf" else _glb(doc))
    one_error(["build", src, "-o", tmp_path / "o.glb", *FAST], src.name, "nested too deeply")
    if where == "glb":
        for cmd in (["inspect", src], ["view", src, "--screenshot", tmp_path / "s.png"],
                    ["check", src]):
            one_error(cmd, src.name, "nested too deeply")


@pytest.mark.parametrize("flag,value,words", [
    ("--screen-height", "inf", ("--screen-height", "not a finite number")),
    ("--screen-height", "nan", ("--screen-height", "not a finite number")),
    ("--screen-height", "1e300", ("--screen-height", "out of range")),
    ("--viewport-height", "1e300", ("--viewport-height", "out of range")),
    ("--lod-error", "-inf", ("--lod-error", "not a finite number")),
    ("--lod-ratio", "nan", ("--lod-ratio", "not a finite number")),
    ("--scale", "1e-320", ("--scale", "1e-320", "out of range")),
    ("--scale", "inf", ("--scale", "not a finite number")),
])
def test_float_build_options_finite_and_in_range(tree, tmp_path, flag, value, words):
    one_error(["build", tree, "-o", tmp_path / "o.glb", flag, value, *FAST], *words)
    assert not (tmp_path / "o.glb").exists()


@pytest.mark.parametrize("cmd", [
    ["check", "{glb}", "--seconds", "1e308"],
    ["check", "{glb}", "--strength", "nan"],
    ["view", "{glb}", "--zoom", "nan", "--screenshot", "{tmp}/s.png"],
    ["view", "{glb}", "--sun-elevation", "inf", "--screenshot", "{tmp}/s.png"],
    ["leaf", "make", "{tmp}/ls", "--extent-mm", "1e308"],
    ["batch", "{tree}", "-o", "{tmp}/out", "--screen-height", "inf"],
    ["stale", "{glb}", "--lod-cell", "inf"],
])
def test_float_options_of_every_command(glb, tree, tmp_path, cmd):
    args = [a.format(glb=glb, tree=tree, tmp=tmp_path) for a in cmd]
    flag = next(a for a in args if a.startswith("--") and a != "--screenshot")
    one_error(args, flag)
    assert not (tmp_path / "s.png").exists() and not (tmp_path / "ls").exists()


def test_python_api_checks_float_options_too():
    from vegbake.cli.buildopts import job_from_options
    from vegbake.errors import OptionsError

    with pytest.raises(OptionsError, match="--screen-height inf is not a finite number"):
        job_from_options(fmt="glb", trunk=None, leaves=None, up_axis="Y", scale=1.0, config=None,
                         noise_size=128, no_ao=False, no_hl2=False, leaf_dir=None,
                         leaf_size=None, ao_rays=None, compact=False, seed=0,
                         screen_height=float("inf"))


def _bad_leafset(src: Path, dst: Path, kind: str) -> Path:
    from PIL import Image

    shutil.copytree(src, dst)
    hl2 = np.load(dst / "front_hl2.npy")
    if kind == "albedo-rgb":
        Image.open(dst / "front_albedo.png").convert("RGB").save(dst / "front_albedo.png")
        return dst / "front_albedo.png"
    if kind == "strings":
        np.save(dst / "front_hl2.npy", np.full(hl2.shape[:2], "x"))
    elif kind == "no-channel-axis":
        np.save(dst / "front_hl2.npy", hl2[..., 0])
    elif kind == "nan":
        hl2 = hl2.copy()
        hl2[3, 3, 1] = np.nan
        np.save(dst / "front_hl2.npy", hl2)
    return dst / "front_hl2.npy"


@pytest.mark.parametrize("kind,words", [
    ("albedo-rgb", ("3 channels", "RGBA", "alpha")),
    ("strings", ("<U1", "not numbers")),
    ("no-channel-axis", ("no channel axis", "RGB")),
    ("nan", ("1 NaN", "re-run `vegbake leaf make/bake`")),
])
def test_bad_leaf_set_names_file_and_fix(tree, leafset, tmp_path, kind, words):
    bad = _bad_leafset(leafset[0], tmp_path / "ls", kind)
    one_error(["build", tree, "-o", tmp_path / "o.glb", "--leaf", tmp_path / "ls", "--no-ao"],
              bad.name, *words)
    assert not (tmp_path / "o.glb").exists()


INSPECT_CASES = {
    "truncated-header": (lambda d, js, b: d[:7], "shorter than the 12-byte header"),
    "bad-magic": (lambda d, js, b: b"glTG" + d[4:], "it starts with b'glTG'"),
    "chunk-past-end": (lambda d, js, b: _glb(js, b, jlen=len(js) + 10 ** 6),
                       "runs past the end of the file"),
    "json-not-json": (lambda d, js, b: _glb(b"{not json", b), "JSON chunk"),
    "bin-missing": (lambda d, js, b: _glb(js), "no GLB BIN chunk"),
    "non-object-json": (lambda d, js, b: _glb(b"[1, 2, 3]", b), "JSON is not an object"),
    "truncated-body": (lambda d, js, b: d[:len(d) // 2], "the header says"),
}


def _malformed(glb: Path, tmp_path: Path, kind: str) -> Path:
    d = glb.read_bytes()
    jl = struct.unpack_from("<I", d, 12)[0]
    js = d[20:20 + jl].rstrip(b" ")
    out = tmp_path / f"{kind}.glb"
    out.write_bytes(INSPECT_CASES[kind][0](d, js, d[20 + jl:]))
    return out


@pytest.mark.parametrize("kind", sorted(INSPECT_CASES))
def test_inspect_malformed_glb_says_what_is_wrong(glb, tmp_path, kind):
    bad = _malformed(glb, tmp_path, kind)
    one_error(["inspect", bad], bad.name, INSPECT_CASES[kind][1])


def test_inspect_report_unchanged_on_a_good_file(glb):
    code, out, err = run_cli(["inspect", str(glb), "--json"])
    assert code == 0, err
    info = json.loads(out)
    assert info["wind"]["branches"] > 1 and info["primitives"][0]["attributes"]["POSITION"]
    assert info["bytes"] == glb.stat().st_size


def test_view_material_index_out_of_range(glb, tmp_path):
    doc, tail = _glb_parts(glb)
    for mesh in doc["meshes"]:
        for p in mesh["primitives"]:
            p["material"] = 99
    bad = tmp_path / "mat.glb"
    bad.write_bytes(_glb(json.dumps(doc).encode(), tail))
    for cmd in (["view", bad, "--screenshot", tmp_path / "s.png"], ["inspect", bad]):
        line = one_error(cmd, "mat.glb", "material", "99", "out of range")
        assert "2 materials" in line, line
    assert not (tmp_path / "s.png").exists()


def _stamp_broken(glb: Path, tmp_path: Path, kind: str) -> Path:
    out = tmp_path / f"{kind}.glb"
    if kind == "not-a-glb":
        out.write_bytes(b"solid x\nendsolid\n")
        return out
    if kind == "truncated":
        d = glb.read_bytes()
        out.write_bytes(d[:len(d) - 1000])
        return out
    doc, tail = _glb_parts(glb)
    stamp = doc["asset"]["extras"]["vegbake_build"]
    if kind == "no-stamp":
        del doc["asset"]["extras"]["vegbake_build"]
    elif kind == "stamp-inputs-string":
        stamp["inputs"] = "x"
    elif kind == "stamp-inputs-numbers":
        stamp["inputs"] = [1, 2]
    elif kind == "stamp-source-number":
        stamp["source"] = 5
    elif kind == "stamp-options-list":
        stamp["options"] = [1]
    elif kind == "asset-string":
        doc["asset"] = "x"
    out.write_bytes(_glb(json.dumps(doc).encode(), tail))
    return out


@pytest.mark.parametrize("kind,reason", [
    ("not-a-glb", "not a glTF file"),
    ("no-stamp", "no vegbake build stamp"),
    ("stamp-inputs-string", "build stamp is malformed ('inputs'"),
    ("stamp-inputs-numbers", "build stamp is malformed ('inputs'"),
    ("stamp-source-number", "build stamp is malformed ('source'"),
    ("stamp-options-list", "build stamp is malformed ('options'"),
    ("asset-string", "no vegbake build stamp"),
    ("truncated", "truncated (its header says"),
])
def test_stale_on_bad_files_is_one_reason_line(glb, tmp_path, kind, reason):
    bad = _stamp_broken(glb, tmp_path, kind)
    for extra in ([], ["--noise-size", "16"]):
        code, out, err = run_cli(["stale", str(bad), *extra])
        assert code == 1 and err == "", (code, err)
        assert out.count("\n") == 1 and out.startswith(f"{bad}: stale: ") and reason in out, out


def test_check_on_a_meshopt_file_matches_the_original(glb, tmp_path):
    """glTF-Transform's meshopt (16-bit indices): `check` reads it like the original."""
    cli = ROOT / "node_modules/.bin/gltf-transform"
    if not cli.exists():
        pytest.skip("glTF-Transform is not installed (npm ci)")
    mo = tmp_path / "mo.glb"
    cfg = ROOT / "js/gltf-transform/gltf-transform.config.mjs"
    subprocess.run([str(cli), "meshopt", str(glb), str(mo), "--config", str(cfg)], check=True,
                   capture_output=True, env={**os.environ, "NODE_PATH": str(ROOT / "node_modules")})
    reps = []
    for f in (glb, mo):
        code, out, err = run_cli(["check", str(f), "--json", "--steps", "5"])
        assert "Traceback" not in err, err
        assert code in (0, 1), err
        reps.append(json.loads(out))
    assert reps[1]["branches"] == reps[0]["branches"]
    assert reps[1]["stretch"]["worst"] == pytest.approx(reps[0]["stretch"]["worst"], abs=0.01)
    assert reps[1]["gap"]["worst"] == pytest.approx(reps[0]["gap"]["worst"], abs=0.002)


# --------------------------------------------------------------------------- signals

EARLY = r"""
import builtins, os, signal, sys
real = builtins.__import__
SIG = getattr(signal, sys.argv[1])
def imp(name, *a, **k):
    if name == "click" and not getattr(imp, "done", False):
        imp.done = True
        os.kill(os.getpid(), SIG)
    return real(name, *a, **k)
builtins.__import__ = imp
sys.argv = ["vegbake", "--help"]
from vegbake.cli import main
main()
"""


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _default_signals():
    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        signal.signal(getattr(signal, name), signal.SIG_DFL)


@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])
def test_interrupt_during_vegbakes_own_imports(signame):
    """The signal lands while `vegbake.cli` imports click (before main() runs)."""
    p = subprocess.run([sys.executable, "-c", EARLY, signame], env=_env(), capture_output=True,
                       text=True, timeout=120, preexec_fn=_default_signals)
    sig = getattr(signal, signame)
    assert p.returncode == 128 + sig, (p.returncode, p.stderr)
    assert p.stderr.strip().splitlines() == [f"vegbake: interrupted ({signame})"], p.stderr


def test_importing_the_cli_installs_no_handler():
    """A program that imports vegbake.cli (not the command) keeps its own Ctrl-C."""
    code = ("import signal, vegbake.cli; "
            "print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)")
    p = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True,
                       text=True, timeout=120, preexec_fn=_default_signals)
    assert p.stdout.strip() == "True", p.stderr


def _spawned_workers(session: int) -> int:
    """multiprocessing children (Dask workers) in ``session``, the resource tracker aside."""
    n = 0
    for st in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = st.read_text().rsplit(")", 1)[1].split()
            cmd = (st.parent / "cmdline").read_bytes()
        except OSError:
            continue
        if int(fields[3]) == session and b"spawn_main" in cmd and b"resource_tracker" not in cmd:
            n += 1
    return n


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
@pytest.mark.parametrize("delay", [0.0, 1.5])
def test_ctrl_c_during_batch_is_one_line(tree, tmp_path, delay):
    """Ctrl-C goes to the whole process group, the Dask workers too (at 0 s they are still
    importing distributed, which printed a KeyboardInterrupt traceback): one line, exit 130."""
    src = tmp_path / "src"
    src.mkdir()
    for i in range(4):
        shutil.copy(tree, src / f"t{i}.obj")
        shutil.copy(tree.with_suffix(".mtl"), src / f"t{i}.mtl")
    p = subprocess.Popen([sys.executable, "-m", "vegbake", "batch", str(src), "-o",
                          str(tmp_path / "out"), "--workers", "2", *FAST],
                         env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True, preexec_fn=_default_signals)
    deadline = time.monotonic() + 120
    while _spawned_workers(p.pid) < 2 and time.monotonic() < deadline and p.poll() is None:
        time.sleep(0.02)
    time.sleep(delay)
    os.killpg(p.pid, signal.SIGINT)
    _, err = p.communicate(timeout=200)
    # the batch finished before the signal (a fast machine): exit 0, or killed by the signal in
    # the interpreter's teardown after its summary line (handlers back at their defaults; every
    # output complete, and a shell reports 130 for it all the same)
    finished = re.search(r"batch: 4 trees: 4 built, 0 up to date, 0 failed", err)
    if p.returncode == 0 or (finished and p.returncode == -signal.SIGINT):
        pytest.skip("the batch finished before the signal (a fast machine)")
    lines = [ln for ln in err.splitlines() if ln.strip() and not ln.startswith("batch:")]
    assert p.returncode == 130, (p.returncode, err)
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert lines == ["vegbake: interrupted (SIGINT)"], err


# --------------------------------------------------------------------------- 2. config names

@pytest.mark.parametrize("text,words", [
    ("[Wind]\nstrength = 2.0\n", ("unknown table [Wind]", "rename it [wind]")),
    ("[wnd]\nstrength = 2.0\n", ("unknown table [wnd]", "rename it [wind]")),
    ("strength = 2.0\n[wind]\n", ("'strength' is outside the [wind] table", "move it under [wind]")),
    ("strenght = 2.0\n", ("'strenght' is outside the [wind] table", "as 'strength'")),
    ("[wind]\nstrenght = 2.0\n", ("wind.strenght", "did you mean 'strength'?")),
    ("[lod]\nlevels = 3\n", ("unknown table [lod]", "put the options under [wind]")),
])
def test_config_unknown_names_are_errors(tree, tmp_path, text, words):
    cfg = tmp_path / "w.toml"
    cfg.write_text(text)
    one_error(["build", tree, "-o", tmp_path / "o.glb", "--config", cfg, *FAST], "w.toml", *words)
    assert not (tmp_path / "o.glb").exists()


# --------------------------------------------------------------------------- 3. messages

def test_out_of_memory_names_the_stage_and_its_option(tree, tmp_path, monkeypatch):
    import vegbake.run as b

    def wind(tree, options, ctx):
        raise MemoryError("Unable to allocate 29.1 GiB for an array with shape (1000000, 3906) "
                          "and data type float64")

    monkeypatch.setattr(b, "wind", wind)
    line = one_error(["build", tree, "-o", tmp_path / "o.glb", *FAST],
                     "wind stage", "29.1 GiB", "--noise-size")
    assert "--leaf-size" not in line


def test_out_of_memory_outside_a_stage_gives_no_wrong_fix(monkeypatch, tmp_path):
    def generate(*a, **k):
        raise MemoryError()

    monkeypatch.setattr("vegbake.cli.example.generate", generate)
    line = one_error(["example", tmp_path / "t.obj"], "example", "out of memory")
    assert "--leaf-size" not in line and "--ao-rays" not in line


def test_unnamed_object_offered_as_trunk_works(tmp_path):
    obj = tmp_path / "un.obj"
    rings = []
    for k in range(6):
        for i in range(8):
            a = 2 * np.pi * i / 8
            rings.append(f"v {0.1 * np.cos(a):.6f} {k * 0.5:.6f} {0.1 * np.sin(a):.6f}")
    faces = []
    for k in range(5):
        for i in range(8):
            a, b = k * 8 + i + 1, k * 8 + (i + 1) % 8 + 1
            faces += [f"f {a} {b} {b + 8}", f"f {a} {b + 8} {a + 8}"]
    n = len(rings)
    obj.write_text("\n".join(rings + faces) + f"\no Foliage_A\nv 0 2 0\nv 0.2 2 0\nv 0.2 2.2 0\n"
                   f"f {n + 1} {n + 2} {n + 3}\no Bits\nv 0 1 0\nv 0 1 1\nv 1 1 0\n"
                   f"f {n + 4} {n + 5} {n + 6}\n")
    line = one_error(["build", obj, "-o", tmp_path / "o.glb", "--trunk", "nosuch", *FAST],
                     "(unnamed)")
    assert "pass --trunk with one of those names" in line
    code, out, err = run_cli(["build", str(obj), "-o", str(tmp_path / "o.glb"), "--trunk",
                              "(unnamed)", "-q", *FAST])
    assert code == 0, err
    code, out, err = run_cli(["inspect", str(tmp_path / "o.glb"), "--json"])
    tris = {p["material"] or p["mesh"]: p["triangles"] for p in json.loads(out)["primitives"]}
    assert sorted(tris.values()) == [1, 80], tris  # the tube is the trunk, Foliage_A the leaves


def test_read_only_file_system_is_named(tree, tmp_path, monkeypatch):
    import vegbake.io.outputs as outputs

    ro = tmp_path / "ro"
    ro.mkdir()

    class VFS:
        f_flag = os.ST_RDONLY

    real_access = os.access
    monkeypatch.setattr(outputs.os, "access",
                        lambda p, m, **k: False if Path(p) == ro else real_access(p, m, **k))
    monkeypatch.setattr(outputs.os, "statvfs", lambda p: VFS())
    line = one_error(["build", tree, "-o", ro / "o.glb", *FAST], "read-only file system",
                     "EROFS")
    assert "permission denied" not in line


def test_a_directory_that_refuses_new_files_is_refused_before_the_bakes(tree, tmp_path,
                                                                         monkeypatch):
    """Permission bits pass on /proc (and on a full disk); the build must still stop up front,
    not at export after the bakes: the error is the build's own check, not the writer's."""
    import errno

    import vegbake.io.outputs as outputs

    def mkstemp(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(outputs.tempfile, "mkstemp", mkstemp)
    line = one_error(["build", tree, "-o", tmp_path / "o.glb", *FAST], "build:",
                     "cannot create a file in", "ENOSPC")
    assert "export" not in line.split(":")[2], line
    assert not (tmp_path / "o.glb").exists()


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux /proc")
def test_proc_as_output_is_refused_up_front(tree):
    line = one_error(["build", tree, "-o", "/proc/vegbake-test.glb", *FAST], "build:",
                     "cannot create a file in /proc")
    assert "ENOENT" in line or "EACCES" in line or "EPERM" in line, line


def test_erofs_while_writing_is_named(tmp_path, monkeypatch):
    import errno

    from vegbake.errors import ExportError
    from vegbake.io import files

    def replace(a, b):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(files.os, "replace", replace)
    with pytest.raises(ExportError, match="Read-only file system, EROFS.*writable file system"):
        files.atomic_write_files({tmp_path / "x.bin": b"1"})
    assert list(tmp_path.iterdir()) == []


def _fake_python(tmp_path: Path, version: str) -> Path:
    p = tmp_path / f"python{version}"
    p.write_text(f"#!/bin/sh\necho {version}\n")
    p.chmod(0o755)
    return p


@pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")
def test_make_test_skips_blender_on_another_python(tmp_path):
    py = _fake_python(tmp_path, "3.12")
    args = ["make", "-s", "-C", str(ROOT), f"PYTHON={py}", f"BPY_VENV={tmp_path / 'nobpy'}"]
    env = {k: v for k, v in os.environ.items() if k != "VEGBAKE_REQUIRE_CONSUMERS"}
    dry = subprocess.run(args + ["-n", "test"], capture_output=True, text=True, env=env)
    assert "bpy==4.2.0" not in dry.stdout and "skipping the Blender tests" in dry.stdout, dry
    p = subprocess.run(args + ["bpy-skip"], capture_output=True, text=True, env=env)
    assert p.returncode == 0 and "needs Python 3.11" in p.stdout and "3.12" in p.stdout, p
    env["VEGBAKE_REQUIRE_CONSUMERS"] = "1"
    p = subprocess.run(args + ["bpy-skip"], capture_output=True, text=True, env=env)
    assert p.returncode != 0 and "VEGBAKE_REQUIRE_CONSUMERS=1" in p.stderr, p


def test_stale_prints_the_same_for_one_file_as_for_many(glb, tmp_path):
    other = tmp_path / "copy.glb"
    shutil.copy(glb, other)  # its stamp's paths are relative to it: its source is missing
    code, one, err = run_cli(["stale", str(glb)])
    assert code == 0 and one == f"{glb}: up to date\n", (one, err)
    code, many, err = run_cli(["stale", str(glb), str(other)])
    assert code == 1 and many.startswith(one) and many.count("\n") == 2, many
    assert run_cli(["stale", str(glb), "-q"])[1] == ""


# --------------------------------------------------------------------------- 4. the command line

SECTION_TITLES = ["Input:", "Hierarchy", "Wind:", "Bakes:", "Levels of detail", "Output:"]


def _help(*cmd) -> str:
    code, out, err = run_cli([*cmd, "--help"])
    assert code == 0, err
    return out


def _rows(text: str) -> dict:
    """``{--flag: its help row text}`` of a help page (continuation lines joined)."""
    rows, cur = {}, None
    for ln in text.splitlines():
        s = ln.strip()
        if ln.startswith("  -"):
            cur = s.split()[0].rstrip(",")
            if cur == "-o" or cur.startswith("-") and not cur.startswith("--"):
                cur = s.split()[1].rstrip(",") if len(s.split()) > 1 else cur
            rows[cur] = s
        elif cur and ln.startswith("    "):
            rows[cur] += " " + s
        else:
            cur = None
    return {k: " ".join(v.split()) for k, v in rows.items()}


@pytest.mark.parametrize("cmd", ["build", "batch", "stale"])
def test_build_options_in_sections(cmd):
    text = _help(cmd)
    at = [text.find("\n" + t) for t in SECTION_TITLES]
    assert all(i > 0 for i in at) and at == sorted(at), (cmd, at)
    rows = _rows(text)
    assert len(rows) >= 25
    for flag in ("--trunk", "--config", "--no-ao", "--lods", "--seed"):
        assert text.count(f"  {flag} ") == 1, flag


def test_shared_options_have_one_definition():
    """build, batch and stale print the very same rows for every option they share."""
    rows = {c: _rows(_help(c)) for c in ("build", "batch", "stale")}
    shared = set(rows["build"]) & set(rows["batch"]) & set(rows["stale"])
    assert {"--trunk", "--up-axis", "--no-translucency", "--screen-height", "--seed"} <= shared
    for flag in shared - {"--help", "--quiet"}:  # stale -q: "the exit code says it"
        assert rows["build"][flag] == rows["batch"][flag] == rows["stale"][flag], flag
    assert rows["build"]["--force"] == rows["batch"]["--force"]


@pytest.mark.parametrize("cmd", [("build",), ("batch",), ("stale",), ("view",), ("check",),
                                 ("example",), ("inspect",), ("shaders",), ("leaf", "make"),
                                 ("leaf", "bake")])
def test_one_default_style(cmd):
    text = _help(*cmd)
    assert "(default" not in text.replace("\n", " "), cmd


def test_up_axis_choice_shown_once_either_case(tree, tmp_path):
    text = _help("build")
    assert text.count("--up-axis [auto|Y|Z|X|-Y|-Z|-X]") == 1 and "y|z|" not in text
    outs = []
    for axis in ("z", "Z"):
        out = tmp_path / f"{axis}{len(outs)}.glb"
        code, _, err = run_cli(["build", str(tree), "-o", str(out), "--up-axis", axis, "-q", *FAST])
        assert code == 0, err
        outs.append(out.read_bytes())
    assert outs[0] == outs[1]


def test_no_translucency_is_the_name_and_no_hl2_still_works(tree, tmp_path):
    assert "--no-translucency" in _rows(_help("build")) and "--no-hl2" not in _help("build")
    assert "--no-translucency" in _rows(_help("view"))
    new, old = tmp_path / "new.glb", tmp_path / "old.glb"
    base = ["--no-ao", "--noise-size", "16"]
    code, _, err = run_cli(["build", str(tree), "-o", str(new), "--no-translucency", "-q", *base])
    assert code == 0 and err == "", err
    code, _, err = run_cli(["build", str(tree), "-o", str(old), "--no-hl2", *base])
    assert code == 0, err
    notes = [ln for ln in err.splitlines() if "deprecated" in ln]
    assert notes == ["vegbake: warning: --no-hl2 is deprecated, use --no-translucency (same "
                     "meaning)"], err
    assert new.read_bytes() == old.read_bytes()
    code, _, err = run_cli(["build", str(tree), "-o", str(old), "--no-hl2", "-q", *base])
    assert code == 0 and err == "", err  # -q: errors only
    code, out, _ = run_cli(["stale", str(new), "--no-hl2", *base])
    assert code == 0 and "up to date" in out


def test_bare_depfile_means_out_d_for_build_as_for_batch(tree, tmp_path):
    out = tmp_path / "o.glb"
    code, _, err = run_cli(["build", str(tree), "-o", str(out), "--depfile", "-q", *FAST])
    assert code == 0, err
    dep = tmp_path / "o.glb.d"
    assert dep.read_text().startswith(f"{out}:") or dep.read_text().startswith("o.glb:"), \
        dep.read_text()[:80]
    code, _, err = run_cli(["build", str(tree), "-o", str(tmp_path / "p.glb"), "--depfile",
                            str(tmp_path / "mine.d"), "-q", *FAST])
    assert code == 0 and (tmp_path / "mine.d").is_file(), err
    assert "--depfile [FILE]" in _help("build") and "  --depfile  " in _help("batch")


def test_leaf_make_says_where_it_wrote(leafset):
    d, printed = leafset
    line = [ln for ln in printed.splitlines() if ln.startswith("leaf: wrote")]
    assert line and f"{d}{os.sep}" in line[0] and "leaf.json and 12 maps" in line[0], printed


def test_example_defaults_to_the_readme_preset():
    import re

    readme = (ROOT / "README.md").read_text()
    preset = re.search(r"vegbake example \S+ --preset (\w+)", readme).group(1)
    text = " ".join(_help("example").split())
    assert f"[default: {preset}]" in text, text


def test_offscreen_gpu_prints_no_xdg_runtime_dir_noise():
    env = {k: v for k, v in _env().items() if k != "XDG_RUNTIME_DIR"}
    code = ("from vegbake.errors import GPUUnavailableError\n"
            "from vegbake.viewer.gpu import get_device\n"
            "try:\n    get_device()\nexcept GPUUnavailableError:\n    print('no-gpu')\n")
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=120)
    if "no-gpu" in p.stdout:
        pytest.skip("no wgpu adapter")
    assert p.returncode == 0, p.stderr
    assert "XDG_RUNTIME_DIR" not in p.stderr, p.stderr


@pytest.mark.parametrize("command", ["view", "inspect", "check", "blender"])
def test_a_source_model_given_to_a_reader_says_build_it_first(tree, command):
    """A new user's first try, ``vegbake view tree.obj``, was told to "re-export" the OBJ."""
    line = one_error([command, tree], f"{command}:", "source model",
                     f"`vegbake build {tree.name} -o {tree.with_suffix('.glb').name}`",
                     f"`vegbake {command} {tree.with_suffix('.glb').name}`")
    assert "re-export" not in line


def test_an_implausible_height_is_told_before_the_bakes(tree, tmp_path):
    """A unit mistake makes the whole bake pointless: its warning comes first (with the
    load's own line), not after minutes of baking, and only once; --json still carries it."""
    out = tmp_path / "tall.glb"
    code, _, err = run_cli(["build", str(tree), "-o", str(out), "--scale", "100", *FAST])
    assert code == 0, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    told = [i for i, ln in enumerate(lines) if "m tall after --scale 100" in ln]
    assert len(told) == 1, err
    assert lines[told[0]].startswith("load: warning:"), err
    first_other = next(i for i, ln in enumerate(lines) if ln.startswith(("hierarchy:", "wind:")))
    assert told[0] < first_other, err
    code, out_json, _ = run_cli(["build", str(tree), "-o", str(out), "--scale", "100", "--force",
                                 "--json", *FAST])
    assert code == 0
    assert any("m tall after --scale 100" in w["message"]
               for w in json.loads(out_json)["warnings"])
