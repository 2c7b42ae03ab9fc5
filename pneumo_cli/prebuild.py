"""The install step: compile the kernels and the default built-in FMUs into ``common/_prebuilt``.

    python -m pneumo_cli.prebuild [--if-stale] [FOLDER]

``setup.py`` runs it when the package is built or installed (``pip install .`` and
``pip install -e .``), so that ``pneumo run`` needs no C compiler afterwards. It calls the same
functions as a run does (``controller.kernels.load``, ``controller.pem_kernel.load``,
``cosim.fine_loop.load_library``, ``cosim.period_loop.load_library``, ``fmu.me.load_library``,
``fmu.build.build_fmu``) inside :func:`common.ccache.prebuild_into`, so the files land under the
keys a run looks up. Exit status 1 with one line per failure.

``--if-stale`` (``make test``) rebuilds only when :func:`inputs_digest` differs from the one in the
manifest: the sources changed since the last build. The digest is a coarse summary of what the
keys cover (every C source and header, the FMU build and model modules, the kernels' loader with the
form of their parsed declarations, casadi's version, FMPy's FMI headers); the lookup itself uses each
file's own key.
"""
from __future__ import annotations

import hashlib
import shutil
import sys
import time
from importlib import metadata
from pathlib import Path

from common import ccache

#: the built-in FMUs the scenarios use: (FMI version, kind), with the paper's parameters and the
#: default CS solver (cosim/master.py and studies/fmu_study.py build these)
DEFAULT_FMUS = ((2, "cs"), (3, "cs"), (3, "me"))


ROOT = Path(__file__).resolve().parent.parent


def inputs_digest() -> str:
    """Hash of the files the prebuilt kernels and FMUs are made from (see the module docstring)."""
    import fmpy

    files = [f for pkg in ("controller", "cosim", "fmu") for f in sorted((ROOT / pkg / "c").glob("*.[ch]"))]
    files += sorted((ROOT / "fmu").glob("*.py")) + sorted((ROOT / "models").rglob("*.py"))
    files += sorted((ROOT / "models" / "data").glob("*")) + [ROOT / "common" / "ccache.py", ROOT / "common" / "native.py"]
    files += sorted((Path(fmpy.__file__).resolve().parent / "c-code").glob("*.h"))
    h = hashlib.sha256(f"casadi={metadata.version('casadi')};fmpy={metadata.version('fmpy')};".encode())
    for f in files:
        h.update(f"{f.relative_to(f.parents[1]).as_posix()}\0".encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def is_current() -> bool:
    """True if ``common/_prebuilt`` exists and was built from the present sources."""
    m = ccache.prebuilt_manifest()
    return m is not None and m.get("inputs") == inputs_digest()


def _kernels() -> list[str]:
    """Build the five kernel libraries; the names of those that failed."""
    from controller import kernels, pem_kernel
    from cosim import fine_loop, period_loop
    from fmu import me

    failed = []
    for what, load in (("the controller core (controller/c/controller_core.c)", kernels.load),
                       ("the prediction-error estimator (controller/c/pem.c)", pem_kernel.load),
                       ("the master's fine loop (cosim/c/fine_loop.c)", fine_loop.load_library),
                       ("the master's period loop (cosim/c/period_loop.c)", period_loop.load_library),
                       ("the Model Exchange integrator", me.load_library)):
        try:
            load()
        except OSError as exc:  # CBuildError is one
            failed.append(f"{what}: {exc}")
    return failed


def _fmus() -> list[str]:
    from fmu.build import build_fmu

    failed = []
    for v, kind in DEFAULT_FMUS:
        try:
            build_fmu(v, kind)
        except OSError as exc:
            failed.append(f"the FMI {v} {kind.upper()} FMU: {exc}")
    return failed


def prebuild(folder: Path) -> list[str]:
    """Build everything into ``folder``; the list of failures (empty: all built).

    A folder of an earlier prebuild is emptied first (its entries of older sources only take room)."""
    if (folder / ccache.MANIFEST).is_file():
        shutil.rmtree(folder)
    with ccache.prebuild_into(folder, inputs=inputs_digest()):
        return _kernels() + _fmus()


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if_stale = "--if-stale" in argv
    argv = [a for a in argv if a != "--if-stale"]
    folder = Path(argv[0]) if argv else ccache.PREBUILT_DIR
    if if_stale and folder.resolve() == ccache.PREBUILT_DIR and is_current():
        print(f"pneumo prebuild: {folder} is up to date")
        return 0
    t0 = time.perf_counter()
    try:
        failed = prebuild(folder)
    except OSError as exc:
        failed = [str(exc)]
    for line in failed:
        print(f"pneumo prebuild: error: {line.splitlines()[0]}", file=sys.stderr)
    if not failed:
        n = sum(1 for f in folder.rglob("*") if f.is_file())
        print(f"pneumo prebuild: {n} files in {folder} ({time.perf_counter() - t0:.1f} s)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
