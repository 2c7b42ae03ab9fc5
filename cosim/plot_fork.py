"""The plot process started as a fork of the command (:func:`fork_plot_process`): what
:meth:`cosim.plot_worker.PlotWorker.start` does where it can, instead of a fresh interpreter.

The fork needs no interpreter start-up and inherits what the command has imported (numpy, when
the command imports it first), so its imports are done sooner, and it has the time to make the
run's figure frames before the simulation ends. It is taken only where it is safe: POSIX ``fork``
on Linux, and this process single-threaded (no Python thread, no native one such as a BLAS pool:
``/proc/self/task``), since a fork holds copies of the other threads' locks but not the threads.
The child never returns into the command: it leaves through ``os._exit`` (no ``atexit``, no
``finally`` of the command's frames), in a session of its own (Ctrl-C reaches the command only),
with the command's signal mask and handlers undone, stdin and stdout pipes to the command and
its stderr the file the command reads the cause of a death from.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path


def can_fork() -> bool:
    """Whether this process may fork its plot process (see the module docstring)."""
    import threading

    if not hasattr(os, "fork") or not sys.platform.startswith("linux") or threading.active_count() != 1:
        return False
    try:
        return len(os.listdir("/proc/self/task")) == 1
    except OSError:
        return False


class Forked:
    """The command's handle of the forked child, with the part of :class:`subprocess.Popen`'s
    interface :class:`cosim.plot_worker.PlotWorker` uses (``pid``, ``stdin``, ``stdout``,
    ``poll``, ``wait``, ``terminate``, ``kill``, ``returncode``)."""

    def __init__(self, pid: int, stdin: int, stdout: int):
        self.pid = pid
        self.stdin = os.fdopen(stdin, "wb")
        self.stdout = os.fdopen(stdout, "rb")
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:  # reaped elsewhere: its end is not known
                self.returncode = 1
                return self.returncode
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if self.poll() is None:
            await_end(self.pid, timeout)
        end = None if timeout is None else time.monotonic() + timeout
        delay = 0.0005
        while self.poll() is None:
            if end is not None and time.monotonic() >= end:
                raise subprocess.TimeoutExpired("plot process", timeout or 0.0)
            time.sleep(delay)
            delay = min(delay * 2, 0.02)
        assert self.returncode is not None
        return self.returncode

    def _signal(self, sig: int) -> None:
        if self.poll() is None:
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def terminate(self) -> None:
        self._signal(signal.SIGTERM)

    def kill(self) -> None:
        self._signal(signal.SIGKILL)


def await_end(pid: int, timeout: float | None) -> None:
    """Block until the child ``pid`` (of this process, not yet waited for) ends or ``timeout``
    seconds pass, woken by its end itself (a pidfd, Linux 5.3+), where the polls of a ``wait``
    (sleeps doubling from 0.5 ms) come up to twice as late as the end: the command waits for the
    plot process's end after its last answer. Returns at once where there is no pidfd; the
    caller's own wait then does it."""
    import select

    try:
        fd = os.pidfd_open(pid)  # Linux only: AttributeError elsewhere
    except (AttributeError, OSError):
        return
    try:
        select.select([fd], [], [], timeout)
    except (OSError, ValueError):
        pass
    finally:
        os.close(fd)


def fork_plot_process(folder: Path, stderr, one_thread: tuple[str, ...]) -> Forked:
    """Fork the plot process (``cosim.plot_child.serve(folder)``); ``stderr``: the file its stderr
    goes to; ``one_thread``: environment variables set to 1 in it (numerical thread pools).
    Raises OSError when it cannot fork."""
    to_child = os.pipe()
    from_child = os.pipe()
    for stream in (sys.stdout, sys.stderr):  # nothing the command buffered is written twice
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass
    try:
        pid = os.fork()
    except OSError:
        for fd in (*to_child, *from_child):
            os.close(fd)
        raise
    if pid == 0:  # the child: never returns
        code = 1
        try:
            os.setsid()
            _undo_signals()
            os.dup2(to_child[0], 0)
            os.dup2(from_child[1], 1)
            os.dup2(stderr.fileno(), 2)
            for fd in (*to_child, *from_child):
                os.close(fd)
            # its folder held open: what names the fork among the processes (/proc/PID/fd), as a
            # fresh child's command line does
            os.open(folder, os.O_RDONLY)
            os.environ.update({name: "1" for name in one_thread})
            from .plot_child import serve

            code = serve(folder)
        except SystemExit as stop:  # SIGTERM (plot_child._stop_drawing): its clean end
            code = stop.code if isinstance(stop.code, int) else 0
        except BaseException:  # noqa: BLE001 - said on its stderr; the command draws the figures
            try:
                import traceback

                traceback.print_exc()
            except BaseException:  # noqa: BLE001
                pass
        finally:
            for stream in (sys.stdout, sys.stderr):
                try:
                    stream.flush()
                except BaseException:  # noqa: BLE001
                    pass
            os._exit(code)
    os.close(to_child[0])
    os.close(from_child[1])
    return Forked(pid, to_child[1], from_child[0])


def _undo_signals() -> None:
    """The command's signal mask and handlers not inherited (its serve sets its own)."""
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_SETMASK, [])
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT):
        try:
            signal.signal(sig, signal.SIG_IGN if sig == signal.SIGINT else signal.SIG_DFL)
        except (ValueError, OSError):
            pass
    try:
        signal.set_wakeup_fd(-1)
    except (ValueError, OSError):
        pass
