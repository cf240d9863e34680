"""colour-science is imported without Matplotlib, and Matplotlib still works afterwards.

``import colour`` always runs ``colour.plotting``, which imports Matplotlib when installed (1-2 s
of a cold build). ``vegbake.quiet.import_colour`` hides Matplotlib for that import and removes the
stand-ins colour puts in ``sys.modules``; these tests run in fresh interpreters.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

PROBE = r"""
import json, sys
first = sys.argv[1] == "matplotlib-first"
if first:
    import matplotlib
from vegbake.quiet import import_colour
from vegbake.bake.optics import spectrum_to_linear_srgb
from vegbake.lod.measure import _delta_e
import numpy as np
colour = import_colour()
loaded = "matplotlib" in sys.modules
from unittest.mock import MagicMock
mocks = sorted(k for k, v in sys.modules.items() if v is None and k.startswith(("matplotlib", "cycler", "mpl_")) or isinstance(v, MagicMock))
wl = np.arange(400.0, 781.0, 5.0)
rgb = spectrum_to_linear_srgb(wl, 0.5 + 0.4 * np.sin(wl / 40.0)).tolist()
de = _delta_e(np.array([0.2, 0.3, 0.1]), np.array([0.21, 0.29, 0.12]))
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
fig = plt.figure()
print(json.dumps({"loaded": loaded, "mocks": mocks, "rgb": rgb, "de": de,
                  "mpl": matplotlib.__version__, "cycler": type(sys.modules["cycler"]).__name__}))
"""


def _probe(order: str) -> dict:
    pytest.importorskip("matplotlib")
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", PROBE, order], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_colour_loads_without_matplotlib_and_matplotlib_still_works():
    hidden = _probe("colour-first")
    assert hidden["loaded"] is False          # Matplotlib was not imported by colour
    assert hidden["mocks"] == []              # no stand-in left in sys.modules
    assert hidden["cycler"] == "module"       # the real cycler, so Matplotlib imports
    assert hidden["mpl"][0].isdigit()
    plain = _probe("matplotlib-first")        # colour with Matplotlib already loaded
    assert plain["loaded"] is True
    assert hidden["rgb"] == plain["rgb"] and hidden["de"] == plain["de"]   # same numbers
    assert 0.5 < hidden["de"] < 5.0
