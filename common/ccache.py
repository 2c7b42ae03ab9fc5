"""Compile small C sources into shared libraries once, cached by a hash of what goes in.

The one place that runs the C compiler (:func:`compile_shared`; the FMU builds of :mod:`fmu.ccode`
call it too). Used for the project's compiled kernels (the controller's per-sample kernels, the
master's fine loop, the Model Exchange integrator). The cache lives in ``kernel`` of the cache
folder (:mod:`common.cachedir`: ``$PNEUMO_CACHE``, else ``~/.cache/pneumo-cosim`` on Linux); a
library is written under a temporary name and renamed, so a killed build never leaves a broken file
behind.

Prebuilt copies: ``pip install`` runs :mod:`pneumo_cli.prebuild`, which builds the kernels and the
default built-in FMUs into ``common/_prebuilt`` under a key of the sources and flags only (no
compiler in it). :func:`prebuilt` returns such a copy when the compiler of this process is the one
it was built with, or when no C compiler is usable; a run then needs no compiler at all.
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

from .atomic import atomic_output, atomic_write_text
from .cachedir import cache_subdir
from .statmemo import by_stat


class CBuildError(OSError):
    """The C compiler is missing or failed; the message says which source and why."""


#: where ``pip install`` puts the prebuilt libraries and FMUs (pneumo_cli/prebuild.py)
PREBUILT_DIR = Path(__file__).resolve().parent / "_prebuilt"
MANIFEST = "manifest.json"
#: set by :func:`prebuild_into` while the install step builds: the folder builds go to
_PREBUILD_TARGET: Path | None = None


def cache_dir() -> Path:
    """The folder of the compiled kernels: ``kernel`` in the cache folder (:mod:`common.cachedir`)."""
    return cache_subdir("kernel")


def compiler_command() -> str:
    """The C compiler to run: ``$CC``, else ``gcc``."""
    return os.environ.get("CC") or "gcc"


class _NoCompiler(Exception):
    """``CC --version`` did not run or failed."""


def _run_version(cc: str) -> str:
    try:
        res = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        raise _NoCompiler from None
    if res.returncode != 0:
        raise _NoCompiler
    lines = res.stdout.strip().splitlines()
    return f"{cc} | {lines[0] if lines else ''}"


@functools.lru_cache(maxsize=8)
def _identity(cc: str) -> str | None:
    """``CC --version``'s first line, kept by the compiler program's path, size and modification
    time (:func:`common.statmemo.by_stat`): every run's FMU cache key asks for it, and starting
    the compiler costs ~3 ms. A compiler that is not found or fails is asked again each time."""
    program = shutil.which(cc)
    try:
        if program is None:
            return _run_version(cc)
        return by_stat("cc-identity", cc, [Path(program)], lambda: _run_version(cc))
    except _NoCompiler:
        return None


def compiler_identity() -> str | None:
    """``'<command> | <first line of --version>'`` of the C compiler, or ``None`` if it cannot run."""
    return _identity(compiler_command())


def no_compiler_message(what: str) -> str:
    cc = compiler_command()
    return (f"cannot build {what}: the C compiler '{cc}' is not usable ('{cc} --version' failed); "
            "install gcc or set CC to a C compiler")


def shared_library_suffix() -> str:
    """``.so``, ``.dylib`` or ``.dll``, as ``fmpy.sharedLibraryExtension`` (the FMU binaries use
    FMPy's own, fmu/settings.py; tests/test_prebuilt.py checks they agree). Not imported from FMPy
    here: that costs 65-200 ms in a process that runs the controller kernels only."""
    if sys.platform.startswith("win"):
        return ".dll"
    return ".dylib" if sys.platform.startswith("darwin") else ".so"


def compile_shared(sources, out: Path, flags, include_dirs=(), libs=("-lm",), what: str = "a C library") -> None:
    """Run the C compiler on the ``.c`` files of ``sources`` into the shared library ``out``.

    Parameters
    ----------
    sources : iterable of path
        The C files (compiled) and headers (skipped here; they are in the keys).
    out : path
        The library to write (the caller makes it atomic).
    flags, include_dirs, libs : sequence of str or path
        Compiler flags, ``-I`` directories and link options (``-lm``).
    what : str
        The library's name in error messages.

    Raises
    ------
    CBuildError
        One line if the compiler cannot run; the compiler's messages if it fails.
    """
    cc = compiler_command()
    c_files = [str(f) for f in sources if Path(f).suffix == ".c"]
    cmd = [cc, *flags, *[f"-I{d}" for d in include_dirs], "-o", str(out), *c_files, *libs]
    try:
        res = subprocess.run(cmd, capture_output=True, text=True)
    except OSError as exc:
        raise CBuildError(f"cannot run the C compiler '{cc}' to build {what} ({exc}); "
                          "install gcc or set CC to a C compiler") from None
    if res.returncode != 0:
        raise CBuildError(f"compiling {what} ({', '.join(Path(c).name for c in c_files)}) failed:\n"
                          f"{res.stderr[-3000:]}")


def source_key(sources, flags, include_dirs=(), libs=()) -> str:
    """Hash of the sources (names and contents), the headers in ``include_dirs`` and the flags.

    The compiler is not in it: that is what a prebuilt copy is found by. Directories enter by
    their headers' contents, not their paths, so that a build in pip's temporary copy of the
    project and the installed package agree."""
    h = hashlib.sha256(" ".join([*flags, "|", *libs]).encode())
    for f in map(Path, sources):
        h.update(f.name.encode())
        h.update(f.read_bytes())
    for d in include_dirs:
        for f in sorted(Path(d).glob("*.h")):
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def with_compiler(key: str, identity: str) -> str:
    """The cache key of a build of ``key`` by the compiler ``identity``."""
    return hashlib.sha256(f"{key}|cc={identity}".encode()).hexdigest()


@contextlib.contextmanager
def prebuild_into(folder: Path, **manifest):
    """While active, :func:`build_library` and :func:`fmu.build.build_fmu` build into ``folder``
    (under the compiler-free key) instead of the user's cache: the install step. ``manifest``:
    further entries of ``folder/manifest.json`` (next to the compiler's identity)."""
    global _PREBUILD_TARGET
    folder = Path(folder)
    identity = compiler_identity()
    if identity is None:
        raise CBuildError(no_compiler_message("the prebuilt kernels and FMUs"))
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_text(folder / MANIFEST, json.dumps({"compiler": identity, **manifest}, indent=1) + "\n")
    _PREBUILD_TARGET = folder
    try:
        yield folder
    finally:
        _PREBUILD_TARGET = None


def prebuild_target() -> Path | None:
    """The folder :func:`prebuild_into` builds into, or ``None`` (normal use)."""
    return _PREBUILD_TARGET


def prebuilt_manifest() -> dict | None:
    """The manifest of the installed prebuilt files (``compiler``, ``inputs``), or ``None``."""
    try:
        m = json.loads((PREBUILT_DIR / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    return m if isinstance(m, dict) and isinstance(m.get("compiler"), str) else None


def _prebuilt_compiler() -> str | None:
    m = prebuilt_manifest()
    return None if m is None else m["compiler"]


def prebuilt(relpath: str) -> Path | None:
    """The installed prebuilt file ``common/_prebuilt/<relpath>``, if there is one and it may be
    used: built by this process's compiler, or no compiler is usable now."""
    f = PREBUILT_DIR / relpath
    built_by = _prebuilt_compiler()
    if built_by is None or not f.is_file():
        return None
    identity = compiler_identity()
    return f if identity is None or identity == built_by else None


def build_library(stem: str, sources, flags=("-O2", "-fPIC", "-shared"), include_dirs=(), libs=("-lm",),
                  what: str = "a compiled kernel") -> Path:
    """Path of the shared library built from ``sources`` (compiled now if not cached).

    The cache key covers the sources' contents, the flags, the headers of the include directories
    and the compiler (command and version); the prebuilt copy of the same sources and flags is
    used when there is one (:func:`prebuilt`).

    Parameters
    ----------
    stem : str
        File name prefix of the library.
    sources, flags, include_dirs, libs, what
        As for :func:`compile_shared`.

    Returns
    -------
    Path
        The prebuilt, cached or just compiled library.

    Raises
    ------
    CBuildError
        No prebuilt copy fits and the compiler cannot run (one line) or fails.
    """
    key = source_key(sources, flags, include_dirs, libs)
    name = f"{stem}_{key[:16]}{shared_library_suffix()}"
    target = prebuild_target()
    if target is None:
        pre = prebuilt(f"kernel/{name}")
        if pre is not None:
            return pre
        identity = compiler_identity()
        if identity is None:
            raise CBuildError(no_compiler_message(what))
        so = cache_dir() / f"{stem}_{with_compiler(key, identity)[:16]}{shared_library_suffix()}"
    else:
        so = target / "kernel" / name
    if so.exists():
        return so
    with atomic_output(so, mode=0o755, prefix=f".{stem}_", suffix=so.suffix) as tmp:
        compile_shared(sources, tmp, flags, include_dirs, libs, what)
    return so
