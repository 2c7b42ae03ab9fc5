"""Linearisation and trim of any Model Exchange FMU.

``linearize_fmu(plant, inputs, outputs, x=None, u=None)`` returns ``A = d(der x)/dx``,
``B = d(der x)/du``, ``C = dy/dx``, ``D = dy/du`` at the FMU's current continuous state (or ``x``)
and inputs (or ``u``), in the FMU's own units; the state order is that of the model description's
``<Derivatives>`` / ``<ContinuousStateDerivative>`` list, which is the order of
``fmiGetContinuousStates``. ``plant`` is a :class:`fmu.loader.FmuPlant` opened with
``kind="me"`` and set up (after ``setup()`` an ME FMU is in continuous-time mode).

Method
------
``method="auto"`` uses the FMU's directional derivatives when the interface declares
``providesDirectionalDerivative`` (FMI 2.0) / ``providesDirectionalDerivatives`` (FMI 3.0), else
central differences. ``"dd"`` and ``"fd"`` force one of them.

Central differences perturb state ``j`` by ``h_j = rel_step * max(nominal_j, |x_j|)`` with
``rel_step = 1e-6`` by default, the nominal from ``fmiGetNominalsOfContinuousStates`` (falling
back to the state variable's ``nominal`` attribute, else 1). The truncation error of a central
difference is ``O(h^2)`` (relative ~1e-12 with this step) and the round-off error ``O(eps/h)``
(relative ~1e-10): the derivatives are good to about 1e-9 relative for a smooth model, far below
what a frequency-response comparison needs, and the step stays well away from the FMU's round-off
for pressures in Pa (h = 0.5 Pa at 5 bar) as for angles in rad (1e-6 rad). Inputs are perturbed the
same way with the input variable's nominal (default 1).

The FMU's continuous states and the inputs are restored afterwards (also on error).

``trim_fmu(plant, input, beta_output)`` solves ``der x = 0`` for the states and one input with the
``beta`` output held at its initial value (or ``beta_target``), by ``scipy.optimize.least_squares``
on the scaled residual with the Jacobian from :func:`linearize_fmu`.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass, field

import numpy as np

from .errors import FmuUsageError

__all__ = ["LinearFmu", "TrimResult", "linearize_fmu", "trim_fmu", "state_names", "TrimError"]

REAL_TYPES = ("Real", "Float64", "Float32")
DEFAULT_REL_STEP = 1e-6


class TrimError(ValueError):
    """The steady-state search did not converge."""


@dataclass
class LinearFmu:
    """A linear model of an ME FMU about an operating point (deviations, FMU units)."""

    state_names: list[str]
    input_names: list[str]
    output_names: list[str]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x0: np.ndarray
    u0: np.ndarray
    y0: np.ndarray
    dx0: np.ndarray
    method: str                      # "dd" (directional derivatives) or "fd" (central differences)
    steps: dict = field(default_factory=dict)  # the FD steps used: {"x": [...], "u": [...]}

    @property
    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.A) if self.A.size else np.array([])

    def frequency_response(self, f_hz) -> np.ndarray:
        """``G(j 2 pi f)`` with shape ``(len(f), n_outputs, n_inputs)``."""
        f = np.atleast_1d(np.asarray(f_hz, dtype=float))
        n = self.A.shape[0]
        out = np.empty((len(f), self.C.shape[0], self.B.shape[1]), dtype=complex)
        for k, fk in enumerate(f):
            s = 2j * np.pi * fk
            out[k] = self.C @ np.linalg.solve(s * np.eye(n) - self.A, self.B) + self.D
        return out


@dataclass
class TrimResult:
    x: np.ndarray
    u: float
    state_names: list[str]
    input_name: str
    beta_name: str
    beta: float
    max_rate_residual: float         # max_j |der x_j| / nominal_j  [1/s]
    nfev: int
    message: str = ""

    def as_dict(self) -> dict:
        return {"states": {n: float(v) for n, v in zip(self.state_names, self.x)},
                "input": {self.input_name: float(self.u)}, "beta": {self.beta_name: float(self.beta)},
                "max_rate_residual": float(self.max_rate_residual), "evaluations": int(self.nfev)}


# ---------------------------------------------------------------------------------------------
# access to the FMU


class _Access:
    """Raw continuous-time access to an ME FMU set up by FmuPlant."""

    def __init__(self, plant):
        if getattr(plant, "kind", None) != "me":
            md = plant.md
            if md.modelExchange is None:
                raise FmuUsageError("linearisation needs a Model Exchange interface; the FMU offers only "
                                    "Co-Simulation")
            raise FmuUsageError("linearisation needs the Model Exchange interface: open the FMU with kind='me' "
                                "(it offers both)")
        self.plant = plant
        self.md = plant.md
        self.major = plant.major
        f = getattr(plant, "fmpy", None)
        if f is None:
            f = getattr(plant, "_fmu", None)
        if f is None:
            raise FmuUsageError("the FMU is not loaded (closed?); open it again")
        if not getattr(plant, "_initialized", True):
            raise FmuUsageError("call setup() before linearising")
        self.f = f
        # states in fmiGetContinuousStates order
        self.state_vars = []     # (state variable, derivative variable)
        names = []
        for d in self.md.derivatives:
            dv = d.variable
            sv = getattr(dv, "derivative", None)
            self.state_vars.append((sv, dv))
            size = _size(dv)
            base = sv.name if sv is not None else dv.name
            names += [base] if size == 1 and not dv.dimensions else [f"{base}[{i + 1}]" for i in range(size)]
        self.names = names
        self.nx = len(names)
        self._xbuf = (ctypes.c_double * max(self.nx, 1))()
        self._dxbuf = (ctypes.c_double * max(self.nx, 1))()
        self._vars = {v.name: v for v in self.md.modelVariables}

    def var(self, name, allowed=None, what="variable"):
        v = self._vars.get(name)
        if v is None or (allowed and v.causality not in allowed):
            import difflib

            pool = sorted(n for n, x in self._vars.items() if not allowed or x.causality in allowed)
            close = difflib.get_close_matches(name, pool, n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            from .errors import UnknownVariableError

            raise UnknownVariableError(f"FMU '{self.md.modelName}' has no {what} '{name}'{hint}")
        if v.type not in REAL_TYPES:
            raise FmuUsageError(f"variable '{name}' has type {v.type}; only real variables can be linearised")
        return v

    def get_x(self) -> np.ndarray:
        if self.nx:
            self.f.getContinuousStates(self._xbuf, self.nx)
        return np.array(self._xbuf[: self.nx])

    def set_x(self, x) -> None:
        if self.nx:
            for i, v in enumerate(x):
                self._xbuf[i] = float(v)
            self.f.setContinuousStates(self._xbuf, self.nx)

    def get_dx(self) -> np.ndarray:
        if not self.nx:
            return np.zeros(0)
        if self.major == 2:
            self.f.getDerivatives(self._dxbuf, self.nx)
        else:
            self.f.getContinuousStateDerivatives(self._dxbuf, self.nx)
        return np.array(self._dxbuf[: self.nx])

    def nominals(self) -> np.ndarray:
        nom = np.ones(self.nx)
        try:
            buf = (ctypes.c_double * max(self.nx, 1))()
            self.f.getNominalsOfContinuousStates(buf, self.nx)
            nom = np.array(buf[: self.nx])
        except Exception:
            k = 0
            for sv, dv in self.state_vars:
                n = _size(dv)
                val = _float(getattr(sv, "nominal", None)) if sv is not None else None
                nom[k:k + n] = val if val else 1.0
                k += n
        nom = np.where(np.isfinite(nom) & (np.abs(nom) > 0), np.abs(nom), 1.0)
        return nom

    def get_values(self, vs) -> np.ndarray:
        if not vs:
            return np.zeros(0)
        vrs = [v.valueReference for v in vs]
        if self.major == 2:
            return np.asarray(self.f.getReal(vrs), dtype=float)
        return np.asarray(self.f.getFloat64(vrs, nValues=sum(_size(v) for v in vs)), dtype=float)

    def set_values(self, vs, values) -> None:
        if not vs:
            return
        vals = [float(x) for x in np.ravel(values)]
        vrs = [v.valueReference for v in vs]
        if self.major == 2:
            self.f.setReal(vrs, vals)
        else:
            self.f.setFloat64(vrs, vals)

    def directional(self, unknowns, known, index: int, seed_size: int) -> np.ndarray:
        seed = [0.0] * seed_size
        seed[index] = 1.0
        vrs = [v.valueReference for v in unknowns]
        if self.major == 2:
            return np.asarray(self.f.getDirectionalDerivative(vrs, [known.valueReference], seed), dtype=float)
        n = sum(_size(v) for v in unknowns)
        return np.asarray(self.f.getDirectionalDerivative(vrs, [known.valueReference], seed, n), dtype=float)


def _size(v) -> int:
    n = 1
    for s in (getattr(v, "shape", None) or ()):
        n *= int(s)
    return n


def _float(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


def _labels(vs) -> list[str]:
    out = []
    for v in vs:
        n = _size(v)
        out += [v.name] if n == 1 and not v.dimensions else [f"{v.name}[{i + 1}]" for i in range(n)]
    return out


def state_names(plant) -> list[str]:
    """Names of the continuous states of an ME FMU (array elements as ``x[1]``, ``x[2]``...)."""
    return _Access(plant).names


def _wrap(fn, what):
    from fmpy.fmi1 import FMICallException

    try:
        return fn()
    except FMICallException as exc:
        raise FmuUsageError(f"{what}: FMU call failed ({exc})") from None


# ---------------------------------------------------------------------------------------------
# linearisation


def linearize_fmu(plant, inputs, outputs, x=None, u=None, method: str = "auto",
                  rel_step: float = DEFAULT_REL_STEP) -> LinearFmu:
    """Linearise an ME FMU (see the module docstring). ``inputs``/``outputs`` are variable names."""
    if method not in ("auto", "dd", "fd"):
        raise FmuUsageError(f"method = {method!r}: use 'auto', 'dd' (directional derivatives) or 'fd'")
    acc = _Access(plant)
    ins = [acc.var(n, ("input", "parameter"), "input") for n in inputs]
    outs = [acc.var(n, None, "output") for n in outputs]
    if method in ("auto", "dd"):
        from .describe import provides_directional_derivatives

        has_dd = provides_directional_derivatives(plant, "me")
        if method == "dd" and not has_dd:
            raise FmuUsageError("the FMU does not declare directional derivatives (providesDirectionalDerivative"
                                "(s)); use method='fd'")
        method = "dd" if has_dd else "fd"

    x_orig = acc.get_x()
    u_orig = acc.get_values(ins)
    try:
        if x is not None:
            x = np.asarray(x, dtype=float).ravel()
            if x.shape != (acc.nx,):
                raise FmuUsageError(f"x has {x.size} values; the FMU has {acc.nx} states ({', '.join(acc.names)})")
            acc.set_x(x)
        if u is not None:
            acc.set_values(ins, np.asarray(u, dtype=float).ravel())
        x0 = acc.get_x()
        u0 = acc.get_values(ins)
        dx0 = acc.get_dx()
        y0 = acc.get_values(outs)
        nx, nu, ny = acc.nx, len(u0), len(y0)
        A = np.zeros((nx, nx))
        B = np.zeros((nx, nu))
        C = np.zeros((ny, nx))
        D = np.zeros((ny, nu))
        steps = {}
        if method == "dd":
            ders = [dv for _, dv in acc.state_vars]
            unknowns = ders + outs
            j = 0
            for sv, dv in acc.state_vars:
                n = _size(dv)
                for i in range(n):
                    col = _wrap(lambda: acc.directional(unknowns, sv, i, n), "fmiGetDirectionalDerivative")
                    A[:, j] = col[:nx]
                    C[:, j] = col[nx:]
                    j += 1
            j = 0
            for v in ins:
                n = _size(v)
                for i in range(n):
                    col = _wrap(lambda: acc.directional(unknowns, v, i, n), "fmiGetDirectionalDerivative")
                    B[:, j] = col[:nx]
                    D[:, j] = col[nx:]
                    j += 1
        else:
            nom = acc.nominals()
            hx = rel_step * np.maximum(nom, np.abs(x0))
            for j in range(nx):
                xp = x0.copy()
                xp[j] += hx[j]
                acc.set_x(xp)
                fp, yp = acc.get_dx(), acc.get_values(outs)
                xp[j] = x0[j] - hx[j]
                acc.set_x(xp)
                fm, ym = acc.get_dx(), acc.get_values(outs)
                A[:, j] = (fp - fm) / (2 * hx[j])
                C[:, j] = (yp - ym) / (2 * hx[j])
            acc.set_x(x0)
            unom = []
            for v in ins:
                val = _float(v.nominal) or (_float(v.declaredType.nominal) if v.declaredType is not None else None)
                unom += [abs(val) if val else 1.0] * _size(v)
            hu = rel_step * np.maximum(np.asarray(unom, dtype=float), np.abs(u0)) if nu else np.zeros(0)
            for j in range(nu):
                up = u0.copy()
                up[j] += hu[j]
                acc.set_values(ins, up)
                fp, yp = acc.get_dx(), acc.get_values(outs)
                up[j] = u0[j] - hu[j]
                acc.set_values(ins, up)
                fm, ym = acc.get_dx(), acc.get_values(outs)
                B[:, j] = (fp - fm) / (2 * hu[j])
                D[:, j] = (yp - ym) / (2 * hu[j])
            acc.set_values(ins, u0)
            steps = {"x": hx.tolist(), "u": hu.tolist(), "rel_step": rel_step}
    finally:
        try:
            acc.set_x(x_orig)
            acc.set_values(ins, u_orig)
        except Exception:
            pass
    for name, M in (("A", A), ("B", B), ("C", C), ("D", D)):
        if not np.all(np.isfinite(M)):
            raise FmuUsageError(f"linearisation gave non-finite entries in {name}; check the operating point")
    return LinearFmu(acc.names, _labels(ins), _labels(outs), A, B, C, D, x0, u0, y0, dx0, method, steps)


# ---------------------------------------------------------------------------------------------
# trim


def trim_fmu(plant, input: str, beta_output: str, x0=None, u0=None, beta_target: float | None = None,
             tol: float = 1e-9, max_nfev: int = 200, method: str = "auto", leave_at_trim: bool = False) -> TrimResult:
    """Steady state ``der x = 0`` with ``beta_output`` at ``beta_target`` (default: its value now).

    Unknowns: the continuous states and ``input``; residual: ``der x_j / nominal_j`` [1/s] and
    ``(beta - beta_target) / max(|beta_target|, 1)``. Raises :class:`TrimError` (a ValueError)
    when ``max_j |der x_j| / nominal_j`` does not fall below ``tol`` [1/s].
    The FMU's states and input are restored unless ``leave_at_trim``.
    """
    from scipy.optimize import least_squares

    acc = _Access(plant)
    vin = acc.var(input, ("input",), "input")
    vbeta = acc.var(beta_output, None, "output")
    if _size(vin) != 1 or _size(vbeta) != 1:
        raise FmuUsageError("trim needs a scalar input and a scalar beta output")
    x_orig = acc.get_x()
    u_orig = float(acc.get_values([vin])[0])
    xs = x_orig if x0 is None else np.asarray(x0, dtype=float).ravel()
    us = u_orig if u0 is None else float(u0)
    if beta_target is None:
        acc.set_x(xs)
        acc.set_values([vin], [us])
        beta_target = float(acc.get_values([vbeta])[0])
    nom = acc.nominals()
    nom = np.maximum(nom, np.abs(xs) * 1e-3 + 1e-300)
    unom = _float(vin.nominal) or 1.0
    bscale = max(abs(beta_target), 1.0)
    nx = acc.nx
    nfev = [0]

    def unpack(z):
        return z[:nx] * nom, z[nx] * unom

    def residual(z):
        x, u = unpack(z)
        acc.set_x(x)
        acc.set_values([vin], [u])
        nfev[0] += 1
        dx = acc.get_dx()
        b = acc.get_values([vbeta])[0]
        r = np.concatenate([dx / nom, [(b - beta_target) / bscale]])
        if not np.all(np.isfinite(r)):
            return np.full(nx + 1, 1e10)
        return r

    def jac(z):
        x, u = unpack(z)
        lin = linearize_fmu(plant, [input], [beta_output], x=x, u=[u], method=method)
        J = np.zeros((nx + 1, nx + 1))
        J[:nx, :nx] = lin.A * nom[None, :] / nom[:, None]
        J[:nx, nx] = lin.B[:, 0] * unom / nom
        J[nx, :nx] = lin.C[0] * nom / bscale
        J[nx, nx] = lin.D[0, 0] * unom / bscale
        return J

    z0 = np.concatenate([xs / nom, [us / unom]])
    try:
        sol = least_squares(residual, z0, jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                            max_nfev=max_nfev)
        x, u = unpack(sol.x)
        r = residual(sol.x)
        worst = float(np.max(np.abs(r[:nx]))) if nx else 0.0
        beta = float(acc.get_values([vbeta])[0])
        ok = worst < tol and abs(beta - beta_target) <= 1e-9 * bscale
        if not ok:
            k = int(np.argmax(np.abs(r[:nx]))) if nx else 0
            raise TrimError(
                f"trim did not converge after {nfev[0]} model evaluations: |der {acc.names[k]}| / nominal = "
                f"{worst:.3g} 1/s (tolerance {tol:g}), {beta_output} = {beta:.6g} (target {beta_target:.6g}); "
                "give start values closer to a steady state in [plant.start]")
        if leave_at_trim:
            x_orig, u_orig = x, u
    finally:
        acc.set_x(x_orig)
        acc.set_values([vin], [u_orig])
    return TrimResult(x, float(u), list(acc.names), input, beta_output, beta, worst, nfev[0], sol.message)
