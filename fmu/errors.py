"""Errors raised by :mod:`fmu.build` and :mod:`fmu.loader`.

Every class derives from :class:`ValueError` (bad input: a wrong file, a wrong name) or
:class:`OSError` (the environment or the FMU's binary failed), so that ``pneumo`` maps them to a
one-line message and exit code 2. Messages name the problem and the fix.
"""
from __future__ import annotations


class FmuError(Exception):
    """Base class of every FMU error (always combined with ValueError or OSError)."""


class NotAnFmuError(FmuError, ValueError):
    """The file does not exist or is not a ZIP archive."""


class CorruptFmuError(FmuError, ValueError):
    """The archive cannot be read or its modelDescription.xml is invalid."""


class MissingModelDescriptionError(CorruptFmuError):
    """The archive has no modelDescription.xml at its root."""


class UnsafeArchiveError(FmuError, ValueError):
    """The archive holds entries that would be extracted outside the target directory."""


class NoBinaryError(FmuError, OSError):
    """The FMU has no binary for this platform (and no sources we could use)."""


class UnknownVariableError(FmuError, ValueError):
    """A variable or parameter name that the FMU does not declare."""


class FmuUsageError(FmuError, ValueError):
    """An API call in the wrong order (e.g. step before setup) or with bad arguments."""


class FmuCallError(FmuError, OSError):
    """An FMU function returned an error status or produced NaN/Inf outputs."""

    def __init__(self, function: str, time: float, detail: str = ""):
        self.function = function
        self.time = time
        msg = f"FMU call {function} failed at t = {time:.9g} s"
        if detail:
            msg += f": {detail}"
        super().__init__(msg)


class FmuBuildError(FmuError, OSError):
    """Generating or compiling an FMU failed (e.g. no C compiler)."""
