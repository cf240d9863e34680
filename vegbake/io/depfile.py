"""Make-style dependency files (``vegbake build --depfile OUT.d``).

The format is what ``gcc -MD -MP`` writes and GNU make ``-include``s::

    out/tree.glb: trees/tree.obj trees/tree.mtl leaves/leaf.json ...
    trees/tree.mtl:
    leaves/leaf.json:

The empty rules for each prerequisite (gcc's ``-MP``) keep make working when an input is
deleted or renamed: the target is rebuilt instead of make stopping with "No rule to make
target".  Paths are written as the build was given them (relative to the directory make
runs in), escaped the way GNU make reads them (checked against GNU make 4.3 in
``tests/test_hostile_io.py``):

=====================  =======================================================
in a file name         written as
=====================  =======================================================
``$``                  ``$$``
space ``#`` ``:``      ``\\ `` ``\\#`` ``\\:``
``* ? [ ]``            ``\\*`` ... (no wildcard expansion)
``%``                  as is in a prerequisite, ``\\%`` in the empty rule of
                       one; refused in an output's name (make takes a target
                       with ``%`` for a pattern rule, escaped or not)
``\\`` before any of   doubled (``a\\ b`` -> ``a\\\\\\ b``)
these
=====================  =======================================================

Names make cannot represent in a rule (newline, carriage return, tab, ``;``, ``=``, ``|``,
``(`` and ``)`` -- archive members --, a trailing ``\\``) are refused by
:func:`check_make_name` before the build, with one line naming the file.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["depfile_text", "make_escape", "make_unescape", "check_make_name", "UNREPRESENTABLE"]

#: Characters escaped with a backslash in every make word.
_ESCAPED = " #:*?[]"
#: Characters GNU make cannot read back in a rule's target or prerequisite.
UNREPRESENTABLE = "\n\r\t;=|()"


def check_make_name(path, *, target: bool = False) -> str | None:
    """Why ``path`` cannot be a make word (the offending character, described), or None.

    ``target``: the path is a rule's target (an output), where ``%`` is refused too."""
    s = Path(path).as_posix()
    if target and "%" in s:
        return "'%' (make reads a target with % as a pattern rule)"
    for c in UNREPRESENTABLE:
        if c in s:
            return {"\n": "a newline", "\r": "a carriage return", "\t": "a tab"}.get(c, repr(c))
    if s.endswith("\\"):
        return "a trailing backslash"
    return None


def make_escape(path, *, target: bool = False) -> str:
    """A path as a make word (see the module docstring); ``target``: the word is a rule's
    target (``%`` escaped; use :func:`depfile_text`, which refuses it in outputs).

    Raises
    ------
    ValueError
        The name holds a character make cannot represent (:func:`check_make_name`).
    """
    bad = check_make_name(path)
    if bad is not None:
        raise ValueError(f"a make depfile cannot name a file with {bad}")
    s = Path(path).as_posix()
    special = _ESCAPED + ("%" if target else "")
    out, i, n = [], 0, len(s)
    while i < n:
        c = s[i]
        if c == "\\":
            j = i
            while j < n and s[j] == "\\":
                j += 1
            # backslashes before an escaped character are doubled, others are literal
            out.append("\\" * ((j - i) * (2 if j < n and s[j] in special else 1)))
            i = j
            continue
        out.append("$$" if c == "$" else "\\" + c if c in special else c)
        i += 1
    return "".join(out)


def make_unescape(word: str) -> str:
    """The file name of a make word :func:`make_escape` wrote (for recognising depfiles)."""
    out, i, n = [], 0, len(word)
    special = _ESCAPED + "%"
    while i < n:
        c = word[i]
        if c == "\\":
            j = i
            while j < n and word[j] == "\\":
                j += 1
            k = j - i
            if j < n and word[j] in special:
                out.append("\\" * (k // 2))
                if k % 2:
                    out.append(word[j])
                    j += 1
            else:
                out.append("\\" * k)
            i = j
            continue
        if c == "$" and word[i + 1:i + 2] == "$":
            out.append("$")
            i += 2
            continue
        out.append(c)
        i += 1
    return "".join(out)


def depfile_text(targets, prerequisites) -> str:
    """The depfile of ``targets`` (one or more outputs) built from ``prerequisites``.

    Raises
    ------
    ValueError
        A name make cannot represent (:func:`check_make_name`).
    """
    targets = [targets] if isinstance(targets, (str, Path)) else list(targets)
    for t in targets:
        bad = check_make_name(t, target=True)
        if bad is not None:
            raise ValueError(f"a make depfile cannot name an output with {bad}")
    head = " ".join(make_escape(t, target=True) for t in targets) + ":"
    lines = [head + "".join(f" \\\n  {make_escape(p)}" for p in prerequisites)]
    lines += [f"{make_escape(p, target=True)}:" for p in prerequisites[1:]]
    return "\n".join(lines) + "\n"
