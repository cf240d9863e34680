"""Frame time of the bundled renderer: static vs wind in the vertex shader vs wind in the
compute pass, measured in one run (interleaved rounds, so a busy machine slows all three
alike; the minimum over rounds is reported beside the median), plus the branch-fetch counts.

    python bench/bench_render.py [--glb tree.glb | --obj tree.obj] [--size 1024x768]
                                 [--rounds 7] [--shadow-size 4096] [--out bench/render.json]

With --obj the tree is built first (`vegbake build`, AO off for speed); with neither, the
`demo` example preset is generated and built.  Writes JSON (default bench/render.json).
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

HERE = Path(__file__).resolve().parent
MODES = {"static": dict(wind=False), "vertex": dict(wind=True, wind_path="vertex"),
         "compute": dict(wind=True, wind_path="compute")}


def _build(obj: Path, out: Path, extra=()) -> Path:
    cmd = [sys.executable, "-m", "vegbake", "build", str(obj), "-o", str(out), "-q", "--no-ao",
           *extra]
    subprocess.run(cmd, check=True)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--glb", type=Path)
    ap.add_argument("--obj", type=Path)
    ap.add_argument("--size", default="1024x768")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--shadow-size", type=int, default=4096)
    ap.add_argument("--out", type=Path, default=HERE / "render.json")
    args = ap.parse_args(argv)

    from vegbake import shaders
    from vegbake.viewer.gltf import load_scene
    from vegbake.viewer.gpu import get_device, read_buffer
    from vegbake.viewer.render import Renderer, RenderOptions

    tmp = tempfile.TemporaryDirectory()
    source = "glb"
    if args.glb is not None:
        glb = args.glb
    elif args.obj is not None:
        glb = _build(args.obj, Path(tmp.name) / "tree.glb")
        source = str(args.obj)
    else:
        obj = Path(tmp.name) / "demo.obj"
        subprocess.run([sys.executable, "-m", "vegbake", "example", str(obj), "--preset", "demo",
                        "-q"], check=True)
        glb = _build(obj, Path(tmp.name) / "demo.glb")
        source = "example preset demo"
    w, h = (int(x) for x in args.size.split("x"))
    t0 = time.perf_counter()
    scene = load_scene(glb)
    load_s = time.perf_counter() - t0
    device = get_device()
    renderer = Renderer(scene, RenderOptions(width=w, height=h, shadow_size=args.shadow_size,
                                             time=1.0))
    view = renderer.ldr.create_view()

    def frame(t):
        renderer.encode_frame(view, time=t)
        read_buffer(device, renderer.stats_buf, 16)        # wait for the GPU

    times = {m: [] for m in MODES}
    for mode, opts in MODES.items():                       # compile + warm up
        renderer.set_options(**opts)
        frame(0.5)
        frame(0.6)
    for r in range(args.rounds):
        for mode, opts in MODES.items():
            renderer.set_options(**opts)
            frame(0.7)                                     # the exposure is cached already
            t1 = time.perf_counter()
            frame(1.0 + 0.1 * r)
            times[mode].append(time.perf_counter() - t1)
    med = {m: statistics.median(v) for m, v in times.items()}
    # the animation pass alone (compute dispatches for every primitive, then a sync)
    anim = []
    renderer.set_options(**MODES["compute"])
    for r in range(args.rounds):
        renderer._write_uniforms(renderer.camera, time=2.0 + 0.1 * r, wind_on=True)
        enc = device.create_command_encoder()
        for g in renderer.gpu_prims:
            if g.has_wind:
                renderer.animators[g.leaves].encode(enc, g.anim_bind, g.n_vertices)
        t1 = time.perf_counter()
        device.queue.submit([enc.finish()])
        read_buffer(device, renderer.stats_buf, 16)
        anim.append(time.perf_counter() - t1)
    levels = scene.wind.levels if scene.wind else 0
    n_vertices = {p.name: int(len(p.positions)) for p in scene.primitives}
    report = {
        "machine": {"python": platform.python_version(), "platform": platform.platform(),
                    "adapter": {k: device.adapter.info.get(k) for k in
                                ("device", "description", "backend_type", "adapter_type")}},
        "source": source,
        "size": [w, h],
        "shadow_size": args.shadow_size,
        "vertices": n_vertices,
        "triangles": int(sum(len(p.indices) for p in scene.primitives) // 3),
        "levels": levels,
        "rounds": args.rounds,
        "frame_seconds_median": med,
        "frame_seconds_all": times,
        "frame_seconds_min": {m: min(v) for m, v in times.items()},
        "ratio_to_static": {m: med[m] / med["static"] for m in MODES},
        "ratio_to_static_of_min": {m: min(times[m]) / min(times["static"]) for m in MODES},
        "ratio_vertex_to_compute": med["vertex"] / med["compute"],
        "animation_pass_seconds_median": statistics.median(anim) if anim else None,
        "fetches": {
            "branch_fetches_per_vertex_evaluation": shaders.branch_fetches_per_vertex(levels),
            "branch_fetches_per_vertex_evaluation_max": shaders.branch_fetches_per_vertex(4),
            "paper_branch_fetches_per_vertex_evaluation": 12,
            "noise_texel_fetches_per_vertex_evaluation": {
                "bark": 4 * levels, "leaves": 4 * levels + 8},
            "wind_evaluations_per_vertex_per_frame": {
                "vertex": {"bark": 2, "leaves": 3,
                           "passes": "bark: shadow + main; leaves: shadow + early-Z + main"},
                "compute": {"bark": 1, "leaves": 1, "passes": "one animation pass"},
                "paper": 3},
            "vertex_stage_branch_fetches_per_vertex": {
                "vertex": shaders.branch_fetches_per_vertex(levels), "compute": 0,
                "static": 0},
        },
        "load_seconds": load_s,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=2) + "\n")
    print(f"bench_render: {w}x{h}, {report['triangles']} triangles, {levels} levels "
          f"on {report['machine']['adapter']['device']}")
    for m in MODES:
        print(f"  {m:8s} median {med[m] * 1000:8.1f} ms  x{report['ratio_to_static'][m]:.2f} of static"
              f"   (min {min(times[m]) * 1000:.1f} ms, x{report['ratio_to_static_of_min'][m]:.2f})")
    print(f"  animation pass alone {report['animation_pass_seconds_median'] * 1000:.1f} ms")
    print(f"  branch fetches per vertex evaluation: {shaders.branch_fetches_per_vertex(levels)} "
          f"(max 4; the paper: 12)")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
