"""The constants of the wind maths the Geometry Nodes graph is built from (no bpy here).

They are vegbake's own (``vegbake/wind/animate.py``); the add-on cannot import vegbake inside
an artist's Blender, so they are repeated here and tests/test_blender_wind.py holds them
equal to the oracle's and to the shaders' single source
(vegbake/shaders/source/wind.vsl).  The bend group (graph.py) computes the Horner coefficients of
animate.bend_series, ``1 / (n! ((b - 1) n + 1))``, n = 1 .. BEND_TERMS - 1, from its Bend input.
"""

import math

__all__ = ["BEND_TERMS", "BEND_LIMIT", "SINC_SMALL", "TINY", "MIN_LENGTH", "LEVEL_STEP", "FLUTTER_V"]

#: Terms of the bend series G(u) (animate.BEND_TERMS).
BEND_TERMS = 12
#: Largest tangent turn of a branch, radians (animate.BEND_LIMIT).
BEND_LIMIT = math.pi / 2
#: Below this angle sinc(x) is 1 - x^2/6 (animate._sinc).
SINC_SMALL = 1e-4

#: Guard of every normalisation (``max(m, 1e-30)``).
TINY = 1e-30
#: Smallest level length the bend divides by (metres).
MIN_LENGTH = 1e-9
#: The noise row of level k's sway is ``phase + LEVEL_STEP k``.
LEVEL_STEP = 0.25
#: The noise row of a leaf's flutter is ``phi + FLUTTER_V``.
FLUTTER_V = 0.5
