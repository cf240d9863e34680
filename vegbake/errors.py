"""The vegbake exception family.

Every error a user can cause is a :class:`VegbakeError`; the CLI turns it into
one line (``stage: file: problem; fix``) and a non-zero exit code.  Each class
also inherits the built-in exception that fits, so callers may catch either.
"""

from __future__ import annotations

__all__ = [
    "VegbakeError",
    "InputError",
    "InvalidMeshError",
    "OptionsError",
    "ExportError",
    "BakeError",
    "GPUUnavailableError",
    "OutOfMemoryError",
]


class VegbakeError(Exception):
    """Base of all vegbake errors.

    Parameters
    ----------
    message : str
        What was expected and what was found.
    stage : str, optional
        The pipeline stage that failed (``load``, ``segment``...).
    path : str, optional
        The file the problem is in.
    fix : str, optional
        How the user can fix it.
    """

    exit_code = 2

    def __init__(self, message: str, *, stage: str = "", path: str = "", fix: str = ""):
        self.message = message
        self.stage = stage
        self.path = str(path) if path else ""
        self.fix = fix
        super().__init__(self.one_line())

    def one_line(self) -> str:
        """The message as one line: ``stage: path: message; fix``."""
        parts = []
        if self.stage:
            parts.append(f"{self.stage}:")
        if self.path:
            parts.append(f"{self.path}:")
        parts.append(self.message)
        line = " ".join(parts)
        if self.fix:
            line += f"; {self.fix}"
        return " ".join(line.split())


class InputError(VegbakeError, OSError):
    """A file is missing, unreadable or not in a supported format."""


class InvalidMeshError(VegbakeError, ValueError):
    """The mesh content is unusable (empty, non-finite, out-of-range indices...)."""


class OptionsError(VegbakeError, ValueError):
    """An option or config file value is invalid."""


class ExportError(VegbakeError, OSError):
    """Writing the output failed."""


class BakeError(VegbakeError, ValueError):
    """A lighting bake got inputs it cannot work with."""


class GPUUnavailableError(VegbakeError, RuntimeError):
    """No wgpu adapter could be found (viewer, GPU tests)."""


class OutOfMemoryError(VegbakeError, MemoryError):
    """A stage could not allocate what the input and options need (the message says which
    stage and what; the fix names the option that sizes that stage)."""
