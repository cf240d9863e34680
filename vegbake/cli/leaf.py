"""``vegbake leaf make|bake``: leaf texture sets with their HL2 translucency maps."""

from __future__ import annotations

import os
import time
from dataclasses import asdict
from pathlib import Path

import click

from ..errors import OptionsError
from .common import Real, emit_json, json_option, make_context, seed_option, verbosity_options

__all__ = ["leaf"]

STAGE = "leaf"


def _optics_options(f):
    """PROSPECT-D biochemistry, wavelength and HL2 bake options shared by make and bake."""
    opts = [
        click.option("--force", is_flag=True,
                     help="Write into OUTDIR even if it holds files vegbake did not write."),
        click.option("--n", "n_struct", type=Real("--n"), default=1.5, show_default=True,
                     help="PROSPECT leaf structure parameter N."),
        click.option("--cab", type=Real("--cab"), default=40.0, show_default=True, help="Chlorophyll a+b, ug/cm2."),
        click.option("--car", type=Real("--car"), default=8.0, show_default=True, help="Carotenoids, ug/cm2."),
        click.option("--cbrown", type=Real("--cbrown"), default=0.0, show_default=True, help="Brown pigments."),
        click.option("--cw", type=Real("--cw"), default=0.01, show_default=True, help="Water thickness, cm."),
        click.option("--cm", type=Real("--cm"), default=0.009, show_default=True, help="Dry matter, g/cm2."),
        click.option("--ant", type=Real("--ant"), default=0.0, show_default=True, help="Anthocyanins, ug/cm2."),
        click.option("--wavelength", type=Real("--wavelength"), default=510.0, show_default=True,
                     help="Wavelength (nm) of the single HL2 map."),
        click.option("--rgb", is_flag=True,
                     help="Bake three HL2 maps (610/550/465 nm) instead of one."),
        click.option("--reference-thickness", type=Real("--reference-thickness"), default=0.2, show_default=True,
                     help="Lamina thickness (mm) at which the slab is fitted to PROSPECT."),
        click.option("--extent-mm", type=Real("--extent-mm"), default=96.0, show_default=True,
                     help="Width of the whole image in mm (texel size = extent / size)."),
        click.option("--azimuths", type=int, default=None, help="HL2 fit grid: azimuths.  [default: 8]"),
        click.option("--elevations", type=int, default=None, help="HL2 fit grid: elevation bands.  [default: 4]"),
        click.option("--kernel-rank", type=int, default=None, help="Thickness kernel components.  [default: 4]"),
        click.option("--no-shadows", is_flag=True, help="No horizon self-shadowing."),
        click.option("--check", is_flag=True,
                     help="Also measure the HL2 error against per-direction transmission (slow)."),
    ]
    for o in reversed(opts):
        f = o(f)
    return f


def _check_outdir(outdir: Path, force: bool) -> None:
    """OUTDIR may be new, empty, a vegbake leaf set (its leaf.json says so), or --force."""
    import json

    from ..bake.leafset import _FORMAT, IMAGE_KEYS, MANIFEST_NAME

    if force or not outdir.is_dir():
        return
    try:
        own = json.loads((outdir / MANIFEST_NAME).read_text("utf-8")).get("format") == _FORMAT
    except (OSError, ValueError, AttributeError, RecursionError):
        own = False
    if own:
        return
    names = {MANIFEST_NAME} | {f"{k}.{e}" for k in IMAGE_KEYS for e in ("png", "npy")}
    names |= {f"{s}_hl2_{c}.{e}" for s in ("front", "back") for c in "rgb" for e in ("png", "npy")}
    clash = sorted(p.name for p in outdir.iterdir() if p.name in names)
    if clash:
        raise OptionsError(f"holds {', '.join(clash[:3])}{' ...' if len(clash) > 3 else ''}, "
                           "which vegbake did not write (no vegbake leaf.json)", stage=STAGE,
                           path=str(outdir), fix="pass another OUTDIR, or --force to overwrite")


def _leaf_options(kw):
    from ..bake.hl2 import HL2Options
    from ..bake.leafset import LeafOptions
    from ..bake.optics import LeafBiochemistry

    bio = LeafBiochemistry(n=kw["n_struct"], cab=kw["cab"], car=kw["car"], cbrown=kw["cbrown"],
                           cw=kw["cw"], cm=kw["cm"], ant=kw["ant"])
    hl2 = {}
    # ranges: the fit grid and kernel cost memory as azimuths x elevations x texels
    for key, name, lo, hi, good in (("azimuths", "n_azimuth", 3, 64, 8),
                                    ("elevations", "n_elevation", 1, 32, 4),
                                    ("kernel_rank", "kernel_rank", 1, 16, 4)):
        if kw[key] is not None:
            flag = "--" + key.replace("_", "-")
            if not lo <= kw[key] <= hi:
                raise OptionsError(f"{flag} {kw[key]} is out of range, it must be in {lo}..{hi}",
                                   stage="leaf", fix=f"pass {flag} {good}")
            hl2[name] = kw[key]
    if kw["no_shadows"]:
        hl2["shadows"] = False
    return LeafOptions(biochemistry=bio, wavelength=kw["wavelength"], rgb=kw["rgb"],
                       reference_thickness=kw["reference_thickness"], extent_mm=kw["extent_mm"],
                       hl2=HL2Options(**hl2))


def _finish(ctx, bake, outdir: Path, report: dict, start: float, check: bool, inputs, as_json: bool):
    from ..bake.leafset import write_leaf_bake

    t0 = time.perf_counter()
    manifest = write_leaf_bake(bake, outdir)
    report["times"]["write_s"] = time.perf_counter() - t0
    written = sorted({e[k] for e in manifest["files"].values() for k in ("png", "npy") if k in e})
    nbytes = sum((outdir / n).stat().st_size for n in written + ["leaf.json"])
    p = bake.params
    if check and inputs is not None:
        from ..bake.hl2 import hl2_error

        t0 = time.perf_counter()
        errors = {}
        for side, (fn, ctx_inputs) in inputs.items():
            errors[side] = hl2_error(**ctx_inputs, options=fn, coefficients=bake.images[f"{side}_hl2"])
            ctx.log(STAGE, f"{side} HL2 relative RMS error {100 * errors[side]['rms']:.2f}%")
        report["hl2_error"] = errors
        report["times"]["check_s"] = time.perf_counter() - t0
    report["times"]["total_s"] = time.perf_counter() - start
    report.update({"outdir": str(outdir), "size": int(bake.size),
                   "hl2_scale": [float(v) for v in bake.hl2_scale],
                   "hl2_bias": [float(v) for v in bake.hl2_bias],
                   "params": {k: v for k, v in p.items() if k not in ("hl2_options", "biochemistry")},
                   "warnings": ctx.warning_lines()})
    if as_json:
        emit_json(report)
    else:
        ctx.log(STAGE, f"sigma_a {p['sigma_a']:.4g}/mm, sigma_s' {p['sigma_s']:.4g}/mm, eta {p['eta']:.4g} "
                       f"at {p['wavelength']:g} nm; T_tot {p['T_tot']:.4f} at {p['thickness_mean']:.3f} mm")
        for line in ctx.warning_lines():
            click.echo(line, err=True)
        if ctx.verbosity > 0:  # where it wrote, as `build` and `example` say it
            click.echo(f"{STAGE}: wrote {outdir}{os.sep} (leaf.json and {len(written)} maps, "
                       f"{nbytes / 1e6:.2f} MB) in {report['times']['total_s']:.2f} s")


def _check_inputs(bake, options, maps):
    """Per-side inputs of :func:`vegbake.bake.hl2.hl2_error` for ``--check``."""
    from ..bake.hl2 import SlabOptics

    p = bake.params
    slab = SlabOptics(p["sigma_a"], p["sigma_s"], p["eta"])
    out = {}
    for side, lit in (("front", "back"), ("back", "front")):
        out[side] = (options.hl2, {"normals": maps[f"{lit}_normals"], "height": maps[f"{lit}_height"],
                                   "thickness": maps["thickness"], "mask": maps["alpha"],
                                   "texel_mm": p["texel_mm"], "slab": slab})
    return out


@click.group("leaf")
def leaf():
    """Leaf texture sets (albedo, normal, thickness, translucency) and their HL2 bakes."""


@leaf.command("make")
@click.argument("outdir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--size", type=int, default=512, show_default=True, help="Texels per side.")
@seed_option
@_optics_options
@verbosity_options
@json_option
def make_cmd(outdir: Path, size: int, seed: int, verbose: int, quiet: bool, as_json: bool, **kw):
    """Write a procedural leaf texture set and its HL2 bake to OUTDIR."""
    from ..bake.hl2 import normals_from_height
    from ..bake.leafset import make_leaf_bake, procedural_leaf_maps

    ctx = make_context(verbose, quiet, seed, as_json)
    _check_outdir(outdir, kw["force"])
    if size < 16 or size > 8192:
        raise OptionsError(f"--size must be within 16-8192, got {size}", stage=STAGE,
                           fix="pass --size 512 or 1024")
    start = time.perf_counter()
    options = _leaf_options(kw)
    ctx.log(STAGE, f"procedural leaf {size}x{size}, seed {seed}, "
                   f"{'RGB' if options.rgb else f'{options.wavelength:g} nm'}")
    rep = {}
    bake = make_leaf_bake(size, seed, options, report=rep,
                          progress=lambda done, total: ctx.step(STAGE, done, total))
    ctx.log(STAGE, f"baked in {rep['total_s']:.2f} s (maps {rep['maps_s']:.2f} s, HL2 "
                   f"{sum(v['total_s'] for v in rep['hl2'].values()):.2f} s)")
    inputs = None
    if kw["check"]:
        maps = procedural_leaf_maps(size, seed, extent_mm=options.extent_mm)
        for lit in ("front", "back"):
            maps[f"{lit}_normals"] = normals_from_height(maps[f"{lit}_height"], maps["texel_mm"])
        inputs = _check_inputs(bake, options, maps)
    report = {"command": "leaf make", "seed": seed, "times": {k: v for k, v in rep.items()}}
    _finish(ctx, bake, outdir, report, start, kw["check"], inputs, as_json)


@leaf.command("bake")
@click.argument("outdir", type=click.Path(file_okay=False, path_type=Path))
@click.option("--thickness", "thickness_path", type=click.Path(path_type=Path), default=None,
              help="Thickness map: float EXR/TIFF in mm, or an integer image scaled by "
                   "--thickness-range.  [default: estimated from --albedo (docs/translucency.md)]")
@click.option("--normal", "normal_path", type=click.Path(path_type=Path), default=None,
              help="Front tangent-space normal map (glTF/OpenGL, green up).  [default: from "
                   "the thickness estimate's height]")
@click.option("--albedo", "albedo_path", type=click.Path(path_type=Path), default=None,
              help="Front albedo, sRGB (PNG, TIFF, EXR, JPEG); its alpha is the cutout.  Alone "
                   "(no --thickness) it is all the bake needs: the rest is estimated from it.  "
                   "[default: PROSPECT reflectance, cutout where thickness > 0]")
@click.option("--opacity", "opacity_path", type=click.Path(path_type=Path), default=None,
              help="A separate cutout (alpha, else the first channel) for an --albedo without "
                   "alpha.  [default: the albedo's alpha]")
@click.option("--size", "size", type=int, default=None,
              help="Texels per side of the estimated maps (without --thickness).  [default: the "
                   "albedo's larger side, at most 1024]")
@click.option("--translucency", "translucency_path", type=click.Path(path_type=Path), default=None,
              help="Translucency colour map, sRGB.  [default: the back one, else PROSPECT "
                   "transmittance]")
@click.option("--back-normal", "back_normal_path", type=click.Path(path_type=Path), default=None,
              help="Back normal map in the back side's frame.  [default: the front mirrored]")
@click.option("--back-albedo", "back_albedo_path", type=click.Path(path_type=Path), default=None,
              help="Back albedo, sRGB.  [default: the front albedo]")
@click.option("--back-translucency", "back_translucency_path", type=click.Path(path_type=Path),
              default=None, help="Back translucency colour map, sRGB (used when there is no "
                                 "front one).  [default: none]")
@click.option("--thickness-range", nargs=2, type=Real("--thickness-range"), default=(0.0, 1.0), show_default=True,
              help="mm at code 0 and at full code, for integer thickness images.")
@_optics_options
@verbosity_options
@json_option
def bake_cmd(outdir: Path, thickness_path, normal_path, albedo_path, opacity_path, size,
             translucency_path, back_normal_path, back_albedo_path, back_translucency_path,
             thickness_range, verbose: int, quiet: bool, as_json: bool, **kw):
    """Bake a user's leaf maps into OUTDIR: thickness + normals (+ colours), or a colour
    image with alpha alone (thickness, normals and translucency estimated from it)."""
    import numpy as np

    from ..bake.hl2 import decode_normals, height_from_normals
    from ..bake.leafset import bake_leaf
    from ..io.images import image_is_float, read_image

    ctx = make_context(verbose, quiet, 0, as_json)
    _check_outdir(outdir, kw["force"])
    start = time.perf_counter()
    options = _leaf_options(kw)
    lo, hi = thickness_range
    if not (0 <= lo < hi):
        raise OptionsError(f"--thickness-range must be 0 <= LO < HI mm, got {lo} {hi}", stage=STAGE)
    if thickness_path is None or normal_path is None:
        if thickness_path is None and albedo_path is None:
            raise OptionsError("pass --albedo (a colour image with alpha) to estimate the leaf, or "
                               "--thickness and --normal", stage=STAGE,
                               fix="vegbake leaf bake OUTDIR --albedo leaf.png")
        return _estimate_cmd(ctx, outdir, options, kw, start, albedo_path, opacity_path, size,
                             thickness_path, normal_path, thickness_range, translucency_path,
                             as_json)
    t0 = time.perf_counter()
    th = read_image(thickness_path, stage=STAGE)[..., 0]
    if not image_is_float(thickness_path, stage=STAGE):
        th = np.where(th > 0, lo + th * (hi - lo), 0.0).astype(np.float32)
    maps = {"front_normal": read_image(normal_path, stage=STAGE, channels=3)}
    for key, path, ch in (("front_albedo", albedo_path, 4), ("front_translucency", translucency_path, 3),
                          ("back_normal", back_normal_path, 3), ("back_albedo", back_albedo_path, 4),
                          ("back_translucency", back_translucency_path, 3)):
        if path is not None:
            maps[key] = read_image(path, stage=STAGE, channels=ch)
    read_s = time.perf_counter() - t0
    ctx.log(STAGE, f"read {len(maps) + 1} maps ({th.shape[1]}x{th.shape[0]}) in {read_s:.2f} s")
    rep = {}
    bake = bake_leaf(th, maps.pop("front_normal"), maps.pop("back_normal", None), **maps,
                     options=options, report=rep)
    ctx.log(STAGE, f"baked in {rep['total_s']:.2f} s")
    inputs = None
    if kw["check"]:
        tex = bake.params["texel_mm"]
        cmaps = {"thickness": bake.images["thickness"], "alpha": bake.images["front_albedo"][..., 3]}
        for side in ("front", "back"):
            n = decode_normals(bake.images[f"{side}_normal"])
            cmaps[f"{side}_normals"] = n
            cmaps[f"{side}_height"] = height_from_normals(n, tex)
        inputs = _check_inputs(bake, options, cmaps)
    report = {"command": "leaf bake", "times": {"read_s": read_s, **rep},
              "inputs": {"thickness": str(thickness_path), "normal": str(normal_path)},
              "options": {"thickness_range": [lo, hi], **{k: v for k, v in asdict(options).items()
                                                          if k != "hl2"}}}
    _finish(ctx, bake, outdir, report, start, kw["check"], inputs, as_json)


def _leaf_image(path):
    """A leaf map as float32 (H, W, C): OpenImageIO formats, else Pillow's (JPEG, WebP...)."""
    from ..io.images import read_image
    from ..io.textures import load_image

    suffix = Path(path).suffix.lower()
    if suffix in (".jpg", ".jpeg", ".webp", ".tga", ".bmp", ".gif"):
        from ..io.textures import decode

        img, problem = load_image(path, what="leaf map")
        if problem:
            raise OptionsError(problem, stage=STAGE, path=str(path),
                               fix="pass a readable PNG, JPEG, TIFF or EXR")
        return decode(img)
    return read_image(path, stage=STAGE)


def _estimate_cmd(ctx, outdir, options, kw, start, albedo_path, opacity_path, size,
                  thickness_path, normal_path, thickness_range, translucency_path, as_json):
    """``leaf bake`` from a colour image (+ optional opacity, normal, thickness): the maps
    not given are estimated (vegbake/bake/leafestimate.py)."""
    import numpy as np

    from ..bake.leafestimate import estimate_leaf_bake
    from ..io.images import image_is_float

    t0 = time.perf_counter()
    albedo = _leaf_image(albedo_path)
    opacity = _leaf_image(opacity_path) if opacity_path is not None else None
    if opacity is not None:
        opacity = opacity[..., -1] if opacity.shape[-1] in (2, 4) else opacity[..., 0]
    elif albedo.shape[-1] not in (2, 4):
        raise OptionsError("the albedo has no alpha channel (the leaf's cutout)", stage=STAGE,
                           path=str(albedo_path),
                           fix="pass a PNG with alpha, or the cutout with --opacity")
    if albedo.shape[-1] == 2:
        albedo = np.concatenate([np.repeat(albedo[..., :1], 3, -1), albedo[..., 1:]], -1)
    normal = _leaf_image(normal_path)[..., :3] if normal_path is not None else None
    thickness = None
    if thickness_path is not None:
        lo, hi = thickness_range
        thickness = _leaf_image(thickness_path)[..., 0]
        if not image_is_float(thickness_path, stage=STAGE):
            thickness = np.where(thickness > 0, lo + thickness * (hi - lo), 0.0)
    if size is None:
        size = int(min(1024, max(albedo.shape[:2])))
    if not 16 <= size <= 8192:
        raise OptionsError(f"--size must be within 16-8192, got {size}", stage=STAGE,
                           fix="pass --size 512 or 1024")
    read_s = time.perf_counter() - t0
    rep = {}
    bake = estimate_leaf_bake(albedo, size=size, extent_mm=options.extent_mm, opacity=opacity,
                              normal=normal, thickness=thickness, options=options, report=rep,
                              name=Path(albedo_path).name)
    if translucency_path is not None:
        from ..bake.optics import srgb_to_linear  # noqa: F401  (the map is sRGB already)

        ctx.warn(STAGE, "--translucency is ignored when the leaf is estimated from --albedo "
                 "(the translucency colour comes from the albedo through PROSPECT)")
    ctx.log(STAGE, f"estimated from {albedo_path} ({size}x{size}) and baked in "
                   f"{time.perf_counter() - t0:.2f} s")
    report = {"command": "leaf bake", "times": {"read_s": read_s, **{k: v for k, v in rep.items()
                                                                     if k != "hl2"}},
              "inputs": {"albedo": str(albedo_path),
                         **({"opacity": str(opacity_path)} if opacity_path else {}),
                         **({"normal": str(normal_path)} if normal_path else {}),
                         **({"thickness": str(thickness_path)} if thickness_path else {})},
              "estimate": bake.params.get("estimate"),
              "pigment_fit": bake.params.get("pigment_fit")}
    _finish(ctx, bake, outdir, report, start, False, None, as_json)
