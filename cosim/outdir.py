"""Output folders: what the tool may replace, and one writer at a time.

* A run folder is replaced as a whole by the next run into it (:func:`common.atomic.replace_dir`),
  so only a folder the tool wrote may be replaced: every run folder holds the marker file
  :data:`RUN_MARKER`, and :func:`check_run_dir` refuses any other non-empty folder (whatever
  files it holds). A sweep folder is recognised by :data:`SWEEP_MARKER` (or the ``sweep.json``
  of a sweep written before markers existed) and refused otherwise when it is not empty.
* :func:`lock` makes one process the writer of a folder: a lock file beside it
  (``.<name>.pneumo-lock``, holding the writer's pid, host, command and start time) is locked
  with ``flock``; a second writer gets an error naming the holder. The kernel releases the lock
  of a process that dies, so a stale lock file of a dead process is simply taken over.
"""
from __future__ import annotations

import fcntl
import json
import os
import socket
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from common.atomic import atomic_write_json

RUN_MARKER = ".pneumo-run"
SWEEP_MARKER = ".pneumo-sweep"


def _resolved(out_dir, flag: str = "--out") -> Path:
    if not str(out_dir).strip():
        raise ValueError(f"{flag} '': give the name of the output folder")
    out = Path(out_dir).expanduser().resolve()
    if out.exists() and not out.is_dir():
        raise ValueError(f"{flag} '{out_dir}' is a file; give a folder")
    if out == Path.cwd() or out in Path.cwd().parents:
        raise ValueError(f"{flag} '{out_dir}' is the current folder or one above it; give a new folder")
    return out


def _has_marker(p: Path, name: str) -> bool:
    m = p / name
    return m.is_file() and not m.is_symlink()


#: what a run folder written before markers existed holds (beside results.csv and summary.json)
_LEGACY_SUFFIXES = {".csv", ".json", ".log", ".png"}


def _legacy_run_folder(p: Path) -> bool:
    """A run folder of a version without markers: its own ``summary.json`` and ``results.csv``
    (checked by content) and nothing but run outputs and variant folders beside them."""
    try:
        summary = json.loads((p / "summary.json").read_text())
        with open(p / "results.csv") as fh:
            head = fh.readline()
    except (OSError, ValueError):
        return False
    if not (isinstance(summary, dict) and {"scenario", "status", "verdict"} <= set(summary)
            and head.startswith("t_s,ref_counts,")):
        return False
    for e in p.iterdir():
        if e.is_symlink():
            return False
        if e.is_dir():
            if not ((e.name.startswith("beta_") or e.name == "lead") and _legacy_run_folder(e)):
                return False
        elif e.suffix.lower() not in _LEGACY_SUFFIXES:
            return False
    return True


def check_run_dir(out_dir) -> Path:
    """The absolute output folder of a run: new, empty, or an earlier run's (it holds
    :data:`RUN_MARKER`, or is a run folder of a version without markers); anything else is
    refused, as a run replaces its folder as a whole."""
    out = _resolved(out_dir)
    if out.is_dir() and any(out.iterdir()) and not (_has_marker(out, RUN_MARKER) or _legacy_run_folder(out)):
        raise ValueError(f"--out '{out_dir}' exists and was not written by 'pneumo run' (it has no {RUN_MARKER} "
                         "marker); a run replaces its folder as a whole: give a new or empty folder")
    return out


def check_sweep_dir(out_dir) -> Path:
    """The absolute output folder of a sweep: new, empty, or an earlier sweep's."""
    out = _resolved(out_dir)
    if out.is_dir() and any(out.iterdir()) and not (_has_marker(out, SWEEP_MARKER) or _has_marker(out, "sweep.json")):
        raise ValueError(f"--out '{out_dir}' exists and was not written by 'pneumo sweep' (it has no {SWEEP_MARKER} "
                         "marker); give a new or empty folder, or the folder of the sweep to resume")
    return out


def mark(folder, marker: str = RUN_MARKER) -> None:
    """Write the marker that makes ``folder`` the tool's own."""
    atomic_write_json(Path(folder) / marker, {"written_by": "pneumo-cosim", "pid": os.getpid(),
                                              "time": time.strftime("%Y-%m-%dT%H:%M:%S%z")})


def lock_path(out: Path) -> Path:
    return out.parent / f".{out.name}.pneumo-lock"


def _holder(fh) -> str:
    try:
        fh.seek(0)
        h = json.loads(fh.read() or "{}")
    except (OSError, ValueError):
        return "another process"
    return (f"pid {h.get('pid')} on {h.get('host')} since {h.get('since')} "
            f"({h.get('command') or 'pneumo'})")


class FolderBusy(ValueError):
    """Another process writes the output folder."""


@contextmanager
def lock(out_dir):
    """Hold the writer's lock of the folder ``out_dir`` for the block (see the module docstring)."""
    out = Path(out_dir).expanduser().resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    path = lock_path(out)
    while True:
        fh = open(path, "a+")
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _holder(fh)
            fh.close()
            raise FolderBusy(f"--out '{out_dir}' is being written by {holder}; wait until it ends or give another "
                             "folder") from None
        except BaseException:
            fh.close()
            raise
        try:
            same = os.stat(path).st_ino == os.fstat(fh.fileno()).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        fh.close()  # the holder removed the file between our open and flock: lock the new one
    try:
        fh.seek(0)
        fh.truncate()
        fh.write(json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                             "since": time.strftime("%Y-%m-%d %H:%M:%S"),
                             "command": " ".join(["pneumo", *sys.argv[1:]])[:300]}))
        fh.flush()
        yield out
    finally:
        try:
            os.unlink(path)
        except OSError:
            pass
        fh.close()
