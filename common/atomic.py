"""Atomic file output: the one place of the project that writes files and folders atomically.

A file is written to a temporary file in the target folder, then renamed onto the target with
``os.replace``: a reader never sees a half-written file, and an interrupted run leaves the
previous version intact. Files get the permissions of a file opened normally (``0666`` less the
user's umask, or the mode given), not the ``0600`` of :func:`tempfile.mkstemp`. Errors name the
real target, never the hidden temporary file.

- :func:`atomic_write_bytes` / :func:`atomic_write_text` / :func:`atomic_write_json` /
  :func:`save_figure`: content in memory written to a file;
- :func:`atomic_output`: a temporary path beside the target for a tool that writes the file
  itself (a compiler, ``numpy.savetxt``), renamed onto the target when the block succeeds;
- :func:`new_work_dir` / :func:`replace_dir`: a folder built beside its target and moved onto it
  as a whole (a run's output folder).
"""
from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Literal

_UMASK_LOCK = threading.Lock()


def umask() -> int:
    """The process umask (read without changing it for longer than one call)."""
    with _UMASK_LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


_umask = umask  # the former private name


def _describe(path: Path, exc: OSError) -> str:
    if path.is_dir():
        return f"cannot write '{path}': it is a folder; give a file name"
    reason = exc.strerror or type(exc).__name__
    return f"cannot write '{path}': {reason}"


def atomic_write_bytes(path, data: bytes) -> Path:
    path = Path(path)
    if not str(path) or path.name in ("", ".", ".."):
        raise OSError(f"cannot write '{path}': give a file name")
    if path.is_dir():
        raise IsADirectoryError(f"cannot write '{path}': it is a folder; give a file name")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise type(exc)(f"cannot create the folder '{path.parent}' for '{path.name}': "
                        f"{exc.strerror or exc}") from None
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise type(exc)(_describe(path, exc)) from None
    try:
        try:
            os.fchmod(fd, 0o666 & ~umask())
        except OSError:
            pass
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise type(exc)(_describe(path, exc)) from None
        raise
    return path


def atomic_write_text(path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path, obj) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=2, allow_nan=True) + "\n")


def atomic_write_csv(path, rows, fields=None, extrasaction: Literal["raise", "ignore"] = "raise") -> Path:
    """``rows`` (dicts) as a CSV file with a header, written atomically; ``fields`` default to the
    first row's keys."""
    import csv
    import io

    rows = list(rows)
    buf = io.StringIO()
    wr = csv.DictWriter(buf, fieldnames=list(fields) if fields is not None else list(rows[0]),
                        extrasaction=extrasaction)
    wr.writeheader()
    wr.writerows(rows)
    return atomic_write_text(path, buf.getvalue())


@contextmanager
def atomic_output(path, mode: int = 0o666, prefix: str | None = None, suffix: str = ".tmp"):
    """``with atomic_output(path) as tmp:`` -- ``tmp`` is an empty file beside ``path`` for a tool
    that writes it; when the block ends without an error it gets ``mode`` (less the umask) and
    replaces ``path``; on any error (or Ctrl-C) it is removed and ``path`` is left as it was."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=prefix or f".{path.name}.", suffix=suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, mode & ~umask())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def new_work_dir(out) -> Path:
    """An empty hidden folder beside ``out`` (normal permissions) to build ``out``'s content in;
    :func:`replace_dir` moves it onto ``out``."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.partial-"))
    os.chmod(work, 0o777 & ~umask())
    return work


def replace_dir(work, out) -> None:
    """Move the finished ``work`` folder to ``out``, replacing an earlier ``out`` as a whole."""
    work, out = Path(work), Path(out)
    old = None
    if out.exists():
        old = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.old-"))
        os.rename(out, old / "run")
    os.rename(work, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def check_new_file(path, force: bool, flag: str = "--out") -> Path:
    """Refuse to overwrite an existing file without ``--force`` (and to write onto a folder)."""
    p = Path(path)
    if not str(path).strip():
        raise ValueError(f"{flag} '': give a file name")
    if p.is_dir():
        raise ValueError(f"{flag} '{p}' is a folder; give a file name")
    if p.exists() and not force:
        raise ValueError(f"{flag} '{p}' exists; pass --force to overwrite it or choose another name")
    return p


def save_figure(fig, path, dpi: int = 120, tight: bool = True, fast_png: bool = False) -> Path:
    """Render a matplotlib figure to PNG (format from the suffix) and write it atomically.

    ``tight``: crop to the drawn content (``bbox_inches="tight"``), which draws the figure twice;
    figures laid out with fixed margins pass ``False`` and are drawn once. ``fast_png``: a PNG
    compressed at zlib level 1 (the same pixels, a file ~15 % larger, a tenth of the figure's
    time less than Pillow's default level 6); with ``tight=False`` also encoded by
    :func:`common.png.encode_rgba` (the same pixels and chunks as matplotlib's PNG; the encoding
    in 0.36-0.42 of Pillow's time, a per-run figure after its data in 0.83: bench/bench_figure.py).
    An SVG is written without its date and with fixed element ids, so that the same figure gives
    the same file."""
    path = Path(path)
    buf = io.BytesIO()
    fmt = path.suffix.lstrip(".").lower() or "png"
    if fast_png and fmt == "png" and not tight:
        return atomic_write_bytes(path, _fast_png(fig, dpi))
    extra: dict = {"pil_kwargs": {"compress_level": 1}} if fast_png and fmt == "png" else {}
    if fmt == "svg":
        import matplotlib

        extra["metadata"] = {"Date": None}
        with matplotlib.rc_context({"svg.hashsalt": "pneumo"}):  # else a random salt per file
            fig.savefig(buf, format=fmt, dpi=dpi, bbox_inches="tight" if tight else None, **extra)
    else:
        fig.savefig(buf, format=fmt, dpi=dpi, bbox_inches="tight" if tight else None, **extra)
    return atomic_write_bytes(path, buf.getvalue())


def _fast_png(fig, dpi: float) -> bytes:
    """``fig`` as the PNG file ``savefig(format="png", pil_kwargs={"compress_level": 1})`` writes
    (same pixels, same chunks but the pixel data's), drawn by savefig (facecolor, dpi, canvas as
    for a PNG) into raw RGBA and encoded by :func:`common.png.encode_rgba`."""
    import matplotlib
    import numpy as np

    from .png import encode_rgba

    buf = io.BytesIO()
    fig.savefig(buf, format="rgba", dpi=dpi)
    # the size of the canvas Agg drew: the figure's size in inches at ``dpi``, truncated as Agg does
    w, h = int(fig.get_figwidth() * dpi), int(fig.get_figheight() * dpi)
    raw = buf.getbuffer()
    if len(raw) != w * h * 4:
        raise RuntimeError(f"save_figure: matplotlib drew {len(raw)} bytes of RGBA, not the {w}x{h} "
                           f"pixels of a {fig.get_figwidth()}x{fig.get_figheight()} in figure at {dpi} dpi; "
                           "save it with fast_png=False")
    software = f"Matplotlib version{matplotlib.__version__}, https://matplotlib.org/"  # as matplotlib writes it
    return encode_rgba(np.frombuffer(raw, np.uint8).reshape(h, w, 4), dpi, {"Software": software})
