"""The plot process itself: ``python -m cosim.plot_child FOLDER``, started by
:class:`cosim.plot_worker.PlotWorker` (whose docstring describes the protocol).

It imports what drawing needs while the command simulates (:func:`warm_up`), then draws each
submission of :class:`~cosim.figure_jobs.FigureJob` objects it is sent, side by side in forks of
itself when asked (:func:`draw_all`), and answers with the file names or the errors.
"""
from __future__ import annotations

import os
import pickle
import shutil
import signal
import sys
from pathlib import Path

from .figure_jobs import Columns, FigureJob

#: the cyclic collector's threshold of the command line (pneumo_cli.GC_THRESHOLD): the imports
#: allocate objects that all survive
_GC_THRESHOLD = (200_000, 30, 30)


def _stop_drawing(signum, frame):
    raise SystemExit(0)


def _job_waiting(fd: int) -> bool:
    """Whether the command has sent something (a job, or EOF) on ``fd``."""
    import select

    try:
        return bool(select.select([fd], [], [], 0)[0])
    except (OSError, ValueError):  # no select on this pipe: no warm-up beyond the imports
        return True


def warm_up(waiting) -> None:
    """Before the data arrives: numpy, matplotlib, :mod:`cosim.plots` and what a first figure
    imports lazily (the Agg canvas, Pillow's formats); then, one after the other until
    ``waiting()`` says a job has come, a throw-away tracking and estimates figure of eight samples
    built (not drawn). A first figure costs twice the next one, most of it matplotlib setting up
    each artist class's property table on first use: paid here, while the command still
    simulates. Measured (CPU, best of 7): the tracking figure 0.31 s without, 0.15 s after this
    warm-up of 0.18 s; also drawing the throw-away figures (at 10 dpi) cost 0.22 s more and saved
    nothing. The real figures are the same byte for byte (tests/test_plot_worker.py)."""
    import matplotlib.backends.backend_agg  # noqa: F401
    import numpy as np
    import PIL.Image

    from . import plots

    PIL.Image.preinit()
    t = np.linspace(0.0, 1.0, 8)
    rec = Columns({"t_s": t, "ref_counts": t, "beta_counts": t, "u_dac_V": t, "dp_Pa": t, "dp_cmd_Pa": t,
                   "theta_a1": t, "theta_b1": t, "P_trace": 1.0 + t})
    for build in (lambda: plots.fig_tracking(rec, "warm-up", 0.5), lambda: plots.fig_estimates(rec, 1, "warm-up", 0.5)):
        if waiting():
            return
        build()


def _draw_each(jobs: list[FigureJob]) -> list:
    out: list[tuple[str, str | None]] = []
    for job in jobs:
        try:
            job.draw()
            out.append((job.name, None))
        except Exception as exc:  # noqa: BLE001 - reported; the command draws it again itself
            out.append((job.name, f"{type(exc).__name__}: {exc}"))
    return out


def cores() -> int:
    """Cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _fork_drawing(jobs: list[FigureJob]) -> tuple[int, int]:
    """A fork of this process drawing ``jobs``: (pid, read end of the pipe of its answers)."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the fork: draw, answer, end without this process's clean-up
        code = 1
        try:
            os.close(r)
            data = pickle.dumps(_draw_each(jobs))
            view = memoryview(data)
            while view:
                view = view[os.write(w, view):]
            code = 0
        finally:
            os._exit(code)
    os.close(w)
    return pid, r


def _collect(pid: int, r: int, jobs: list[FigureJob]) -> list:
    chunks = []
    try:
        while True:
            chunk = os.read(r, 1 << 16)
            if not chunk:
                break
            chunks.append(chunk)
    finally:
        os.close(r)
    _, status = os.waitpid(pid, 0)
    try:
        return pickle.loads(b"".join(chunks))
    except Exception:  # noqa: BLE001 - the fork died before it answered
        how = (f"killed by signal {os.WTERMSIG(status)}" if os.WIFSIGNALED(status)
               else f"exit code {os.WEXITSTATUS(status)}")
        return [(job.name, f"its drawing process ended ({how})") for job in jobs]


def draw_all(jobs: list[FigureJob], side_by_side: bool = True) -> list:
    """Every job drawn, with ``side_by_side`` in groups side by side (one per core, forks of this
    process), answers in the order of ``jobs``."""
    import threading

    forkable = side_by_side and hasattr(os, "fork") and threading.active_count() == 1
    k = min(len(jobs), cores()) if forkable else 1
    groups = [jobs[i::k] for i in range(k)]
    forks: list[tuple[int, int, list[FigureJob]]] = []
    try:
        for group in groups[1:]:
            forks.append((*_fork_drawing(group), group))
        answers = [_draw_each(groups[0])]
        while forks:
            pid, r, group = forks[0]
            answers.append(_collect(pid, r, group))
            forks.pop(0)
    finally:
        for pid, r, _group in forks:  # stopped (SIGTERM): the forks stop too
            try:
                os.kill(pid, signal.SIGTERM)
                os.waitpid(pid, 0)
                os.close(r)
            except OSError:
                pass
    out = [None] * len(jobs)
    for i, group_answers in enumerate(answers):
        for j, answer in enumerate(group_answers):
            out[i + j * k] = answer
    return out


def serve(folder: Path) -> int:
    """The child's main loop (see the module docstring); returns its exit code."""
    import gc
    import time

    times = {"started": time.time()}
    signal.signal(signal.SIGTERM, _stop_drawing)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the command decides when the drawing stops
    gc.set_threshold(*_GC_THRESHOLD)
    inp = sys.stdin.buffer
    answers = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # a library's print goes to stderr, never into the answers
    try:
        try:
            warm_up(lambda: _job_waiting(inp.fileno()))
        except Exception:  # noqa: BLE001 - only a head start: the figures are drawn all the same
            pass
        times["ready"] = time.time()
        while True:
            try:
                seq, path, side_by_side = pickle.load(inp)
            except EOFError:
                return 0
            times["received"] = time.time()
            try:
                with open(path, "rb") as fh:
                    jobs = pickle.load(fh)
                os.unlink(path)
                replies: list | str = draw_all(jobs, side_by_side)
            except Exception as exc:  # noqa: BLE001 - answered; the command draws them itself
                replies = f"{type(exc).__name__}: {exc}"
            times["answered"] = time.time()
            pickle.dump((seq, replies, times), answers)
            answers.flush()
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def main() -> None:
    """``python -m cosim.plot_child FOLDER``: :func:`serve`, then the end of the process without
    the interpreter's tear-down of matplotlib's modules (0.1-0.2 s the command would wait for;
    nothing is left unwritten: every answer is flushed, every figure written and closed)."""
    code = serve(Path(sys.argv[1]))
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


if __name__ == "__main__":
    main()
