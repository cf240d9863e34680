"""vegbake in Blender: the ``vegbake_wind`` add-on (a Geometry Nodes graph of the wind) and
``vegbake blender``, which runs Blender's Python to write a .blend that sways on playback.

``vegbake_wind/`` is a Blender add-on package (it imports ``bpy``; only its ``glbdata``
module is importable here).  :func:`make_blend` runs ``make_blend.py`` in Blender 4.2's
Python: ``VEGBAKE_BPY`` (the Python of a venv with PyPI's ``bpy``, as ``make bpy`` makes),
``~/.cache/vegbake/bpy-4.2``, or a ``blender`` >= 4.2 on the PATH (``blender -b -P``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

from ..errors import ExportError, InputError, OptionsError
from ..io.files import cannot_write

__all__ = ["ADDON_DIR", "find_blender", "make_blend", "write_addon_zip"]

HERE = Path(__file__).resolve().parent
ADDON_DIR = HERE / "vegbake_wind"
SCRIPT = HERE / "make_blend.py"
#: Blender's Python writing a small tree takes seconds; a stuck one is stopped after this.
TIMEOUT_S = 600


def find_blender():
    """The command prefix that runs a script in Blender >= 4.2's Python, or None.

    Returns
    -------
    list of str or None
        ``[python]`` for a bpy venv, ``[blender, -b, --factory-startup, --python-exit-code,
        2, -P]`` for a Blender executable (the script's arguments follow ``--``).
    """
    for cand in (os.environ.get("VEGBAKE_BPY"), str(Path.home() / ".cache/vegbake/bpy-4.2/bin/python")):
        if cand and Path(cand).is_file() and os.access(cand, os.X_OK):
            return [cand]
    exe = shutil.which("blender")
    if exe:
        try:
            ver = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=60).stdout
            major, minor = (int(x) for x in ver.split()[1].split(".")[:2])
            if (major, minor) >= (4, 2):
                return [exe, "-b", "--factory-startup", "--python-exit-code", "2", "-P"]
        except (OSError, ValueError, IndexError, subprocess.SubprocessError):
            pass
    return None


def make_blend(src, out, strength=None, direction=None) -> dict:
    """Write ``out`` (.blend): ``src`` imported by Blender with the wind modifier on.

    The file lands whole or not at all (written beside ``out`` under a temporary name, then
    renamed).

    Returns
    -------
    dict
        What the Blender side reported (objects, vertices, nodes, seconds).

    Raises
    ------
    InputError, OptionsError, ExportError
        One line each: the file, the problem, the fix.
    """
    from .vegbake_wind.glbdata import WindFileError, read_wind

    src, out = Path(src), Path(out)
    try:
        read_wind(src)           # the file's problems, before Blender starts
    except WindFileError as exc:
        raise InputError(str(exc), stage="blender") from None
    if out.suffix.lower() != ".blend":
        raise OptionsError("the output must end in .blend", stage="blender", path=str(out),
                           fix="pass -o tree.blend")
    if out.is_dir():
        raise OptionsError("the output is a folder", stage="blender", path=str(out),
                           fix="pass a file path, e.g. -o tree.blend")
    if not out.parent.is_dir():
        raise OptionsError("the output's folder does not exist", stage="blender", path=str(out),
                           fix="create the folder first")
    _check_writable(out)         # before Blender starts, which takes seconds
    cmd = find_blender()
    if cmd is None:
        raise OptionsError("no Blender >= 4.2 found", stage="blender", path=str(src),
                           fix="set VEGBAKE_BPY to the Python of a venv with `pip install bpy==4.2.0` "
                               "(`make bpy`), or put blender 4.2+ on the PATH")
    fd, tmp = _temp_beside(out, ".tmp.blend")
    os.close(fd)
    os.unlink(tmp)
    args = [str(src.resolve()), tmp, "-" if strength is None else repr(float(strength)),
            "-" if direction is None else repr(float(direction))]
    full = [*cmd, str(SCRIPT), *(["--"] if len(cmd) > 1 else []), *args]
    try:
        try:
            proc = subprocess.run(full, capture_output=True, text=True, timeout=TIMEOUT_S)
        except subprocess.TimeoutExpired:
            raise ExportError(f"Blender did not finish in {TIMEOUT_S} s", stage="blender",
                              path=str(src), fix="check the Blender install (VEGBAKE_BPY)") from None
        except OSError as exc:
            raise OptionsError(f"cannot run Blender ({exc.strerror or exc})", stage="blender",
                               path=cmd[0], fix="set VEGBAKE_BPY to a working bpy 4.2 Python") from None
        lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("VEGBAKE_RESULT ")]
        if proc.returncode != 0 or not lines or not os.path.isfile(tmp):
            err = [ln.strip() for ln in proc.stderr.splitlines() if ln.strip()]
            last = err[-1] if err else f"Blender exited with {proc.returncode}"
            if proc.returncode == 2 and err:
                raise InputError(last, stage="blender")
            raise ExportError(f"Blender failed: {last[:300]}", stage="blender", path=str(src),
                              fix="run the command again with VEGBAKE_BPY set to bpy 4.2's Python")
        report = json.loads(lines[-1][len("VEGBAKE_RESULT "):])
        os.replace(tmp, out)
        return report
    finally:
        for leftover in (tmp, tmp + "1"):
            if os.path.exists(leftover):
                os.unlink(leftover)


def _temp_beside(out: Path, suffix: str):
    """``tempfile.mkstemp`` in ``out``'s folder; a refusal is one line naming ``out``."""
    try:
        return tempfile.mkstemp(prefix=f".{out.name}.", suffix=suffix, dir=out.parent)
    except OSError as exc:
        raise cannot_write(exc, out, "blender") from None


def _check_writable(out: Path) -> None:
    """Create and remove a temporary file beside ``out`` (ExportError if the OS refuses)."""
    fd, tmp = _temp_beside(out, ".tmp")
    os.close(fd)
    os.unlink(tmp)


def write_addon_zip(path) -> int:
    """Write the add-on as a zip Blender installs (Preferences > Add-ons > Install from Disk).

    Byte-identical for the same sources (sorted entries, fixed timestamps).

    Returns
    -------
    int
        Number of files in the zip.
    """
    path = Path(path)
    files = sorted(p for p in ADDON_DIR.glob("*.py"))
    fd, tmp = _temp_beside(path, ".tmp")
    os.close(fd)
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            for f in files:
                info = zipfile.ZipInfo(f"vegbake_wind/{f.name}", date_time=(2024, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                zf.writestr(info, f.read_bytes())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return len(files)
