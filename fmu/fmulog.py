"""The FMU's own log messages, caught instead of printed to stdout.

FMPy's default logger prints every message; a plant's log belongs in the run's ``fmu.log`` and its
last error in the one-line error message. :class:`FmuLog` keeps the newest ``keep`` lines in memory
and, when given a path, appends every line to that file as it arrives.
"""
from __future__ import annotations

import collections
import os

STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]


class FmuLog:
    def __init__(self, path: str | os.PathLike | None = None, keep: int = 2000):
        self.lines: collections.deque[str] = collections.deque(maxlen=keep)
        self.count = 0
        self.last_error: str | None = None
        self._file = None
        self.path = None
        if path is not None:
            self.open(path)

    def open(self, path) -> None:
        """Append every further message to ``path`` (earlier ones in memory are written first)."""
        self.close()
        self.path = str(path)
        self._file = open(self.path, "a", encoding="utf-8", buffering=1)
        for ln in self.lines:
            self._file.write(ln + "\n")

    def add(self, instance: str, status: int, category: str, message: str) -> None:
        label = STATUS[status] if 0 <= status < len(STATUS) else str(status)
        line = f"[{label}] {instance}: {category + ': ' if category else ''}{message}".rstrip()
        self.lines.append(line)
        self.count += 1
        if status >= 3:  # error, fatal
            self.last_error = message.strip()
        if self._file is not None:
            self._file.write(line + "\n")

    def mark(self) -> int:
        """A position to ask later whether an error was logged since."""
        return self.count

    def error_since(self, mark: int) -> str | None:
        if self.count == mark:
            return None
        for ln in reversed(list(self.lines)[-(self.count - mark):]):
            if ln.startswith(("[ERROR]", "[FATAL]")):
                return ln.split("] ", 1)[1]
        return None

    def close(self) -> None:
        if self._file is not None:
            try:
                self._file.close()
            finally:
                self._file = None


def _text(b) -> str:
    if b is None:
        return ""
    if isinstance(b, bytes):
        return b.decode("utf-8", "replace")
    return str(b)


def fmi2_callbacks(log: FmuLog):
    """fmi2CallbackFunctions whose logger feeds ``log`` (variadic arguments formatted by FMPy's proxy)."""
    from ctypes import byref

    from fmpy.fmi2 import (calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)

    def logger(component, instance, status, category, message):
        log.add(_text(instance), int(status), _text(category), _text(message))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(logger)
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    try:
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(byref(cb))
    except Exception:  # noqa: BLE001 - without the proxy the format string itself is logged
        pass
    return cb


def fmi3_logger(log: FmuLog, instance: str):
    def logger(env, status, category, message):
        log.add(instance, int(status), _text(category), _text(message))

    return logger
