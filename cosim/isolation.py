"""A run's plant in a child process: a crashing or hanging third-party FMU cannot take the tool with it.

The FMU's C code runs in the same process as whatever calls it. A ``doStep`` that segfaults,
aborts or calls ``_exit`` ends that process with no Python code running, and one that blocks in C
never returns to the interpreter, so neither Ctrl-C nor SIGTERM can stop it. :func:`run_master`
therefore runs the whole master (:class:`~cosim.master.Master`: plant, controller, recording) in a
fresh interpreter (``python -m cosim.isolation``) when the plant is a third-party FMU or a time
limit is set (``isolate = "auto"``), and watches it:

* The child records its rows into a file-backed array (``numpy.memmap``) that the parent reads
  back whatever happens: a killed child loses no recorded row, and nothing is copied while it runs.
* A child that dies before it reports its result is a ``fault`` with the signal or exit code named,
  its results kept up to the last recorded controller instant.
* ``timeout``: past the wall-clock limit the child gets SIGTERM (it ends its run as if
  interrupted and reports), and SIGKILL :data:`GRACE_S` later if it does not (blocked in C).
  The run is a ``fault`` "timeout: ...".
* Ctrl-C / SIGTERM to the parent: the child (in its own session, so the terminal's Ctrl-C reaches
  the parent only) gets SIGTERM, and SIGKILL on a second signal or after :data:`GRACE_S`.
* The child's temporary files (the extracted FMU, the row file) live in a private folder that the
  parent removes on every exit path; the child is killed with the parent (``PR_SET_PDEATHSIG``).

The child starts from a new interpreter rather than a fork, so that it is safe to start from a
threaded process (a Dask worker) and from a daemonic one (which ``multiprocessing`` refuses).

``subprocess`` and ``multiprocessing.connection`` are imported when a child is started: a run
whose plant stays in this process (``pneumo run paper-fig7``) does not pay their ~7 ms of import.
"""
from __future__ import annotations

import ctypes
import json
import math
import os
import pickle
import shutil
import signal
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from common import signals

from .recorder import Recorder

if TYPE_CHECKING:
    from .result import RunResult

#: seconds a child has to end its run after SIGTERM before it is killed
GRACE_S = 2.0
#: poll interval of the parent [s] (how late a timeout or a dead child is noticed)
POLL_S = 0.05
ISOLATE_CHOICES = ("auto", "always", "never")
_HEADER = 8  # int64 words before the rows: n rows filled, columns, capacity


def use_child(sc, isolate: str = "auto", timeout: float | None = None) -> bool:
    """Whether the run of ``sc`` goes to a child process (see the module docstring)."""
    if isolate not in ISOLATE_CHOICES:
        raise ValueError(f"--isolate {isolate!r}: give one of {', '.join(ISOLATE_CHOICES)}")
    if timeout is not None and not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and timeout > 0):
        raise ValueError(f"--timeout {timeout!r}: give a positive number of seconds")
    if isolate == "never":
        if timeout is not None:
            raise ValueError("--timeout needs the plant in a child process (only a child process can be stopped "
                             "while an FMU blocks in its C code): drop --isolate never")
        return False
    return isolate == "always" or timeout is not None or sc.plant.kind == "fmu"


def run_master(sc, fmu_log=None, progress: bool = False, profile: bool = False, isolate: str = "auto",
               timeout: float | None = None, plant_cache: dict | None = None,
               radii_later: bool = False) -> RunResult:
    """Run ``sc`` in this process or in a child (:func:`use_child`); returns the
    :class:`~cosim.master.RunResult`. Set-up errors are raised as in-process (ValueError ...).
    ``radii_later``: :meth:`cosim.master.Master.run`'s, in this process (a child's recorder has
    every row's radii as it records it)."""
    timeout = timeout if timeout is not None else getattr(sc, "timeout", None)
    if not use_child(sc, isolate, timeout):
        from .master import Master

        return Master(sc, fmu_log=fmu_log, plant_cache=plant_cache).setup().run(progress=progress, profile=profile,
                                                                                radii_later=radii_later)
    return _Child(sc, fmu_log, progress, profile, timeout).run()


# ------------------------------------------------------------------------------------------ parent
def _signal_name(rc: int) -> str:
    try:
        return signal.Signals(-rc).name
    except ValueError:
        return f"signal {-rc}"


def _tail(path, n: int = 20) -> list[str] | None:
    if path is None:
        return None
    try:
        return Path(path).read_text(errors="replace").splitlines()[-n:]
    except OSError:
        return None


_LIVE: dict[int, tuple] = {}  # pid -> (Popen, its temporary folder): the children of this process
_LIVE_LOCK = threading.Lock()


def stop_all() -> int:
    """Kill this process's plant children and remove their folders (a sweep worker being shut down
    after Ctrl-C: its task thread never gets to clean up). Returns how many were running."""
    import subprocess
    with _LIVE_LOCK:
        live = list(_LIVE.values())
    for proc, tmp in live:
        _send(proc, signal.SIGKILL)
        try:
            proc.wait(timeout=5)
        except (subprocess.TimeoutExpired, OSError):
            pass
        shutil.rmtree(tmp, ignore_errors=True)
    return len(live)


class _Child:
    def __init__(self, sc, fmu_log, progress, profile, timeout):
        self.sc, self.fmu_log, self.progress, self.profile, self.timeout = sc, fmu_log, progress, profile, timeout

    def run(self):
        tmp = Path(tempfile.mkdtemp(prefix="pneumo_child_"))
        try:
            return self._run(tmp)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)

    def _start(self, tmp: Path):
        import subprocess
        from multiprocessing.connection import Connection

        rows = tmp / "rows.f64"
        r, w = os.pipe()
        root = str(Path(__file__).resolve().parents[1])
        env = dict(os.environ, TMPDIR=str(tmp), PYTHONPATH=os.pathsep.join(
            [root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
        try:
            proc = subprocess.Popen([sys.executable, "-m", "cosim.isolation", str(w)], stdin=subprocess.PIPE,
                                    pass_fds=(w,), start_new_session=True, env=env, cwd=os.getcwd())
        except BaseException:
            os.close(r)
            raise
        finally:
            os.close(w)
        with _LIVE_LOCK:
            _LIVE[proc.pid] = (proc, tmp)
        conn = Connection(r, writable=False)
        job = {"scenario": self.sc, "fmu_log": str(self.fmu_log) if self.fmu_log else None, "rows": str(rows),
               "progress": self.progress, "profile": self.profile}
        assert proc.stdin is not None  # stdin=PIPE
        try:
            proc.stdin.write(pickle.dumps(job))
            proc.stdin.close()
        except BrokenPipeError:
            pass  # the child died at once: reported below from its exit code
        return proc, conn, rows

    def _run(self, tmp: Path):
        import subprocess

        t0 = time.monotonic()
        proc, conn, rows = self._start(tmp)
        setup = done = error = None
        esc = _Escalation(self.timeout, t0)
        try:
            while True:
                try:
                    if conn.poll(POLL_S):
                        try:
                            msg = conn.recv()
                        except (EOFError, OSError):
                            break  # the child closed its end: it has exited
                        if msg[0] == "setup":
                            setup = msg[1]
                        elif msg[0] == "done":
                            done = msg[1]
                            break
                        elif msg[0] == "error":
                            error = msg[1:]
                            break
                    elif proc.poll() is not None:
                        if not conn.poll(0):
                            break
                    esc.tick(proc)
                except KeyboardInterrupt:
                    esc.interrupt(proc)
        finally:
            if proc.poll() is None:
                try:
                    # reported (or closed its end: exiting): let it finish, so that its own exit status is read
                    proc.wait(timeout=GRACE_S if done is not None or error is not None else 1.0)
                except (subprocess.TimeoutExpired, KeyboardInterrupt):
                    _send(proc, signal.SIGKILL)
            # the second signal during this wait must not leave a live child
            _wait_uninterrupted(proc)
            with _LIVE_LOCK:
                _LIVE.pop(proc.pid, None)
            conn.close()
        wall = time.monotonic() - t0
        if error is not None:
            if esc.stop == "interrupt":
                raise KeyboardInterrupt
            kind, message = error
            raise (ValueError if kind == "ValueError" else OSError if kind == "OSError" else RuntimeError)(message)
        if setup is None and done is None:
            if esc.stop == "interrupt":
                raise KeyboardInterrupt
            if esc.stop == "timeout":
                raise ValueError(f"plant set-up failed: timeout: the set-up took longer than {self.timeout:g} s")
            raise ValueError(f"plant set-up failed: {self._death(proc.returncode)}")
        rec = _read_rows(rows, self.sc)
        if done is not None:
            res = done.replace(recorder=rec)
            if esc.stop == "timeout" and res.status in ("interrupted", "ok"):
                res = res.replace(status="fault", message=self._timeout_message(res.sim_time), fault_time=res.sim_time)
            return res
        from .result import Design, Offline, PlantInfo, Profile, RunResult, RunStatus

        t_last = float(rec.data[rec.n - 1, 0]) if rec.n else 0.0
        status: RunStatus
        if esc.stop == "interrupt":
            status, message = "interrupted", "interrupted by the user (the plant process was stopped)"
        elif esc.stop == "timeout":
            status, message = "fault", self._timeout_message(t_last)
        else:
            status, message = "fault", f"{self._death(proc.returncode)} after t = {t_last:.4g} s"
        got = setup or {}   # set up, then died or stopped: what the set-up reported
        return RunResult(self.sc, rec, status, message, t_last, wall, t_last, Profile(), {},
                         cast(Design, got.get("design", {})), self.sc.nyquist_warnings(), Offline(),
                         cast(PlantInfo, got.get("plant_info", {})), [], _tail(self.fmu_log))

    def _timeout_message(self, t: float) -> str:
        return (f"timeout: the run took more than {self.timeout:g} s of wall-clock time and was stopped at "
                f"t = {t:.4g} s of simulated time")

    def _death(self, rc) -> str:
        log = " (see fmu.log)" if self.fmu_log else ""
        if rc is not None and rc < 0:
            return f"the plant process died with {_signal_name(rc)}: the FMU crashed in its own code{log}"
        return f"the plant process exited with code {rc} without a result: the FMU ended the process{log}"


class _Escalation:
    """How the parent stops a child: a time limit or the first signal sends SIGTERM; SIGKILL follows
    after :data:`GRACE_S` or at a further signal. ``stop`` says why: ``"timeout"`` or ``"interrupt"``."""

    def __init__(self, timeout: float | None, t0: float):
        self.timeout, self.t0, self.n_signals = timeout, t0, signals.count()
        self.stop: str | None = None
        self.stop_at: float | None = None

    def tick(self, proc) -> None:
        now = time.monotonic()
        if self.stop is None and self.timeout is not None and now - self.t0 > self.timeout:
            self.stop, self.stop_at = "timeout", now
            _send(proc, signal.SIGTERM)
        if self.stop_at is not None and (now - self.stop_at > GRACE_S or signals.count() > self.n_signals + 1):
            _send(proc, signal.SIGKILL)

    def interrupt(self, proc) -> None:
        if self.stop_at is None or self.stop == "timeout":
            self.stop, self.stop_at = "interrupt", time.monotonic()
            _send(proc, signal.SIGTERM)
        else:
            _send(proc, signal.SIGKILL)


def _send(proc, sig) -> None:
    try:
        proc.send_signal(sig)
    except (ProcessLookupError, OSError):
        pass


def _wait_uninterrupted(proc) -> None:
    while True:
        try:
            proc.wait()
            return
        except KeyboardInterrupt:
            _send(proc, signal.SIGKILL)


def _read_rows(path: Path, sc):
    """The rows the child recorded, as a :class:`~cosim.recorder.Recorder` (empty if none)."""
    from .run_record import run_columns

    cols, _ = run_columns(sc.controller)
    rec = Recorder(cols, 1)
    try:
        head = np.fromfile(path, dtype=np.int64, count=_HEADER)
    except (OSError, ValueError):
        return rec
    if len(head) < 3 or head[1] != len(cols):
        return rec
    n, ncol, cap = (int(x) for x in head[:3])
    mm = np.memmap(path, dtype=np.float64, mode="r", offset=_HEADER * 8, shape=(cap, ncol))
    rec.data = np.array(mm[:n]) if n else rec.data
    rec.n = n
    del mm
    return rec


# ----------------------------------------------------------------------- a command in a child process
#: set in a command run by :func:`run_command_isolated`: the file its rows go to
ROWS_ENV = "PNEUMO_ISOLATED_ROWS"


def rows_buffer(shape: tuple[int, int], header: list[str], t0: float, h: float):
    """The ``(rows, columns)`` array an open-loop command fills row by row (``Y[k] = ...``).

    In-process a plain ``numpy.empty``; in a child of :func:`run_command_isolated` the rows live in
    the file the parent reads back after a crash, with the CSV header and the time grid
    ``t0 + k h`` of row ``k``."""
    path = os.environ.get(ROWS_ENV)
    if not path:
        return np.empty(shape)
    Path(path + ".json").write_text(json.dumps({"header": header, "t0": t0, "h": h}))
    return _CountedRows(path, shape)


class _CountedRows:
    """Rows in a file-backed array; the header word counts the rows filled from the top."""

    def __init__(self, path, shape):
        rows, cols = shape
        self._head = np.memmap(path, dtype=np.int64, mode="w+", shape=(_HEADER + rows * cols,))
        self._head[:3] = (0, cols, rows)
        self.data = np.memmap(path, dtype=np.float64, mode="r+", offset=_HEADER * 8, shape=shape)

    def __setitem__(self, k, row):
        self.data[k] = row
        if k + 1 > self._head[0]:
            self._head[0] = k + 1

    def __getitem__(self, k):
        return self.data[k]

    def __len__(self):
        return len(self.data)


def _strip_options(argv: list[str]) -> list[str]:
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a in ("--isolate", "--timeout"):
            skip = True
        elif not a.startswith(("--isolate=", "--timeout=")):
            out.append(a)
    return out


def run_command_isolated(argv: list[str], out, timeout: float | None, name: str) -> int:
    """Run the command line ``argv`` (``pneumo ARGV --isolate never``) in a child process and watch it.

    The child reports its own results and errors (its exit code is returned); when it dies by a
    signal, passes ``timeout`` or is stopped by Ctrl-C / SIGTERM, the rows it recorded through
    :func:`rows_buffer` are written to ``out`` (CSV, atomically) and one line says what happened:
    exit 1 for a crash or a timeout, 130 / 143 for an interrupt."""
    import subprocess

    from common.atomic import atomic_write_text

    tmp = Path(tempfile.mkdtemp(prefix="pneumo_child_"))
    rows = tmp / "rows.f64"
    root = str(Path(__file__).resolve().parents[1])
    env = dict(os.environ, TMPDIR=str(tmp), **{ROWS_ENV: str(rows)}, PYTHONPATH=os.pathsep.join(
        [root] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    t0 = time.monotonic()
    esc = _Escalation(timeout, t0)
    try:
        # the child's output is passed on through this process's sys.stdout / sys.stderr when it ends
        with open(tmp / "stdout", "wb") as fo, open(tmp / "stderr", "wb") as fe:
            proc = subprocess.Popen([sys.executable, "-m", "pneumo_cli.cli", *_strip_options(argv), "--isolate", "never"],
                                    start_new_session=True, env=env, stdout=fo, stderr=fe)
        try:
            while proc.poll() is None:
                try:
                    time.sleep(POLL_S)
                    esc.tick(proc)
                except KeyboardInterrupt:
                    esc.interrupt(proc)
        finally:
            if proc.poll() is None:
                _send(proc, signal.SIGKILL)
            _wait_uninterrupted(proc)
            _relay(tmp / "stdout", sys.stdout)
            # once stopped here, this process says what happened (the child's own "interrupted" is dropped)
            _relay(tmp / "stderr", sys.stderr, drop="pneumo " if esc.stop else None)
        rc = proc.returncode
        if esc.stop is None and rc >= 0:
            return rc
        kept = _write_partial(rows, out, atomic_write_text)
        where = f"; the {kept} rows recorded so far are in {out}" if kept else "; nothing was recorded"
        if esc.stop == "interrupt":
            signals.stderr_line(f"pneumo {name}: interrupted{where}")
            return signals.EXIT_TERMINATED if signals.first() == signal.SIGTERM else signals.EXIT_INTERRUPTED
        if esc.stop == "timeout":
            signals.stderr_line(f"pneumo {name}: fault: timeout: stopped after {timeout:g} s of wall-clock time{where}")
        else:
            signals.stderr_line(f"pneumo {name}: fault: the FMU's process died with {_signal_name(rc)}: the FMU "
                                f"crashed in its own code{where}")
        return 1
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _relay(path: Path, stream, drop: str | None = None) -> None:
    try:
        text = path.read_text(errors="replace")
        if drop:
            text = "".join(ln for ln in text.splitlines(True) if not ln.startswith(drop))
        if text:
            stream.write(text)
            stream.flush()
    except (OSError, ValueError):
        pass


def _write_partial(rows: Path, out, write) -> int:
    try:
        meta = json.loads(Path(str(rows) + ".json").read_text())
        head = np.fromfile(rows, dtype=np.int64, count=_HEADER)
    except (OSError, ValueError):
        return 0
    n, ncol, cap = (int(x) for x in head[:3])
    if n < 1:
        return 0
    mm = np.memmap(rows, dtype=np.float64, mode="r", offset=_HEADER * 8, shape=(cap, ncol))
    lines = [",".join(meta["header"])]
    for k in range(n):
        lines.append(repr(float(meta["t0"] + k * meta["h"])) + "," + ",".join(repr(float(y)) for y in mm[k]))
    del mm
    write(out, "\n".join(lines) + "\n")
    return n


# ------------------------------------------------------------------------------------------- child
class _MappedRecorder(Recorder):
    """A :class:`~cosim.recorder.Recorder` whose rows live in the file the parent reads back
    (:attr:`path`, set in the child before the run)."""

    path: str = ""

    def __init__(self, columns, capacity):
        super().__init__(columns, 1)
        cap = max(int(capacity), 1)
        # a sparse file: pages are written only as rows are recorded
        self._head = np.memmap(self.path, dtype=np.int64, mode="w+", shape=(_HEADER + cap * len(columns),))
        self._head[:3] = (0, len(columns), cap)
        self.data = np.memmap(self.path, dtype=np.float64, mode="r+", offset=_HEADER * 8, shape=(cap, len(columns)))

    @property
    def n(self):
        return int(self._head[0]) if hasattr(self, "_head") else 0

    @n.setter
    def n(self, value):
        if hasattr(self, "_head"):
            self._head[0] = value

    def add(self, row) -> None:
        n = int(self._head[0])
        if n == len(self.data):
            raise RuntimeError("recorder full")  # its capacity is the run's length: never reached
        self.data[n] = row
        self._head[0] = n + 1  # after the row: a killed child never shows a half-written row


def _die_with_parent() -> None:
    """SIGKILL when the parent dies (Linux ``prctl(PR_SET_PDEATHSIG)``); elsewhere nothing."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass


def _child_main(fd: int) -> int:
    from multiprocessing.connection import Connection

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides and forwards SIGTERM
    _die_with_parent()
    conn = Connection(fd, readable=False)
    phase = {"stoppable": True}

    def on_term(signum, frame):
        if phase["stoppable"]:
            phase["stoppable"] = False
            raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, on_term)
    lock = threading.Lock()

    def send(msg):
        with lock:
            conn.send(msg)

    try:
        job = pickle.load(sys.stdin.buffer)
        from .master import Master

        _MappedRecorder.path = job["rows"]
        # the rows go to the parent's file
        master = Master(job["scenario"], fmu_log=job["fmu_log"], recorder_class=_MappedRecorder)
        master.setup()
        send(("setup", {"design": master.design, "plant_info": master.plant_info}))
        res = master.run(progress=job["progress"], profile=job["profile"])
    except KeyboardInterrupt:
        return 0
    except Exception as exc:  # noqa: BLE001 - reported to the parent, which raises it
        phase["stoppable"] = False
        kind = "ValueError" if isinstance(exc, ValueError) else "OSError" if isinstance(exc, OSError) else "other"
        text = str(exc) if kind != "other" else f"{type(exc).__name__}: {exc}"
        send(("error", kind, text))
        return 0
    phase["stoppable"] = False
    # the rows are in the parent's file; the result travels without them
    send(("done", res.replace(recorder=Recorder([], 1))))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(_child_main(int(sys.argv[1])))
    except (BrokenPipeError, KeyboardInterrupt):
        sys.exit(1)  # the parent is gone, or stopped us before the run began
