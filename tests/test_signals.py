"""SIGINT, SIGTERM and SIGHUP at every stage of a real `vegbake build` subprocess.

Each run's process signals itself when a chosen stage starts (the stage functions are
wrapped by a tiny launcher, so the signal lands there deterministically), and once more
from the parent at a wall-clock delay.  The promise checked: a one-line "interrupted"
message, exit code 128 + signal, and no output, temporary or derived file left behind
(or, if the signal came after the last rename, the complete output).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

LAUNCHER = r"""
import os, signal, sys
stage, signame = sys.argv[1], sys.argv[2]
sig = getattr(signal, signame)
import vegbake.run as b  # where build_tree finds its stages (vegbake/run.py)
import vegbake.io.files as files

def hit(fn):
    def wrapped(*a, **k):
        os.kill(os.getpid(), sig)
        return fn(*a, **k)
    return wrapped

if stage == "temp":        # a temporary file is half written
    def _half(path, data):
        import tempfile
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix="." + path.name + ".", suffix=".tmp", dir=path.parent)
        try:
            os.write(fd, data[: len(data) // 2])
            os.kill(os.getpid(), sig)
            os.write(fd, data[len(data) // 2:])
        except BaseException:
            os.close(fd); os.unlink(tmp); raise
        os.close(fd)
        return tmp
    files._temp_for = _half
elif stage == "rename":    # between the .bin and the .gltf renames: signals are held
    orig_replace = os.replace
    calls = []
    def replace(a, b):
        if str(b).endswith(("o.bin", "o.gltf")):
            calls.append(b)
        if len(calls) == 1 and str(b).endswith("o.bin"):
            os.kill(os.getpid(), sig)
        return orig_replace(a, b)
    files.os.replace = replace
elif stage == "load":
    b.load_tree = hit(b.load_tree)
else:
    name = {"hierarchy": "hierarchy", "wind": "wind", "leaf": "leaf_stage", "bark": "bark_stage",
            "ao": "ao_stage"}[stage]
    setattr(b, name, hit(getattr(b, name)))
from vegbake.cli import main
main(sys.argv[3:])
"""

CASES = [("load", "SIGTERM"), ("hierarchy", "SIGINT"), ("wind", "SIGTERM"), ("leaf", "SIGINT"),
         ("bark", "SIGHUP"), ("ao", "SIGTERM"), ("temp", "SIGINT"), ("rename", "SIGTERM")]


@pytest.fixture(scope="module")
def tree_obj(tmp_path_factory):
    from vegbake.examples import write_example

    d = tmp_path_factory.mktemp("sig")
    obj, _ = write_example(d / "tree.obj", "small", 0)
    return obj


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    return env


def _default_signals():
    """preexec_fn of every child: SIGINT, SIGTERM and SIGHUP at their defaults, whatever this
    process inherited (under `nohup` SIGHUP is ignored, and an ignored signal stays ignored
    across exec, so the child would never see the SIGHUP these tests send)."""
    for name in ("SIGINT", "SIGTERM", "SIGHUP"):
        signal.signal(getattr(signal, name), signal.SIG_DFL)


def _leftovers(d: Path, keep) -> list:
    return sorted(p.name for p in d.iterdir() if p.name not in keep)


def test_signal_at_every_stage_leaves_nothing(tree_obj, tmp_path):
    procs = []
    for stage, signame in CASES:
        d = tmp_path / f"{stage}-{signame}"
        d.mkdir()
        out = d / "o.gltf"  # two files: the .gltf and its derived .bin
        args = [sys.executable, "-c", LAUNCHER, stage, signame, "build", str(tree_obj), "-o",
                str(out), "--leaf-size", "16", "--ao-rays", "2"]
        procs.append((stage, signame, d, subprocess.Popen(args, env=_env(), stdout=subprocess.PIPE,
                                                          stderr=subprocess.PIPE, text=True,
                                                          preexec_fn=_default_signals)))
    for stage, signame, d, p in procs:
        so, se = p.communicate(timeout=240)
        sig = getattr(signal, signame)
        lines = [ln for ln in se.splitlines() if ln.strip() and not ln.startswith(("load:", "hierarchy:", "ao:"))]
        assert p.returncode == 128 + sig, (stage, signame, p.returncode, se)
        assert lines == [f"vegbake: interrupted ({signame})"], (stage, se)
        left = _leftovers(d, ())
        if stage == "rename":  # held until both renames are done: the whole output, no temp
            assert left == ["o.bin", "o.gltf"], left
            doc = json.loads((d / "o.gltf").read_text())
            assert doc["buffers"][0]["byteLength"] == (d / "o.bin").stat().st_size
        else:
            assert left == [], (stage, signame, left)


def _glb_complete(path: Path) -> bool:
    data = path.read_bytes()
    return data[:4] == b"glTF" and int.from_bytes(data[8:12], "little") == len(data)


def test_sigterm_from_outside_at_random_times(tree_obj, tmp_path):
    """The parent sends SIGTERM at wall-clock delays; whatever the stage, no partial file.

    The delays are fractions of this machine's own time for the same build (measured first),
    so they land inside the stages on a fast or a loaded machine alike.
    """
    # --no-cache: every run bakes its leaf set, so the timed run and the signalled ones match
    args = ["--leaf-size", "64", "--ao-rays", "16", "-q", "--no-cache"]

    def start(out):
        return subprocess.Popen([sys.executable, "-m", "vegbake", "build", str(tree_obj), "-o",
                                 str(out), *args], env=_env(), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, preexec_fn=_default_signals)

    t0 = time.monotonic()
    p = start(tmp_path / "full.glb")
    p.communicate(timeout=240)
    assert p.returncode == 0
    full = time.monotonic() - t0
    results = []
    for frac in (0.35, 0.65):
        d = tmp_path / f"t{frac}"
        d.mkdir()
        p = start(d / "o.glb")
        time.sleep(frac * full)
        p.send_signal(signal.SIGTERM)
        so, se = p.communicate(timeout=240)
        left = _leftovers(d, ())
        if p.returncode == 0:  # finished before the signal
            assert left == ["o.glb"] and _glb_complete(d / "o.glb")
        elif p.returncode == -signal.SIGTERM:
            # Python's default disposition: still importing (nothing written yet), or already
            # in the interpreter's teardown, which resets the handlers (the output complete)
            assert left == [] or (left == ["o.glb"] and _glb_complete(d / "o.glb")), left
        else:
            assert p.returncode == 128 + signal.SIGTERM, se
            assert "Traceback" not in se
            # nothing, or (signal held through the final rename) the whole output
            assert left == [] or (left == ["o.glb"] and _glb_complete(d / "o.glb")), left
        results.append(p.returncode)
    assert any(r == 128 + signal.SIGTERM for r in results), (full, results)
