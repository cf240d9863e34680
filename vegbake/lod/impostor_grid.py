"""The impostor's view grid, chosen by the criteria (docs/lod.md "Alpha to coverage in the
criteria's frames"): the default grid's impostor, and where it passes at no rung, one on a
finer grid, kept where that passes."""

from __future__ import annotations

import time

__all__ = ["FALLBACK_GRID", "measure_impostor_grids"]

#: The impostor's view grid (views per side, how the phase and gain views are picked) baked
#: and measured where the default grid's impostor passes at no rung (ez-tree ash_medium: 12 x
#: 12 passes nowhere, 16 x 16 from 22.6 px; 16 x 16 for every tree made the oak's 5.7 px fail:
#: docs/lod.md "Alpha to coverage in the criteria's frames").
FALLBACK_GRID = (16, "subgrid")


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
    if results and not results[-1]["criteria"]["pass"] and imp.views != FALLBACK_GRID[0]:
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
