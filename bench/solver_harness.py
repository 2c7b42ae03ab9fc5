"""The CS FMU's integrator without the FMI layer, for benchmarks and statistics.

Compiles a small C driver against the ``sources/`` of a built CS FMU (plant_solver.c,
plant_model.c, plant_config.h exactly as shipped) and runs ``plant_integrate`` over a sequence of
communication steps, returning the outputs after each step, the time taken (CPU time of the
thread, which a loaded, shared machine disturbs far less than wall time) and the solver's
cumulative statistics (accepted and rejected internal steps, evaluations of f and df/dz,
factorisations). The FMI interface has no variables for these statistics; this is how
bench/bench_solver.py and tests/test_fmu_solver.py read them.
"""
from __future__ import annotations

import ctypes
import subprocess
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <string.h>
#include <time.h>
#include "plant_model.h"
#include "plant_solver.h"
#define EXPORT __attribute__((visibility("default")))
static double now(void) { struct timespec t; clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
static PlantSolverState s;
static PlantSolverWork w;
/* outputs: 0 none, 1 all (plant_h) after every step; stats: steps, rejected, f, jac, fact */
EXPORT int run(int n, double H, const double *u, const double *x0, const double *p, double rtol,
               double atol, double *Y, long *stats, double *secs, int outputs) {
    double z0[PLANT_NX], t0;
    int i, k, rc = 0;
    for (i = 0; i < PLANT_NX; ++i) z0[i] = x0[i] / PLANT_SCALE[i];
    memset(&s, 0, sizeof s);
    memset(&w, 0, sizeof w);
    s.rtol = rtol; s.atol = atol; s.max_steps = PLANT_MAX_STEPS_DEFAULT;
    plant_solver_init(&s, z0);
    t0 = now();
    for (k = 0; k < n; ++k) {
        rc = plant_integrate(&s, &w, u[k], p, 0, H);   /* p constant: one generation */
        if (rc) break;
        if (outputs) plant_outputs(&w, s.z, u[k], p, Y + (long)k * PLANT_NY);
    }
    *secs = now() - t0;
    stats[0] = s.n_steps; stats[1] = s.n_rejected; stats[2] = s.n_f; stats[3] = s.n_jac; stats[4] = s.n_fact;
    return rc;
}
EXPORT int ny(void) { return PLANT_NY; }
EXPORT const char *method(void) { return plant_solver_name(); }
"""


@dataclass
class Run:
    rc: int
    Y: np.ndarray          # outputs after each step (zeros when not asked for)
    seconds: float         # CPU time of the thread
    steps: int
    rejected: int
    f_evals: int
    jacobians: int
    factorisations: int

    def per_step(self, n: int) -> dict:
        """Statistics per communication step."""
        return {"accepted": self.steps / n, "rejected": self.rejected / n, "f": self.f_evals / n,
                "jacobians": self.jacobians / n, "factorisations": self.factorisations / n}


class SolverHarness:
    """The integrator of the CS FMU at ``fmu_path``, compiled with the FMU's own flags."""

    def __init__(self, fmu_path, workdir=None, defines=()):
        from fmu.build import CFLAGS

        self._tmp = None
        if workdir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="pneumo_solver_")
            workdir = self._tmp.name
        d = Path(workdir)
        with zipfile.ZipFile(fmu_path) as zf:
            for name in zf.namelist():
                if name.startswith("sources/"):
                    (d / Path(name).name).write_bytes(zf.read(name))
        (d / "solver_driver.c").write_text(_DRIVER)
        so = d / "solver_driver.so"
        cmd = ["gcc", *CFLAGS, *[f"-D{x}" for x in defines], "-I", str(d), str(d / "solver_driver.c"),
               str(d / "plant_solver.c"),
               str(d / "plant_model.c"), "-o", str(so), "-lm"]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        self.lib = ctypes.CDLL(str(so))
        self.lib.method.restype = ctypes.c_char_p
        self.method = self.lib.method().decode()
        self.ny = self.lib.ny()

    def run(self, u, x0_si, p_plant, H, rtol=1e-8, atol=1e-8, outputs=True) -> Run:
        u = np.ascontiguousarray(u, dtype=float)
        x0 = np.ascontiguousarray(x0_si, dtype=float)
        p = np.ascontiguousarray(p_plant, dtype=float)
        n = len(u)
        Y = np.zeros((n, self.ny))
        st = (ctypes.c_long * 5)()
        sec = ctypes.c_double()
        ptr = lambda a: a.ctypes.data_as(ctypes.c_void_p)  # noqa: E731
        rc = self.lib.run(n, ctypes.c_double(H), ptr(u), ptr(x0), ptr(p), ctypes.c_double(rtol),
                          ctypes.c_double(atol), ptr(Y), st, ctypes.byref(sec), int(bool(outputs)))
        return Run(rc, Y, sec.value, *[int(x) for x in st])


def plant_parameter_vector(params) -> np.ndarray:
    """The FMU's plant parameters (PLANT_PARAMETERS order) from a ParameterSet."""
    from models.parameters import PLANT_PARAMETERS

    return np.array([params[q.name] for q in PLANT_PARAMETERS], dtype=float)
