"""Linearisation of the plant at a trim by CasADi Jacobians, and the analog pressure loop.

Open loop: input valve voltage ``u`` (V); outputs ``beta`` (rad) and ``dp = p_a - p_b`` (Pa);
states in SI. With the analog pressure loop of eq. 8 closed, ``u = u0 + kp*(dp_d - dp)``, the input
becomes the commanded pressure difference ``dp_d`` (Pa) and, through the D/A scale
``dp_command_gain``, the controller voltage ``v`` (V) of the ARMA model (eq. 13).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from common.constants import TS

from . import memo
from .parameters import ParameterSet
from .signal_names import signal_name, system_name
from .trim import Trim, default_model, find_trim, trim_fields

if TYPE_CHECKING:  # annotations only: discretize imports this module
    from .discretize import Discretization
    from .plant import PlantModel


@dataclass
class Linearization:
    """Continuous linear model about a trim (SI states, deviations from the trim)."""

    trim: Trim
    state_names: list[str]
    A: np.ndarray
    B: np.ndarray      # input: valve voltage, V
    C: np.ndarray      # rows: beta [rad], dp [Pa]
    D: np.ndarray
    A_cl: np.ndarray   # pressure loop closed (eq. 8)
    B_cl: np.ndarray   # input: dp_d, Pa
    kp: float
    tau: float         # pressure-loop time constant (eq. 10) read off the linearised loop, s
    tau_eq10: float    # eq. 10 evaluated with the model's volumes and valve gain, s
    dp_command_gain: float
    counts_per_rad: float
    domega_ddp: float  # d(beta'')/d(dp) at the trim, rad/s^2/Pa (F = J_hat beta'' of section 5)
    params: ParameterSet | None = None
    state_units: list[str] = field(default_factory=list)   # SI unit of each state, as state_names

    @property
    def name(self) -> str:
        """``plant at beta = 600 counts``: the python-control systems' name (legends, printing)."""
        return system_name(f"plant at beta = {self.trim.beta_counts:g} counts")

    @property
    def state_labels(self) -> list[str]:
        """The states with their units as python-control signal names (``p_a_Pa``, ``omega_rad_per_s``)."""
        units = self.state_units or [""] * len(self.state_names)
        return [signal_name(n, u) for n, u in zip(self.state_names, units)]

    def discrete(self, Ts: float | None = None) -> Discretization:
        """The controller's plant discretised with a zero-order hold (the exact discretisation
        behind eq. 13 and 18).

        Parameters
        ----------
        Ts : float, optional
            Sampling interval [s]; default ``1 / control_rate`` of the parameters (1/91 s).

        Returns
        -------
        Discretization
            From the D/A voltage [V] to ``beta`` [counts], the pressure loop closed.
        """
        from .discretize import discretize

        if Ts is None:
            Ts = self.params.Ts if self.params is not None else TS
        return discretize(self, Ts)

    def to_control(self, closed_loop: bool = False):
        """The linear model as a python-control ``StateSpace`` named for its trim.

        Parameters
        ----------
        closed_loop : bool
            False: open loop, input ``u_valve_V`` [V]; True: the pressure loop closed (eq. 8),
            input ``dp_d_Pa`` [Pa].

        Returns
        -------
        control.StateSpace
            Outputs ``beta_rad`` [rad] and ``dp_Pa`` [Pa], SI states named with their units
            (``beta_rad``, ``omega_rad_per_s``, ``p_a_Pa`` ...), deviations from the trim.
        """
        import control

        A, B = (self.A_cl, self.B_cl) if closed_loop else (self.A, self.B)
        return control.ss(A, B, self.C, self.D, states=self.state_labels,
                          inputs=["dp_d_Pa" if closed_loop else "u_valve_V"], outputs=["beta_rad", "dp_Pa"],
                          name=self.name + (", pressure loop closed" if closed_loop else ""))

    def as_dict(self) -> dict:
        """What ``pneumo linearize --json`` prints.

        Returns
        -------
        dict
            Plain Python types: the trim, A, B, C, D (SI), the discrete model at the controller's
            rate, poles, zeros, the pressure-loop time constants [s] and the reduced model (eq. 18).
        """
        from .linear_report import report_dict

        return report_dict(self, self.discrete(), self.params)

    @property
    def poles_open_loop(self) -> np.ndarray:
        """Eigenvalues of ``A`` [1/s] (the pressure loop open)."""
        return np.linalg.eigvals(self.A)

    @property
    def poles_closed_pressure_loop(self) -> np.ndarray:
        """Eigenvalues of ``A_cl`` [1/s] (the pressure loop of eq. 8 closed)."""
        return np.linalg.eigvals(self.A_cl)

    def controller_plant(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The continuous plant the digital controller sees.

        Returns
        -------
        A, B, C : numpy.ndarray
            From the D/A voltage ``v`` [V] to ``beta`` [counts], the pressure loop closed; SI
            states.
        """
        return self.A_cl, self.B_cl * self.dp_command_gain, self.C[:1] * self.counts_per_rad


def linearize(beta_counts: float, params: ParameterSet | None = None, model: PlantModel | None = None) -> Linearization:
    """Linearise the plant at the trim for ``beta_counts`` (eq. 1 and 2 about the operating point).

    Parameters
    ----------
    beta_counts : float
        Arm angle of the trim [counts].
    params : ParameterSet, optional
        The plant's parameters; default :meth:`ParameterSet.paper`.
    model : PlantModel, optional
        The CasADi model to linearise; default the one built for ``params.options``.

    Returns
    -------
    Linearization
        ``A, B, C, D`` about the trim (SI states, valve voltage [V] in, ``beta`` [rad] and ``dp``
        [Pa] out), the pressure loop closed (``A_cl``, ``B_cl``), its time constants ``tau`` and
        ``tau_eq10`` [s] (eq. 10).

    Raises
    ------
    TrimError
        No trim at ``beta_counts`` (outside the stroke, or the supply cannot hold the arm there).

    Notes
    -----
    With the model of ``params.options`` (``model`` not given) the result is kept on disk per
    angle and parameter set (:mod:`models.memo`): a repeated call reads it back, bit for bit.
    """
    params = params or ParameterSet.paper()
    if model is None:
        key = f"beta={beta_counts!r}:{type(beta_counts).__name__};{memo.params_key(params)}"
        return memo.memoized("linearization", key, lambda: _linearize(beta_counts, params, default_model(params)),
                             _fields, lambda d: _from_fields(d, params))
    return _linearize(beta_counts, params, model)


def _fields(lin: Linearization) -> dict:
    """What :mod:`models.memo` keeps of ``lin``: every field but the parameter set (the caller's)."""
    d = {k: v for k, v in vars(lin).items() if k != "params"}
    d["trim"] = trim_fields(lin.trim)
    return d


def _from_fields(d: dict, params: ParameterSet) -> Linearization:
    return Linearization(**{**d, "trim": Trim(**d["trim"]), "params": params})


def _linearize(beta_counts: float, params: ParameterSet, model: PlantModel) -> Linearization:
    import casadi as ca  # here: a linearisation read from the memo needs no CasADi

    trim = find_trim(beta_counts, params, model)
    z, u, p = model.expr["z"], model.expr["u"], model.expr["p"]
    jac = ca.Function("plant_jacobians", [z, u, p], [ca.jacobian(model.expr["zdot"], z), ca.jacobian(model.expr["zdot"], u),
                                         ca.jacobian(model.expr["y"], z), ca.jacobian(model.expr["y"], u)])
    Az, Bz, Cz, Dz = (np.asarray(m) for m in jac(trim.z, trim.u, params.vector()))
    S = model.scale
    A = (S[:, None] * Az) / S[None, :]
    B = S[:, None] * Bz
    rows = [model.output_index("beta"), model.output_index("dp")]
    C = Cz[rows] / S[None, :]
    D = Dz[rows]

    kp = params["kp"]
    c_dp = C[1]
    A_cl = A - kp * np.outer(B[:, 0], c_dp)
    B_cl = kp * B
    tau = _pressure_loop_tau(A_cl, model.state_names)

    ia, ib = model.state_index("p_a"), model.state_index("p_b")
    # eq. 9-10: d(dp')/dx with the arm locked, x the valve input; tau = 1/(kp * that gain).
    gain = B[ia, 0] - B[ib, 0]
    iw = model.state_index("omega")
    domega_ddp = 0.5 * (A[iw, ia] - A[iw, ib])
    # with spool dynamics (spool_order >= 1) the voltage drives the spool, not the pressures:
    # eq. 10's direct valve gain is then zero and its tau undefined
    tau_eq10 = 1.0 / (kp * gain) if gain != 0.0 else float("nan")
    return Linearization(trim, model.state_names, A, B, C, D, A_cl, B_cl, kp, tau, tau_eq10,
                         params["dp_command_gain"], 1.0 / params.rad_per_count, domega_ddp, params,
                         state_units=[s.unit for s in model.states])


def _pressure_loop_tau(A_cl: np.ndarray, names: list[str]) -> float:
    """Time constant of the differential-pressure mode with the arm locked (beta, omega frozen).

    The locked-arm pressure subsystem has a fast mode in which ``p_a`` and ``p_b`` move in
    opposition (the force loop of eq. 9) and slow common-mode/thermal modes; tau is -1/lambda of the
    mode whose eigenvector has the largest differential content.
    """
    idx = [i for i, n in enumerate(names) if n not in ("beta", "omega")]
    sub = A_cl[np.ix_(idx, idx)]
    lam, vec = np.linalg.eig(sub)
    ia, ib = idx.index(names.index("p_a")), idx.index(names.index("p_b"))
    diff = np.abs(vec[ia] - vec[ib]) / (np.abs(vec[ia] + vec[ib]) + 1e-300)
    k = int(np.argmax(diff))
    return float(-1.0 / lam[k].real)
