"""A value computed from the contents of files, kept on disk while those files are unchanged.

A cache key such as the FMU's (:func:`fmu.build._hash_inputs`: the SHA-256 of some 35 C and Python
sources) is computed by every run, and the sources change only when someone edits them. The key
is kept under ``stat`` of the cache folder (:mod:`common.cachedir`) together with each file's
``(path, size, mtime_ns)``: while none of them changes, the value is read back instead of
reading and hashing the files again; an edited file (another size or modification time) is
hashed again.

A file modified less than :data:`RACY_S` before it was read is not trusted to this check (an edit
in the same tick of a coarse file-system clock, keeping the size, would look unchanged): the value
is computed but not kept then. A cache folder that cannot be written only costs the computation.
"""
from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from common.atomic import atomic_write_text
from common.cachedir import cache_subdir, prune

#: files modified this recently (seconds) are hashed on every call (module docstring)
RACY_S = 2.0
#: most values kept; past it the older half is removed (every edit of a source adds one)
MAX_ENTRIES = 256


def _signature(files: Sequence[Path]) -> tuple[str, bool] | None:
    """``path:size:mtime_ns`` of every file joined, and whether one was modified within
    :data:`RACY_S`; None when a file cannot be stat'ed (the computation reports it)."""
    parts = []
    newest = 0
    try:
        for f in files:
            st = os.stat(f)
            parts.append(f"{os.fspath(f)}:{st.st_size}:{st.st_mtime_ns}")
            newest = max(newest, st.st_mtime_ns)
    except OSError:
        return None
    return "\n".join(parts), time.time_ns() - newest < RACY_S * 1e9


def by_stat(what: str, context: str, files: Sequence[Path], compute: Callable[[], str]) -> str:
    """``compute()``, or the value it returned before for the same ``context`` and unchanged ``files``.

    Parameters
    ----------
    what : str
        The computation (``"fmu-key"``): the file name's prefix under ``stat`` of the cache folder.
    context : str
        Everything besides the files' contents that the value depends on (parameters, versions).
    files : sequence of pathlib.Path
        The files whose contents ``compute`` reads, identified by path, size and ``mtime_ns``.
    compute : callable
        Returns the value (text) from the files; its exceptions propagate and nothing is kept.

    Returns
    -------
    str
        The value of ``compute()`` for the files as they are now.
    """
    sig = _signature(files)
    if sig is None:
        return compute()
    stamp, racy = sig
    text = f"{context}\n{stamp}"
    folder = cache_subdir("stat")
    path = folder / f"{what}-{hashlib.sha256(text.encode()).hexdigest()[:32]}.json"
    try:
        doc = json.loads(path.read_text())
        if doc.get("key") == text and isinstance(doc.get("value"), str):  # a collision is a miss
            return doc["value"]
    except (OSError, ValueError, AttributeError):
        pass
    value = compute()
    if not racy and _signature(files) == sig:  # no file changed while it was read
        try:
            atomic_write_text(path, json.dumps({"key": text, "value": value}))
            prune(folder, ".json", MAX_ENTRIES)
        except OSError:
            pass
    return value
