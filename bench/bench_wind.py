"""Cost of the wind per vertex on the GPU (lavapipe here): the first version (the paper's
displacement sway, bench/legacy/) against the length-preserving bend with rotating leaves,
without and with the previous frame's position (motion vectors), measured in one run.

    python bench/bench_wind.py [--glb tree.glb] [--rounds 15] [--repeat 20] [--out bench/wind.json]

Each measurement dispatches the animation pass of every primitive ``--repeat`` times in one
submission and waits for the GPU; rounds interleave the variants (a busy machine slows all
alike) and the median over rounds is reported.  Without --glb the `paper` example preset is
generated and built (no AO, no HL2).  Writes JSON (default bench/wind.json).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
LEGACY = HERE / "legacy"


def legacy_source() -> str:
    """The first version's animation pass, its wind.wgsl inlined (same bindings)."""
    comp = (LEGACY / "animate_v1.comp.wgsl").read_text()
    return comp.replace('#include "wind_v1.wgsl"', (LEGACY / "wind_v1.wgsl").read_text())


def legacy_uniform(params: dict, *, time: float, levels: int, noise_size: int) -> bytes:
    """The first version's 112-byte uniform (time unwrapped, speeds per second)."""
    f = np.zeros(24, np.float32)
    f[0:3] = params["windDirection"]
    f[3] = params["strength"]
    f[4:8] = params["amplitude"]
    f[8:12] = params["speed"]
    f[12:16] = params["bend"]
    f[16:20] = [params["push"], params["leafTurn"], params["gust"], params["flutter"]]
    f[20:24] = [params["flutterSpeed"], params["gustSpeed"], params["gustScale"], time]
    return f.tobytes() + np.array([levels, noise_size, 0, 0], np.uint32).tobytes() \
        + bytes(160 - 112)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--glb", type=Path)
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--repeat", type=int, default=20)
    ap.add_argument("--out", type=Path, default=HERE / "wind.json")
    args = ap.parse_args(argv)

    import wgpu

    from vegbake.viewer.gltf import load_scene
    from vegbake.viewer.gpu import (ANIMATED_STRIDE, WindAnimator, WindData, get_device,
                                    pack_rest_vertices, read_buffer)

    tmp = tempfile.TemporaryDirectory()
    glb = args.glb
    source = str(glb)
    if glb is None:
        obj = Path(tmp.name) / "paper.obj"
        glb = Path(tmp.name) / "paper.glb"
        run = [sys.executable, "-m", "vegbake"]
        subprocess.run([*run, "example", str(obj), "--preset", "paper", "-q"], check=True)
        subprocess.run([*run, "build", str(obj), "-o", str(glb), "-q", "--no-ao", "--no-translucency"],
                       check=True)
        source = "example preset paper"
    scene = load_scene(glb)
    w = scene.wind
    device = get_device()
    wind = WindData.create(device, branch_table=w.branch_table, noise=w.noise, params=w.params,
                           levels=w.levels)
    legacy_wind = WindData.create(device, branch_table=w.branch_table, noise=w.noise,
                                  params=w.params, levels=w.levels)
    device.queue.write_buffer(legacy_wind.uniform, 0, legacy_uniform(
        w.params, time=1.5, levels=w.levels, noise_size=w.noise.shape[0]))
    wind.update(device, time=1.5, previous_time=1.5 - 1 / 60)
    legacy = legacy_source()
    variants = {
        "v1 sway (first version)": dict(source=legacy, motion=False, data=legacy_wind),
        "bend + leaf rotation": dict(source=None, motion=False, data=wind),
        "bend + leaf rotation + motion vectors": dict(source=None, motion=True, data=wind),
    }
    prims = []
    for prim in scene.primitives:
        if prim.rows is None:
            continue
        leaves = prim.pivots is not None
        n = len(prim.positions)
        packed = pack_rest_vertices(prim.positions, prim.normals, prim.weights, prim.rows,
                                    pivots=prim.pivots if leaves else None, curve=prim.curve)
        rest = device.create_buffer_with_data(data=packed, usage=wgpu.BufferUsage.STORAGE)
        # the first version's RestVertex is the first 6 vec4 of today's 9 (no curve offsets)
        rec = np.frombuffer(packed, np.float32).reshape(n, -1, 4)[:, :6]
        rest_v1 = device.create_buffer_with_data(data=np.ascontiguousarray(rec).tobytes(),
                                                 usage=wgpu.BufferUsage.STORAGE)
        out = device.create_buffer(size=n * ANIMATED_STRIDE, usage=wgpu.BufferUsage.STORAGE
                                   | wgpu.BufferUsage.COPY_SRC)
        prims.append(("leaves" if leaves else "bark", leaves, n, (rest, rest_v1), out))
    passes = {}
    for name, v in variants.items():
        for kind, leaves, n, rest, out in prims:
            an = WindAnimator(device, leaves=leaves, motion=v["motion"], source=v["source"])
            buf = rest[1] if v["source"] is legacy else rest[0]
            passes[(name, kind)] = (an, an.bind(v["data"], buf, out), n, out)

    def run(name, kind):
        an, bind, n, out = passes[(name, kind)]
        enc = device.create_command_encoder()
        for _ in range(args.repeat):
            an.encode(enc, bind, n)
        t0 = time.perf_counter()
        device.queue.submit([enc.finish()])
        read_buffer(device, out, 16)
        return (time.perf_counter() - t0) / args.repeat

    for key in passes:                                   # compile + warm up
        run(*key)
    times = {key: [] for key in passes}
    for _ in range(args.rounds):
        for key in passes:
            times[key].append(run(*key))
    counts = {kind: n for kind, _, n, _, _ in prims}
    report = {
        "machine": {"python": platform.python_version(), "platform": platform.platform(),
                    "adapter": {k: device.adapter.info.get(k) for k in
                                ("device", "description", "backend_type", "adapter_type")}},
        "source": source, "levels": w.levels, "vertices": counts, "rounds": args.rounds,
        "repeat": args.repeat,
        "ns_per_vertex_median": {}, "ns_per_vertex_min": {}, "ratio_to_v1": {},
    }
    base = "v1 sway (first version)"
    print(f"bench_wind: {source}, {counts} vertices, {w.levels} levels, "
          f"on {report['machine']['adapter']['device']}")
    for name in variants:
        for kind in counts:
            med = statistics.median(times[(name, kind)]) / counts[kind] * 1e9
            mn = min(times[(name, kind)]) / counts[kind] * 1e9
            ref = statistics.median(times[(base, kind)]) / counts[kind] * 1e9
            key = f"{name} | {kind}"
            report["ns_per_vertex_median"][key] = med
            report["ns_per_vertex_min"][key] = mn
            report["ratio_to_v1"][key] = med / ref
            print(f"  {name:40s} {kind:6s} {med:7.1f} ns/vertex (min {mn:.1f})  x{med / ref:.2f}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out}")


def markdown(report) -> str:
    """The per-vertex cost table of a bench_wind report (for docs/bench.md)."""
    counts = report["vertices"]
    out = [f"{report['source']}: {', '.join(f'{n:,} {k}' for k, n in counts.items())} vertices, "
           f"{report['levels']} levels, on {report['machine']['adapter']['device']} (software "
           f"Vulkan on this machine's CPUs); the animation pass dispatched {report['repeat']}x per "
           f"submission, median of {report['rounds']} interleaved rounds.", "",
           "| animation pass | bark ns/vertex | x first version | leaves ns/vertex | "
           "x first version |", "|---|---|---|---|---|"]
    names = sorted({k.split(" | ")[0] for k in report["ns_per_vertex_median"]},
                   key=lambda n: list(report["ns_per_vertex_median"]).index(n + " | bark"))
    for name in names:
        cells = []
        for kind in ("bark", "leaves"):
            key = f"{name} | {kind}"
            cells += [f"{report['ns_per_vertex_median'][key]:.0f}",
                      f"{report['ratio_to_v1'][key]:.2f}"]
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    main()
