"""Switch heights of the default chain, measured (#21, docs/lod.md "The default chain").

A level is drawn from the largest tree height on screen at which it passes C1-C4 against LOD
0 (lod/measure.py: rendered by the bundled viewer with the wind on, 4x supersampled, two
azimuths, ꟻLIP against the wind's own frame-to-frame change).  The heights tried are the
ladder :data:`LADDER` (a factor sqrt(2) apart, capped by the finer level's switch height).

What a measurement costs grows with the square of its height (a 256 px rung renders 1296^2
pixels, a 16 px one 84^2), so the search (:func:`search_height`) spends its renders low:
from the bottom up to the first rung that passes (``SCAN`` rungs at most, else the level is
left out), then the cap (the finer level's height, where LOD 0's frames are already
rendered), and where the cap fails it walks up from the first pass and stops at the first
failing rung.  :class:`Bench` renders LOD 0 once per height and azimuth (its frame, its
exposure and the wind's floor) for every level, keeps one renderer per level, stops a rung at
its first failing azimuth, and keeps each result in the build cache under the sha256 of the
chain's bytes (a rebuild of the same tree measures nothing).
The impostor is searched from ``IMPOSTOR_MAX_PX`` (its views' tile: above it the atlas is
magnified) or the finer level's height, if lower, down to ``IMPOSTOR_MIN_PX`` (4 px), every
rung of that range open to the scan (its colour fails low and its wind floor high, so a first
pass can sit at 22.6 or 32 px above failing rungs, or at 5.7 px under failing ones: the
ez-tree oak); where it passes nowhere it is drawn from ``IMPOSTOR_FALLBACK_PX`` down, and the
report says so (``measured.pass`` false).
"""

from __future__ import annotations

import hashlib
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["LADDER", "MIN_PX", "IMPOSTOR_MIN_PX", "IMPOSTOR_MAX_PX", "IMPOSTOR_FALLBACK_PX",
           "search_height",
           "impostor_height", "pick_chain", "measure_chain", "Bench"]

#: Heights (pixels) a switch may sit at, largest first.
LADDER = (256.0, 181.0, 128.0, 90.5, 64.0, 45.3, 32.0, 22.6, 16.0, 11.3, 8.0, 5.7, 4.0)
#: A mesh level that fails the criteria at this height is left out (#21: >= 16 px).
MIN_PX = 16.0
#: Rungs tried from the bottom up for the first pass (a level failing all of them is left out).
SCAN = 3
#: The impostor's search goes down to here (a 20 m tree 4 px tall in a 1080-pixel, 40-degree
#: view is 5.5 km away; ꟻLIP sees the crop at FLIP_PPD = 67 pixels per degree: docs/lod.md
#: "The impostor below 8 px") ...
IMPOSTOR_MIN_PX = 4.0
#: ... from here (or the finer level's switch height where that is lower): the impostor's
#: views are :data:`vegbake.lod.impostor.TILE` (32) texels tall, so above 32 px it is drawn
#: magnified.
IMPOSTOR_MAX_PX = 32.0
#: Where the impostor passes at no rung it is drawn from here down (the lowest rung before
#: the ladder reached 4 px: the finer mesh level is not drawn smaller for nothing).
IMPOSTOR_FALLBACK_PX = 8.0
#: Viewport height (pixels) the impostor is measured in (lod/measure.py level_camera).
VIEWPORT = 1080.0
#: Build-cache kind of one measured rung.
CACHE_KIND = "lod-criteria"
#: The keys of a criteria row that the chain keeps.
ROW_KEYS = ("c1", "c2", "c2_pixels", "c2_surface", "c3", "c4", "flip", "pass", "pixels",
            "floor", "azimuths")


def search_height(passes, top: float, bottom: float, scan: int = SCAN):
    """The largest ladder height in [bottom, top] where ``passes(h)["pass"]`` holds.

    The criteria get easier as the tree gets smaller, but not strictly (C2's surface colour
    can fail at the smallest heights, where a few bark pixels weigh more): the rungs are
    tried from the bottom up until one passes (at most ``scan`` of them); then the top rung;
    where that fails, the rungs above the first pass one by one up to the first that fails
    (assuming a level that fails at h fails above it).  Small rungs are cheap and large ones
    dear, so this costs about the price of the rung above the answer twice, where a
    bisection would pay for the top rung and the large midpoints.

    Returns (height or None, {height: result} of every call); None when none of the
    bottom ``scan`` rungs passes.
    """
    rungs = [h for h in LADDER if bottom <= h <= top][::-1]     # smallest first
    seen = {}

    def ok(i):
        h = rungs[i]
        if h not in seen:
            seen[h] = passes(h)
        return bool(seen[h]["pass"])

    first = next((i for i in range(min(int(scan), len(rungs))) if ok(i)), None)
    if first is None:
        return None, seen
    last = len(rungs) - 1
    if first == last or ok(last):
        return rungs[last], seen
    best = first
    for i in range(first + 1, last):
        if not ok(i):
            break
        best = i
    return rungs[best], seen


def impostor_height(passes, cap: float):
    """The largest rung from ``min(cap, IMPOSTOR_MAX_PX)`` down to ``IMPOSTOR_MIN_PX`` where
    the impostor passes, and ``{height: result}`` of every call: the rungs are tried from
    the top down to the first pass.  Unlike the mesh levels (:func:`search_height`), the
    impostor's passes are not one range: it passes at 22.6-32 px on paper and fails below
    (C3 at the trunk's base), and passes at 5.7 px under failing 8-32 px rungs on the ez-tree
    oak (the wind's and the view grid's floors fall with the height); every rung is
    small (at most 32 px), so all of them may be paid for."""
    rungs = [h for h in LADDER if IMPOSTOR_MIN_PX <= h <= min(float(cap), IMPOSTOR_MAX_PX)]
    seen: dict = {}
    for h in rungs:                                             # largest first
        seen[h] = passes(h)
        if seen[h]["pass"]:
            return h, seen
    return None, seen


def pick_chain(heights, passes_at, bottom=None):
    """Which measured levels the chain draws: each from its own switch height ``h_k`` down
    to the next drawn level's ``h_(k+1)``, passing the criteria at both (#21: "at its switch
    height h_k and at h_(k+1)"; before, only at ``h_k``: pine_small's 30 % level passed at
    256 px and was drawn down to its impostor's 5.7 px, where it fails C3).

    From the bottom (the impostor, else the coarsest level that passes anywhere) up, the
    coarsest level above it that is drawn over some range (its height above the bottom's)
    and passes at the bottom's height is drawn next; a level passing from no higher than the
    level below it is drawn over no heights ("covered"), one failing at the level below's
    height is left out for a finer one ("fails_below"); LOD 0 (always passing) is above all.

    Parameters
    ----------
    heights : list of (float or None)
        Per level after LOD 0, finest first (the impostor last, if any): the largest height
        at which it passes, None where it passes nowhere.
    passes_at : callable (i, h) -> bool
        Whether entry ``i`` passes at ``h`` (asked only of entries above the bottom).
    bottom : int or None
        The entry drawn last whatever its measurement (the impostor); None: the coarsest
        entry with a height.

    Returns
    -------
    reasons : list of (str or None)
        Per entry: None where drawn, else ``"fails"``, ``"covered"`` or ``"fails_below"``.
    at : list of (float or None)
        Per entry: the next drawn level's height it was measured at (None for the bottom and
        the entries not asked).
    """
    n = len(heights)
    reasons = [None if h is not None else "fails" for h in heights]
    at: list = [None] * n
    if bottom is None:
        bottom = max((i for i, h in enumerate(heights) if h is not None), default=None)
    if bottom is None:
        return reasons, at
    reasons[bottom] = None
    cur = bottom
    for i in range(bottom - 1, -1, -1):             # coarsest first
        if heights[i] is None:
            continue
        below = float(heights[cur])
        if heights[i] <= below:
            reasons[i] = "covered"
            continue
        at[i] = below
        if passes_at(i, below):
            cur = i
        else:
            reasons[i] = "fails_below"
    return reasons, at


def _scene(glb: bytes):
    from ..viewer.gltf import load_scene

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "chain.glb"
        p.write_bytes(glb)
        return load_scene(p)


def _plain(x):
    """JSON-safe copy of a criteria row (floats, bools, lists, dicts)."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    return float(x)


class Bench:
    """C1-C4 of the levels of one chain file, with LOD 0's frames rendered once.

    The values are those of :func:`vegbake.lod.measure.measure_criteria` for one level and
    height (the same cameras, exposure, frames and floor), except that a rung stops at its
    first failing azimuth (``azimuths`` in the row lists those measured).

    Parameters
    ----------
    glb : bytes
        The chain (every level, the impostor last where there is one).
    supersample : int
    cache : vegbake.cache.Cache or None
        Rows are kept under the sha256 of ``glb`` and the measurement's parameters.
    """

    def __init__(self, glb: bytes, *, supersample: int = 4, cache=None, time: float = 2.0,
                 shadow_size: int = 2048):
        from ..viewer.gpu import get_device

        self._glb: bytes | None = glb     # read into a scene when a rung is first rendered
        self._loaded = None
        self.sha = hashlib.sha256(glb).hexdigest()
        self.supersample, self.cache, self.time = int(supersample), cache, float(time)
        self.shadow_size = int(shadow_size)
        self.device = get_device()
        self.renderers: dict = {}
        self.lod0: dict = {}            # (pixels, azimuth, viewport) -> (frame, floor, stats)
        self.renders = 0                # frames rendered (for the report and the tests)
        self.hits = 0                   # rows read from the cache

    @property
    def scene(self):
        """The chain's viewer scene, read on first use: a build whose rungs all come from the
        cache renders nothing and never reads it (paper's warm LOD stage: 0.67 s of 2.4 s)."""
        if self._loaded is None:
            self._loaded, self._glb = _scene(self._glb), None
        return self._loaded

    def _renderer(self, k: int, side: int):
        """Level ``k``'s renderer at ``side`` px; LOD 0's and one other level's are kept.

        A renderer holds its level's buffers, shadow and leaf-layer maps (about 200 MiB on
        a 157 000-triangle conifer on lavapipe); the search measures one level after the
        other, so the others are released before a new one is made (the frames are the
        same: a renderer starts from LOD 0's exposure at every frame)."""
        from ..viewer.render import Renderer, RenderOptions

        big = side * self.supersample
        r = self.renderers.get(k)
        if r is None:
            if [j for j in self.renderers if j not in (0, k)]:
                self.release(keep=0)
            opts = RenderOptions(width=big, height=big, time=self.time,
                                 shadow_size=self.shadow_size, ground=False,
                                 resolve=self.supersample)
            r = self.renderers[k] = Renderer(self.scene.level(k), opts, device=self.device)
        elif (r.options.width, r.options.height) != (big, big):
            r.set_options(width=big, height=big)
        return r

    def release(self, keep=None) -> None:
        """Drop the renderers (all, or all but level ``keep``'s); made again when asked."""
        import gc

        self.renderers = {j: r for j, r in self.renderers.items() if j == keep}
        gc.collect()                                       # wgpu frees on the objects' drop

    def _frame(self, r, cam, t):
        from .measure import render_frame

        self.renders += 1
        return render_frame(r, cam, t, self.supersample)

    def _lod0(self, pixels: float, az: float, viewport):
        """LOD 0's frame, the wind's floor and LOD 0's rest-pose exposure at this view."""
        from ..viewer.gpu import read_buffer
        from .measure import FLIP_PPD, WIND_DT, compare_frames, level_camera

        key = (float(pixels), float(az), viewport)
        if key not in self.lod0:
            cam, side = level_camera(self.scene, pixels, azimuth=float(az), viewport=viewport)
            r0 = self._renderer(0, side)
            r0.invalidate_exposure()                       # LOD 0's rest pose at this view
            f0 = self._frame(r0, cam, self.time)
            stats = read_buffer(self.device, r0.stats_buf, 16)
            floor = compare_frames(f0, self._frame(r0, cam, self.time + WIND_DT), pixels,
                                   ppd=FLIP_PPD)
            self.lod0[key] = (cam, side, f0, floor, stats)
        return self.lod0[key]

    def parts(self, k: int, pixels: float, viewport=None, *, full: bool = False) -> dict:
        """What the cached row of :meth:`criteria` is keyed by (the cache adds vegbake's
        sources)."""
        from .bakecache import render_fingerprint

        return {"glb": self.sha, "level": int(k), "pixels": float(pixels), "viewport": viewport,
                "supersample": self.supersample, "time": self.time,
                "shadow_size": self.shadow_size, "full": bool(full),
                "render": render_fingerprint()}

    def criteria(self, k: int, pixels: float, viewport=None, *, full: bool = False) -> dict:
        """C1-C4 of level ``k`` at ``pixels`` (the worst azimuth; the row of
        ``measure_criteria`` without ``per_azimuth``); ``full``: from every azimuth even
        where the first fails."""
        parts = self.parts(k, pixels, viewport, full=full)
        if self.cache is not None:
            got = self.cache.get(CACHE_KIND, parts)
            if got is not None:
                self.hits += 1
                return got[0]
        row = self._measure(k, pixels, viewport, full)
        if self.cache is not None:
            self.cache.put(CACHE_KIND, parts, row, {})
        return row

    def _measure(self, k, pixels, viewport, full):
        from .measure import AZIMUTHS, FLIP_PPD, LIMITS, compare_frames

        rows = []
        for az in AZIMUTHS:
            cam, side, f0, floor, stats = self._lod0(pixels, az, viewport)
            if k == 0:
                fk = f0
            else:
                rk = self._renderer(k, side)
                self.device.queue.write_buffer(rk.stats_buf, 0, stats)   # LOD 0's exposure
                rk._stats_valid = True
                fk = self._frame(rk, cam, self.time)
            m = compare_frames(f0, fk, pixels, ppd=FLIP_PPD)
            m["c4"] = m["flip"] / max(floor["flip"], 1e-9)
            m["floor"] = floor
            rows.append((float(az), m))
            if not full and not all(m[c] <= LIMITS[c] for c in LIMITS):
                break                                      # the rung fails: no more views
        worst = {c: max(m[c] for _, m in rows)
                 for c in ("c1", "c2", "c2_pixels", "c2_surface", "c3", "c4", "flip")}
        fl = {c: max(m["floor"][c] for _, m in rows) for c in ("c1", "c2", "c3", "flip")}
        return _plain({"level": int(k), "pixels": float(pixels), **worst, "floor": fl,
                       "azimuths": [a for a, _ in rows],
                       "pass": all(worst[c] <= LIMITS[c] for c in LIMITS)
                       and len(rows) == len(AZIMUTHS)})


def measure_chain(tree, levels, impostor, *, top: float, supersample: int = 4, log=None,
                  cache=None):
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
    cache : vegbake.cache.Cache or None
        Where measured rungs are kept (:class:`Bench`).

    Returns
    -------
    heights : list of (float or None)
        Per mesh level after LOD 0, then the impostor: its switch height, None for a mesh
        level the chain does not draw (:func:`pick_chain`: it fails at ``MIN_PX``, is drawn
        over no heights, or fails at the next drawn level's height).
    results : list of dict
        Per entry: the criteria at the switch height (``measure_criteria``'s row, no
        images), ``tried`` (height -> pass) and ``rungs`` (height -> C1-C4) of the search;
        ``next``: the row at the next drawn level's height (mesh levels asked there);
        ``left_out``: why a level with a passing height is not drawn (``"covered"``,
        ``"fails_below"``); the last entry also ``bench`` (frames rendered, cached rungs
        read).
    """
    import dataclasses

    from ..io.gltf_write import write_glb_bytes

    meta = dict(tree.meta)
    if impostor is not None:
        meta["impostor"] = dataclasses.replace(impostor) if dataclasses.is_dataclass(impostor) \
            else impostor
    # placeholder switch heights (falling, finite): the criteria are asked at given heights
    placed = tuple(dataclasses.replace(lv, switch_height=float(top) / 2 ** lv.index)
                   for lv in levels)
    bench = Bench(write_glb_bytes(tree.replace(lods=placed, meta=meta)),
                  supersample=supersample, cache=cache)
    benches = [bench]
    imp_bench = {}
    if impostor is not None:
        imp_bench[bool(impostor.sways)] = bench

    def drawn_from(h):
        """The bench whose impostor is written as it is when drawn from ``h``: swaying
        where its sway there is half a pixel or more, else static (the file the chain
        writes; lod/impostor.py ``STATIC_PX``)."""
        from .impostor import STATIC_PX

        sways = impostor.sway_m * h / max(impostor.height, 1e-12) >= STATIC_PX
        if sways not in imp_bench:
            # the same file with the impostor's switch height where it sways 1 px (or 0.25
            # px), below the last mesh level's placeholder
            px = 1.0 if sways else 0.25
            s = min(px * impostor.height / max(impostor.sway_m, 1e-12),
                    0.99 * float(top) / 2 ** (len(levels) - 1))
            m = {**meta, "impostor": type(impostor)(**{**impostor.__dict__,
                                                       "switch_height": s})}
            for b in benches:                              # one bench's renderers at a time
                b.release()
            imp_bench[sways] = Bench(write_glb_bytes(tree.replace(lods=placed, meta=m)),
                                     supersample=supersample, cache=cache)
            benches.append(imp_bench[sways])
        return imp_bench[sways]

    entries = list(range(1, len(levels))) + ([len(levels)] if impostor is not None else [])
    heights, results = [], []
    cap = float(top)
    for k in entries:
        is_imp = impostor is not None and k == len(levels)

        def passes(h, k=k, is_imp=is_imp, full=False):
            # the impostor as a player sees it: the crop of a viewport-tall view from as far
            # away as the tree is that tall (its parallax depends on the distance), and
            # swaying or static as the file drawing it from there writes it
            if is_imp:
                return drawn_from(h).criteria(k, h, VIEWPORT, full=full)
            return bench.criteria(k, h, None, full=full)

        h, seen = impostor_height(passes, cap) if is_imp else search_height(passes, cap, MIN_PX)
        tried = {float(x): bool(r["pass"]) for x, r in sorted(seen.items(), reverse=True)}
        rungs = {float(x): {c.upper(): round(float(r[c]), 4) for c in ("c1", "c2", "c3", "c4")}
                 for x, r in sorted(seen.items(), reverse=True)}
        row = None
        if h is None and is_imp:             # drawn from the fallback anyway: every azimuth
            h = min(IMPOSTOR_FALLBACK_PX, cap)
            row = passes(h, full=True)
        if h is not None:
            row = row or seen.get(h) or passes(h)
            row = {c: row[c] for c in ROW_KEYS}
            cap = h
        if log is not None:
            log(f"level {k}{' (impostor)' if is_imp else ''}: " + ", ".join(
                f"{x:g} px {'pass' if p else 'fail'}" for x, p in tried.items())
                + (f" -> drawn up to {h:g} px" if h is not None else " -> left out"))
        heights.append(h)
        results.append({"criteria": row, "tried": tried, "rungs": rungs})
    # each mesh level also at the next drawn level's switch height (the mesh levels' camera)
    nexts: dict = {}

    for b in benches[1:]:                                  # the impostor's benches are done
        b.release()

    def passes_at(i, h):
        nexts[i] = {c: v for c, v in bench.criteria(entries[i], h, None).items()
                    if c in ROW_KEYS}
        return bool(nexts[i]["pass"])

    reasons, _ = pick_chain(heights, passes_at,
                            bottom=len(entries) - 1 if impostor is not None else None)
    for i, why in enumerate(reasons):
        if i in nexts:
            results[i]["next"] = nexts[i]
        if why is not None and heights[i] is not None:
            results[i]["left_out"] = why
            heights[i] = None
        if log is not None and i in nexts:
            log(f"level {entries[i]} at the next level's {nexts[i]['pixels']:g} px: "
                + ("pass" if nexts[i]["pass"] else "fail -> left out"))
    renders, hits = sum(b.renders for b in benches), sum(b.hits for b in benches)
    for b in benches:
        b.release()
    if results:
        results[-1]["bench"] = {"renders": renders, "cached": hits}
    if log is not None:
        log(f"measured: {renders} frames rendered, {hits} rungs from the cache")
    return heights, results
