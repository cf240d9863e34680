"""GPU availability for the tests, checked once in a subprocess (a broken driver can crash
or hang the process that asks), and the example tree built through the real CLI."""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

_PROBE = """
import wgpu
a = wgpu.gpu.request_adapter_sync(power_preference="high-performance")
if a is None:
    raise SystemExit("no adapter")
d = a.request_device_sync()
m = d.create_shader_module(code="@compute @workgroup_size(1) fn main() {}")
print(a.info.get("device", "?"), "|", a.info.get("backend_type", "?"))
"""


@functools.lru_cache(maxsize=None)
def gpu_status() -> tuple[bool, str]:
    """(available, description or the reason it is not)."""
    try:
        import wgpu  # noqa: F401
    except ImportError:
        return False, "wgpu is not installed (pip install 'vegbake[test]')"
    try:
        proc = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                              timeout=120)
    except subprocess.TimeoutExpired:
        return False, "the wgpu adapter probe timed out after 120 s"
    if proc.returncode != 0:
        lines = (proc.stderr or proc.stdout).strip().splitlines()
        return False, "no usable wgpu adapter: " + (lines[-1] if lines else f"exit {proc.returncode}")
    return True, proc.stdout.strip().splitlines()[-1]


def requires_gpu():
    """Skip without an adapter, saying why; in CI (VEGBAKE_REQUIRE_GPU=1) fail instead."""
    ok, why = gpu_status()
    if not ok and os.environ.get("VEGBAKE_REQUIRE_GPU") == "1":
        raise RuntimeError(f"VEGBAKE_REQUIRE_GPU=1 but {why}; install mesa-vulkan-drivers")
    return pytest.mark.skipif(not ok, reason=why)


def glslang() -> str | None:
    return shutil.which("glslangValidator")


def requires_glslang():
    """Skip without glslangValidator; in CI (VEGBAKE_REQUIRE_GPU=1) fail instead."""
    if glslang() is None and os.environ.get("VEGBAKE_REQUIRE_GPU") == "1":
        raise RuntimeError("VEGBAKE_REQUIRE_GPU=1 but glslangValidator is missing; "
                           "install glslang-tools")
    return pytest.mark.skipif(glslang() is None,
                              reason="glslangValidator is not installed (apt-get install glslang-tools)")


#: ``{key: folder}``: a pristine copy of each example build this process made, keyed by what
#: the build's output depends on (preset, leaf size, options, the VEGBAKE_* environment the
#: CLI reads: ``VEGBAKE_LODS`` from conftest.py, or unset by a LOD test).
_BUILT: dict[tuple, Path] = {}


@functools.lru_cache(maxsize=None)
def _built_store() -> Path:
    """This process's folder of pristine example builds (removed at exit)."""
    import atexit
    import tempfile

    d = Path(tempfile.mkdtemp(prefix="vegbake-build-example-"))
    atexit.register(shutil.rmtree, d, True)
    return d


def build_example(directory: Path, *, preset: str = "small", leaf_size: int = 64,
                  extra=()) -> Path:
    """``vegbake example`` + ``vegbake build`` into ``directory``; returns the .glb path.

    A build is byte-identical for the same input and options (tests/test_export.py), so the same
    build asked again in this test session (several test files build ``small`` the same way)
    is a copy of the first one's ``.obj`` and ``.glb`` (:data:`_BUILT`), not a second run."""
    directory = Path(directory)
    obj = directory / f"{preset}.obj"
    glb = directory / f"{preset}.glb"
    if glb.exists():
        return glb
    key = (preset, int(leaf_size), tuple(str(a) for a in extra),
           tuple(sorted((k, v) for k, v in os.environ.items() if k.startswith("VEGBAKE_")
                        and k != "VEGBAKE_CACHE_DIR")))
    if key in _BUILT:
        directory.mkdir(parents=True, exist_ok=True)
        for p in (obj, glb):
            shutil.copyfile(_BUILT[key] / p.name, p)
        return glb
    run = [sys.executable, "-m", "vegbake"]
    for args in ([*run, "example", str(obj), "--preset", preset, "-q"],
                 [*run, "build", str(obj), "-o", str(glb), "--leaf-size", str(leaf_size), "-q",
                  *extra]):
        proc = subprocess.run(args, capture_output=True, text=True, timeout=600)
        if proc.returncode != 0:
            raise RuntimeError(f"{' '.join(args)} failed:\n{proc.stdout}\n{proc.stderr}")
    keep = _built_store() / str(len(_BUILT))
    keep.mkdir()
    for p in (obj, glb):
        shutil.copyfile(p, keep / p.name)
    _BUILT[key] = keep
    return glb


def dispatch(device, pipeline, bind_groups, count: int, workgroup: int = 64):
    """Run a compute ``pipeline`` over ``count`` invocations with ``bind_groups`` at 0, 1, ..."""
    enc = device.create_command_encoder()
    cp = enc.begin_compute_pass()
    cp.set_pipeline(pipeline)
    for i, group in enumerate(bind_groups):
        cp.set_bind_group(i, group)
    cp.dispatch_workgroups((count + workgroup - 1) // workgroup)
    cp.end()
    device.queue.submit([enc.finish()])
