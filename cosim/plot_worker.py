"""The plot process of ``pneumo run``: the figures drawn in a second process, beside the run.

Importing matplotlib and drawing two figures is half the time a user waits for ``pneumo run
paper-fig7``, all of it after the simulation. :meth:`PlotWorker.start` starts the child right
after the command line is parsed: where it is safe (Linux, this process single-threaded:
:mod:`cosim.plot_fork`) as a fork of the command, made right after numpy's import, which it
inherits with the interpreter's start-up; else (or with ``PNEUMO_PLOT_FORK=0``) a fresh
interpreter (``python -m cosim.plot_child``). While the command sets up, the child imports
matplotlib and :mod:`cosim.plots` (:func:`cosim.plot_child.warm_up`; without the help text
matplotlib would build for every artist class, :func:`cosim.plot_child.no_property_tables`). As soon as the scenario is
loaded and the run's folder exists, before the simulation, the run sends the figures it will draw
without their data (:meth:`PlotWorker.prepare`, :func:`cosim.result_files.planned_figures`); the
child builds their frames (:class:`cosim.plots.Frame`: every artist, the lines holding
placeholders) and lays out each PNG frame (:meth:`cosim.plots.Frame.layout_steps`), one step at
a time while nothing else has come.
The run hands it the figures of its recorded columns (:class:`~cosim.figure_jobs.FigureJob`) as
soon as the simulation ends; the child fills each frame with its data (a frame the data do not
fit, such as a run that ended before the switch time, or one not built yet: the figure drawn from
scratch) and writes it, on the second core, while the command writes results.csv and
summary.json. With more than one figure and a core free the child forks itself (it is
single-threaded, and its fork inherits the imports and the frames) so that the figures are drawn
side by side; on two cores that fork is made as soon as the frames are built and lays out the
second figure's frame in turns with the child (:class:`cosim.plot_drawing._Drawer`: the pages they
share are copied during the layout rather than after the data). The files are the same byte
for byte as those drawn from scratch in the command's own process (tests/test_plot_worker.py,
tests/test_plot_frames.py).

Protocol: on the child's stdin, messages each pickled after its length (8 bytes, little endian):
``("frames", seq, jobs)``, the figures without their data; ``("figures", seq, path,
side_by_side)``, the pickled jobs in a file of a private temporary folder (a file, so that the
command never waits for a child still importing to read a pipe). The child answers on its stdout
``(seq, [(name, error or None), ...], times)`` for figures and ``(seq, [(name, "built" or
"laid out"), ...], times)`` for frames once it has made them (read only when asked,
:meth:`PlotWorker.frames_made`; ``times``: see :attr:`PlotWorker.times`). EOF on stdin ends the
child; SIGTERM stops it with its temporary files removed.

Failures never lose a figure that can be drawn: a child that cannot start, dies, or fails on a
figure has that figure drawn in the command's process (:func:`cosim.figure_jobs.draw_here`, with
a warning line naming the cause), whose error, if it fails too, is the run's error as before.
"""
from __future__ import annotations

import os
import pickle
import shutil
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from .figure_jobs import Columns, FigureJob, Pending, _Later, draw_here
from .plot_drawing import cores
from .plot_fork import await_end

#: the numerical libraries' thread pools off in the child: its numpy does no matrix work, and a
#: pool's spinning threads would compete with the command for the two cores
ONE_THREAD = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")

def _warn(text: str) -> None:
    try:
        sys.stderr.write(f"warning: {text}\n")
    except (OSError, ValueError):
        pass


class _FromWorker(Pending):
    def __init__(self, worker: PlotWorker, seq: int, jobs: list[FigureJob]):
        self._worker, self._seq, self._jobs = worker, seq, jobs

    def result(self) -> list[str]:
        replies = self._worker._reply(self._seq)
        if self._worker.aborted:
            raise RuntimeError("the plot process was stopped (abort): its figures are not drawn")
        n = len(self._jobs)
        if replies is None:  # it died: said once, by PlotWorker._failed
            return [draw_here(job) for job in self._jobs]
        if isinstance(replies, str):  # the whole submission failed in the child
            replies = [(job.name, replies) for job in self._jobs]
        errors = [r[1] for r in replies[:n]] + ["no answer"] * (n - len(replies))
        names = []
        for job, error in zip(self._jobs, errors):
            if error is not None:
                _warn(f"the plot process did not draw {job.name} ({error}); drawing it in this process")
                draw_here(job)
            names.append(job.name)
        return names


class PlotWorker:
    """The command's side of the plot process (see the module docstring): :meth:`submit` figures,
    :meth:`Pending.result` their file names; :meth:`close` when done (waits for the child),
    :meth:`abort` on an error or Ctrl-C (stops it). Also a context manager doing one or the other."""

    def __init__(self, proc: subprocess.Popen, stderr, folder: Path):
        self._proc = proc
        self._stderr = stderr          # the child's stderr, an anonymous temporary file
        self._folder = folder          # the job files
        self._seq = 0
        self._submitted = False        # figures handed over (not only frames)
        self._replies: dict[int, list] = {}
        self._jobs: dict[int, list[FigureJob]] = {}
        self._stopped = False
        #: :meth:`abort` was called: the figures submitted are not drawn
        self.aborted = False
        #: the child's clock (``time.time()``) when it started, was ready (imports done), received
        #: the frames, built, laid out and gave out each frame, received the figures, wrote each and
        #: answered: the
        #: timeline of bench/bench_process.py (one dict per answer, each holding every mark so far)
        self.times: list[dict] = []
        #: why the child draws no more (None while it does)
        self.failure: str | None = None
        #: the figures of a submission drawn side by side in forks of the child: True, False, or
        #: None (default): when a core is free (:func:`_core_free`) as they are handed over
        self.side_by_side: bool | None = None

    @classmethod
    def start(cls, fork: bool | None = None) -> PlotWorker | None:
        """Start the child; None when it cannot be started (the figures are then drawn in this
        process). ``fork``: as a fork of this process (:mod:`cosim.plot_fork`), or a fresh
        interpreter; default: a fork where it is safe (:func:`cosim.plot_fork.can_fork`)."""
        from .plot_fork import can_fork, fork_plot_process

        if fork is None:
            fork = os.environ.get("PNEUMO_PLOT_FORK", "1") != "0" and can_fork()
            if fork:
                # the fork inherits numpy's import (which this process makes anyway); unless it
                # started a thread pool (a user's OPENBLAS_NUM_THREADS), then: a fresh interpreter
                import numpy  # noqa: F401

                fork = can_fork()
        if fork:
            folder = Path(tempfile.mkdtemp(prefix="pneumo-plots-"))
            err = tempfile.TemporaryFile()
            try:
                return cls(fork_plot_process(folder, err, ONE_THREAD), err, folder)  # type: ignore[arg-type]
            except OSError:  # no fork now (a process limit): a fresh interpreter may still start
                err.close()
                shutil.rmtree(folder, ignore_errors=True)
        env = dict(os.environ, **{name: "1" for name in ONE_THREAD})
        env["PYTHONSAFEPATH"] = "1"  # not the current folder first on its path (a user's cosim/ or numpy/)
        # the child imports the cosim this process runs, wherever it was started from
        root = str(Path(__file__).resolve().parents[1])
        env["PYTHONPATH"] = os.pathsep.join([root] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
        folder = Path(tempfile.mkdtemp(prefix="pneumo-plots-"))
        err = tempfile.TemporaryFile()
        try:
            proc = subprocess.Popen([sys.executable, "-m", "cosim.plot_child", str(folder)],
                                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err, env=env,
                                    close_fds=True, start_new_session=True)  # Ctrl-C reaches the command only
        except (OSError, ValueError):
            err.close()
            shutil.rmtree(folder, ignore_errors=True)
            return None
        return cls(proc, err, folder)

    def submit(self, jobs: list[FigureJob]) -> Pending:
        """Hand ``jobs`` to the child (the recorded columns copied, see :class:`Columns`)."""
        jobs = list(jobs)
        if not jobs or self.failure is not None:
            return _Later(jobs)
        from common.atomic import atomic_write_bytes

        self._seq += 1
        seq = self._seq
        self._submitted = True
        portable = _portable_jobs(jobs)
        path = self._folder / f"{seq}.pickle"
        try:
            atomic_write_bytes(path, pickle.dumps(portable, protocol=pickle.HIGHEST_PROTOCOL))
            side = self.side_by_side if self.side_by_side is not None else _core_free(self._proc.pid)
            self._send(("figures", seq, str(path), side))
        except (OSError, ValueError, pickle.PicklingError) as exc:
            gone = isinstance(exc, BrokenPipeError) or self._proc.poll() is not None
            self._failed(self._death() if gone else f"{type(exc).__name__}: {exc}")
            return _Later(jobs)
        self._jobs[seq] = jobs
        return _FromWorker(self, seq, jobs)

    def prepare(self, frames: list[FigureJob]) -> int | None:
        """Hand the child the figures to come without their data (``frames``: jobs whose first
        argument is :class:`~cosim.figure_jobs.Expected`, :func:`cosim.result_files.planned_figures`),
        so that it builds and draws them while this process simulates; a later :meth:`submit` of
        the same figures fills them. Only a head start: nothing is lost when it fails. Returns
        the number to ask :meth:`frames_made` with (None: nothing sent)."""
        if not frames or self.failure is not None:
            return None
        self._seq += 1
        try:
            self._send(("frames", self._seq, list(frames)))
        except (OSError, ValueError, pickle.PicklingError) as exc:
            gone = isinstance(exc, BrokenPipeError) or self._proc.poll() is not None
            self._failed(self._death() if gone else f"{type(exc).__name__}: {exc}")
            return None
        return self._seq

    def frames_made(self, seq: int) -> list[tuple[str, str]] | None:
        """Waits until the child has made the frames of :meth:`prepare` ``seq`` (all of them, or
        as many as it could before figures came): (file name, "built" or "laid out") of each; None
        if the child died first. The run itself never waits for them (tests and benchmarks do)."""
        return self._reply(seq)

    def _send(self, message: tuple) -> None:
        """``message`` on the child's stdin: its pickle after its length (cosim.plot_child._Inbox)."""
        data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
        stdin = self._proc.stdin
        assert stdin is not None  # Popen(stdin=PIPE)
        stdin.write(len(data).to_bytes(8, "little") + data)
        stdin.flush()

    def _reply(self, seq: int) -> list | None:
        """The child's answer to submission ``seq`` (None if it died first)."""
        while seq not in self._replies and self.failure is None:
            try:
                got, replies, times = pickle.load(self._proc.stdout)  # type: ignore[arg-type]  # PIPE
            except (EOFError, OSError, ValueError, pickle.UnpicklingError, TypeError):
                self._failed(self._death())
                break
            self._replies[got] = replies
            self.times.append(dict(times, seq=got))
        self._jobs.pop(seq, None)
        return self._replies.pop(seq, None)

    def _death(self) -> str:
        """What the child said before it ended (the last line of its stderr), and how it ended."""
        try:
            code = self._proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            code = None
        try:
            self._stderr.seek(0)
            lines = self._stderr.read().decode(errors="replace").strip().splitlines()
        except (OSError, ValueError):
            lines = []
        how = ("it is not answering" if code is None else
               f"it was killed by signal {-code}" if code < 0 else f"it ended with exit code {code}")
        return how + (f": {lines[-1].strip()}" if lines else "")

    def _failed(self, why: str) -> None:
        if self.failure is None:
            self.failure = f"the plot process failed: {why}"
            _warn(f"{self.failure}; drawing the figures in this process")
        self._stop()

    def close(self) -> None:
        """No more figures: the child ends (EOF on its stdin) and is waited for, woken by its end
        (:func:`cosim.plot_fork.await_end`: measured 4.1-5.6 ms from EOF, most of it the kernel
        freeing the child's memory, where the polls of ``wait`` took 8.1 ms); a child never used
        is stopped at once (it may still be importing)."""
        if self.failure is None and self._submitted and not self._jobs:
            try:
                self._proc.stdin.close()  # type: ignore[union-attr]  # Popen(stdin=PIPE)
                if self._proc.poll() is None:
                    await_end(self._proc.pid, 30)
                self._proc.wait(timeout=30)
            except (OSError, ValueError, subprocess.TimeoutExpired):
                pass
        self._stop()

    def abort(self) -> None:
        """Stop the child now (an error or Ctrl-C in the run): nothing more is written, its
        temporary files are removed."""
        if self.failure is None:
            self.failure = "the plot process was stopped"
        self.aborted = True
        self._stop()

    def _stop(self) -> None:
        if self._stopped:
            return
        self._stopped = True
        proc = self._proc
        if proc.poll() is None:
            proc.terminate()  # its handler ends the drawing: atomic writes remove their temporary files
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass
        if proc.returncode != 0:  # not its own clean end (which stops its forks): they may be left
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except (OSError, AttributeError):
                pass
        proc.wait()
        for jobs in self._jobs.values():  # the temporary files of a killed write, if any
            for job in jobs:
                for stray in Path(job.path).parent.glob(f".{job.name}.*.tmp"):
                    stray.unlink(missing_ok=True)
        self._jobs.clear()
        for stream in (proc.stdin, proc.stdout, self._stderr):
            try:
                if stream is not None:
                    stream.close()
            except (OSError, ValueError):
                pass
        shutil.rmtree(self._folder, ignore_errors=True)

    def __enter__(self) -> PlotWorker:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def _portable_jobs(jobs: list[FigureJob]) -> list[FigureJob]:
    """``jobs`` with each recorder as plain columns (:func:`_portable`), one copy of a recorder
    that several jobs draw from, which the pickle then holds once: paper-fig7's two figures of
    one run, 789 kB pickled with a copy each (copied and pickled in 0.6-1.5 ms), half that."""
    copies: dict[int, object] = {}

    def portable(arg):
        if id(arg) not in copies:  # the jobs hold every arg: no id is reused meanwhile
            copies[id(arg)] = _portable(arg)
        return copies[id(arg)]

    return [FigureJob(j.func, tuple(portable(a) for a in j.args), j.path, j.kwargs) for j in jobs]


def _portable(arg):
    """A recorder as plain columns (what pickles compactly and without its file mapping)."""
    if hasattr(arg, "names") and hasattr(arg, "column") and not isinstance(arg, Columns):
        return Columns.of(arg)
    return arg


def _core_free(child: int) -> bool:
    """Whether a core is free for a second drawing process besides the child (pid ``child``): no
    process runnable right now but this one, the child and its own children, such as the drawer
    it made ahead, which may be taking its step of the layout as the data come
    (:class:`cosim.plot_drawing._Drawer`; counted, it made the two figures be drawn one after the
    other in most runs: ~0.1 s more) (``/proc/loadavg``, ``/proc/PID/stat``,
    ``/proc/PID/task/PID/children``; elsewhere: assumed). Measured on 2 cores, the two figures of paper-fig7: side by side the
    child's CPU 0.17 s and its fork's 0.16 s (so ~0.17 s of wall time with a core free), one after
    the other 0.29 s; with other work filling the cores (load 3.4) side by side took 0.26-0.46 s
    of wall time against 0.29-0.31 s (the fork's copied pages cost 0.03 s of CPU, and the second
    process waits for a core)."""
    try:
        with open("/proc/loadavg") as fh:
            running = int(fh.read().split()[3].split("/")[0])
    except (OSError, ValueError, IndexError):
        return True
    ours = [child]
    try:
        with open(f"/proc/{child}/task/{child}/children") as fh:
            ours += [int(pid) for pid in fh.read().split()]
    except (OSError, ValueError):
        pass
    for pid in ours:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                running -= fh.read().rsplit(")", 1)[1].split()[0] == "R"  # warming up, laying out: ours
        except (OSError, IndexError):
            pass
    return running - 1 <= cores() - 2
