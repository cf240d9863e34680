"""Make-style dependency files (``vegbake build --depfile OUT.d``).

The format is what ``gcc -MD -MP`` writes and GNU make ``-include``s::

    out/tree.glb: trees/tree.obj trees/tree.mtl leaves/leaf.json ...
    trees/tree.mtl:
    leaves/leaf.json:

The empty rules for each prerequisite (gcc's ``-MP``) keep make working when an input is
deleted or renamed: the target is rebuilt instead of make stopping with "No rule to make
target".  Paths are written as the build was given them (relative to the directory make
runs in), with spaces, ``#`` and ``$`` escaped.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["depfile_text", "make_escape"]


def make_escape(path) -> str:
    """A path as a make word: ``$`` doubled, space and ``#`` backslash-escaped."""
    s = Path(path).as_posix()
    return s.replace("$", "$$").replace("#", "\\#").replace(" ", "\\ ")


def depfile_text(targets, prerequisites) -> str:
    """The depfile of ``targets`` (one or more outputs) built from ``prerequisites``."""
    targets = [targets] if isinstance(targets, (str, Path)) else list(targets)
    head = " ".join(make_escape(t) for t in targets) + ":"
    lines = [head + "".join(f" \\\n  {make_escape(p)}" for p in prerequisites)]
    lines += [f"{make_escape(p)}:" for p in prerequisites[1:]]
    return "\n".join(lines) + "\n"
