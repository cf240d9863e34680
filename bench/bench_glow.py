"""Issue #22's glow figures: backlit and front-lit leaf luminance with and without
translucency, the brightest 10 % of leaf pixels over the median sky luminance, the hue of the
lift, all in the viewer's photometric units (kcd/m^2) at its default (automatic) exposure.
Leaf and sky pixels come from the id target.  Camera at 1.6 m eye height, sun 20 deg up.

    python bench/bench_glow.py [--tree paper|oak|FILE.glb ...] [--out bench/glow.json]
        [--images DIR]

``oak`` is ez-tree's Oak Small (seed 1) with its own textures (tests/corpus.py, needs node),
``ez:PRESET`` another ez-tree preset (e.g. ``ez:Aspen Small``), ``sap:PRESET`` one of
Blender's Sapling presets, seed 0 (``sap:white_birch``; tests/sapling.py, needs Debian's
``blender``);
``paper`` is vegbake's paper preset; ``thin`` the same tree with a thin, pale leaf of high
transmittance (:data:`THIN_LEAF`, PROSPECT-D, docs/translucency.md §16).  Builds use 64 px
leaf maps and 8 AO rays.

The front-lit change (the issue's "< 10 %"): the sun behind the camera, the mean luminance of
the leaf pixels with translucency on over the same with it off, minus 1, at the defaults
("total": the sun's light through the leaves, the sky's light through them and the bounce's
transmitted part all switch with translucency) and with the sun's light through the leaves
alone ("sun alone": ``sky_transmission`` and ``bounce`` off in both frames).  Cycles' figure
for the same definition (its translucent BSDF on / off, 8 bounces) is
``bench/bench_glow_cycles.py``'s front-lit lift minus 1.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


#: PROSPECT-D parameters (``vegbake leaf make``) of the ``thin`` tree's leaf: one layer and a
#: little more (N 1.2), a fifth of a healthy leaf's chlorophyll (8 ug/cm^2), little water and
#: dry matter: transmittance 0.41 at 550 nm, luminance 0.34 (the default leaf's 0.15 and 0.10).
#: Thinner optics (N 1.0-1.1) fail the slab's first-scattering depth check at 0.2 mm.
THIN_LEAF = ("--n", "1.2", "--cab", "8", "--car", "2", "--cw", "0.004", "--cm", "0.0015")


def build_tree(name: str, directory: Path, extra: tuple = ()) -> Path:
    """Build the bench tree ``name`` into ``directory`` (``extra``: more ``vegbake build`` arguments)."""
    run = [sys.executable, "-m", "vegbake"]
    if name.endswith(".glb"):
        return Path(name)
    leaf = []
    if name in ("paper", "thin"):
        obj = directory / "paper.obj"
        subprocess.run([*run, "example", str(obj), "--preset", "paper", "-q"], check=True)
        if name == "thin":
            leaf = ["--leaf", str(directory / "thin_leaf")]
            subprocess.run([*run, "leaf", "make", leaf[1], "--size", "64", *THIN_LEAF, "-q"],
                           check=True)
            name = "paper_thin"
    elif name == "oak" or name.startswith("ez:"):
        sys.path.insert(0, str(HERE.parent / "tests"))
        from corpus import generate

        preset = "Oak Small" if name == "oak" else name[3:]
        obj = generate(directory / "ez", presets=[preset], seeds=[1], textures=True)[0].obj
        name = preset.replace(" ", "_").lower()
    elif name.startswith("sap:"):
        sys.path.insert(0, str(HERE.parent / "tests"))
        from sapling import generate as sapling_generate

        preset = name[4:]
        obj = sapling_generate(directory / "sap", presets=[preset], seeds=[0])[0].obj
        name = f"{preset}_s0"
    else:
        raise SystemExit(f"bench_glow: tree {name!r} is unknown; pass paper, thin, oak, ez:PRESET, "
                         f"sap:PRESET or a .glb")
    glb = directory / f"{name}.glb"
    subprocess.run([*run, "build", str(obj), "-o", str(glb), "--leaf-size", "64", "--ao-rays",
                    "8", "--noise-size", "32", *leaf, *extra, "-q"], check=True)
    return glb


def measure(glb: Path, *, size=(256, 192), eye_height=1.6, sun_elevation=20.0,
            camera_azimuth=20.0, images: Path | None = None, tag="tree", **extra) -> dict:
    """Every figure of the issue's target table for one tree (see the module docstring)."""
    from vegbake.viewer.gltf import load_scene
    from vegbake.viewer.render import IDS, Renderer, RenderOptions

    r = Renderer(load_scene(glb), RenderOptions(width=size[0], height=size[1], shadow_size=1024,
                                                layer_size=512, time=1.0,
                                                sun_elevation=sun_elevation, **extra))
    cam = r.camera
    cam.azimuth = camera_azimuth
    cam.elevation = math.degrees(math.asin(np.clip((eye_height - cam.target[1]) / cam.distance,
                                                   -1, 1)))
    out = {}
    for name, az in (("backlit", camera_azimuth + 180.0), ("front_lit", camera_azimuth)):
        row = {}
        for trans in (True, False):
            r.set_options(sun_azimuth=az, translucency=trans)
            hdr = r.render(hdr=True)
            ids = r.ids()
            ldr = r.render()
            leaf = ids == IDS["leaves"]
            y = hdr[..., :3] @ LUMINANCE
            k = "on" if trans else "off"
            row[f"leaf_pixels"] = int(leaf.sum())
            row[f"luminance_{k}"] = float(y[leaf].mean())
            row[f"rgb_{k}"] = [float(v) for v in hdr[leaf, :3].mean(axis=0)]
            ly = np.sort(y[leaf])
            row[f"top10_{k}"] = float(ly[int(0.9 * len(ly)):].mean())
            row["sky_median"] = float(np.median(y[ids == IDS["sky"]]))
            row[f"exposure_{k}"] = r.stats()[0]
            if images is not None:
                from PIL import Image

                images.mkdir(parents=True, exist_ok=True)
                Image.fromarray(ldr[..., :3]).save(images / f"{tag}_{name}_{k}.png")
        row["ratio"] = row["luminance_on"] / row["luminance_off"]
        if name == "front_lit":
            # the sun's light through the leaves alone: no sky through them, no bounce
            lum = []
            for trans in (True, False):
                r.set_options(sun_azimuth=az, translucency=trans, sky_transmission=False,
                              bounce=False)
                lum.append(float((r.render(hdr=True)[..., :3] @ LUMINANCE)[r.ids() == IDS["leaves"]].mean()))
            r.set_options(sky_transmission=extra.get("sky_transmission", True),
                          bounce=extra.get("bounce", True))
            row["change_total"] = row["ratio"] - 1.0
            row["change_sun_alone"] = lum[0] / lum[1] - 1.0
        row["top10_over_sky"] = row["top10_on"] / row["sky_median"]
        row["lift_rgb"] = [a - b for a, b in zip(row["rgb_on"], row["rgb_off"])]
        out[name] = row
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tree", action="append", default=None)
    ap.add_argument("--out", type=Path, default=HERE / "glow.json")
    ap.add_argument("--images", type=Path, default=None)
    args = ap.parse_args(argv)
    tmp = tempfile.TemporaryDirectory()
    res = {}
    for t in args.tree or ["paper", "oak"]:
        glb = build_tree(t, Path(tmp.name))
        res[glb.stem] = m = measure(glb, images=args.images, tag=glb.stem)
        for k, row in m.items():
            print(f"{t:8s} {k:9s} leaf px {row['leaf_pixels']:5d}  Y on {row['luminance_on']:.3f}"
                  f" off {row['luminance_off']:.3f} ratio {row['ratio']:.3f}  top10/sky "
                  f"{row['top10_over_sky']:.3f} (sky {row['sky_median']:.3f})  lift rgb "
                  f"{np.round(row['lift_rgb'], 3)}")
        f = m["front_lit"]
        print(f"{t:8s} front-lit change (mean leaf Y, translucency on / off - 1; target < 10 %): "
              f"total {100 * f['change_total']:+.1f} %, sun's light through the leaves alone "
              f"{100 * f['change_sun_alone']:+.1f} %  (Cycles: bench_glow_cycles.py front-lit lift - 1)")
    args.out.write_text(json.dumps(res, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
