"""Checks of every build option at the edge, before any work: types, ranges, resources.

:func:`check_build_options` runs in :func:`vegbake.cli.buildopts.job_from_options`, so
``build``, ``batch`` and ``stale`` refuse the same values with the same one-line
:class:`~vegbake.errors.OptionsError`.  Checks that need the model (magnitudes float32
cannot hold after ``--scale``, a trunk too small to segment) run in the loader
(:mod:`vegbake.io.mesh`).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from .errors import OptionsError

__all__ = ["check_build_options", "check_real", "real_problem", "available_memory",
           "AO_BYTES_PER_RAY", "LIMITS", "FLOAT_LIMITS"]

#: Inclusive ranges of the integer options: name -> (low, high, suggested value).
LIMITS = {
    "noise_size": (8, 4096, 128),     # vegbake.wind.noise.spectral_noise
    "leaf_size": (16, 8192, 512),     # leaf maps: 8192^2 texels x ~30 float maps ~ 8 GB
    "seed": (0, 2 ** 64 - 1, 0),      # numpy SeedSequence takes non-negative integers
}
#: Every float option of every command: flag -> (low, high, suggested value), inclusive
#: unless the low end is 0.0 and the option must be positive (``open`` below).  NaN and
#: +-inf are refused everywhere (``--screen-height inf`` overflowed in the LOD budget).  The
#: click type :class:`vegbake.cli.common.Real` and :func:`check_build_options` both read it.
FLOAT_LIMITS = {
    # build / batch / stale
    "--scale": (1e-12, 1e12, "0.01"),           # the loader's 1e-6..1000 m trunk covers this
    "--screen-height": (1.0, 65536.0, "300"),   # pixels; 64k-pixel-tall trees are no screen
    "--viewport-height": (1.0, 65536.0, "1080"),
    "--lod-error": (1e-6, 1000.0, "0.01"),      # pixels
    "--lod-cell": (1e-6, 1000.0, "0.05"),
    "--lod-twig": (1e-6, 1000.0, "0.5"),
    "--lod-ratio": (1e-6, 1.0, "0.5"),
    # check
    "--strength": (0.0, 100.0, "3"),
    "--seconds": (0.0, 86400.0, "20"),
    "--max-gap": (0.0, 100.0, "0.1"),
    "--max-stretch": (0.0, 1000.0, "5"),
    # view
    "--time": (-1e9, 1e9, "0"),
    "--sun-elevation": (-90.0, 90.0, "35"),
    "--sun-azimuth": (-3600.0, 3600.0, "110"),
    "--turbidity": (1.0, 20.0, "3"),
    "--camera-azimuth": (-3600.0, 3600.0, "20"),
    "--camera-elevation": (-90.0, 90.0, "20"),
    "--camera-height": (-1e4, 1e4, "1.6"),
    "--zoom": (1e-3, 1e3, "1"),
    "--haze": (0.0, 1.0, "0.0015"),
    "--key": (1e-4, 100.0, "0.18"),
    # leaf make / bake (PROSPECT inputs: their own checks give the physical ranges)
    "--n": (1.0, 10.0, "1.5"),
    "--cab": (0.0, 1e4, "40"),
    "--car": (0.0, 1e4, "8"),
    "--cbrown": (0.0, 1e4, "0"),
    "--cw": (0.0, 100.0, "0.01"),
    "--cm": (0.0, 100.0, "0.009"),
    "--ant": (0.0, 1e4, "0"),
    "--wavelength": (400.0, 2500.0, "510"),
    "--reference-thickness": (1e-4, 100.0, "0.2"),
    "--extent-mm": (1.0, 10000.0, "96"),
    "--thickness-range": (0.0, 1000.0, "0 1"),
}


def real_problem(flag: str, value, shown: str | None = None) -> str | None:
    """Why ``value`` is not acceptable for the float option ``flag`` (None when it is);
    ``shown`` is the value as the user wrote it."""
    low, high, _ = FLOAT_LIMITS.get(flag, (-math.inf, math.inf, ""))
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"{value!r} is not a number"
    if not math.isfinite(value):
        return f"{value!r} is not a finite number"
    if not low <= value <= high:
        return f"{shown or f'{value:g}'} is out of range, it must be in {low:g}..{high:g}"
    return None


def check_real(flag: str, value, stage: str = "build") -> None:
    """:class:`OptionsError` naming ``flag`` when ``value`` breaks :data:`FLOAT_LIMITS`."""
    problem = real_problem(flag, value)
    if problem is not None:
        good = FLOAT_LIMITS.get(flag, (0, 0, "1"))[2]
        raise OptionsError(f"{flag} {problem}", stage=stage, fix=f"pass {flag} {good}")


#: Bytes one AO ray in flight costs (samples, origins, directions, layer count, RGB weight
#: and its square in vegbake/bake/ao/cast.py: about 90), rounded up.  One vertex's rays are
#: in flight together.
AO_BYTES_PER_RAY = 96
#: Rays one casting thread of vegbake.bake.ao keeps in flight when vertices cast fewer
#: (vegbake.bake.ao.CHUNK_RAYS; one chunk per thread).
_AO_BATCH_RAYS = 1 << 15


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux MemAvailable), or None."""
    try:
        with open("/proc/meminfo", "rb") as fh:
            for line in fh:
                if line.startswith(b"MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _gib(n: float) -> str:
    return f"{n / 2 ** 30:.1f} GiB"


def _integer(name: str, value, stage: str) -> int:
    flag = "--" + name.replace("_", "-")
    low, high, good = LIMITS[name]
    if isinstance(value, bool) or not isinstance(value, int):
        raise OptionsError(f"{flag} must be an integer, got {value!r}", stage=stage,
                           fix=f"pass {flag} {good}")
    if not low <= value <= high:
        raise OptionsError(f"{flag} {value} is out of range, it must be in {low}..{high}",
                           stage=stage, fix=f"pass {flag} {good}")
    return value


def check_build_options(*, scale, noise_size, leaf_size, ao_rays, seed, config=None,
                        leaf_dir=None, no_ao=False, no_hl2=False, stage: str = "build",
                        memory: int | None = None, floats: dict | None = None) -> None:
    """Refuse invalid build options with one line naming the option and the fix.

    Parameters
    ----------
    floats : dict, optional
        The other float options, ``{"--screen-height": 300.0, ...}`` (:data:`FLOAT_LIMITS`).
    memory : int, optional
        Bytes available (default: :func:`available_memory`); an AO ray budget that needs
        more is refused with the number it would need.
    """
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale) \
            or scale <= 0:
        raise OptionsError(f"--scale must be a finite number > 0, got {scale!r}", stage=stage,
                           fix="pass --scale 0.01 for centimetres, 1 for metres")
    check_real("--scale", scale, stage)
    for flag, value in (floats or {}).items():
        if value is not None:
            check_real(flag, value, stage)
    _integer("noise_size", noise_size, stage)
    if not no_hl2 and leaf_dir is None:
        _integer("leaf_size", leaf_size, stage)
    _integer("seed", seed, stage)
    if ao_rays is not None and not no_ao:
        if isinstance(ao_rays, bool) or not isinstance(ao_rays, int) or ao_rays < 1:
            raise OptionsError(f"--ao-rays must be an integer >= 1, got {ao_rays!r}", stage=stage,
                               fix="pass --ao-rays 64")
        need = max(ao_rays, 1) * AO_BYTES_PER_RAY
        have = available_memory() if memory is None else memory
        if have is not None and need > have // 2:
            fit = max(1, (have // 2) // AO_BYTES_PER_RAY)
            raise OptionsError(f"--ao-rays {ao_rays} needs about {_gib(need)} for one vertex's "
                               f"rays in flight, and {_gib(have)} is available (vegbake uses "
                               "at most half)", stage=stage,
                               fix=f"pass --ao-rays {min(fit, 4096)} or fewer (by default the count is "
                                   "chosen per tree, typically 50-250)")
    for flag, value, kind in (("--config", config, "file"), ("--leaf", leaf_dir, "dir")):
        if value is None:
            continue
        p = Path(value)
        try:
            st = p.stat()
        except FileNotFoundError:
            raise OptionsError(f"{flag} {kind} not found", stage=stage, path=str(p),
                               fix=f"check the {flag} path") from None
        except OSError as exc:
            raise OptionsError(f"{flag}: cannot read ({exc.strerror})", stage=stage, path=str(p),
                               fix=f"check the {flag} path (a symlink loop?)") from None
        import stat as _stat

        if kind == "file" and not _stat.S_ISREG(st.st_mode):
            raise OptionsError(f"{flag} is not a regular file", stage=stage, path=str(p),
                               fix="pass a TOML file with a [wind] table")
        if kind == "dir" and not _stat.S_ISDIR(st.st_mode):
            raise OptionsError(f"{flag} is not a directory", stage=stage, path=str(p),
                               fix="pass the leaf set directory (from `vegbake leaf make`)")
        if kind == "dir":
            _check_leaf_manifest(p)


def _check_leaf_manifest(d: Path) -> None:
    """The --leaf set's leaf.json, validated before any work (the key that is wrong named)."""
    from .bake.leafset import MANIFEST_NAME, read_manifest
    from .errors import InputError

    mpath = d / MANIFEST_NAME
    if not mpath.exists():
        raise InputError(f"no {MANIFEST_NAME} in the leaf directory", stage="leaf", path=str(d),
                         fix="run `vegbake leaf make DIR` or `vegbake leaf bake ... DIR` first")
    read_manifest(mpath)
