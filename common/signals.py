"""Ctrl-C and SIGTERM for the command line: the first stops the work, later ones never interrupt
the clean-up.

The first SIGINT raises :class:`KeyboardInterrupt` and the first SIGTERM :class:`Terminated` (a
KeyboardInterrupt), so that a run ends through its normal interrupt path and keeps its partial
results. A second signal is counted but raises nothing: it arrives while the partial results
are being written or the workers stopped, where an exception would lose them or print a
chained traceback; code that can stop sooner on it polls :func:`count` (a child process is
killed at once). A third signal ends the process at once (exit 130 or 143), for a clean-up that
hangs.
"""
from __future__ import annotations

import os
import signal
import sys
from contextlib import contextmanager

EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that runs keep their partial results and clean up."""


_received: list[int] = []


def count() -> int:
    """Signals received since :func:`handling` began."""
    return len(_received)


def first() -> int | None:
    """The first signal received (``signal.SIGINT`` or ``signal.SIGTERM``), or None."""
    return _received[0] if _received else None


def _handler(signum, frame):
    _received.append(signum)
    n = len(_received)
    if n == 1:
        raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()
    if n >= 3:
        try:
            os.write(2, b"pneumo: stopped at once on the third signal\n")
        except OSError:
            pass
        os._exit(EXIT_TERMINATED if _received[0] == signal.SIGTERM else EXIT_INTERRUPTED)


def _startup_handler(signum, frame):
    try:
        os.write(2, b"pneumo: interrupted\n")
    except OSError:
        pass
    os._exit(EXIT_INTERRUPTED)


def quiet_startup() -> None:
    """Ctrl-C while the command line is still importing (before :func:`handling`): one line and
    exit 130 at once, not a traceback of the import (nothing is written yet, nothing to clean up)."""
    try:
        if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
            signal.signal(signal.SIGINT, _startup_handler)
    except (ValueError, OSError):
        pass


@contextmanager
def handling():
    """Install the handlers for SIGINT and SIGTERM for the block (main thread only; elsewhere a
    no-op) and restore the previous ones after it. A signal the process was started with ignored
    (``nohup``, a background job of a script) stays ignored."""
    _received.clear()
    old = {}
    for s in (signal.SIGINT, signal.SIGTERM):
        try:
            if signal.getsignal(s) is not signal.SIG_IGN:
                old[s] = signal.signal(s, _handler)
        except (ValueError, OSError):  # not the main thread
            pass
    try:
        yield
    finally:
        for s, h in old.items():
            try:
                signal.signal(s, h)
            except (ValueError, OSError):
                pass


@contextmanager
def blocked(*sigs):
    """Block ``sigs`` (default SIGINT) for the block: processes started inside inherit the mask and
    never see them; a signal that arrives meanwhile is delivered when the block ends."""
    sigs = sigs or (signal.SIGINT,)
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def stderr_line(text: str) -> None:
    """One line on stderr, ignoring a closed stderr."""
    try:
        print(text, file=sys.stderr)
    except (OSError, ValueError):
        pass
