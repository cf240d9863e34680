"""The look figures of issue #8, measured as tests/test_look.py measures them: backlit and
front-lit mean linear leaf luminance with and without translucency, the backlit hue, the
near-white highlight fraction, and the frame time of each setting (one run).

    python bench/bench_look.py [--glb tree.glb] [--size 256x192] [--out bench/look.json]

Without --glb the `paper` preset is generated and built (leaf maps 64 px, 8 AO rays).
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def build_paper(directory: Path) -> Path:
    obj, glb = directory / "paper.obj", directory / "paper.glb"
    run = [sys.executable, "-m", "vegbake"]
    subprocess.run([*run, "example", str(obj), "--preset", "paper", "-q"], check=True)
    subprocess.run([*run, "build", str(obj), "-o", str(glb), "--leaf-size", "64", "--ao-rays",
                    "8", "-q"], check=True)
    return glb


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--glb", type=Path)
    ap.add_argument("--size", default="256x192")
    ap.add_argument("--eye-height", type=float, default=1.6)
    ap.add_argument("--sun-elevation", type=float, default=20.0)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--out", type=Path, default=HERE / "look.json")
    args = ap.parse_args(argv)

    from vegbake.viewer.gltf import load_scene
    from vegbake.viewer.render import Renderer, RenderOptions

    tmp = tempfile.TemporaryDirectory()
    glb = args.glb or build_paper(Path(tmp.name))
    w, h = (int(x) for x in args.size.split("x"))
    r = Renderer(load_scene(glb), RenderOptions(width=w, height=h, shadow_size=1024,
                                                layer_size=512, time=1.0,
                                                sun_elevation=args.sun_elevation))
    cam = r.camera
    cam.azimuth = 20.0
    cam.elevation = math.degrees(math.asin((args.eye_height - cam.target[1]) / cam.distance))

    def leaves(**opt):
        r.set_options(**{"translucency": True, "shadows": True, "bloom": 0.12, **opt})
        t0 = time.perf_counter()
        for _ in range(args.rounds):
            hdr = r.render(hdr=True)
        ms = (time.perf_counter() - t0) / args.rounds * 1000
        mask = r.leaf_mask()
        ldr = r.render()
        return ((hdr[..., :3] @ LUMINANCE)[mask].mean(), hdr[mask, :3].mean(axis=0), mask, ldr,
                ms)

    out = {"glb": str(glb), "size": args.size, "eye_height_m": args.eye_height,
           "sun_elevation_deg": args.sun_elevation}
    for name, az in (("backlit", 200.0), ("front_lit", 20.0)):
        for shadows in (True, False):
            on, rgb, mask, ldr, ms_on = leaves(sun_azimuth=az, shadows=shadows)
            off, _, _, _, ms_off = leaves(sun_azimuth=az, shadows=shadows, translucency=False)
            _, _, _, ldr0, _ = leaves(sun_azimuth=az, shadows=shadows, bloom=0.0)
            white = float(((ldr0[..., :3].min(axis=-1) >= 230) & mask).sum() / mask.sum())
            key = f"{name}{'' if shadows else '_no_shadows'}"
            out[key] = {"leaf_pixels": int(mask.sum()), "luminance_on": float(on),
                        "luminance_off": float(off), "ratio": float(on / off),
                        "rgb_on": [float(x) for x in rgb], "white_fraction": white,
                        "frame_ms_on": ms_on, "frame_ms_off": ms_off}
            print(f"{key:22s} leaf px {mask.sum():5d}  Y on {on:.3f} off {off:.3f}  "
                  f"ratio {on / off:.3f}  rgb {np.round(rgb, 3)}  white {white:.4f}  "
                  f"frame {ms_on:.0f} ms")
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
