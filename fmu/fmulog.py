"""The FMU's own log messages, caught instead of printed to stdout.

FMPy's default logger prints every message; a plant's log belongs in the run's ``fmu.log`` and its
last error in the one-line error message. :class:`FmuLog` keeps the newest ``keep`` lines in memory
and, when given a path, appends every line to that file as it arrives.
"""
from __future__ import annotations

import collections
import os
from typing import TextIO

STATUS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]


class FmuLog:
    def __init__(self, path: str | os.PathLike | None = None, keep: int = 2000):
        self.lines: collections.deque[str] = collections.deque(maxlen=keep)
        self.count = 0
        self.last_error: str | None = None
        self._file: TextIO | None = None
        self.path: str | None = None
        if path is not None:
            self.open(path)

    def open(self, path) -> None:
        """Append every further message to ``path`` (earlier ones in memory are written first)."""
        self.close()
        self.path = str(path)
        f = self._file = open(self.path, "a", encoding="utf-8", buffering=1)
        for ln in self.lines:
            f.write(ln + "\n")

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


# FMI 2 logger lifetime
# ---------------------
# FMPy's variadic proxy (fmpy/logging) keeps the Python logger in ONE static C variable, replaced by
# every addLoggerProxy call: with a logger per instance, the static pointed at the logger of the last
# instance created, and once that instance's callbacks were garbage-collected every FMU that logged
# (another instance, or this one failing mid-run) called freed memory: SIGSEGV, typically during a
# later garbage collection. So there is one logger thunk for the whole process, never freed, and it
# dispatches on the componentEnvironment pointer, a key of :data:`_LOGS`.
_LOGS: dict[int, FmuLog] = {}
_NEXT_KEY = [1]
_THUNKS: dict = {}  # the process-wide ctypes callbacks (kept for the life of the process)


def _dispatch(component, instance, status, category, message):
    try:
        log = _LOGS.get(int(component or 0))
        if log is not None:
            log.add(_text(instance), int(status), _text(category), _text(message))
    except Exception:  # noqa: BLE001 - an exception must never cross into the FMU's C code
        pass


def _thunks():
    if not _THUNKS:
        from fmpy.fmi2 import (calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackLoggerTYPE, free)

        _THUNKS["logger"] = fmi2CallbackLoggerTYPE(_dispatch)
        _THUNKS["allocate"] = fmi2CallbackAllocateMemoryTYPE(calloc)
        _THUNKS["free"] = fmi2CallbackFreeMemoryTYPE(free)
    return _THUNKS


def fmi2_callbacks(log: FmuLog):
    """``(fmi2CallbackFunctions, key)``: callbacks whose logger feeds ``log`` (variadic arguments
    formatted by FMPy's proxy). Keep the structure until after fmi2FreeInstance (FMUs keep a
    pointer to it) and call :func:`release_fmi2_callbacks` with ``key`` then."""
    from ctypes import byref, c_void_p

    from fmpy.fmi2 import fmi2CallbackFunctions

    t = _thunks()
    key = _NEXT_KEY[0]
    _NEXT_KEY[0] += 1
    _LOGS[key] = log
    cb = fmi2CallbackFunctions()
    cb.logger = t["logger"]
    cb.allocateMemory = t["allocate"]
    cb.freeMemory = t["free"]
    cb.componentEnvironment = c_void_p(key)
    try:
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(byref(cb))  # the proxy's static now holds the process-wide thunk
    except Exception:  # noqa: BLE001 - without the proxy the format string itself is logged
        pass
    return cb, key


def release_fmi2_callbacks(key: int) -> None:
    """The instance of ``key`` is freed: its later messages (none should come) are dropped."""
    _LOGS.pop(key, None)


def fmi3_logger(log: FmuLog, instance: str):
    def logger(env, status, category, message):
        log.add(instance, int(status), _text(category), _text(message))

    return logger
