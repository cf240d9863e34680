"""Photometric units and automatic exposure of the viewer (issue #22).

Units.  The HDR frame holds luminance in **kcd/m^2** (1.0 = 1000 cd/m^2) and the sun's
illuminance in **klx**: Preetham's sky model gives its zenith luminance in kcd/m^2
(``vegbake/viewer/sky.py``), the sun is ``SUN_ILLUMINANCE`` klx through the atmosphere, and a
Lambertian surface of albedo rho under E klx has luminance rho E / pi kcd/m^2.  The thousands
keep a daylight scene inside rgba16float (largest value 65504, i.e. 6.5e7 cd/m^2; the sun's
drawn disc, at most about 2000 kcd/m^2, stays well inside).  ``CANDELA_PER_UNIT`` converts.

Exposure.  Reinhard et al. (2002) scale the frame by ``a / Lbar`` (Lbar the log-average
luminance).  Their key ``a = 0.18`` is a mid-grey for an average scene; a daylight scene is a
high-key one and needed a per-scene ``--key``.  By default the key is chosen from the scene's
absolute log-average luminance as Krawczyk, Myszkowski & Seidel (2005, "Lightness perception
in tone reproduction for high dynamic range images", eq. 11) do:

    a(Lbar) = 1.03 - 2 / (2 + log10(Lbar_cd + 1)),      Lbar_cd in cd/m^2

so a sunlit scene (Lbar about 5000 cd/m^2) gets a = 0.68, an overcast one (500 cd/m^2)
0.60 and a dim room (50 cd/m^2) 0.49.  This needs the photometric units above: in arbitrary
units the key would be arbitrary.  ``post.wgsl``'s ``auto_key`` is the same formula; an
explicit ``--key`` still overrides it.

Equivalent camera exposure, for the record: the saturation-based EV100 of a scene of average
luminance L is ``log2(L_cd * 100 / 12.5)`` (ISO 2720, K = 12.5), :func:`ev100`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CANDELA_PER_UNIT", "auto_key", "exposure_scale", "ev100"]

#: cd/m^2 per unit of the HDR frame (and lx per unit of sun illuminance).
CANDELA_PER_UNIT = 1000.0


def auto_key(log_average):
    """Krawczyk et al. (2005) eq. 11 key for a log-average luminance in frame units
    (kcd/m^2). Array-like in, same shape out."""
    lbar = np.asarray(log_average, np.float64) * CANDELA_PER_UNIT
    return 1.03 - 2.0 / (2.0 + np.log10(np.maximum(lbar, 0.0) + 1.0))


def exposure_scale(log_average, key=None):
    """Reinhard's ``a / Lbar``: what the tone mapper multiplies the frame by (``key`` None:
    :func:`auto_key`)."""
    a = auto_key(log_average) if key is None else np.asarray(key, np.float64)
    return a / np.maximum(np.asarray(log_average, np.float64), 1e-6)


def ev100(log_average):
    """Saturation-based EV100 of a frame of log-average luminance ``log_average`` (kcd/m^2)."""
    return np.log2(np.maximum(np.asarray(log_average, np.float64) * CANDELA_PER_UNIT, 1e-9)
                   * 100.0 / 12.5)
