"""Frames the impostor tests compare (test_impostor.py, test_impostor_atlas.py): LOD 0 and a
level rendered at one exposure, and the wind times the impostor's colour is the mean of."""

from __future__ import annotations

import numpy as np


def frames(scene, level, cam, size, ss=4, times=(0.0,), **kw):
    """LOD 0 and ``level`` at the same exposure, ``ss`` x supersampled (lod/measure.py Frame):
    the coverage of a pixel is the share of its subsamples that show the tree (a 1x frame
    over-covers: alpha-tested leaves at coarse mips, +35 % on demo at 32 px).  LOD 0's frame
    is the mean of its frames at ``times``; the level's is at the first."""
    from vegbake.lod.measure import Frame, render_frame, share_exposure
    from vegbake.viewer.render import Renderer, RenderOptions

    opts = RenderOptions(width=size * ss, height=size * ss, ground=False, shadow_size=1024, **kw)
    r0 = Renderer(scene.level(0), opts)
    r0.render(camera=cam)
    fs = [render_frame(r0, cam, t, ss) for t in times]
    f0 = Frame(srgb=np.mean([f.srgb for f in fs], axis=0),
               alpha=np.mean([f.alpha for f in fs], axis=0),
               surface=np.mean([f.surface for f in fs], axis=0))
    r1 = Renderer(scene.level(level), opts)
    share_exposure(r0, r1)
    return f0, render_frame(r1, cam, times[0], ss)


def phase_times():
    """The wind times the impostor's colour and coverage are the mean of."""
    from vegbake.lod.impostor import WIND_PERIOD, WIND_PHASES

    return tuple((k + 0.5) * WIND_PERIOD / WIND_PHASES for k in range(WIND_PHASES))
