"""Shared fixtures and helpers of the FMU tests (import them explicitly in each test module).

The FMUs are built once per session into a temporary cache; the reference trajectories are computed
once per session with :func:`models.simulate.simulate`.

Accuracy measure: for each output, ``max_k |y_fmu(t_k) - y_ref(t_k)| / max_k |y_ref(t_k)|`` over
the whole trajectory (the relative error of the "max abs error over max abs reference" kind).

The reference uses CVODES with rtol = 1e-12, atol = 1e-14 rather than simulate()'s defaults
(1e-10/1e-12): with the defaults the reference itself is off by up to 7e-6 in omega during the
end-stop contacts (checked against the tighter setting), which is above the 1e-6 we test for.
"""
from __future__ import annotations

import functools

import numpy as np
import pytest

from models.parameters import ParameterSet
from models.plant import build_plant
from models.simulate import simulate
from models.trim import find_trim

H = 1.0 / 9100.0
REF_RTOL, REF_ATOL = 1e-12, 1e-14
TOL = 1e-6

#: (beta_counts, input kind, duration): two full 2 s cases (both reach the stroke end) and shorter
#: ones at the other operating points, to keep the suite fast.
CASES = [(600, "step", 2.0), (1100, "sine", 2.0), (1100, "step", 0.5), (200, "step", 0.5),
         (200, "sine", 0.5), (600, "sine", 0.5)]
SHORT_CASES = [c[:2] + (0.25,) for c in CASES]


@functools.lru_cache(maxsize=None)
def params() -> ParameterSet:
    return ParameterSet.paper()


@functools.lru_cache(maxsize=None)
def model():
    return build_plant(params().options)


@functools.lru_cache(maxsize=None)
def trim(beta: float):
    return find_trim(beta, params(), model())


def input_signal(beta: float, kind: str, t: np.ndarray) -> np.ndarray:
    """Valve voltage per interval: a 0.3 V step at 10 ms, or a 0.5 V 2 Hz sine, about the trim."""
    u0 = trim(beta).u
    tk = t[:-1]
    if kind == "step":
        return np.where(tk >= 0.01, u0 + 0.3, u0)
    return u0 + 0.5 * np.sin(2 * np.pi * 2.0 * tk)


@functools.lru_cache(maxsize=None)
def reference(beta: float, kind: str, duration: float):
    """(t, u, Y) with Y[k] = outputs at t[k+1] evaluated with the input u[k] of the step just taken."""
    n = int(round(duration / H))
    t = np.arange(n + 1) * H
    u = input_signal(beta, kind, t)
    m = model()
    res = simulate(t, u, trim(beta).z, params(), m, rtol=REF_RTOL, atol=REF_ATOL)
    Y = np.asarray(m.h.map(n)(res.z[1:].T, u[None, :], params().vector())).T
    return t, u, Y


def run_plant(plant, beta: float, t: np.ndarray, u: np.ndarray, outputs) -> np.ndarray:
    """Set the start state to the trim at ``beta``, drive ``plant`` with ``u`` and collect outputs."""
    tr = trim(beta)
    plant.setup(start_values={f"{s}_start": tr.x_si[s] for s in model().state_names})
    io = plant.bind(inputs=["u_valve"], outputs=outputs)
    Y = np.empty((len(u), len(outputs)))
    for k in range(len(u)):
        Y[k] = io.step(H, u[k])
    return Y


def relative_errors(Y: np.ndarray, Yref: np.ndarray, names) -> dict:
    err = np.max(np.abs(Y - Yref), axis=0) / np.maximum(np.max(np.abs(Yref), axis=0), 1e-300)
    return dict(zip(names, err))


@pytest.fixture(scope="session")
def fmu_cache(tmp_path_factory):
    # a fixed directory: every test module that imports this fixture shares the built FMUs
    d = tmp_path_factory.getbasetemp() / "fmu_cache"
    d.mkdir(exist_ok=True)
    return d


def _build(v, kind, cache):
    from fmu.build import build_fmu

    return build_fmu(v, kind, cache_dir=cache)


@pytest.fixture(scope="session")
def fmu_cs2(fmu_cache):
    return _build(2, "cs", fmu_cache)


@pytest.fixture(scope="session")
def fmu_cs3(fmu_cache):
    return _build(3, "cs", fmu_cache)


@pytest.fixture(scope="session")
def fmu_me3(fmu_cache):
    return _build(3, "me", fmu_cache)


@pytest.fixture(scope="session")
def all_fmus(fmu_cs2, fmu_cs3, fmu_me3):
    return {"cs2": fmu_cs2, "cs3": fmu_cs3, "me3": fmu_me3}
