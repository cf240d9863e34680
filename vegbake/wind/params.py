"""Artist parameters of the wind animation and their TOML form.

The ``[wind]`` table of a ``--config`` file (and of what the viewer saves)::

    [wind]
    strength = 1.0
    direction = 0.0            # degrees, azimuth about +Y; 0 blows along +X, 90 along -Z
    amplitude = [0.1, 0.17, 0.17, 0.13]     # metres per level (omitted: 0.012, 0.02, 0.02, 0.015 x height, lowered by curvature)
    speed = [0.05, 0.09, 0.16, 0.3]         # noise tiles per second per level
    bend = [2.0, 1.5, 1.5, 1.5]             # weight exponent per level
    push = 0.4
    leaf_turn = 0.35           # radians per unit strength
    gust = 0.6
    flutter = 0.35
    flutter_speed = 0.6
    gust_speed = 3.0           # metres per second
    gust_scale = 0.0           # metres per noise tile (0: the tree's height)
    period = 3600.0            # seconds after which the motion repeats exactly

Every value has a documented range (:data:`RANGES`, docs/wind.md); a value outside it is a
one-line error.  :meth:`WindParams.resolved` rounds the speeds so that the motion repeats
exactly after ``period`` seconds (time is wrapped to ``[0, period)`` before it reaches float32).
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError, OptionsError

__all__ = ["WindParams", "DEFAULT_AMPLITUDE_FRACTION", "RANGES", "read_config",
           "params_to_toml", "wind_direction", "wrap_time"]

#: Default amplitude per level as a fraction of the tree height.
DEFAULT_AMPLITUDE_FRACTION = (0.012, 0.02, 0.02, 0.015)

#: Documented range of every parameter (inclusive); amplitudes and the gust scale only need
#: to be >= 0 (they are lengths in metres).  Per-level values are checked one by one.
RANGES = {
    "strength": (0.0, 10.0),
    "direction": (-360.0, 360.0),
    "speed": (0.0, 2.0),
    "bend": (1.0, 4.0),
    "push": (0.0, 2.0),
    "leaf_turn": (0.0, 1.0),
    "gust": (0.0, 2.0),
    "flutter": (0.0, 2.0),
    "flutter_speed": (0.0, 4.0),
    "gust_speed": (0.0, 50.0),
    "period": (60.0, 86400.0),
}
#: Lengths (amplitudes, gust scale, level lengths) are metres in [0, MAX_LENGTH]; a gust scale
#: is 0 (the tree's height) or at least MIN_GUST_SCALE.
MAX_LENGTH = 1000.0
MIN_GUST_SCALE = 0.01


def _four(name, value):
    arr = tuple(float(x) for x in value)
    if len(arr) != 4:
        raise OptionsError(f"wind.{name} must have 4 values (one per level), got {len(arr)}",
                           stage="wind", fix=f"write {name} = [a, b, c, d]")
    return arr


@dataclass(frozen=True)
class WindParams:
    """Artist parameters (docs/wind.md).  Lengths in metres, angles in radians unless noted.

    ``amplitude`` of ``None`` and ``gust_scale`` of 0 are resolved from the tree height by
    :meth:`resolved`.
    """

    strength: float = 1.0
    direction: float = 0.0  # degrees
    amplitude: tuple | None = None
    speed: tuple = (0.05, 0.09, 0.16, 0.3)
    bend: tuple = (2.0, 1.5, 1.5, 1.5)
    push: float = 0.4
    leaf_turn: float = 0.35
    gust: float = 0.6
    flutter: float = 0.35
    flutter_speed: float = 0.6
    gust_speed: float = 3.0
    gust_scale: float = 0.0
    period: float = 3600.0
    level_length: tuple | None = None  # set by the wind stage (not an artist parameter)

    def __post_init__(self):
        if self.amplitude is not None:
            object.__setattr__(self, "amplitude", _four("amplitude", self.amplitude))
        object.__setattr__(self, "speed", _four("speed", self.speed))
        object.__setattr__(self, "bend", _four("bend", self.bend))
        if self.level_length is not None:
            object.__setattr__(self, "level_length", _four("level_length", self.level_length))
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            vals = v if isinstance(v, tuple) else (v,)
            if v is not None and not all(math.isfinite(x) for x in vals):
                raise OptionsError(f"wind.{f.name} is not finite", stage="wind",
                                   fix="use finite numbers")
        for name, (lo, hi) in RANGES.items():
            v = getattr(self, name)
            for x in (v if isinstance(v, tuple) else (v,)):
                if not lo <= x <= hi:
                    raise OptionsError(f"wind.{name} = {x:g} is out of range, it must be in "
                                       f"[{lo:g}, {hi:g}]", stage="wind",
                                       fix=f"use a value between {lo:g} and {hi:g}")
        for name in ("amplitude", "level_length"):
            v = getattr(self, name)
            if v is not None and not all(0 <= x <= MAX_LENGTH for x in v):
                raise OptionsError(f"wind.{name} must be in [0, {MAX_LENGTH:g}] m", stage="wind",
                                   fix="use lengths in metres")
        if not (self.gust_scale == 0 or MIN_GUST_SCALE <= self.gust_scale <= MAX_LENGTH):
            raise OptionsError(f"wind.gust_scale = {self.gust_scale:g} is out of range, it must be "
                               f"0 (the tree's height) or in [{MIN_GUST_SCALE:g}, {MAX_LENGTH:g}] m",
                               stage="wind", fix="use 0 or a length in metres")

    def resolved(self, height: float, level_length=None) -> "WindParams":
        """Absolute amplitudes and gust scale for a tree of ``height`` metres, speeds rounded
        so the motion repeats after exactly ``period`` seconds.

        Each noise rate (``speed``, ``flutter_speed`` and ``gust_speed / gust_scale``, in
        tiles per second) becomes a whole number of tiles per period: the noise tiles, so the
        motion at ``t`` and ``t + k period`` is the same.  ``level_length``: (4,) the wind
        stage's per-level weight normalisers (kept from ``self`` if not given).
        """
        amp = self.amplitude
        if amp is None:
            amp = tuple(f * height for f in DEFAULT_AMPLITUDE_FRACTION)
        gs = self.gust_scale if self.gust_scale > 0 else min(max(height, MIN_GUST_SCALE),
                                                             MAX_LENGTH)
        per = self.period

        def q(rate, hi=math.inf):
            n = round(rate * per)
            return (n if n / per <= hi else n - 1) / per

        ll = self.level_length if level_length is None else level_length
        return dataclasses.replace(self, amplitude=amp, gust_scale=gs,
                                   speed=tuple(q(f, RANGES["speed"][1]) for f in self.speed),
                                   flutter_speed=q(self.flutter_speed, RANGES["flutter_speed"][1]),
                                   gust_speed=q(self.gust_speed / gs, RANGES["gust_speed"][1] / gs) * gs, level_length=ll)

    @property
    def wind_vector(self) -> np.ndarray:
        return wind_direction(self.direction)

    def to_extension(self) -> dict:
        """The ``parameters`` object of the glTF extension (camelCase, absolute units)."""
        if self.amplitude is None:
            raise ValueError("resolve the parameters with .resolved(height) first")
        out = {
            "windDirection": [float(x) for x in self.wind_vector],
            "strength": self.strength,
            "amplitude": list(self.amplitude),
            "speed": list(self.speed),
            "bend": list(self.bend),
            "push": self.push,
            "leafTurn": self.leaf_turn,
            "gust": self.gust,
            "flutter": self.flutter,
            "flutterSpeed": self.flutter_speed,
            "gustSpeed": self.gust_speed,
            "gustScale": self.gust_scale,
            "period": self.period,
        }
        if self.level_length is not None:
            out["levelLength"] = list(self.level_length)
        return out

    @classmethod
    def from_extension(cls, ext: dict) -> "WindParams":
        d = ext["windDirection"]
        direction = math.degrees(math.atan2(-d[2], d[0]))
        return cls(strength=ext["strength"], direction=direction, amplitude=ext["amplitude"],
                   speed=ext["speed"], bend=ext["bend"], push=ext["push"],
                   leaf_turn=ext["leafTurn"], gust=ext["gust"], flutter=ext["flutter"],
                   flutter_speed=ext["flutterSpeed"], gust_speed=ext["gustSpeed"],
                   gust_scale=ext["gustScale"], period=ext.get("period", 3600.0),
                   level_length=ext.get("levelLength"))


def wind_direction(azimuth_degrees: float) -> np.ndarray:
    """Unit horizontal wind vector: +X turned by ``azimuth_degrees`` about +Y (right handed).

    Returns
    -------
    (3,) float64
    """
    a = math.radians(azimuth_degrees)
    return np.array([math.cos(a), 0.0, -math.sin(a)]) + 0.0  # + 0.0: no negative zeros


def wrap_time(t, period: float):
    """Time wrapped to ``[0, period)`` in float64 (before it reaches a float32 uniform)."""
    return np.mod(np.asarray(t, np.float64), float(period))


#: The keys of a ``[wind]`` table (``level_length`` is the tree's, not the artist's).
_KEYS = {f.name for f in dataclasses.fields(WindParams)} - {"level_length"}


def read_config(path) -> WindParams:
    """Read the ``[wind]`` table of a TOML file into :class:`WindParams`."""
    path = Path(path)
    from ..io.source import read_bytes

    try:
        data = tomllib.loads(read_bytes(path, stage="config").decode("utf-8"))
    except InputError as exc:  # missing, FIFO, directory, symlink loop, permission
        raise OptionsError(exc.message, stage="config", path=str(path),
                           fix="check the --config path") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise OptionsError(f"cannot read config ({exc})", stage="config", path=str(path),
                           fix="pass a readable UTF-8 TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise OptionsError(f"not valid TOML ({exc})", stage="config", path=str(path),
                           fix="fix the TOML syntax") from None
    except RecursionError:
        raise OptionsError("TOML nested too deeply to read", stage="config", path=str(path),
                           fix="write a flat [wind] table of numbers (docs/wind.md)") from None
    table = data.get("wind", {})
    if not isinstance(table, dict):
        raise OptionsError("[wind] must be a table", stage="config", path=str(path),
                           fix="write the options under a [wind] header")
    _check_names(data, table, path)
    _check_table(table, path)
    try:
        return WindParams(**table)
    except OptionsError as exc:
        raise OptionsError(exc.message, stage="config", path=str(path), fix=exc.fix) from None
    except (TypeError, ValueError) as exc:
        raise OptionsError(f"bad wind value ({exc})", stage="config", path=str(path),
                           fix="use numbers, and lists of 4 numbers for per-level values") from None


_LISTS = ("amplitude", "speed", "bend")


def _nearest(name: str, valid) -> str:
    """The valid name closest to ``name`` (case-insensitive first, then difflib), or ''."""
    import difflib

    folded = {v.lower(): v for v in valid}
    if name.lower() in folded:
        return folded[name.lower()]
    near = difflib.get_close_matches(name.lower(), list(folded), n=1, cutoff=0.6)
    return folded[near[0]] if near else ""


def _check_names(data: dict, table: dict, path: Path) -> None:
    """A misspelt table (``[Wind]``, ``[wnd]``), a key outside ``[wind]`` or an unknown wind key
    is an error naming the key and the nearest valid name (it would otherwise be ignored)."""
    def bad(problem, fix):
        return OptionsError(problem, stage="config", path=str(path), fix=fix)

    for key, value in data.items():
        if key == "wind":
            continue
        if isinstance(value, dict):
            near = _nearest(key, ["wind"])
            raise bad(f"unknown table [{key}] (vegbake reads only [wind])",
                      f"rename it [{near}]" if near else "put the options under [wind]")
        if key in _KEYS or _nearest(key, _KEYS):
            near = key if key in _KEYS else _nearest(key, _KEYS)
            raise bad(f"key {key!r} is outside the [wind] table",
                      f"move it under [wind]{'' if near == key else f' as {near!r}'}")
        raise bad(f"unknown key {key!r} (vegbake reads only the [wind] table)",
                  "put the options under [wind] (docs/wind.md)")
    for key in table:
        if key not in _KEYS:
            near = _nearest(key, _KEYS)
            raise bad(f"unknown wind option wind.{key}",
                      f"did you mean {near!r}?" if near
                      else f"use one of: {', '.join(sorted(_KEYS))}")


def _check_table(table: dict, path: Path) -> None:
    """Types of a ``[wind]`` table: TOML booleans and strings are not numbers, per-level values
    are lists of 4, integers must fit a float.  Ranges are :data:`RANGES` (WindParams)."""
    def bad(key, problem, fix):
        return OptionsError(f"wind.{key} {problem}", stage="config", path=str(path), fix=fix)

    for key, value in table.items():
        lo, hi = RANGES.get(key, (0.0, math.inf))
        hint = f"write a number in {lo:g}..{hi:g}" if math.isfinite(hi) else "write a number >= 0"
        items = value if key in _LISTS else [value]
        if key in _LISTS and (not isinstance(value, list) or len(value) != 4):
            shown = repr(value) if len(repr(value)) <= 40 else type(value).__name__
            raise bad(key, f"must have 4 values (one per level), got {shown}",
                      f"write {key} = [a, b, c, d]")
        if key not in _LISTS and isinstance(value, (list, dict)):
            raise bad(key, "must be one number, not a list or table", hint)
        for x in items:
            if isinstance(x, bool) or not isinstance(x, (int, float)):
                kind = "a boolean" if isinstance(x, bool) else f"a {type(x).__name__}"
                shown = repr(x) if len(repr(x)) <= 24 else "..."
                raise bad(key, f"must be a number, got {kind} {shown}", hint)
            try:
                f = float(x)
            except OverflowError:
                f = math.inf
            if not (math.isfinite(f) and lo <= f <= hi):
                shown = repr(x) if len(repr(x)) <= 24 else f"{f:.3g}"
                raise bad(key, f"= {shown} is out of range", hint)


def params_to_toml(params: WindParams) -> str:
    """The ``[wind]`` table text for ``params`` (readable by :func:`read_config`)."""
    import tomli_w

    d = {k: (list(v) if isinstance(v, tuple) else v)
         for k, v in dataclasses.asdict(params).items() if v is not None and k in _KEYS}
    return tomli_w.dumps({"wind": d})
