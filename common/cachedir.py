"""The project's cache folder, defined once: ``$PNEUMO_CACHE`` when set, else the user cache folder
of the platform (platformdirs: ``~/.cache/pneumo-cosim`` on Linux, or ``$XDG_CACHE_HOME/pneumo-cosim``;
``~/Library/Caches/pneumo-cosim`` on macOS; ``%LOCALAPPDATA%\\pneumo-cosim\\Cache`` on Windows).

Its subfolders: ``kernel`` (compiled C kernels, :mod:`common.ccache`), ``fmu`` (built FMUs,
:mod:`fmu.build`), ``fmu-descriptions`` (parsed model descriptions, :mod:`fmu.mdcache`), ``models``
(trims, linearisations, :mod:`models.memo`), ``stat`` (values of files kept while the files are
unchanged: the FMU key, the compiler's identity, the C library's name, :mod:`common.statmemo`),
``logs`` (crash logs of the command line).
"""
from __future__ import annotations

import os
from pathlib import Path

APP_NAME = "pneumo-cosim"
#: the environment variable that moves the whole cache (tests and CI give each worker its own)
CACHE_ENV = "PNEUMO_CACHE"


def cache_root() -> Path:
    """The cache folder (module docstring); not created here.

    Returns
    -------
    pathlib.Path
        ``$PNEUMO_CACHE`` (``~`` expanded) when set and not empty, else the platform's user cache
        folder for ``pneumo-cosim``.
    """
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    from platformdirs import user_cache_dir

    return Path(user_cache_dir(APP_NAME, appauthor=False))


def cache_subdir(name: str) -> Path:
    """``cache_root() / name``: the cache of one kind of artefact (``"kernel"``, ``"fmu"``, ``"logs"``)."""
    return cache_root() / name


def prune(folder: Path, suffix: str, max_entries: int) -> None:
    """With ``max_entries`` or more ``*suffix`` files in ``folder``, the older half deleted (by
    modification time): a value cache that keeps growing stays bounded. Errors are ignored (another
    process may prune at the same time; an unreadable folder only costs the computation)."""
    try:
        files = [e for e in os.scandir(folder) if e.name.endswith(suffix)]
    except OSError:
        return
    if len(files) < max_entries:
        return
    files.sort(key=lambda e: e.stat().st_mtime_ns)
    for e in files[: len(files) // 2]:
        try:
            os.unlink(e.path)
        except OSError:
            pass
