"""stderr holds vegbake's own lines only: the whole CLI under ``python -W error``.

``-W error`` turns any Python warning (numpy RuntimeWarnings, DeprecationWarnings, the
ColourUsageWarning colour-science raises on import without matplotlib) into a failure, so a
clean exit proves the CLI raises none.  matplotlib is hidden from the process to reproduce
a user's install without the bench extra.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

NO_MATPLOTLIB = r"""
import sys
class _Block:
    def find_spec(self, name, path=None, target=None):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError("matplotlib hidden by the test")
sys.meta_path.insert(0, _Block())
from vegbake.cli import main
main(sys.argv[1:])
"""


def run(*args, cwd):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("PYTHONWARNINGS", None)
    return subprocess.run([sys.executable, "-W", "error", "-c", NO_MATPLOTLIB, *map(str, args)],
                          cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def own_lines_only(stderr: str):
    for line in stderr.splitlines():
        assert "Warning" not in line and "Traceback" not in line, stderr
        assert line.split(":")[0] in ("vegbake", "load", "hierarchy", "wind", "leaf", "bark", "ao",
                                      "segment", "export", "inspect", "build", "view"), line


def test_whole_cli_under_w_error_without_matplotlib(tmp_path):
    r = run("example", tmp_path / "t.obj", "--preset", "small", "-q", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = run("build", tmp_path / "t.obj", "-o", tmp_path / "t.glb", "--leaf-size", "32",
            "--ao-rays", "4", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "matplotlib" not in r.stderr.lower() and "colour" not in r.stderr.lower()
    own_lines_only(r.stderr)
    r = run("inspect", tmp_path / "t.glb", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    own_lines_only(r.stderr)
    # extreme values: a one-line error, not a numpy RuntimeWarning
    (tmp_path / "big.obj").write_text("o Trunk\nv 0 0 0\nv 1e30 0 0\nv 0 1e30 0\nf 1 2 3\n")
    r = run("build", tmp_path / "big.obj", "--scale", "1e10", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    own_lines_only(r.stderr)
    # a click usage error: one line
    r = run("build", "--no-such-option", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.startswith("vegbake: error: ") and \
        r.stderr.count("\n") == 1, r.stderr


def test_python_warnings_are_counted_not_printed(capsys):
    """Without -W, a warning raised inside a command becomes one counted vegbake line."""
    import warnings

    import click

    from vegbake.cli import COMMANDS, main

    @click.command("warny")
    def warny():
        for _ in range(3):
            warnings.warn("something odd", RuntimeWarning)

    import vegbake.cli as cli_mod

    sys.modules["_warny"] = type(sys)("_warny")
    sys.modules["_warny"].warny = warny
    COMMANDS["warny"] = "_warny:warny"
    saved = list(sys.warnoptions)
    sys.warnoptions.clear()
    try:
        try:
            main(["warny"])
        except SystemExit as exc:
            assert exc.code == 0
    finally:
        sys.warnoptions[:] = saved
        del COMMANDS["warny"]
    err = capsys.readouterr().err
    assert err.strip() == "vegbake: warning: RuntimeWarning: something odd (3x)", err
    assert cli_mod  # imported for the registry


def test_progress_bars_for_every_long_stage(tmp_path, monkeypatch, capsys):
    """A bar with ETA for hierarchy, leaf (HL2), AO and export when stderr is a terminal
    (forced here with VEGBAKE_PROGRESS=1); nothing under -q."""
    from vegbake.cli import main
    from vegbake.examples import write_example

    obj, _ = write_example(tmp_path / "t.obj", "small", 0)
    monkeypatch.setenv("VEGBAKE_PROGRESS", "1")
    for quiet in (False, True):
        # --no-cache: a leaf set read from the bake cache takes no time and draws no bar
        args = ["build", str(obj), "-o", str(tmp_path / "t.glb"), "--leaf-size", "32",
                "--ao-rays", "4", "--no-cache"] + (["-q"] if quiet else [])
        try:
            main(args)
        except SystemExit as exc:
            assert exc.code == 0
        err = capsys.readouterr().err
        for stage in ("hierarchy", "leaf", "ao", "export"):
            drawn = any(ln.startswith(f"{stage}:") and "%|" in ln
                        for ln in err.replace("\r", "\n").splitlines())
            assert drawn != quiet, (stage, quiet, err[-500:])


def test_c_library_lines_on_fd2_are_kept_off_stderr(capfd):
    """What C code writes to fd 2 inside quiet_c_stderr (libpng's "iCCP: known incorrect
    sRGB profile", the Vulkan loader's XDG_RUNTIME_DIR notice) is collected, not printed."""
    from vegbake.quiet import quiet_c_stderr

    lines = []
    with quiet_c_stderr(lines):
        os.write(2, b"libpng warning: iCCP: known incorrect sRGB profile\n")
    assert lines == ["libpng warning: iCCP: known incorrect sRGB profile"]
    os.write(2, b"after\n")
    assert capfd.readouterr().err == "after\n"


def test_out_of_memory_is_one_line(capsys):
    """A MemoryError (sizes past the machine) is one vegbake: error: line, exit 2."""
    import click

    from vegbake.cli import COMMANDS, main

    @click.command("oom")
    def oom():
        raise MemoryError("Unable to allocate 48.3 GiB for an array")

    sys.modules["_oom"] = type(sys)("_oom")
    sys.modules["_oom"].oom = oom
    COMMANDS["oom"] = "_oom:oom"
    try:
        try:
            main(["oom"])
        except SystemExit as exc:
            assert exc.code == 2
    finally:
        del COMMANDS["oom"]
    err = capsys.readouterr().err
    # the command is named, and the fix points at its own --help (#18: no fix for another stage)
    assert err.count("\n") == 1 and err.startswith("vegbake: error: oom: out of memory (Unable"), err
    assert "'vegbake oom --help'" in err, err
