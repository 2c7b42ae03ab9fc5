"""The compiled form of the orifice flows (models/valve.py flow_function(compiled=True)): the FMUs'
plant_f is generated from it (fmu/ccode.py), with the choked flow a parameter term, and must give
the bits of the plain form compiled with the same flags. Both model files are generated, compiled
with the FMUs' numeric flags and evaluated through ctypes at states over the whole range: choked
and subsonic edges, reversed flows, chamber pressures at the critical ratio."""
from __future__ import annotations

import ctypes

import numpy as np
import pytest

from fmu.settings import C_DIR, NUMERIC_CFLAGS
from fmu_fixtures import model, params, trim

pytest.importorskip("casadi")


def _library(tmp_path, compiled: bool):
    """plant_model.c of the form into its own folder, compiled with the FMUs' numeric flags."""
    from common import ccache
    from fmu.ccode import generate_model_code

    src = tmp_path / ("compiled" if compiled else "plain")
    src.mkdir()
    sizes = generate_model_code(model(), src, compiled=compiled)
    out = src / "plant_model.so"
    ccache.compile_shared([src / "plant_model.c"], out, ["-std=c99", *NUMERIC_CFLAGS, "-fPIC", "-shared"],
                          [src, C_DIR], what="the plant model")
    return ctypes.CDLL(str(out)), sizes


class _Model:
    """plant_ppre / plant_pre / plant_f / plant_fj of one generated library."""

    def __init__(self, lib, sizes, p):
        self.lib, self.sizes = lib, sizes
        dbl = ctypes.POINTER(ctypes.c_double)
        for name in ("plant_ppre", "plant_pre", "plant_f", "plant_fj"):
            getattr(lib, name).argtypes = [ctypes.POINTER(dbl), ctypes.POINTER(dbl), ctypes.c_void_p, dbl,
                                           ctypes.c_int]
        self.w = (ctypes.c_double * (sizes["sz_w"] + 1))()
        self.iw = (ctypes.c_longlong * (sizes["sz_iw"] + 1))()
        self.p = np.ascontiguousarray(p, dtype=float)
        self.d = np.zeros(sizes["nd"] + 1)
        self.c = np.zeros(sizes["nc"] + 1)
        self._call("plant_ppre", [self.p], [self.d])

    def _call(self, name, args, res):
        dbl = ctypes.POINTER(ctypes.c_double)
        a = (dbl * 8)(*[x.ctypes.data_as(dbl) for x in args])
        r = (dbl * 8)(*[x.ctypes.data_as(dbl) for x in res])
        assert getattr(self.lib, name)(a, r, ctypes.cast(self.iw, ctypes.c_void_p), self.w, 0) == 0

    def eval(self, z, u):
        uu = np.array([u])
        self._call("plant_pre", [uu, self.d, self.p], [self.c])
        f, fj, J = np.zeros(6), np.zeros(6), np.zeros(36)
        self._call("plant_f", [z, self.c, uu, self.p], [f])
        self._call("plant_fj", [z, self.c, uu, self.p], [fj, J])
        return f, fj, J


def _states(n, x0, rng):
    """Scaled states (beta, omega, p_a / 1e5 Pa, p_b / 1e5 Pa, T_a / 300 K, T_b / 300 K) from below
    the atmosphere to above the supply, some at the exhaust's and the supply's critical ratio."""
    z = np.empty((n, 6))
    z[:, 0] = x0[0] * rng.uniform(0.6, 1.4, n)
    z[:, 1] = rng.uniform(-10.0, 10.0, n)
    z[:, 2:4] = rng.uniform(0.8, 7.3, (n, 2))
    z[:, 4:6] = rng.uniform(250.0, 350.0, (n, 2)) / 300.0
    k = n // 8
    z[:k, 2] = 1.01325 / 0.5283 * (1.0 + 1e-9 * rng.uniform(-1, 1, k))   # exhaust edge of A at Pcr
    z[k:2 * k, 3] = 6.0 * 0.5283 * (1.0 + 1e-9 * rng.uniform(-1, 1, k))   # supply edge of B at Pcr
    return z


def test_compiled_form_gives_the_bits_of_the_plain_one(tmp_path):
    from models.parameters import PLANT_PARAMETERS

    m, tr = model(), trim(600.0)
    x0 = np.array([tr.x_si[s] for s in m.state_names]) / np.array(m.scale)
    p = np.array([params()[q.name] for q in PLANT_PARAMETERS])
    (lc, sc), (lp, sp) = _library(tmp_path, True), _library(tmp_path, False)
    comp, plain = _Model(lc, sc, p), _Model(lp, sp, p)
    # the choked flow and 1/kappa are parameter terms of the compiled form; the (u, p) terms the
    # two forms share are computed once (fmu/ccode.py: cse), so plant_pre grows by a few only
    assert sc["nd"] > sp["nd"] and sp["nc"] <= sc["nc"] <= sp["nc"] + 8, (sc, sp)
    rng = np.random.default_rng(7)
    zs, us = _states(4000, x0, rng), rng.uniform(-3.0, 3.0, 4000)
    for z, u in zip(zs, us):
        fc, fjc, Jc = comp.eval(z, u)
        fp, fjp, Jp = plain.eval(z, u)
        assert np.all(np.isfinite(fc))
        # bit for bit (tobytes: -0.0 and NaN payloads too)
        assert fc.tobytes() == fp.tobytes(), (z, u, fc - fp)
        assert fjc.tobytes() == fjp.tobytes() and Jc.tobytes() == Jp.tobytes(), (z, u)
