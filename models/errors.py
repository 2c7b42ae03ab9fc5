"""Errors raised by the plant model for bad input.

They subclass :class:`ValueError` so that the command line reports them as one line with exit code 2.
"""


class ParameterError(ValueError):
    """A parameter is unknown, of the wrong type or outside its physical range."""


class TrimError(ValueError):
    """No steady operating point was found for the requested arm angle."""
