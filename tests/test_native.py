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
