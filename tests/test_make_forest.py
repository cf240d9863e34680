"""examples/Makefile.forest: make -j2 rebuilds exactly the trees whose inputs changed."""

import os
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from vegbake.examples import write_example

ROOT = Path(__file__).resolve().parents[1]
MAKEFILE = ROOT / "examples" / "Makefile.forest"
FLAGS = "--no-ao --no-translucency --noise-size 16"

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make")


def _make(cwd, *extra, flags=FLAGS):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    vegbake = f"{shlex.quote(sys.executable)} -m vegbake"
    res = subprocess.run(["make", "-f", str(MAKEFILE), "-j2", f"VEGBAKE={vegbake}",
                          f"VEGBAKE_FLAGS={flags}", "TREES=trees", "OUT=out", *extra],
                         cwd=cwd, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    return [line.split(" build ")[1].split()[0] for line in res.stdout.splitlines()
            if " -m vegbake build " in line]


def _mtimes(out):
    return {p.name: p.stat().st_mtime_ns for p in sorted(out.glob("*.glb"))}


def _touch_later(path, newer_than):
    """Touch ``path`` (now), making sure it is newer than the file ``newer_than``."""
    while True:
        os.utime(path)
        if path.stat().st_mtime_ns > newer_than.stat().st_mtime_ns:
            return
        time.sleep(0.01)  # coarse file-system clock


def test_make_j2_rebuilds_only_what_changed(tmp_path):
    for i in range(3):
        write_example(tmp_path / "trees" / f"t{i}.obj", "small", i)
    out = tmp_path / "out"
    assert sorted(_make(tmp_path)) == ["trees/t0.obj", "trees/t1.obj", "trees/t2.obj"]
    assert sorted(p.name for p in out.glob("*.glb.d")) == ["t0.glb.d", "t1.glb.d", "t2.glb.d"]
    first = _mtimes(out)
    assert len(first) == 3
    assert _make(tmp_path) == [] and _mtimes(out) == first  # up to date: nothing runs

    _touch_later(tmp_path / "trees" / "t1.obj", out / "t1.glb")
    assert _make(tmp_path) == ["trees/t1.obj"]
    second = _mtimes(out)
    assert [n for n in first if first[n] != second[n]] == ["t1.glb"]

    _touch_later(tmp_path / "trees" / "t2.mtl", out / "t2.glb")  # known to make only through the depfile
    assert _make(tmp_path) == ["trees/t2.obj"]
    third = _mtimes(out)
    assert [n for n in second if second[n] != third[n]] == ["t2.glb"]

    # `make check` runs `vegbake stale` on every output: all up to date
    _make(tmp_path, "check")
    # a new flag rebuilds every tree, once
    assert len(_make(tmp_path, flags=FLAGS + " --seed 1")) == 3
    assert _make(tmp_path, flags=FLAGS + " --seed 1") == []
