"""Compiled libraries behind a typed interface: cffi (ABI mode) reading the library's own header.

The C header is the one declaration of every struct and function a library exports: :func:`load`
hands its text to ``cffi.FFI.cdef`` (preprocessor lines other than ``#define NAME <int>`` are
dropped, so the header stays an ordinary C header), then opens the library built by
:func:`common.ccache.build_library` (prebuilt at install, cached otherwise). Python then calls the
functions with cffi's type checks: structs are ``ffi.new("Type *")``, arrays are passed with
``ffi.from_buffer("double[]", array)`` -- no hand-copied ``ctypes`` mirrors, no raw addresses.

Parsing the header (cffi's C parser, pycparser) costs more than a short run's controller: the
parsed declarations are kept as the small Python module of cffi's out-of-line ABI mode
(``set_source(name, None)``), written by the install step into ``common/_prebuilt/kernel`` or, at
the first load, into the kernel cache, and found by a hash of the declarations and cffi's
version: a header that changes is parsed again.
"""
from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import io
import re
from pathlib import Path

from common import ccache
from common.atomic import atomic_write_text
from common.ccache import build_library

#: the flags every project kernel is compiled with: no fused multiply-add, so that results do not
#: depend on which instructions a compiler picks
FLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off")

_KEEP = re.compile(r"^\s*#\s*define\s+\w+\s+-?\d+\s*$")
_LOADED: dict[tuple, tuple] = {}


def declarations(header: Path) -> str:
    """The header's text as cffi's ``cdef`` takes it: preprocessor lines other than integer
    ``#define`` constants removed, line continuations joined."""
    text = Path(header).read_text().replace("\\\n", " ")
    text = re.sub(r"/\*.*?\*/", " ", text, flags=re.S)
    return "\n".join(line for line in text.splitlines()
                     if not line.lstrip().startswith("#") or _KEEP.match(line))


def load(stem: str, header: Path, sources, what: str, flags=FLAGS, include_dirs=(), libs=("-lm",)):
    """``(ffi, lib)`` for the library ``stem`` built from ``sources`` and declared by ``header``.

    Parameters
    ----------
    stem : str
        File name prefix of the library (``controller_core``).
    header : path
        The header that declares what the library exports (read by ``cffi``).
    sources : sequence of path
        The ``.c`` files and headers the library is built from (all in the cache key).
    what : str
        The library's name in error messages ("the controller kernels").

    Returns
    -------
    tuple
        ``(cffi.FFI, library)``; the same pair on every call in a process.

    Raises
    ------
    common.ccache.CBuildError
        No prebuilt copy fits and no C compiler can build it (the message says what to install).
    """
    key = (stem, str(header), tuple(str(s) for s in sources), tuple(flags), tuple(map(str, include_dirs)),
           tuple(libs))
    if key not in _LOADED:
        so = build_library(stem, [*sources, header], flags, include_dirs, libs, what=what)
        ffi = declared(stem, header)
        _LOADED[key] = (ffi, ffi.dlopen(str(so)))
    return _LOADED[key]


def declared(stem: str, header: Path):
    """The ``FFI`` holding the declarations of ``header``: from the module of cffi's out-of-line
    ABI mode made for this text and cffi version (prebuilt, else cached), else parsed now (and
    the module written into the cache for the next process; the install step writes it into the
    prebuilt folder)."""
    import _cffi_backend

    text = declarations(header)
    digest = hashlib.sha256(f"cffi={_cffi_backend.__version__}\0{text}".encode()).hexdigest()[:16]
    name = f"_{stem}_ffi_{digest}"
    target = ccache.prebuild_target()
    if target is None:
        for folder in (ccache.PREBUILT_DIR / "kernel", ccache.cache_dir()):
            ffi = _from_module(folder / f"{name}.py", name)
            if ffi is not None:
                return ffi
    import cffi

    ffi = cffi.FFI()
    ffi.cdef(text)
    out = (target / "kernel" if target is not None else ccache.cache_dir()) / f"{name}.py"
    try:
        _write_module(ffi, name, out)
    except OSError:
        if target is not None:
            raise  # the install step must write it; a read-only cache only costs the parse again
    return ffi


def _write_module(ffi, name: str, out: Path) -> None:
    """``ffi``'s declarations as the module of cffi's out-of-line ABI mode, written to ``out``."""
    ffi.set_source(name, None)
    buf = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()):  # emit_python_code reports "generating ..."
        ffi.emit_python_code(buf)
    atomic_write_text(out, buf.getvalue())


def _from_module(path: Path, name: str):
    """The ``ffi`` of the out-of-line module at ``path``, or None when there is none or it does
    not load (cffi refuses another version's module; a damaged file): then the header is parsed.

    Loaded by importlib's source loader, which keeps the module's byte code in ``__pycache__``
    beside it (when that folder can be written): compiling the controller core's module costs
    ~6 ms, every run when it was ``exec``-ed from its text."""
    if not path.is_file():
        return None
    try:
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:
            return None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except Exception:  # noqa: BLE001 - any failure only costs the parse
        return None
    return getattr(module, "ffi", None)
