"""The frame of a loaded tree: its turn to +Y up, the warning when the declared or given up axis
disagrees with the geometry's (:mod:`vegbake.io.axes`), and the warning for an implausible
height with the likely ``--scale``.  Used by :func:`vegbake.io.mesh.assemble`.
"""

from __future__ import annotations

import dataclasses
import math

from ..pipeline import Context
from ..tree import Mesh
from .axes import axis_of_vector, rotate
from .source import STAGE

__all__ = ["turn", "warn_axis", "check_units", "TALL_WARN_M", "SHORT_WARN_M",
           "MIN_DETECT_VERTICES"]


def turn(mesh: Mesh, axis: str) -> Mesh:
    """The mesh turned so that ``axis`` becomes +Y (positions and normals)."""
    return dataclasses.replace(mesh, positions=rotate(mesh.positions, axis),
                               normals=rotate(mesh.normals, axis))


def warn_axis(ctx: Context, guess, frame, how: str, axis: str, fmt: str) -> None:
    """One line: the tree does not stand up along the declared or given axis; the fix."""
    raw = guess.direction @ frame if frame is not None else guess.direction  # file coordinates
    fix, _ = axis_of_vector(raw)
    what = (f"--up-axis {axis}" if how == "given"
            else f"the {fmt.upper()} file's declared up axis {axis}")
    ctx.warn(STAGE, f"the tree stands along {guess.axis} (stem to crown, cos {guess.cosine:.2f}) "
             f"with {what}, not along +Y: pass --up-axis {fix}")


#: A trunk with fewer vertices has no evident up axis; auto keeps +Y.
MIN_DETECT_VERTICES = 64
#: A tree taller than this (metres, after the file's unit and --scale) gets a warning: the
#: tallest living trees are ~116 m (coast redwoods); generators' trees in centimetres or
#: decimetres come out 10-100x too tall (ez-tree's oak is ~107 units).
TALL_WARN_M = 100.0
#: A tree shorter than this (metres) gets a warning (a tree in kilometres, or a file in
#: metres scaled by a wrong --scale).
SHORT_WARN_M = 0.05


def check_units(ctx: Context, trunk: Mesh, leaves, unit: float, scale: float) -> float:
    """Warn (one line, with the likely ``--scale``) about a tree of implausible height."""
    ys = [trunk.positions[:, 1]] + ([leaves.positions[:, 1]] if leaves is not None else [])
    lo = min(float(y.min()) for y in ys)
    hi = max(float(y.max()) for y in ys)
    height = hi - lo
    if SHORT_WARN_M <= height <= TALL_WARN_M or not height > 0:
        return height
    unit_text = f"the file's unit ({unit:g} m) and " if unit != 1.0 else ""
    kind = (f"taller than {TALL_WARN_M:g} m (only a few redwoods are)" if height > TALL_WARN_M
            else f"shorter than {SHORT_WARN_M * 100:g} cm")
    ctx.warn(STAGE, f"the tree is {height:.3g} m tall after {unit_text}--scale {scale:g}, {kind}: "
             f"{_scale_hint(height, scale)}", now=True)
    return height


#: Unit mistakes and the --scale factor that undoes each.
_UNIT_FIXES = ((0.01, "centimetres"), (0.1, "decimetres"), (0.001, "millimetres"),
               (1000.0, "kilometres"), (100.0, "hectometres"), (10.0, "decametres"))


def _scale_hint(height: float, scale: float) -> str:
    """The one or two unit fixes that bring ``height`` nearest a 15 m tree (between 1 m and
    100 m), e.g. ``if its units are decimetres pass --scale 0.1 (a 10.7 m tree), if
    centimetres 0.01 (1.07 m)``."""
    fits = [(abs(math.log(height * f / 15.0)), f, name) for f, name in _UNIT_FIXES
            if 1.0 <= height * f <= TALL_WARN_M]
    fits.sort()
    if not fits:
        return "check its units and pass --scale"
    out = []
    for i, (_, f, name) in enumerate(fits[:2]):
        out.append(f"{'if its units are ' if i == 0 else 'if '}{name} "
                   f"{'pass --scale ' if i == 0 else ''}{scale * f:g} "
                   f"({'a ' if i == 0 else ''}{height * f:.3g} m{' tree' if i == 0 else ''})")
    return ", ".join(out)
