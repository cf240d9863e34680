"""The constants of the wind maths the Geometry Nodes graph is built from (no bpy here).

They are vegbake's own (``vegbake/wind/animate.py``); the add-on cannot import vegbake inside
an artist's Blender, so they are repeated here and tests/test_blender_wind.py holds them
equal to the oracle's, the bend series included.
"""

import math

__all__ = ["BEND_TERMS", "BEND_LIMIT", "SINC_SMALL", "bend_coefficients"]

#: Terms of the bend series G(u) (animate.BEND_TERMS).
BEND_TERMS = 12
#: Largest tangent turn of a branch, radians (animate.BEND_LIMIT).
BEND_LIMIT = math.pi / 2
#: Below this angle sinc(x) is 1 - x^2/6 (animate._sinc).
SINC_SMALL = 1e-4


def bend_coefficients(m: float, terms: int = BEND_TERMS):
    """Horner coefficients ``1 / (n! (m n + 1))``, n = 1 .. terms - 1, of
    ``H(u) = sum (i u)^(n-1) c_n`` (animate.bend_series; ``G(u) - 1 = i u H(u)``)."""
    return [1.0 / (math.factorial(n) * (m * n + 1.0)) for n in range(1, terms)]
