"""Checks of the maps a leaf set's files hold (what ``vegbake build --leaf DIR`` reads).

A hand-made or damaged leaf set may hold a string array, an albedo without alpha, an HL2
map without its channel axis or NaN; each is a one-line :class:`~vegbake.errors.InputError`
naming the file and the fix, before the maps reach the bakes (they used to surface as an
IndexError or a broadcasting ValueError, or as "image has NaN" at export).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["checked_map"]

_STAGE = "leaf"


def _channels(key: str) -> int | None:
    """Channels a leaf map holds: RGBA albedo (alpha is the cutout), RGB normal, translucency
    and HL2 coefficients, a single-channel thickness (None: ``(size, size)``)."""
    if key.endswith("albedo"):
        return 4
    if key == "thickness":
        return None
    return 3


def checked_map(key: str, arr: np.ndarray, path: Path) -> np.ndarray:
    """``arr`` as float32 after checking its dtype, channel axis and values, or a one-line
    :class:`InputError` naming the file and the fix (a string array, a missing channel axis
    or alpha, NaN: what a hand-made or damaged leaf set holds)."""
    fix = "re-run `vegbake leaf make/bake` (or write the file as the leaf set format says, " \
          "docs/format.md)"
    if arr.dtype.kind not in "biuf":
        raise InputError(f"{key} holds {arr.dtype} values, not numbers", stage=_STAGE,
                         path=str(path), fix=fix)
    want = _channels(key)
    have = arr.shape[2] if arr.ndim == 3 else None
    if arr.ndim > 3 or (want is None and have not in (None, 1)):
        raise InputError(f"{key} has shape {arr.shape}, a {key} map is (size, size)",
                         stage=_STAGE, path=str(path), fix=fix)
    if want is not None and have != want:
        what = ("no channel axis" if have is None else f"{have} channel{'s' * (have != 1)}")
        need = {4: "RGBA (colour + alpha cutout)", 3: "RGB"}[want]
        fix_here = ("save it as an RGBA PNG whose alpha is the leaf's cutout" if want == 4
                    and path.suffix == ".png" else fix)
        raise InputError(f"{key} has {what} (shape {arr.shape}), it must be {need}",
                         stage=_STAGE, path=str(path), fix=fix_here)
    out = np.asarray(arr, np.float32)
    if out.ndim == 3 and want is None:
        out = out[..., 0]
    bad = int(np.count_nonzero(~np.isfinite(out)))
    if bad:
        raise InputError(f"{key} holds {bad} NaN or infinite value{'s' * (bad != 1)}",
                         stage=_STAGE, path=str(path), fix=fix)
    return out
