"""common.native: the header is the declaration cffi uses; types are checked at the call."""
import numpy as np
import pytest

from common import native


def _lib(tmp_path):
    (tmp_path / "t.h").write_text(
        "#ifndef T_H\n#define T_H\n#include <stddef.h>\n#define TN 4\n"
        "typedef struct { int n; double s; } TCtx;  /* a context */\n"
        "double t_sum(TCtx *c, const double *x);\n#endif\n")
    (tmp_path / "t.c").write_text(
        '#include "t.h"\ndouble t_sum(TCtx *c, const double *x) {\n'
        "  double s = 0; for (int i = 0; i < c->n; i++) s += x[i]; c->s = s; return s; }\n")
    return native.load("t_native_test", tmp_path / "t.h", [tmp_path / "t.c"], what="a test library",
                       include_dirs=(tmp_path,))


def test_declarations_keep_integer_defines_only(tmp_path):
    _lib(tmp_path)
    text = native.declarations(tmp_path / "t.h")
    assert "#define TN 4" in text and "#include" not in text and "#ifndef" not in text


def test_typed_call_and_struct(tmp_path, monkeypatch):
    monkeypatch.setenv("PNEUMO_CACHE", str(tmp_path / "cache"))
    ffi, lib = _lib(tmp_path)
    c = ffi.new("TCtx *")
    c.n = 3
    assert lib.t_sum(c, ffi.from_buffer("double[]", np.array([1.0, 2.0, 3.5]))) == 6.5
    assert c.s == 6.5 and lib.TN == 4
    with pytest.raises(TypeError):
        lib.t_sum(c, 3.0)  # cffi checks the argument types against the header


def test_declarations_parsed_once_then_loaded_without_cffis_parser(tmp_path, monkeypatch):
    """The first load parses the header and keeps cffi's out-of-line module in the cache; a new
    process loads that module (no pycparser) and calls the library the same; an edited header is
    parsed again."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    monkeypatch.setenv("PNEUMO_CACHE", str(tmp_path / "cache"))
    _lib(tmp_path)
    modules = sorted((tmp_path / "cache").rglob("_t_native_test_ffi_*.py"))
    assert len(modules) == 1
    child = ("import sys, numpy as np\n"
             "from pathlib import Path\n"
             "from common import native\n"
             f"d = Path({str(tmp_path)!r})\n"
             "ffi, lib = native.load('t_native_test', d / 't.h', [d / 't.c'], what='a test library', "
             "include_dirs=(d,))\n"
             "c = ffi.new('TCtx *'); c.n = 2\n"
             "print(lib.t_sum(c, ffi.from_buffer('double[]', np.array([1.5, 2.0]))), lib.TN, "
             "'pycparser' in sys.modules)\n")
    env = dict(os.environ, PYTHONPATH=str(root), PNEUMO_CACHE=str(tmp_path / "cache"))
    res = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, cwd=root, env=env)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.split() == ["3.5", "4", "False"]
    h = tmp_path / "t.h"
    h.write_text(h.read_text().replace("#define TN 4", "#define TN 5"))
    res = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, cwd=root, env=env)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.split() == ["3.5", "5", "True"]  # parsed again (and kept beside the first)
    assert len(sorted((tmp_path / "cache").rglob("_t_native_test_ffi_*.py"))) == 2


def test_a_damaged_declarations_module_is_parsed_again(tmp_path, monkeypatch):
    monkeypatch.setenv("PNEUMO_CACHE", str(tmp_path / "cache"))
    _lib(tmp_path)
    (module,) = (tmp_path / "cache").rglob("_t_native_test_ffi_*.py")
    module.write_text("this is not python\n")
    native._LOADED.clear()
    ffi, lib = _lib(tmp_path)
    c = ffi.new("TCtx *")
    c.n = 1
    assert lib.t_sum(c, ffi.from_buffer("double[]", np.array([2.5]))) == 2.5
    assert "ffi = _cffi_backend.FFI(" in module.read_text()  # written again


def test_the_install_step_writes_the_declarations_module_into_the_prebuilt_folder(tmp_path, monkeypatch):
    import shutil

    from common import ccache

    if shutil.which("gcc") is None:
        pytest.skip("needs gcc to build the prebuilt copy")
    pre = tmp_path / "prebuilt"
    monkeypatch.setattr(ccache, "PREBUILT_DIR", pre)
    monkeypatch.setenv("PNEUMO_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CC", "gcc")
    native._LOADED.clear()
    with ccache.prebuild_into(pre):
        _lib(tmp_path)
    assert len(list((pre / "kernel").glob("_t_native_test_ffi_*.py"))) == 1
    native._LOADED.clear()
    ffi, lib = _lib(tmp_path)  # found in the prebuilt folder: nothing parsed into the user's cache
    assert not list((tmp_path / "cache").rglob("_t_native_test_ffi_*.py"))
    assert lib.TN == 4


def test_the_declarations_module_is_loaded_from_its_byte_code(tmp_path, monkeypatch):
    """The out-of-line module is imported by importlib's source loader: its byte code is kept in
    ``__pycache__`` beside it, and a later process loads that without compiling the text."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    monkeypatch.setenv("PNEUMO_CACHE", str(tmp_path / "cache"))
    _lib(tmp_path)   # parses the header, writes the module
    child = ("import importlib.machinery, sys\n"
             "from pathlib import Path\n"
             "from common import native\n"
             "if sys.argv[1] == 'no-compile':\n"
             "    def refuse(*a, **k): raise AssertionError('compiled')\n"
             "    importlib.machinery.SourceFileLoader.source_to_code = refuse\n"
             f"d = Path({str(tmp_path)!r})\n"
             "ffi, lib = native.load('t_native_test', d / 't.h', [d / 't.c'], what='a test library', "
             "include_dirs=(d,))\n"
             "print(lib.TN, 'pycparser' in sys.modules)\n")
    env = dict(os.environ, PYTHONPATH=str(root), PNEUMO_CACHE=str(tmp_path / "cache"))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    res = subprocess.run([sys.executable, "-c", child, "first"], capture_output=True, text=True, cwd=root, env=env)
    assert res.returncode == 0 and res.stdout.split() == ["4", "False"], res.stderr[-2000:]
    (module,) = (tmp_path / "cache").rglob("_t_native_test_ffi_*.py")
    assert list((module.parent / "__pycache__").glob(f"{module.stem}.*.pyc"))
    res = subprocess.run([sys.executable, "-c", child, "no-compile"], capture_output=True, text=True, cwd=root,
                         env=env)
    assert res.returncode == 0 and res.stdout.split() == ["4", "False"], res.stderr[-2000:]
