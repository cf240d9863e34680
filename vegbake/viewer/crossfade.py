"""Dithered cross-fade between LOD levels (docs/lod.md "Transitions").

As Unity's LOD cross-fade and Unreal's dithered LOD transition: over a band of screen
heights about each switch height both levels are drawn, and a share of the pixels that
grows across the band (a 4 x 4 Bayer pattern, shaders/source/lod_fade.vsl) shows the coarser
level instead of the finer one, so a level never replaces another within one frame.  The
band is ``BAND`` of the switch height either side: level k+1 takes over the pixels as the
tree shrinks from ``(1 + BAND) h`` to ``(1 - BAND) h`` tall.
"""

from __future__ import annotations

from .scene import Scene

__all__ = ["BAND", "fade_state", "fade_scene"]

#: Half width of the cross-fade band, as a share of the switch height.
BAND = 0.15


def fade_state(scene: Scene, pixels: float, band: float = BAND):
    """The cross-fade at a tree height of ``pixels``: (finer level, coarser level, share of
    pixels handed over, 0..1), or None outside every band (one level drawn).

    Level k (k >= 1) is drawn alone while ``pixels <= (1 - band) h_k`` down to the next band,
    and level k - 1 alone above ``(1 + band) h_k``.
    """
    hs = scene.lod_heights
    for k in range(1, len(hs)):
        h = float(hs[k])
        lo, hi = (1.0 - band) * h, (1.0 + band) * h
        if lo < pixels < hi:
            return k - 1, k, (hi - pixels) / (hi - lo)
    return None


def fade_scene(scene: Scene, finer: int, coarser: int) -> Scene:
    """A scene that draws both levels, each primitive tagged with its side of the fade
    (:meth:`vegbake.viewer.render.Renderer.set_lod_fade` sets the share)."""
    a, b = scene.lods[finer], scene.lods[coarser]
    return Scene(primitives=list(a) + list(b), wind=scene.wind, path=scene.path,
                 extras=scene.extras, lods=scene.lods, lod_heights=scene.lod_heights,
                 fade_sides=[0] * len(a) + [1] * len(b))
