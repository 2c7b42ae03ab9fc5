"""Reference simulation of the plant with CasADi's stiff integrators (CVODES BDF or IDAS).

The input is held constant over each interval of the output grid (zero-order hold), the way a
co-simulation master drives an FMU; each interval is a separate integrator call, so the integrator
restarts cleanly at every input discontinuity. This is the yardstick every FMU is checked against.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .parameters import ParameterSet
from .plant import PlantModel, build_plant


@dataclass
class SimulationResult:
    t: np.ndarray
    z: np.ndarray          # scaled states, (N+1, nx)
    u: np.ndarray          # input held on [t_k, t_k+1), (N,)
    outputs: dict[str, np.ndarray]  # SI outputs at t (input of the following interval at t_k)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.outputs[name]


def make_stepper(model: PlantModel, h: float, method: str = "cvodes", rtol: float = 1e-10,
                 atol: float = 1e-12) -> ca.Function:
    """CasADi Function ``(z0, u, p) -> z(h)`` integrating the plant over one interval of length ``h``.

    Tolerances apply to the scaled states (pressures in 1e5 Pa, temperatures in 300 K).
    """
    z, u, p = model.expr["z"], model.expr["u"], model.expr["p"]
    opts = {"abstol": atol, "reltol": rtol, "max_num_steps": 100000}
    if method not in ("cvodes", "idas"):
        raise ValueError(f"method = {method!r}: use 'cvodes' (BDF) or 'idas'")
    dae = {"x": z, "p": ca.vertcat(u, p), "ode": model.expr["zdot"]}
    F = ca.integrator("plant_step", method, dae, 0.0, h, opts)
    zz = ca.MX.sym("z", model.nx)
    uu = ca.MX.sym("u")
    pp = ca.MX.sym("p", p.numel())
    return ca.Function("step", [zz, uu, pp], [F(x0=zz, p=ca.vertcat(uu, pp))["xf"]], ["z0", "u", "p"], ["zf"])


def simulate(t: np.ndarray, u, z0, params: ParameterSet | None = None, model: PlantModel | None = None,
             method: str = "cvodes", rtol: float = 1e-10, atol: float = 1e-12) -> SimulationResult:
    """Simulate on the uniform grid ``t`` with the input ``u`` held on each interval.

    Parameters
    ----------
    t : array (N+1,)
        Uniform time grid, s.
    u : array (N,) or callable ``u(t) -> V``
        Valve voltage per interval (a callable is sampled at the left end of each interval).
    z0 : array (nx,)
        Initial scaled state, e.g. ``find_trim(...).z``.
    """
    params = params or ParameterSet.paper()
    model = model or build_plant(params.options)
    t = np.asarray(t, dtype=float)
    h = np.diff(t)
    if t.ndim != 1 or len(t) < 2 or not np.allclose(h, h[0], rtol=1e-9, atol=0):
        raise ValueError("t must be a uniform grid of at least two points")
    n = len(t) - 1
    uv = np.array([u(tk) for tk in t[:-1]]) if callable(u) else np.asarray(u, dtype=float).ravel()
    if uv.shape != (n,):
        raise ValueError(f"u must have one value per interval ({n}), got {uv.shape}")
    step = make_stepper(model, float(h[0]), method, rtol, atol)
    sim = step.mapaccum("sim", n)
    pv = np.asarray(params.vector())
    zs = np.asarray(sim(np.asarray(z0, dtype=float), uv[None, :], pv)).T  # (n, nx)
    Z = np.vstack([np.asarray(z0, dtype=float)[None, :], zs])
    u_at = np.append(uv, uv[-1])
    Y = np.asarray(model.h.map(n + 1)(Z.T, u_at[None, :], pv))
    outputs = {name: Y[i] for i, name in enumerate(model.output_names)}
    return SimulationResult(t, Z, uv, outputs)
