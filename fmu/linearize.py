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
central differences. ``"dd"`` and ``"fd"`` force one of them. The directional derivatives are
checked once per plant (and set of inputs and outputs) against central differences: an FMU's
directional derivatives can be wrong (the Reference FMUs' VanDerPol gave C = 0 where C = I), and
when a matrix differs by more than :data:`DD_CHECK_RTOL` of its largest entry the differences are
used from then on. ``LinearFmu.method`` and ``LinearFmu.check`` say what was used and why.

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
    check: dict = field(default_factory=dict)  # directional derivatives against differences

    @property
    def method_text(self) -> str:
        """Which method gave the matrices, and why (for reports)."""
        what = "directional derivatives" if self.method == "dd" else "central differences"
        note = self.check.get("directional_derivatives")
        if note and "DISAGREE" in note:
            return f"central differences ({note.split(': the differences')[0]})"
        return f"{what} ({note})" if note else what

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
    """Raw continuous-time access to an ME FMU set up by FmuPlant.

    Inputs and outputs are :class:`fmu.variables.Ref` signals resolved by the plant's variable
    model (shapes after the structural parameters set at setup): whole scalars, one element of an
    FMI 3 array (``y[1]``, ``u[2]``) or a whole array (every element)."""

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
        self.vars = plant.vars
        # states in fmiGetContinuousStates order
        self.state_vars = []     # (state variable, derivative variable)
        names = []
        for d in self.md.derivatives:
            dv = d.variable
            sv = getattr(dv, "derivative", None)
            self.state_vars.append((sv, dv))
            size = self.vars.size(dv)
            base = sv.name if sv is not None else dv.name
            names += [base] if size == 1 and not dv.dimensions else [f"{base}[{i + 1}]" for i in range(size)]
        self.names = names
        self.nx = len(names)
        self._xbuf = (ctypes.c_double * max(self.nx, 1))()
        self._dxbuf = (ctypes.c_double * max(self.nx, 1))()

    def var(self, name, allowed=None, what="variable"):
        """A Ref for ``name`` (``u``, ``y[1]``, ``A[1,2]``): real types only."""
        from .variables import REAL_TYPES as _REAL

        base = self.vars.by_name.get(name)
        if base is not None and base.type not in _REAL:
            raise FmuUsageError(f"variable '{name}' has type {base.type}; only real variables can be linearised")
        return self.vars.resolve(name, allowed, what)

    def size(self, r) -> int:
        return 1 if r.offset is not None else r.size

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
                n = self.vars.size(dv)
                val = _float(getattr(sv, "nominal", None)) if sv is not None else None
                nom[k:k + n] = val if val else 1.0
                k += n
        nom = np.where(np.isfinite(nom) & (np.abs(nom) > 0), np.abs(nom), 1.0)
        return nom

    def _whole(self, r) -> list[float]:
        if self.major == 2:
            return [float(self.f.getReal([r.vr])[0])]
        fn = self.f.getFloat32 if r.type == "Float32" else self.f.getFloat64
        return [float(x) for x in fn([r.vr], nValues=r.size)]

    def get_values(self, refs) -> np.ndarray:
        out: list[float] = []
        for r in refs:
            vals = self._whole(r)
            out += [vals[r.offset]] if r.offset is not None else vals
        return np.asarray(out, dtype=float)

    def set_values(self, refs, values) -> None:
        vals = [float(x) for x in np.ravel(values)]
        k = 0
        for r in refs:
            if r.offset is not None:
                whole = self._whole(r)
                whole[r.offset] = vals[k]
                k += 1
            else:
                whole = vals[k:k + r.size]
                k += r.size
            if self.major == 2:
                self.f.setReal([r.vr], whole)
            elif r.type == "Float32":
                self.f.setFloat32([r.vr], whole)
            else:
                self.f.setFloat64([r.vr], whole)

    def directional(self, unknowns, known, index: int) -> np.ndarray:
        """d(unknowns)/d(element ``index`` of the variable of ``known``); ``unknowns``: the state
        derivative variables, then output Refs (elements picked from their whole arrays)."""
        ders, outs = unknowns
        uvars = list(ders) + [r.var for r in outs]
        seed = [0.0] * known.size
        seed[index] = 1.0
        vrs = [v.valueReference for v in uvars]
        if self.major == 2:
            col = np.asarray(self.f.getDirectionalDerivative(vrs, [known.vr], seed), dtype=float)
        else:
            n = sum(self.vars.size(v) for v in uvars)
            col = np.asarray(self.f.getDirectionalDerivative(vrs, [known.vr], seed, n), dtype=float)
        out = [col[:self.nx]]
        k = self.nx
        for r in outs:
            whole = col[k:k + r.size]
            k += r.size
            out.append(whole[[r.offset]] if r.offset is not None else whole)
        return np.concatenate(out) if out else np.zeros(0)


def _float(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


def _labels(refs) -> list[str]:
    out = []
    for r in refs:
        if r.offset is not None or (r.size == 1 and not r.var.dimensions):
            out.append(r.name)
        else:
            out += [f"{r.name}[{i + 1}]" for i in range(r.size)]
    return out


def _nominal(r) -> float:
    v = r.var
    val = _float(v.nominal) or (_float(v.declaredType.nominal) if v.declaredType is not None else None)
    return abs(val) if val else 1.0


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

#: directional derivatives and central differences must agree to this, relative to the largest
#: entry of each matrix (central differences are good to ~1e-9 relative, see the module docstring)
DD_CHECK_RTOL = 1e-5


def _jacobians_dd(acc, ins, outs, nu, ny):
    nx = acc.nx
    A, B, C, D = np.zeros((nx, nx)), np.zeros((nx, nu)), np.zeros((ny, nx)), np.zeros((ny, nu))
    ders = [dv for _, dv in acc.state_vars]
    j = 0
    for sv, dv in acc.state_vars:
        known = acc.vars.resolve(sv.name, element=False)
        for i in range(acc.vars.size(dv)):
            col = _wrap(lambda: acc.directional((ders, outs), known, i), "fmiGetDirectionalDerivative")
            A[:, j], C[:, j] = col[:nx], col[nx:]
            j += 1
    j = 0
    for r in ins:
        idx = [r.offset] if r.offset is not None else range(r.size)
        for i in idx:
            col = _wrap(lambda: acc.directional((ders, outs), r, i), "fmiGetDirectionalDerivative")
            B[:, j], D[:, j] = col[:nx], col[nx:]
            j += 1
    return A, B, C, D


def _jacobians_fd(acc, ins, outs, x0, u0, rel_step):
    nx, nu, ny = acc.nx, len(u0), len(acc.get_values(outs))
    A, B, C, D = np.zeros((nx, nx)), np.zeros((nx, nu)), np.zeros((ny, nx)), np.zeros((ny, nu))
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
    for r in ins:
        unom += [_nominal(r)] * acc.size(r)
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
    if nu:
        acc.set_values(ins, u0)
    return (A, B, C, D), {"x": hx.tolist(), "u": hu.tolist(), "rel_step": rel_step}


def _disagreement(dd, fd) -> dict:
    """Largest difference of each matrix relative to its largest entry (and to 1 for tiny ones)."""
    out = {}
    for name, a, b in zip("ABCD", dd, fd):
        if a.size == 0:
            continue
        scale = max(float(np.max(np.abs(b))), float(np.max(np.abs(a))), 1e-300)
        out[name] = float(np.max(np.abs(a - b))) / max(scale, 1e-12)
    return out


def linearize_fmu(plant, inputs, outputs, x=None, u=None, method: str = "auto",
                  rel_step: float = DEFAULT_REL_STEP, check: bool = True) -> LinearFmu:
    """Linearise an ME FMU (see the module docstring). ``inputs``/``outputs`` are variable names
    (array elements as ``y[1]``; a whole array stands for all its elements); ``inputs`` may be
    empty (a plant without inputs: ``B`` and ``D`` have no columns).

    With ``method="auto"`` and directional derivatives declared, they are compared once with
    central differences (``check``): when a matrix differs by more than :data:`DD_CHECK_RTOL` of
    its largest entry, the differences are used and ``LinearFmu.check`` says so.
    """
    if method not in ("auto", "dd", "fd"):
        raise FmuUsageError(f"method = {method!r}: use 'auto', 'dd' (directional derivatives) or 'fd'")
    acc = _Access(plant)
    ins = [acc.var(n, ("input", "parameter"), "input") for n in inputs]
    outs = [acc.var(n, None, "output") for n in outputs]
    has_dd = False
    if method in ("auto", "dd"):
        from .describe import provides_directional_derivatives

        has_dd = provides_directional_derivatives(plant, "me")
        if method == "dd" and not has_dd:
            raise FmuUsageError("the FMU does not declare directional derivatives (providesDirectionalDerivative"
                                "(s)); use method='fd'")
    x_orig = acc.get_x()
    u_orig = acc.get_values(ins)
    chk: dict = {}
    try:
        if x is not None:
            x = np.asarray(x, dtype=float).ravel()
            if x.shape != (acc.nx,):
                raise FmuUsageError(f"x has {x.size} values; the FMU has {acc.nx} states ({', '.join(acc.names)})")
            acc.set_x(x)
        if u is not None and ins:
            acc.set_values(ins, np.asarray(u, dtype=float).ravel())
        x0 = acc.get_x()
        u0 = acc.get_values(ins)
        dx0 = acc.get_dx()
        y0 = acc.get_values(outs)
        nu, ny = len(u0), len(y0)
        steps = {}
        used = "fd"
        if method == "fd" or not has_dd:
            mats, steps = _jacobians_fd(acc, ins, outs, x0, u0, rel_step)
            chk = {"directional_derivatives": "not declared by the FMU" if method == "auto" else "not used"}
        else:
            # compared once per plant and signal set (trim linearises at every iteration)
            cache = plant.__dict__.setdefault("_dd_check", {})
            key = (tuple(inputs), tuple(outputs))
            earlier = cache.get(key) if method == "auto" and check else None
            if earlier is not None and not earlier["ok"]:
                mats, steps = _jacobians_fd(acc, ins, outs, x0, u0, rel_step)
                chk = earlier["report"]
            else:
                dd = _jacobians_dd(acc, ins, outs, nu, ny)
                mats, used = dd, "dd"
                if earlier is not None:
                    chk = earlier["report"]
                elif method == "auto" and check:
                    fd, steps = _jacobians_fd(acc, ins, outs, x0, u0, rel_step)
                    diff = _disagreement(dd, fd)
                    worst = max(diff.values(), default=0.0)
                    ok = bool(np.all([np.all(np.isfinite(m)) for m in dd])) and worst <= DD_CHECK_RTOL
                    where = max(diff, key=lambda k: diff[k]) if diff else ""
                    chk = {"directional_derivatives": "checked: they agree with central differences" if ok else
                           f"the FMU's directional derivatives DISAGREE with central differences (relative "
                           f"difference {worst:.3g} in {where}): the differences are used",
                           "max_relative_difference": diff, "tolerance": DD_CHECK_RTOL, "agree": ok}
                    cache[key] = {"ok": ok, "report": chk}
                    if not ok:
                        mats, used = fd, "fd"
                else:
                    chk = {"directional_derivatives": "used unchecked (method='dd')"}
        A, B, C, D = mats
    finally:
        try:
            acc.set_x(x_orig)
            if ins:
                acc.set_values(ins, u_orig)
        except Exception:
            pass
    for name, M in (("A", A), ("B", B), ("C", C), ("D", D)):
        if not np.all(np.isfinite(M)):
            raise FmuUsageError(f"linearisation gave non-finite entries in {name}; check the operating point")
    return LinearFmu(acc.names, _labels(ins), _labels(outs), A, B, C, D, x0, u0, y0, dx0, used,
                     steps if used == "fd" else {}, chk)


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
    for r, what in ((vin, "input"), (vbeta, "beta output")):
        if acc.size(r) != 1:
            raise FmuUsageError(f"trim needs a scalar {what}: '{r.name}' is an array of {r.size} elements; "
                                f"name one element, e.g. '{r.name}[1]'")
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
    unom = _nominal(vin)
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
