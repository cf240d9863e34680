"""Switch heights of the default chain, measured (#21, docs/lod.md "The default chain").

A level is drawn from the largest tree height on screen at which it passes C1-C4 against LOD
0 (lod/measure.py: rendered by the bundled viewer with the wind on, 4x supersampled, two
azimuths, ꟻLIP against the wind's own frame-to-frame change).  The heights tried are the
ladder :data:`LADDER` (a factor sqrt(2) apart, capped by the finer level's switch height);
the criteria get easier as the tree gets smaller, so the search starts at the bottom
(``MIN_PX``) and goes up to the first rung that passes (``SCAN`` rungs at most), then bisects
upwards; a mesh level that passes at none of them is left out of the chain.
The impostor is searched the same way down to ``IMPOSTOR_MIN_PX``; where it passes nowhere
it is drawn from there down, and the report says so (``measured.pass`` false).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

__all__ = ["LADDER", "MIN_PX", "IMPOSTOR_MIN_PX", "search_height", "measure_chain"]

#: Heights (pixels) a switch may sit at, largest first.
LADDER = (256.0, 181.0, 128.0, 90.5, 64.0, 45.3, 32.0, 22.6, 16.0, 11.3, 8.0)
#: A mesh level that fails the criteria at this height is left out (#21: >= 16 px).
MIN_PX = 16.0
#: Rungs tried from the bottom up for the first pass (a level failing all of them is left out).
SCAN = 3
#: The impostor's search goes down to here.
IMPOSTOR_MIN_PX = 8.0
#: Viewport height (pixels) the impostor is measured in (lod/measure.py level_camera).
VIEWPORT = 1080.0


def search_height(passes, top: float, bottom: float):
    """The largest ladder height in [bottom, top] where ``passes(h)["pass"]`` holds.

    The criteria get easier as the tree gets smaller, but not strictly (C2's surface colour
    can fail at the smallest heights, where a few bark pixels weigh more): the rungs are
    tried from the bottom up until one passes (at most ``SCAN`` of them), then bisected
    upwards from there (assuming a level that passes at h passes between that rung and h).
    Returns (height or None, {height: result} of every call); None when none of the
    bottom ``SCAN`` rungs passes.
    """
    rungs = [h for h in LADDER if bottom <= h <= top]      # largest first
    seen = {}

    def ok(i):
        h = rungs[i]
        if h not in seen:
            seen[h] = passes(h)
        return bool(seen[h]["pass"])

    first = next((i for i in range(len(rungs) - 1, max(len(rungs) - 1 - SCAN, -1), -1)
                  if ok(i)), None)
    if first is None:
        return None, seen
    lo, hi = first, 0                   # rungs[lo] passes; the largest passing index above
    if lo == hi or ok(hi):
        return rungs[hi] if ok(hi) else rungs[lo], seen
    while lo - hi > 1:
        mid = (lo + hi) // 2
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return rungs[lo], seen


def _scene(glb: bytes):
    from ..viewer.gltf import load_scene

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "chain.glb"
        p.write_bytes(glb)
        return load_scene(p)


def measure_chain(tree, levels, impostor, *, top: float, supersample: int = 4, log=None):
    """Switch heights of ``levels[1:]`` (and of ``impostor``) from the criteria.

    Parameters
    ----------
    tree : Tree
        LOD 0 (``lods`` empty).
    levels : tuple of LodLevel
        LOD 0 and the mesh levels (their switch heights are ignored).
    impostor : Impostor or None
    top : float
        LOD 0's switch height (the closest view).

    Returns
    -------
    heights : list of (float or None)
        Per mesh level after LOD 0, then the impostor: its switch height, None for a mesh
        level that fails at ``MIN_PX``.
    results : list of dict
        Per entry: the criteria at the switch height (``measure_criteria``'s row, no
        images), ``tried`` (height -> pass) and ``rungs`` (height -> C1-C4) of the search.
    """
    import dataclasses

    from ..io.gltf_write import write_glb_bytes
    from .measure import measure_criteria

    meta = dict(tree.meta)
    if impostor is not None:
        meta["impostor"] = dataclasses.replace(impostor) if dataclasses.is_dataclass(impostor) \
            else impostor
    # placeholder switch heights (falling, finite): the criteria are asked at given heights
    placed = tuple(dataclasses.replace(lv, switch_height=float(top) / 2 ** lv.index)
                   for lv in levels)
    glb = write_glb_bytes(tree.replace(lods=placed, meta=meta))
    scene = _scene(glb)
    entries = list(range(1, len(levels))) + ([len(levels)] if impostor is not None else [])
    heights, results = [], []
    cap = float(top)
    for k in entries:
        is_imp = impostor is not None and k == len(levels)

        def passes(h, k=k, is_imp=is_imp):
            # the impostor as a player sees it: the crop of a viewport-tall view from as far
            # away as the tree is that tall (its parallax depends on the distance)
            (row,) = measure_criteria(scene, levels=[k], heights={k: [h]},
                                      supersample=supersample,
                                      viewport=VIEWPORT if is_imp else None)
            return row

        h, seen = search_height(passes, cap, IMPOSTOR_MIN_PX if is_imp else MIN_PX)
        tried = {float(x): bool(r["pass"]) for x, r in sorted(seen.items(), reverse=True)}
        rungs = {float(x): {c.upper(): round(float(r[c]), 4) for c in ("c1", "c2", "c3", "c4")}
                 for x, r in sorted(seen.items(), reverse=True)}
        if h is None and is_imp:
            h = IMPOSTOR_MIN_PX
        row = None
        if h is not None:
            row = seen.get(h) or passes(h)
            row = {c: row[c] for c in ("c1", "c2", "c2_pixels", "c2_surface", "c3", "c4",
                                       "flip", "pass", "pixels")} | {"floor": row["floor"]}
            cap = h
        if log is not None:
            log(f"level {k}{' (impostor)' if is_imp else ''}: " + ", ".join(
                f"{x:g} px {'pass' if p else 'fail'}" for x, p in tried.items())
                + (f" -> drawn up to {h:g} px" if h is not None else " -> left out"))
        heights.append(h)
        results.append({"criteria": row, "tried": tried, "rungs": rungs})
    return heights, results
