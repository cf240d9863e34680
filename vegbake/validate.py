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

__all__ = ["check_build_options", "available_memory", "AO_BYTES_PER_RAY", "LIMITS"]

#: Inclusive ranges of the integer options: name -> (low, high, suggested value).
LIMITS = {
    "noise_size": (8, 4096, 128),     # vegbake.wind.noise.spectral_noise
    "leaf_size": (16, 8192, 512),     # leaf maps: 8192^2 texels x ~30 float maps ~ 8 GB
    "seed": (0, 2 ** 64 - 1, 0),      # numpy SeedSequence takes non-negative integers
}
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
                        memory: int | None = None) -> None:
    """Refuse invalid build options with one line naming the option and the fix.

    Parameters
    ----------
    memory : int, optional
        Bytes available (default: :func:`available_memory`); an AO ray budget that needs
        more is refused with the number it would need.
    """
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not math.isfinite(scale) \
            or scale <= 0:
        raise OptionsError(f"--scale must be a finite number > 0, got {scale!r}", stage=stage,
                           fix="pass --scale 0.01 for centimetres, 1 for metres")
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
    import json

    from .bake.leafset import MANIFEST_NAME, check_manifest
    from .errors import InputError
    from .io.source import read_bytes

    mpath = d / MANIFEST_NAME
    if not mpath.exists():
        raise InputError(f"no {MANIFEST_NAME} in the leaf directory", stage="leaf", path=str(d),
                         fix="run `vegbake leaf make DIR` or `vegbake leaf bake ... DIR` first")
    try:
        manifest = json.loads(read_bytes(mpath, stage="leaf").decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"cannot parse the leaf manifest ({' '.join(str(exc).split())})",
                         stage="leaf", path=str(mpath), fix="re-run the leaf bake") from None
    check_manifest(manifest, mpath)
