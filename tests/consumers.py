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
        curve = None if prim.curve is None else prim.curve.transpose(0, 2, 1)
        for t in times:
            if name == "leaves":
                p, _ = animate.animate_leaves(prim.positions, prim.normals, prim.weights, prim.rows,
                                              prim.pivots, packed, w.noise, params, t, w.levels,
                                              curve)
            else:
                p = animate.animate_bark(prim.positions, prim.weights, prim.rows, packed, w.noise,
                                         params, t, w.levels, curve)
            anim.append(p)
        out[name] = {"rest": prim.positions.astype(np.float64), "rows": prim.rows.astype(np.int64),
                     "weights": prim.weights.astype(np.float64), "anim": anim}
    return out


def oracle_at(glb: Path):
    """The oracle of ``glb`` at any time, strength and direction (every wind vertex, bark then
    leaves, in glTF order).

    Returns
    -------
    scene, at, rest, leaf
        ``at(t, strength, direction, normals=False)`` -> (n, 3) positions (and normals);
        ``rest`` (n, 3); ``leaf`` (n,) bool.
    """
    import dataclasses

    scene = load_scene(glb)
    w = scene.wind
    params = WindParams.from_extension(w.params)
    packed = w.branch_table.reshape(-1, 16)[: w.rows, :4]
    prims = [p for p in scene.primitives if p.rows is not None]

    def at(t, strength, direction, normals=False):
        pr = dataclasses.replace(params, strength=strength, direction=direction)
        out, nrm = [], []
        for p in prims:
            curve = None if p.curve is None else p.curve.transpose(0, 2, 1)
            if p.pivots is not None:
                q, n = animate.animate_leaves(p.positions, p.normals, p.weights, p.rows, p.pivots,
                                              packed, w.noise, pr, t, w.levels, curve)
            else:
                q = animate.animate_bark(p.positions, p.weights, p.rows, packed, w.noise, pr, t,
                                         w.levels, curve)
                n = p.normals
            out.append(q)
            nrm.append(n)
        return (np.concatenate(out), np.concatenate(nrm)) if normals else np.concatenate(out)

    leaf = np.concatenate([np.full(len(p.positions), p.pivots is not None) for p in prims])
    return scene, at, np.concatenate([p.positions for p in prims]), leaf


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


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")


def has_selenium() -> bool:
    try:
        import selenium  # noqa: F401
        return True
    except ImportError:
        return False


def browser_ok() -> bool:
    return bool(CHROMIUM and CHROMEDRIVER and has_selenium() and has_node_module("three"))


BROWSER_WHY = "chromium, chromium-driver, selenium and three (npm ci) are needed"


def serve(tree_dir: Path):
    """An HTTP server of the repository root (the demo pages, js/, node_modules/) that also
    serves ``tree_dir``'s files under ``/__tree__/``. Returns (server, base URL)."""
    import functools
    import http.server
    import threading

    class Handler(http.server.SimpleHTTPRequestHandler):
        def translate_path(self, path):
            if path.startswith("/__tree__/"):
                return str(Path(tree_dir) / Path(path.split("?")[0]).name)
            return super().translate_path(path)

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0),
                                             functools.partial(Handler, directory=str(ROOT)))
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server, f"http://127.0.0.1:{server.server_port}"


def chromium(window: str = "480,480"):
    """Headless Chromium (the OS package) through chromedriver, WebGL2 on SwiftShader."""
    from selenium import webdriver

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--use-angle=swiftshader",
              "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist", f"--window-size={window}"):
        opts.add_argument(a)
    driver = webdriver.Chrome(options=opts,
                              service=webdriver.ChromeService(executable_path=CHROMEDRIVER))
    driver.set_script_timeout(180)
    return driver


def open_page(driver, url: str, ready: str = "vegbake") -> dict:
    """Load ``url`` and wait for ``window[ready].ready`` (a promise); its value or {error}."""
    driver.get(url)
    return driver.execute_async_script("""
        const [name, done] = [arguments[0], arguments[arguments.length - 1]];
        const wait = () => window[name] ? window[name].ready.then(done, (e) => done({error: String(e)}))
                                        : setTimeout(wait, 50);
        wait();""", ready)
