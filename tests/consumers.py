"""Shared pieces of the consumer round trips (glTF-Transform, three.js, Blender): one example
tree built through the real CLI, and the numpy oracle (vegbake/wind/animate.py) of that file."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np

from vegbake.viewer.gltf import load_scene
from vegbake.wind import animate
from vegbake.wind.params import WindParams

ROOT = Path(__file__).resolve().parents[1]
#: Times (s) at which every consumer's wind is compared with the oracle.
TIMES = (0.75, 3.1)
#: Accuracy target of every consumer: max |position - oracle| / tree height.
TOLERANCE = 1e-4


def node() -> str | None:
    return shutil.which("node")


def has_node_module(name: str) -> bool:
    return (ROOT / "node_modules" / name / "package.json").is_file()


def oracle(glb: Path, times=TIMES) -> dict:
    """Rest and animated positions of every wind primitive of ``glb`` (as read by vegbake)."""
    scene = load_scene(glb)
    w = scene.wind
    params = WindParams.from_extension(w.params)
    packed = w.branch_table.reshape(-1, 16)[: w.rows, :4]
    out = {"height": scene.height, "times": list(times), "levels": w.levels}
    for prim in scene.primitives:
        if prim.rows is None:
            continue
        name = "leaves" if prim.pivots is not None else "bark"
        anim = []
        for t in times:
            if name == "leaves":
                p, _ = animate.animate_leaves(prim.positions, prim.normals, prim.weights, prim.rows,
                                              prim.pivots, packed, w.noise, params, t, w.levels)
            else:
                p = animate.animate_bark(prim.positions, prim.weights, prim.rows, packed, w.noise,
                                         params, t, w.levels)
            anim.append(p)
        out[name] = {"rest": prim.positions.astype(np.float64), "rows": prim.rows.astype(np.int64),
                     "weights": prim.weights.astype(np.float64), "anim": anim}
    return out


def oracle_json(data: dict, path: Path) -> Path:
    """Write :func:`oracle`'s result as JSON (flat lists) for the Node/browser tests."""
    doc = {k: v for k, v in data.items() if k not in ("bark", "leaves")}
    for name in ("bark", "leaves"):
        if name in data:
            d = data[name]
            doc[name] = {"rest": d["rest"].reshape(-1).tolist(), "rows": d["rows"].reshape(-1).tolist(),
                         "anim": [a.reshape(-1).tolist() for a in d["anim"]]}
    Path(path).write_text(json.dumps(doc))
    return Path(path)


def example_tree(directory: Path, preset: str = "small", extra=()) -> Path:
    """The example tree built by the CLI (no AO: the consumers test the wind and the leaves)."""
    from gpu_util import build_example

    return build_example(directory, preset=preset, leaf_size=64, extra=("--no-ao", *extra))


def env_with_node_path() -> dict:
    env = dict(os.environ)
    env["NODE_PATH"] = str(ROOT / "node_modules")
    return env


def requires(ok: bool, why: str):
    """Skip a consumer test without its tool, saying why; with VEGBAKE_REQUIRE_CONSUMERS=1
    (CI) fail instead."""
    import pytest

    if not ok and os.environ.get("VEGBAKE_REQUIRE_CONSUMERS") == "1":
        raise RuntimeError(f"VEGBAKE_REQUIRE_CONSUMERS=1 but {why}")
    return pytest.mark.skipif(not ok, reason=why)


def bpy_python() -> str | None:
    """The Python of the bpy 4.2 venv (VEGBAKE_BPY, or the Makefile's cache path)."""
    for cand in (os.environ.get("VEGBAKE_BPY"),
                 str(Path.home() / ".cache/vegbake/bpy-4.2/bin/python")):
        if cand and Path(cand).is_file():
            return cand
    return None
