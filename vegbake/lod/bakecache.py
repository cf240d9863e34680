"""What the default chain renders, kept in the build cache (vegbake/cache.py) by content.

The default chain renders twice: the impostor's views (lod/impostor.py) and the C1-C4 rungs of
its search (lod/measured.py).  Both depend only on the bytes of what they render (LOD 0's
file; the chain's file), their parameters, the shaders and the adapter that renders them, so a
rebuild of the same tree with the same options reads them back instead (a hit returns what a
fresh render made: the output is byte-identical with and without the cache).  The cache's own
key adds the sha256 of vegbake's Python sources; :func:`render_fingerprint` adds the shader
sources (WGSL, GLSL, VSL), the wgpu version and the adapter (another GPU or driver renders
other values).
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

import numpy as np

__all__ = ["render_fingerprint", "cached_impostor", "IMPOSTOR_KIND"]

#: Build-cache kind of a baked impostor.
IMPOSTOR_KIND = "lod-impostor"
_SCALARS = ("views", "tile", "radius", "radiance_scale", "switch_height", "seconds", "sway_m",
            "height", "gain_first_lod")
_ARRAYS = ("color", "normal_depth", "center", "sun", "positions", "normals", "uvs", "faces",
           "weights", "rows", "pivot", "source", "level_gain", "view_gain")
#: The modules whose code makes the impostor: part of its cache key.
_IMPOSTOR_CODE = ("impostor.py", "impostor_views.py", "impostor_tiles.py", "octahedral.py")


@functools.lru_cache(maxsize=1)
def render_fingerprint() -> str:
    """sha256 of the shader sources, the wgpu version and the adapter's description."""
    import wgpu

    from ..viewer.gpu import get_device

    root = Path(__file__).resolve().parent.parent / "shaders"
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.suffix != ".py" and "__pycache__" not in p.parts:
            h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes())
    dev = get_device()
    info = getattr(getattr(dev, "adapter", None), "info", None) or {}
    h.update(f"wgpu {wgpu.__version__} {sorted(dict(info).items())}".encode())
    return h.hexdigest()


def cached_impostor(tree, lod0_glb: bytes, *, switch_height: float, cache, log=None,
                    grid=None):
    """:func:`vegbake.lod.impostor.bake_impostor` of ``lod0_glb`` with the grid of
    :data:`~vegbake.lod.impostor.VIEWS` views picked by :data:`~vegbake.lod.impostor.SUBSET`
    (read at the call; ``grid``: ``(views, subset)`` instead), from ``cache`` where it holds
    one baked from the same bytes and grid (None: always baked).  Returns (impostor, hit)."""
    from . import impostor as impostor_mod
    from .impostor import Impostor, bake_impostor

    views, subset = grid if grid is not None else (impostor_mod.VIEWS, impostor_mod.SUBSET)
    grid = {"views": int(views), "subset": str(subset)}
    here = Path(__file__).resolve().parent
    code = hashlib.sha256(b"".join((here / f).read_bytes() for f in _IMPOSTOR_CODE)).hexdigest()
    parts = {"glb": hashlib.sha256(lod0_glb).hexdigest(), "switch_height": float(switch_height),
             "render": render_fingerprint(), "code": code, **grid} if cache is not None else None
    if cache is not None:
        got = cache.get(IMPOSTOR_KIND, parts)
        if got is not None:
            head, arrays = got
            kw = {k: head[k] for k in _SCALARS} | {k: arrays.get(k) for k in _ARRAYS}
            kw["curve"] = arrays["curve"] if "curve" in arrays else None
            kw["seconds"] = 0.0                                 # nothing baked this time
            return Impostor(**kw), True
    imp = bake_impostor(tree, lod0_glb, switch_height=switch_height, **grid)
    if cache is not None:
        arrays = {k: np.asarray(getattr(imp, k)) for k in _ARRAYS
                  if getattr(imp, k, None) is not None}
        if getattr(imp, "curve", None) is not None:
            arrays["curve"] = np.asarray(imp.curve)
        head = {k: getattr(imp, k) for k in _SCALARS}
        head = {k: (int(v) if k in ("views", "tile", "gain_first_lod") else float(v))
                for k, v in head.items()}
        cache.put(IMPOSTOR_KIND, parts, head, arrays)
    return imp, False
