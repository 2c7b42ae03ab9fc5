"""Build FMUs of the pneumatic plant.

Three kinds are produced from the CasADi model in :mod:`models.plant`:

* FMI 2.0 Co-Simulation and FMI 3.0 Co-Simulation: CasADi generates C code of the right-hand
  side ``f``, its Jacobian ``df/dz`` and the outputs ``h``; the project's FMI framework
  (``fmu/c/fmi2_functions.c`` or ``fmu/c/fmi3_functions.c`` over ``fmu/c/fmi_instance.c``) integrates
  it over each communication step with the Rosenbrock solver of ``fmu/c/plant_solver.c``:
  by default the L-stable order-4 method of
  Hairer's ros4.f (``solver="ros4l"``: three evaluations of f per step), or RODAS4 (``"rodas4"``,
  the method before issue 15: six), or the Rosenbrock-W methods ROS3PW / ROS34PW2 with the
  Jacobian kept over steps (``"ra3pw"``, ``"ra34pw2"``: cheaper, order 3, about 1e-6 relative error
  at the end-stop impacts); see fmu/c/plant_solver.h.
* FMI 3.0 Model Exchange: the same sources (one FMI framework, after the Reference FMUs: the
  shims ``fmu/c/fmi2_functions.c`` / ``fmi3_functions.c`` over the instance module
  ``fmu/c/fmi_instance.c`` and the model file ``fmu/c/plant_core.c``), built with
  ``PLANT_INTERFACE_ME``: the importer integrates the states (in SI) from the derivatives of the
  generated ``f``; directional and adjoint derivatives come from the generated Jacobian
  ``plant_lin``. Its variables keep the value references of CasADi's exporter, which built it
  before issue 22 (:func:`fmu.description.me_variables`).

Builds are cached under ``fmu`` of the cache folder (:mod:`common.cachedir`: ``$PNEUMO_CACHE``, else
``~/.cache/pneumo-cosim`` on Linux) by a hash of every
input: the C sources, the build modules (this one, :mod:`fmu.settings`, :mod:`fmu.ccode`,
:mod:`fmu.description`), the model sources, the parameter values and
options, the compiler flags and the compiler version. A repeated call returns the cached archive
without compiling; the key itself is kept while the sources are unchanged (:mod:`common.statmemo`:
their paths, sizes and modification times), so that a run does not read and hash them again.

``pip install`` builds the default FMUs (FMI 2 CS, FMI 3 CS, FMI 3 ME with the paper's parameters
and the default solver) into the package (:mod:`pneumo_cli.prebuild`) under the same key without the
compiler; :func:`build_fmu` returns that copy when the key matches and the compiler is the one it was
built with or none is usable (:func:`common.ccache.prebuilt`), so the scenarios need no compiler.

The modules: :mod:`fmu.settings` (identifiers, flags, tolerances, solvers: re-exported here),
:mod:`fmu.description` (the variables and the modelDescription.xml), :mod:`fmu.ccode` (CasADi
code generation and compiling).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import uuid
from pathlib import Path
from typing import TYPE_CHECKING

from common import ccache
from common.cachedir import cache_subdir
from common.statmemo import by_stat
from models.memo import casadi_version
from models.parameters import ParameterSet

from . import ccode
from .ccode import compiler_version, config_header, fmi_headers_dir, generate_model_code
from .settings import (BUILD_FORMAT, C_DIR, CFLAGS, HEADERS, SOURCES, DEFAULT_ATOL, DEFAULT_MAX_STEPS,
                       DEFAULT_RTOL, DEFAULT_SOLVER, EXPERIMENT_TOLERANCE, GLIBC_COMPAT, IDENTIFIERS, MODEL_NAME,
                       MODELS_DIR, PLATFORM_DIR, SHARED_LIB_EXT, SOLVER_TOL_MAX, SOLVER_TOL_MIN, SOLVERS)

if TYPE_CHECKING:  # at run time through __getattr__ below
    from .description import base_unit, output_dependencies

__all__ = ["build_fmu", "default_cache_dir", "fmi_headers_dir", "compiler_version", "output_dependencies",
           "base_unit", "BUILD_COUNT", "CFLAGS", "BUILD_FORMAT", "MODEL_NAME", "IDENTIFIERS", "PLATFORM_DIR",
           "DEFAULT_RTOL", "DEFAULT_ATOL", "DEFAULT_MAX_STEPS", "SOLVER_TOL_MIN", "SOLVER_TOL_MAX", "SOLVERS",
           "DEFAULT_SOLVER", "EXPERIMENT_TOLERANCE", "C_DIR", "MODELS_DIR", "GLIBC_COMPAT"]

#: Number of real (non-cached) builds done by this process, for tests and diagnostics.
BUILD_COUNT = 0

#: the Python sources whose text goes into the cache key (fmu.description by its path: a run that
#: finds its FMU built does not import it, nor its XML writer)
_BUILD_MODULES = [Path(str(ccode.__file__)).resolve()] + [
    Path(__file__).resolve().parent / name for name in ("description.py", "build.py", "settings.py")]

#: the names of fmu.description re-exported here, imported when first asked for
_FROM_DESCRIPTION = ("base_unit", "output_dependencies")


def __getattr__(name: str):
    if name in _FROM_DESCRIPTION:
        from . import description

        return getattr(description, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def default_cache_dir() -> Path:
    """The folder of the built FMUs: ``fmu`` in the cache folder (:mod:`common.cachedir`)."""
    return cache_subdir("fmu")


def _check_args(fmi_version, kind) -> tuple[int, str]:
    try:
        v = int(fmi_version)
    except (TypeError, ValueError):
        v = None
    if v not in (2, 3):
        raise ValueError(f"fmi_version = {fmi_version!r}: use 2 or 3")
    if kind not in ("cs", "me"):
        raise ValueError(f"kind = {kind!r}: use 'cs' (Co-Simulation) or 'me' (Model Exchange)")
    if (v, kind) not in IDENTIFIERS:
        raise ValueError("FMI 2.0 Model Exchange is not built; use --fmi 3 --kind me or --kind cs")
    return v, kind



def _hash_inputs(v: int, kind: str, params: ParameterSet, solver: str = DEFAULT_SOLVER) -> str:
    """Hash of everything that goes into the build except the compiler; read back while the
    sources keep their paths, sizes and modification times (:func:`common.statmemo.by_stat`)."""
    head = f"format={BUILD_FORMAT};v={v};kind={kind};flags={' '.join(CFLAGS)};"
    if kind == "cs":
        head += f"solver={solver};"
    head += f"casadi={casadi_version()};"  # no CasADi import (models.memo); the compiler: _cache_entry
    head += f"rtol={DEFAULT_RTOL};atol={DEFAULT_ATOL};"
    head += "".join(f"{name}={params.values[name]!r};" for name in sorted(params.values))
    head += repr(params.options)
    files = sorted(C_DIR.glob("*.[ch]")) + sorted(_BUILD_MODULES) + sorted(MODELS_DIR.glob("*.py"))

    def digest() -> str:
        h = hashlib.sha256(head.encode())
        for f in files:
            h.update(f.name.encode())
            h.update(f.read_bytes())
        return h.hexdigest()

    return by_stat("fmu-key", head, files, digest)



def build_fmu(fmi_version: int = 2, kind: str = "cs", params: ParameterSet | None = None,
              out: str | os.PathLike | None = None, cache_dir: str | os.PathLike | None = None,
              solver: str | None = None) -> Path:
    """Build (or fetch from the cache) an FMU of the plant and return its path.

    Parameters
    ----------
    fmi_version : 2 or 3
    kind : "cs" or "me"
        Co-Simulation (FMI 2.0 and 3.0) or Model Exchange (FMI 3.0).
    params : ParameterSet, optional
        Start values of the tunable parameters and the model options (default: the paper set).
        The state start values default to the trim at ``beta_mid_counts``.
    out : path, optional
        Where to write the ``.fmu`` (atomically). Default: the cache entry itself.
    cache_dir : path, optional
        Cache directory (default :func:`default_cache_dir`: ``fmu`` in :func:`common.cachedir.cache_root`). Given
        explicitly, the FMU is built there (or found there) and never taken from the prebuilt ones.
    solver : str, optional
        Integration method of the Co-Simulation FMUs, one of :data:`SOLVERS` (default
        :data:`DEFAULT_SOLVER`); ignored for Model Exchange.
    """
    global BUILD_COUNT
    v, kind = _check_args(fmi_version, kind)
    params = params or ParameterSet.paper()
    if not isinstance(params, ParameterSet):
        raise ValueError(f"params must be a ParameterSet, got {type(params).__name__}")
    if out is not None and Path(out).suffix != ".fmu":
        raise ValueError(f"output file '{out}' must end in .fmu")
    solver = DEFAULT_SOLVER if solver is None else solver
    if solver not in SOLVERS:
        raise ValueError(f"solver = {solver!r}: use one of {', '.join(map(repr, SOLVERS))}")
    ident = IDENTIFIERS[(v, kind)]
    key = _hash_inputs(v, kind, params, solver)
    cached = _cache_entry(key, ident, cache_dir)
    if not cached.exists():
        guid = "{" + str(uuid.UUID(key[:32])) + "}"
        with tempfile.TemporaryDirectory(prefix="pneumo_fmu_") as tmp:
            root = _build(v, kind, ident, guid, params, Path(tmp), solver)
            archive = Path(tmp) / f"{ident}.fmu"
            from fmpy.util import create_zip_archive

            create_zip_archive(archive, root)
            _write_output(cached, archive.read_bytes())
        BUILD_COUNT += 1
    return deliver(cached, out)


def deliver(cached: Path, out) -> Path:
    """The built FMU: ``cached`` itself when ``out`` is ``None``, else a copy written atomically at
    ``out`` (the plant and the controller builders)."""
    if out is None:
        return cached
    out = Path(out)
    if out.resolve() != cached.resolve():
        _write_output(out, cached.read_bytes())
    return out


def _cache_entry(key: str, ident: str, cache_dir) -> Path:
    """Where the FMU of ``key`` is (or goes): the prebuilt copy (common.ccache.prebuilt), the
    install step's folder, or the cache entry of ``key`` and the compiler."""
    target = ccache.prebuild_target()
    if target is not None:
        return target / "fmu" / key[:20] / f"{ident}.fmu"
    if cache_dir is None:
        pre = ccache.prebuilt(f"fmu/{key[:20]}/{ident}.fmu")
        if pre is not None:
            return pre
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    return cache / ccache.with_compiler(key, compiler_version())[:20] / f"{ident}.fmu"


def _write_output(path: Path, data: bytes) -> Path:
    """Write ``path`` atomically with the user's umask (common.atomic)."""
    from common.atomic import atomic_write_bytes

    return atomic_write_bytes(path, data)


def _build(v: int, kind: str, ident: str, guid: str, params: ParameterSet, tmp: Path,
           solver: str = DEFAULT_SOLVER) -> Path:
    """Write the files of an FMU under ``tmp/fmu`` (compiled) and return that root."""
    from . import description
    from .description import cs_model_description, me_model_description, me_variables, plant_variables

    model, trim, outputs, pars, starts = plant_variables(params)
    root = tmp / "fmu"
    src = root / "sources"
    binp = root / "binaries" / PLATFORM_DIR[v]
    src.mkdir(parents=True)
    binp.mkdir(parents=True)
    sizes = generate_model_code(model, src, me=kind == "me")
    me_vars = me_variables(model, trim, outputs, pars, starts) if kind == "me" else None
    (src / "plant_config.h").write_text(config_header(model, trim, params, guid, sizes, pars, starts, solver,
                                                      me_variables=me_vars))
    for name in SOURCES[v] + HEADERS:
        if not (src / name).exists():
            shutil.copy2(C_DIR / name, src / name)
    ccode.compile_shared([src / f for f in SOURCES[v]], [src, fmi_headers_dir()], binp / f"{ident}{SHARED_LIB_EXT}")
    if kind == "me":
        md = me_model_description(ident, guid, model, trim, outputs, pars, starts)
    else:
        md = cs_model_description(v, ident, guid, model, trim, outputs, pars, starts, solver)
    (root / "modelDescription.xml").write_text(md)
    if v == 3:
        (src / "buildDescription.xml").write_text(description.build_description(ident, SOURCES[3]))
    return root
