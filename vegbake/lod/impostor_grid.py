"""The impostor's view grid, chosen by the criteria (docs/lod.md "Alpha to coverage in the
criteria's frames"): the default grid's impostor, and where it passes at no rung, one on a
finer grid, kept where that passes, when the default one came near passing."""

from __future__ import annotations

import time

__all__ = ["FALLBACK_GRID", "FALLBACK_NEAR", "nearest_pass", "measure_impostor_grids"]

#: The impostor's view grid (views per side, how the phase and gain views are picked) baked
#: and measured where the default grid's impostor passes at no rung (ez-tree ash_medium: 12 x
#: 12 passes nowhere, 16 x 16 from 22.6 px; 16 x 16 for every tree made the oak's 5.7 px fail:
#: docs/lod.md "Alpha to coverage in the criteria's frames").
FALLBACK_GRID = (16, "subgrid")
#: The finer grid is baked only where the default grid's impostor came this near passing at
#: some rung (:func:`nearest_pass`): ez-tree ash_medium's 12 x 12 impostor is at 1.20 (C3 0.180
#: at 22.6 px) and passes on 16 x 16; the bundled demo tree's second bake passed nowhere and
#: doubled its default build (26.5 / 27.2 -> 54.2 / 52.4 s, LOD stage 22.8 / 23.5 -> 50.4 /
#: 48.1 s, two interleaved pairs, quiet machine, ``--no-cache``).
FALLBACK_NEAR = 1.25


def nearest_pass(rungs) -> float:
    """How near an impostor came to passing: over the rungs tried, the smallest of the
    largest criterion-over-its-limit ratio (below 1 passes).

    Parameters
    ----------
    rungs : dict
        ``{height: {"C1": v, "C2": v, "C3": v, "C4": v}}`` (``measure_chain``'s ``rungs``).

    Returns
    -------
    float
        ``inf`` where no rung was tried.
    """
    from .measure import LIMITS

    return min((max(r[c.upper()] / LIMITS[c] for c in LIMITS) for r in rungs.values()),
               default=float("inf"))


def measure_impostor_grids(tree, levels, lod0_glb: bytes, *, top: float, cache=None, log=None):
    """:func:`measure_chain` with the impostor of the default grid, and where that passes at
    no rung, again with one of :data:`FALLBACK_GRID`, kept where it passes.  Returns
    ``(impostor, cache_hit, heights, results, bake_seconds)``."""
    from .bakecache import cached_impostor
    from .measured import measure_chain

    switch = float(top) / 2 ** len(levels)
    say = log or (lambda m, level=2: None)
    t0 = time.perf_counter()
    imp, hit = cached_impostor(tree, lod0_glb, switch_height=switch, cache=cache)
    bake = time.perf_counter() - t0
    heights, results = measure_chain(tree, levels, imp, top=top, log=say, cache=cache)
    near = nearest_pass(results[-1].get("rungs", {})) if results else float("inf")
    failed = bool(results) and not results[-1]["criteria"]["pass"]
    if failed and imp.views != FALLBACK_GRID[0] and near > FALLBACK_NEAR:
        say(f"the impostor passes at no rung on its {imp.views} x {imp.views} views (at best "
            f"{near:.2f} of a limit): no finer grid tried", level=1)
    elif failed and imp.views != FALLBACK_GRID[0]:
        t0 = time.perf_counter()
        fine, fine_hit = cached_impostor(tree, lod0_glb, switch_height=switch, cache=cache,
                                         grid=FALLBACK_GRID)
        bake += time.perf_counter() - t0
        got = measure_chain(tree, levels, fine, top=top, log=say, cache=cache)
        ok = bool(got[1][-1]["criteria"]["pass"])
        say(f"the impostor passes at no rung on its {imp.views} x {imp.views} views; on "
            f"{fine.views} x {fine.views} " + (f"from {got[0][-1]:g} px: kept" if ok else
                                                "nowhere either"), level=1)
        if ok:
            imp, hit, (heights, results) = fine, fine_hit, got
    return imp, hit, heights, results, bake
