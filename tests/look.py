"""The look of an input tree against vegbake's output in three.js (issue #19, item 2).

:func:`render_pair` renders one tree twice in headless Chromium through ``tests/web/look.html``:
the input as three.js's own OBJLoader + MTLLoader (or GLTFLoader) shows it, and vegbake's
output through ``js/three/vegbake-three.js`` at t = 0 with translucency off, with one camera
(framed on the input) and one light.  :func:`look_metrics` compares the frames: the mean
colour of each frame's tree pixels (alpha > 0), averaged in linear sRGB and converted to CIE
L*a*b* (D65), their CIEDE2000 difference (colour-science), and the tree's coverage.
"""

from __future__ import annotations

import base64
import io

import numpy as np

__all__ = ["render_pair", "look_metrics", "block_delta_e", "decode_png"]


def decode_png(data_url: str) -> np.ndarray:
    """(H, W, 4) uint8 of a ``data:image/png;base64,...`` URL."""
    from PIL import Image

    raw = base64.b64decode(data_url.split(",", 1)[1])
    with Image.open(io.BytesIO(raw)) as im:
        return np.asarray(im.convert("RGBA"))


_RENDER = """const [kind, files, done] = arguments;
        window.look.render(kind, files).then(done, (e) => done('error: ' + e));"""


def _frame(driver, kind: str, files: dict) -> np.ndarray:
    r = driver.execute_async_script(_RENDER, kind, files)
    if not str(r).startswith("data:"):
        raise RuntimeError(str(r)[:300])
    return decode_png(r)


def render_pair(driver, url: str, input_files: dict, glb: str, output_files=None,
                output=True):
    """(input frame, output frame) as (H, W, 4) uint8; ``input_files`` is ``{"obj", "mtl"}``,
    ``{"gltf"}`` or ``{"fbx"}`` (file names served under ``/__tree__/``; ``noSpecular``: the
    input's Phong highlight off); ``output_files`` may add ``{"frame": "own"}`` (the output
    framed on its own box, for an input three.js draws in other units).  ``output=False``
    renders the input alone (output frame None): an output framed on its own box does not
    depend on the input, so a second input render of the same tree needs no second one."""
    from consumers import open_page

    info = open_page(driver, f"{url}/tests/web/look.html", ready="look")
    if isinstance(info, dict) and info.get("error"):
        raise RuntimeError(info["error"])
    ref = _frame(driver, "input", input_files)
    out = _frame(driver, "output", {"glb": glb, **(output_files or {})}) if output else None
    return ref, out


def _mean_lab(img: np.ndarray):
    from vegbake.bake.optics import linear_to_srgb, srgb_to_linear
    from vegbake.quiet import import_colour

    colour = import_colour()
    mask = img[..., 3] > 0
    lin = srgb_to_linear(img[..., :3][mask].astype(np.float64) / 255.0).mean(axis=0)
    xyz = colour.sRGB_to_XYZ(linear_to_srgb(lin))
    return colour.XYZ_to_Lab(xyz), int(mask.sum()), lin


def _blocks(img: np.ndarray, block: int):
    """Per block x block tile: mean linear RGB of its tree pixels and their count."""
    from vegbake.bake.optics import srgb_to_linear

    h, w = img.shape[:2]
    hb, wb = h // block, w // block
    a = img[:hb * block, :wb * block]
    m = (a[..., 3] > 0).astype(np.float64)
    lin = srgb_to_linear(a[..., :3].astype(np.float64) / 255.0) * m[..., None]
    tile = lambda x: x.reshape(hb, block, wb, block, *x.shape[2:]).sum(axis=(1, 3))
    n = tile(m)
    return tile(lin) / np.maximum(n, 1)[..., None], n


def block_delta_e(ref: np.ndarray, out: np.ndarray, block: int = 16) -> float:
    """Mean CIEDE2000 over the tiles where both frames have tree pixels (half the tile or
    more): a colour map that the mean alone would not tell apart (a procedural leaf of the
    same mean green) shows here."""
    from vegbake.bake.optics import linear_to_srgb
    from vegbake.quiet import import_colour

    colour = import_colour()
    cr, nr = _blocks(ref, block)
    co, no = _blocks(out, block)
    both = (nr >= block * block / 2) & (no >= block * block / 2)
    if not both.any():
        return float("nan")
    lab = [colour.XYZ_to_Lab(colour.sRGB_to_XYZ(linear_to_srgb(c[both]))) for c in (cr, co)]
    return float(np.mean(colour.delta_E(lab[0], lab[1], method="CIE 2000")))


def look_metrics(ref: np.ndarray, out: np.ndarray) -> dict:
    """ΔE00 of the mean tree colours, the tiles' mean ΔE00 and the coverages of two frames."""
    from vegbake.quiet import import_colour

    colour = import_colour()
    lab_r, n_r, lin_r = _mean_lab(ref)
    lab_o, n_o, lin_o = _mean_lab(out)
    de = float(colour.delta_E(lab_r, lab_o, method="CIE 2000"))
    both = (ref[..., 3] > 0) & (out[..., 3] > 0)
    return {"delta_e00": de, "block_delta_e00": block_delta_e(ref, out), "coverage_input": n_r, "coverage_output": n_o,
            "coverage_rel": (n_o - n_r) / max(n_r, 1),
            "overlap": int(both.sum()) / max(n_r, 1),
            "lab_input": [float(x) for x in lab_r], "lab_output": [float(x) for x in lab_o],
            "linear_input": [float(x) for x in lin_r], "linear_output": [float(x) for x in lin_o]}
