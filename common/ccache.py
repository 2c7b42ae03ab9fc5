"""Compile small C sources into shared libraries once, cached by a hash of what goes in.

Used for the project's compiled kernels (the controller's per-sample kernels, the master's fine
loop, the Model Exchange integrator). The cache lives in ``~/.cache/pneumo-cosim/kernel`` (or
``$PNEUMO_CACHE/kernel``); a library is written under a temporary name and renamed, so a killed
build never leaves a broken file behind.
"""
from __future__ import annotations

import hashlib
import os
import subprocess
from pathlib import Path

from .atomic import atomic_output


class CBuildError(OSError):
    """The C compiler is missing or failed; the message says which source and why."""


def cache_dir() -> Path:
    env = os.environ.get("PNEUMO_CACHE")
    base = Path(env).expanduser() if env else Path.home() / ".cache" / "pneumo-cosim"
    return base / "kernel"


def build_library(stem: str, sources, flags=("-O2", "-fPIC", "-shared"), include_dirs=(), libs=("-lm",),
                  what: str = "a compiled kernel") -> Path:
    """Path of the shared library built from ``sources`` (compiled now if not cached).

    The cache key covers the sources' contents, the flags, the include directories and the
    compiler command; ``what`` names the library in error messages.
    """
    cc = os.environ.get("CC", "gcc")
    srcs = [Path(s) for s in sources]
    h = hashlib.sha256(" ".join([cc, *flags, *map(str, include_dirs), *libs]).encode())
    for f in srcs:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    so = cache_dir() / f"{stem}_{h.hexdigest()[:16]}.so"
    if so.exists():
        return so
    c_files = [str(f) for f in srcs if f.suffix == ".c"]
    with atomic_output(so, mode=0o755, prefix=f".{stem}_", suffix=".so") as tmp:
        cmd = [cc, *flags, *[f"-I{d}" for d in include_dirs], "-o", str(tmp), *c_files, *libs]
        try:
            res = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as exc:
            raise CBuildError(f"cannot run the C compiler '{cc}' to build {what} ({exc}); "
                              "install gcc or set CC to a C compiler") from None
        if res.returncode != 0:
            raise CBuildError(f"compiling {what} ({', '.join(Path(c).name for c in c_files)}) failed:\n"
                              f"{res.stderr[-3000:]}")
    return so

