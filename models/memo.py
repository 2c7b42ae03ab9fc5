"""On-disk memo of the model's computations that a run repeats: trims, linearisations, the stroke.

Every ``pneumo run`` of the built-in plant solves the same trim (:func:`models.trim.find_trim`,
CasADi Newton rootfinders), the stroke's end angles and, for the lead design, the linearisation
(:func:`models.linearization.linearize`): ~45 ms of a run's set-up, with the same numbers each
time. They are kept under ``models`` of the cache folder (:mod:`common.cachedir`), one small
JSON file per result, found by a hash of everything the numbers depend on, as the FMU cache is
(:mod:`fmu.build`):

* the computation's name and arguments (the angle, the tolerance ...),
* the parameter vector (each value's ``repr``, names and order) and the model options,
* the text of the model's sources (``models/*.py``, ``common/constants.py``),
* the numerical libraries: numpy's version, and where CasADi and numpy are installed with the
  sizes and modification times of their package files (CasADi's found without importing it).

Floats are written with ``repr`` (the shortest text that reads back as the same double), arrays as
their shape, memory order (C or Fortran) and values, so that a result read back is bit for bit the one computed; the Python type
of every value is kept too (``float`` or ``numpy.float64``). A file that cannot be read or does not
decode is a miss; a cache folder that cannot be written only costs the computation again.
"""
from __future__ import annotations

import hashlib
import importlib.util
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal, TypeVar

import numpy as np

from common.atomic import atomic_write_text
from common.cachedir import cache_subdir, prune

T = TypeVar("T")

#: bump when the encoding or what a cached computation returns changes
FORMAT = 1
#: most files kept; past it the oldest half is removed (a sweep over many parameter sets)
MAX_ENTRIES = 4096

_MODELS_DIR = Path(__file__).resolve().parent
_CONSTANTS = _MODELS_DIR.parent / "common" / "constants.py"
_ENV_DIGEST: list[str] = []   # computed once per process


def cache_dir() -> Path:
    """The memo's folder: ``models`` in the cache folder (:func:`common.cachedir.cache_subdir`)."""
    return cache_subdir("models")


def _library_identity(name: str) -> str:
    """Where package ``name`` is installed and the sizes and times of its own files (``__init__.py``,
    ``version.py``, ``NAME.py``, ``_NAME*``, ``libNAME.*``: its Python wrapper and compiled core, not
    the many plugin libraries CasADi bundles), without importing it (CasADi's import alone costs ~15 ms):
    a reinstall or an upgrade changes it."""
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        return f"{name}=missing"
    folder = Path(spec.origin).parent
    own = (f"{name}.py", f"_{name}", f"lib{name}.", "__init__.py", "version.py")
    parts = [str(folder)]
    try:
        for entry in sorted(os.scandir(folder), key=lambda e: e.name):
            if entry.name.startswith(own) and entry.is_file():
                st = entry.stat()
                parts.append(f"{entry.name}:{st.st_size}:{st.st_mtime_ns}")
    except OSError:
        parts.append("unreadable")
    return ";".join(parts)


def _environment_digest() -> str:
    """Hash of the model's sources and of the numerical libraries (the part of every key that
    does not depend on the computation)."""
    if not _ENV_DIGEST:
        h = hashlib.sha256(f"memo={FORMAT};numpy={np.__version__};".encode())
        for lib in ("casadi", "numpy"):
            h.update(_library_identity(lib).encode())
        for f in sorted(_MODELS_DIR.glob("*.py")) + [_CONSTANTS]:
            h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
        _ENV_DIGEST.append(h.hexdigest())
    return _ENV_DIGEST[0]


def casadi_version() -> str:
    """CasADi's ``__version__``, kept in the memo (keyed by its installed files, see the module
    docstring), so that a caller that needs only the version, such as a cache key, does not import
    CasADi (~15 ms CPU).

    Returns
    -------
    str
        ``casadi.__version__`` as importing it gives.
    """
    def version() -> str:
        import casadi

        return str(casadi.__version__)  # type: ignore[attr-defined]  # casadi has no stubs

    return memoized("casadi-version", "", version, str, str)


def params_key(params) -> str:
    """A :class:`~models.parameters.ParameterSet` as key text: every value's ``repr`` by name and
    the options' ``repr``."""
    return ";".join(f"{n}={params.values[n]!r}" for n in params.names) + f";{params.options!r}"


def memoized(what: str, key: str, compute: Callable[[], T], encode: Callable[[T], Any],
             decode: Callable[[Any], T]) -> T:
    """The result of ``compute()`` kept on disk under ``what`` and ``key``.

    Parameters
    ----------
    what : str
        The computation (``"trim"``): the file name's prefix.
    key : str
        Text naming everything of the arguments the result depends on (:func:`params_key` for a
        parameter set); the model's sources and libraries are added here.
    compute : callable
        Computes the result on a miss (its exceptions propagate; nothing is written then).
    encode, decode : callable
        The result to and from plain values for :func:`dump` / :func:`load` (a decode that fails
        is a miss).

    Returns
    -------
    object
        The cached result, bit for bit the one ``compute`` returned when it was written.
    """
    digest = hashlib.sha256(f"{_environment_digest()}\0{what}\0{key}".encode()).hexdigest()[:32]
    path = cache_dir() / f"{what}-{digest}.json"
    try:
        doc = json.loads(path.read_text())
        if doc.get("key") == key:  # a hash collision (or a damaged file) is a miss
            return decode(load(doc["value"]))
    except (OSError, ValueError, KeyError, TypeError, IndexError):
        pass
    result = compute()
    try:
        text = json.dumps({"what": what, "key": key, "value": dump(encode(result))}, allow_nan=True)
        prune(path.parent, ".json", MAX_ENTRIES)
        atomic_write_text(path, text)
    except (OSError, TypeError, ValueError):
        pass   # unwritable folder, or a value the encoding does not take: computed again next time
    return result


def dump(value) -> Any:
    """``value`` as JSON-able data that :func:`load` turns back into an identical value: floats,
    ``numpy.float64`` scalars, float64 arrays, ints, strings, None, lists, tuples and dicts with
    string keys (anything else raises TypeError)."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.ndarray):
        if value.dtype != np.float64:
            raise TypeError(f"memo: arrays of {value.dtype} are not kept")
        order: Literal["C", "F"] = "F" if value.flags.f_contiguous and not value.flags.c_contiguous else "C"
        return {"t": "array", "shape": list(value.shape), "order": order,
                "v": [float(x) for x in value.ravel(order=order)]}
    if isinstance(value, np.float64):
        return {"t": "f64", "v": float(value)}
    if type(value) is float:
        return {"t": "float", "v": value}
    if type(value) is int:
        return {"t": "int", "v": value}
    if isinstance(value, (list, tuple)):
        return {"t": type(value).__name__, "v": [dump(x) for x in value]}
    if isinstance(value, dict) and all(isinstance(k, str) for k in value):
        return {"t": "dict", "v": [[k, dump(v)] for k, v in value.items()]}
    raise TypeError(f"memo: values of type {type(value).__name__} are not kept")


def load(doc) -> Any:
    """The value :func:`dump` wrote as ``doc``."""
    if doc is None or isinstance(doc, (bool, str)):
        return doc
    t, v = doc["t"], doc["v"]
    if t == "array":
        order = doc.get("order", "C")
        if order not in ("C", "F"):
            raise ValueError(f"memo: unknown array order {order!r}")
        return np.array(np.array(v, dtype=np.float64).reshape(doc["shape"], order=order), order=order)
    if t == "f64":
        return np.float64(v)
    if t == "float":
        return float(v)
    if t == "int":
        return int(v)
    if t == "list":
        return [load(x) for x in v]
    if t == "tuple":
        return tuple(load(x) for x in v)
    if t == "dict":
        return {k: load(x) for k, x in v}
    raise ValueError(f"memo: unknown type tag {t!r}")
