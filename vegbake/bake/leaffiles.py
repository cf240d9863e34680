"""Leaf sets on disk: PNGs (glTF-ready), exact ``.npy`` floats and the ``leaf.json``
manifest, written whole or not at all, read back and checked."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

from ..errors import InputError, OptionsError
from .leaftypes import _FORMAT, _STAGE, IMAGE_KEYS, MANIFEST_NAME, LeafBake

# --------------------------------------------------------------------------- files

def _png_plan(bake: LeafBake):
    """key -> (file name, bits, array of [0, 1] codes)."""
    plan = {}
    for key in ("front_albedo", "back_albedo", "front_normal", "back_normal",
                "front_translucency", "back_translucency"):
        plan[key] = (f"{key}.png", 8, bake.images[key])
    for key, img in bake.images.items():
        if "_hl2" in key:
            plan[key] = (f"{key}.png", 16, img * bake.hl2_scale.astype(np.float32) + bake.hl2_bias.astype(np.float32))
    t = bake.images["thickness"]
    t_max = float(max(t.max(), 1e-6))
    plan["thickness"] = ("thickness.png", 16, t / t_max)
    return plan, t_max


def _npy_bytes(a) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(a), allow_pickle=False)
    return buf.getvalue()


def write_leaf_bake(bake: LeafBake, outdir) -> dict:
    """Write the bake: PNGs (glTF-ready), exact ``.npy`` floats and ``leaf.json``.

    The set is written into a hidden temporary folder beside (or, when OUTDIR exists, inside)
    OUTDIR and lands whole: a new OUTDIR is that folder renamed, an existing one gets its
    files renamed in with the interrupt signals held and the folder locked, ``leaf.json``
    last.  An error or an interrupt (Ctrl-C, SIGTERM) before then removes the temporary
    folder, so OUTDIR holds the previous set or nothing, never part of a set, and a re-run
    needs no ``--force``.

    Parameters
    ----------
    bake : LeafBake
    outdir : str or Path

    Returns
    -------
    dict
        The manifest written.
    """
    import os
    import shutil
    import tempfile

    from ..io.files import _signals_held, directory_lock
    from ..io.images import encode_png

    out = Path(outdir)
    fresh = not out.exists()
    where = out.parent if fresh else out
    try:
        where.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".leafset.", suffix=".tmp", dir=where))
    except OSError as exc:
        raise OptionsError(f"cannot write the leaf set ({exc.strerror or exc})", stage=_STAGE,
                           path=str(out), fix="choose a writable OUTDIR") from None
    try:
        plan, t_max = _png_plan(bake)
        files = {}
        names = []
        for key, (name, bits, codes) in plan.items():
            (tmp / name).write_bytes(encode_png(codes, bits))
            files[key] = {"png": name, "bits": bits}
            names.append(name)
        for key, img in bake.images.items():
            if "_hl2" in key or key == "thickness":
                name = f"{key}.npy"
                (tmp / name).write_bytes(_npy_bytes(np.asarray(img, np.float32)))
                files[key]["npy"] = name
                names.append(name)
        files["thickness"]["scale_mm"] = t_max
        manifest = {
            "format": _FORMAT,
            "size": int(bake.size),
            "hl2_scale": [float(v) for v in bake.hl2_scale],
            "hl2_bias": [float(v) for v in bake.hl2_bias],
            "files": files,
            "encodings": {
                "albedo": "sRGB-encoded RGB, linear alpha (cutout), 8-bit",
                "normal": "tangent space (n + 1)/2, x right, y up the image, z out of that side, 8-bit",
                "translucency": "sRGB-encoded tint; linear RGB = srgb_to_linear(tint) * translucency_gain * t(l)",
                "hl2": "16-bit, c = (code - hl2_bias) / hl2_scale per channel; exact float32 in .npy",
                "thickness": "16-bit, mm = code * scale_mm; exact float32 in .npy",
            },
            "params": bake.params,
        }
        text = json.dumps(manifest, indent=2, sort_keys=True, allow_nan=False) + "\n"
        (tmp / MANIFEST_NAME).write_text(text, encoding="utf-8")
        names.append(MANIFEST_NAME)
        umask = os.umask(0)
        os.umask(umask)
        for name in names:
            os.chmod(tmp / name, 0o666 & ~umask)
        with directory_lock([out / MANIFEST_NAME if not fresh else out]), _signals_held():
            if fresh and not out.exists():
                os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes 0700
                os.rename(tmp, out)  # the whole set appears at once
                tmp = None
            else:
                for name in names:  # leaf.json last: a reader sees the old set or the new
                    os.replace(tmp / name, out / name)
    except OSError as exc:
        raise OptionsError(f"cannot write the leaf set ({exc.strerror or exc})", stage=_STAGE,
                           path=str(out), fix="choose a writable OUTDIR") from None
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    return manifest


def _manifest_error(key: str, problem: str, mpath) -> InputError:
    return InputError(f"leaf.json key {key!r} {problem}", stage=_STAGE, path=str(mpath),
                      fix="re-run `vegbake leaf make/bake`, or fix that key (docs/format.md, leaf sets)")


def _finite_list(value, n=None) -> bool:
    return (isinstance(value, list) and (n is None or len(value) == n) and len(value) > 0
            and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                    for x in value))


def read_manifest(mpath) -> dict:
    """The parsed and checked leaf.json at ``mpath`` (one-line :class:`InputError` otherwise)."""
    from ..io.source import read_bytes

    try:
        manifest = json.loads(read_bytes(mpath, stage=_STAGE).decode("utf-8"))
    except RecursionError:
        raise InputError("cannot parse the leaf manifest (JSON nested too deeply)", stage=_STAGE,
                         path=str(mpath), fix="re-run the leaf bake") from None
    except (UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"cannot parse the leaf manifest ({' '.join(str(exc).split())})",
                         stage=_STAGE, path=str(mpath), fix="re-run the leaf bake") from None
    check_manifest(manifest, mpath)
    return manifest


def check_manifest(manifest, mpath="leaf.json") -> None:
    """Validate a leaf.json against its schema; the error names the key that is wrong.

    Raises
    ------
    InputError
        ``leaf.json key 'size' must be an integer in 16..8192, got 'big'`` and the like.
    """
    if not isinstance(manifest, dict):
        raise InputError(f"leaf.json must be a JSON object, got a {type(manifest).__name__}",
                         stage=_STAGE, path=str(mpath), fix="re-run `vegbake leaf make/bake`")
    for key in ("format", "size", "hl2_scale", "hl2_bias", "files", "params"):
        if key not in manifest:
            raise _manifest_error(key, "is missing", mpath)
    if manifest["format"] != _FORMAT:
        raise _manifest_error("format", f"is {manifest['format']!r}, expected {_FORMAT!r}", mpath)
    size = manifest["size"]
    if isinstance(size, bool) or not isinstance(size, int) or not 16 <= size <= 8192:
        raise _manifest_error("size", f"must be an integer in 16..8192, got {size!r}"[:120], mpath)
    for key in ("hl2_scale", "hl2_bias"):
        if not _finite_list(manifest[key], 3):
            raise _manifest_error(key, f"must be a list of 3 finite numbers, got "
                                       f"{manifest[key]!r}"[:160], mpath)
    if any(x == 0 for x in manifest["hl2_scale"]):
        raise _manifest_error("hl2_scale", "must not hold 0 (codes are divided by it)", mpath)
    files = manifest["files"]
    if not isinstance(files, dict):
        raise _manifest_error("files", "must be an object of {name: {png, bits[, npy]}}", mpath)
    missing = [k for k in IMAGE_KEYS if k not in files]
    if missing:
        raise _manifest_error(f"files.{missing[0]}", "is missing", mpath)
    for key, entry in files.items():
        if not isinstance(entry, dict):
            raise _manifest_error(f"files.{key}", "must be an object with 'png' (and 'npy')", mpath)
        if "png" not in entry and "npy" not in entry:
            raise _manifest_error(f"files.{key}", "names no 'png' or 'npy' file", mpath)
        for kind in ("png", "npy"):
            name = entry.get(kind)
            if kind in entry and (not isinstance(name, str) or not name or "/" in name
                                  or "\\" in name or name in (".", "..")):
                raise _manifest_error(f"files.{key}.{kind}", "must be a file name inside the leaf "
                                      f"directory, got {name!r}"[:120], mpath)
        bits = entry.get("bits", 8)
        if bits not in (8, 16) or isinstance(bits, bool):
            raise _manifest_error(f"files.{key}.bits", f"must be 8 or 16, got {bits!r}", mpath)
    params = manifest["params"]
    if not isinstance(params, dict):
        raise _manifest_error("params", "must be an object", mpath)
    if "translucency_color_mean" in params and not _finite_list(params["translucency_color_mean"], 3):
        raise _manifest_error("params.translucency_color_mean", "must be a list of 3 finite "
                              "numbers", mpath)
    for key in ("roughness", "translucency_gain"):
        v = params.get(key)
        if v is not None and not (_finite_list(v) or (isinstance(v, (int, float))
                                                       and not isinstance(v, bool)
                                                       and math.isfinite(v))):
            raise _manifest_error(f"params.{key}", f"must be a finite number, got {v!r}"[:120],
                                  mpath)


def read_leaf_bake(outdir) -> LeafBake:
    """Read a bake written by :func:`write_leaf_bake` (what ``vegbake build --leaf DIR`` reuses).

    Colour, normal maps come from the PNGs; HL2 and thickness from the exact ``.npy``.

    Parameters
    ----------
    outdir : str or Path

    Returns
    -------
    LeafBake
    """
    from ..io.images import read_image
    from .leafcheck import checked_map

    d = Path(outdir)
    mpath = d / MANIFEST_NAME
    if not mpath.is_file():
        raise InputError(f"no {MANIFEST_NAME} in the leaf directory", stage=_STAGE, path=str(d),
                         fix="run `vegbake leaf make DIR` or `vegbake leaf bake ... DIR` first")
    from ..io.source import check_regular_file

    manifest = read_manifest(mpath)
    size = int(manifest["size"])
    images = {}
    for key, entry in manifest["files"].items():
        for kind in ("npy", "png"):
            if kind in entry:
                check_regular_file(d / entry[kind], _STAGE, fix="re-run the leaf bake")
        if "npy" in entry:
            p = d / entry["npy"]
            try:
                arr = np.load(p, allow_pickle=False)
            except (OSError, ValueError) as exc:
                raise InputError(f"cannot read {entry['npy']} ({exc})", stage=_STAGE, path=str(p),
                                 fix="re-run the leaf bake") from None
        else:
            arr = read_image(d / entry["png"], stage=_STAGE)
            if key.endswith("normal") or key.endswith("translucency"):
                arr = arr[..., :3]
        expect = (size, size)
        if arr.ndim < 2 or arr.shape[:2] != expect:
            shown = "x".join(str(n) for n in arr.shape[1::-1]) if arr.ndim >= 2 else \
                f"{arr.ndim}-d {arr.shape}"
            raise InputError(f"{key} is {shown}, manifest says {size}x{size}",
                             stage=_STAGE, path=str(d), fix="re-run the leaf bake")
        images[key] = checked_map(key, arr, d / entry.get("npy", entry.get("png")))
    missing = [k for k in IMAGE_KEYS if k not in images]
    if missing:
        raise InputError(f"leaf set lacks {', '.join(missing)}", stage=_STAGE, path=str(d),
                         fix="re-run the leaf bake")
    return LeafBake(size=size, images=images, hl2_scale=np.asarray(manifest["hl2_scale"], np.float64),
                    hl2_bias=np.asarray(manifest["hl2_bias"], np.float64), params=manifest["params"])
