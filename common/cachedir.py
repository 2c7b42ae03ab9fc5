"""The project's cache folder, defined once: ``$PNEUMO_CACHE`` when set, else the user cache folder
of the platform (platformdirs: ``~/.cache/pneumo-cosim`` on Linux, or ``$XDG_CACHE_HOME/pneumo-cosim``;
``~/Library/Caches/pneumo-cosim`` on macOS; ``%LOCALAPPDATA%\\pneumo-cosim\\Cache`` on Windows).

Its subfolders: ``kernel`` (compiled C kernels, :mod:`common.ccache`), ``fmu`` (built FMUs,
:mod:`fmu.build`), ``fmu-descriptions`` (parsed model descriptions, :mod:`fmu.mdcache`), ``models``
(trims, linearisations, :mod:`models.memo`), ``logs`` (crash logs of the command line).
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
