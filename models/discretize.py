"""Exact zero-order-hold discretisation and ARMA models (eq. 13-14, 18).

The controller's view of the plant: input the D/A voltage ``v`` (V) held over each sampling
interval ``T = 1/91 s``, output the arm angle in encoder counts, the analog pressure loop closed.
``A(q^-1) y = B(q^-1) u`` with ``a = [a1..an]`` and ``b = [b1..bn]`` as in eq. 13.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from typing import TYPE_CHECKING

import numpy as np

from .signal_names import system_name

if TYPE_CHECKING:  # annotations only: linearize imports this module (Linearization.discrete)
    from .linearization import Linearization


def zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation via the matrix exponential of ``[[A, B], [0, 0]] T``."""
    # imported here: scipy.linalg costs ~0.2 s, and a scenario run needs only reduced_model()
    from scipy.linalg import expm

    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * T)
    return E[:n, :n], E[:n, n:]


def arma_from_ss(Ad: np.ndarray, Bd: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ARMA coefficients (eq. 13) of a strictly proper SISO discrete system.

    ``den = det(zI - Ad)``, ``num = det(zI - Ad + Bd C) - den`` (the determinant identity
    ``C adj(zI - A) B = det(zI - A + B C) - det(zI - A)``), which is what ``scipy.signal.ss2tf``
    computes for D = 0; written out here because importing scipy.signal costs ~1.2 s.
    """
    Ad = np.atleast_2d(np.asarray(Ad, dtype=float))
    Bd = np.asarray(Bd, dtype=float).reshape(Ad.shape[0], -1)[:, :1]
    C = np.asarray(C, dtype=float).reshape(1, -1)
    den = np.poly(Ad)
    num = np.poly(Ad - np.dot(Bd, C)) + (0.0 - 1) * den
    return den[1:] / den[0], num[1:] / den[0]


@dataclass
class ReducedModel:
    """Section 5's third-order model: ``counts'' = v / J_hat`` behind ``1/(tau s + 1)`` (eq. 11).

    ``J_hat`` is in V*s^2/count: the D/A voltage that gives one count/s^2 of arm acceleration.
    """

    J_hat: float
    tau: float
    Ts: float
    name: str = "reduced model"    # python-control system name

    def state_space(self):
        """States ``[beta_counts, rate, u_filtered]``; input v [V]."""
        A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0 / self.J_hat], [0.0, 0.0, -1.0 / self.tau]])
        B = np.array([[0.0], [0.0], [1.0 / self.tau]])
        C = np.array([[1.0, 0.0, 0.0]])
        return A, B, C

    def arma(self) -> tuple[np.ndarray, np.ndarray]:
        """Exact ZOH ARMA coefficients; equal to eq. 18 (checked in the tests)."""
        A, B, C = self.state_space()
        Ad, Bd = zoh(A, B, self.Ts)
        return arma_from_ss(Ad, Bd, C)

    def to_control(self):
        """The discrete transfer function of eq. 18 (D/A volts -> counts) as python-control TF."""
        import control

        a, b = self.arma()
        return control.tf(np.r_[0.0, b], np.r_[1.0, a], self.Ts, inputs=["v_V"], outputs=["beta_counts"],
                          name=self.name)


@dataclass
class Discretization:
    Ts: float
    Ad: np.ndarray
    Bd: np.ndarray
    Cd: np.ndarray
    a: np.ndarray
    b: np.ndarray
    reduced: ReducedModel
    name: str = "plant"                                       # python-control system name
    state_labels: list[str] = field(default_factory=list)     # states with units (SI, as the continuous model)

    @property
    def poles(self) -> np.ndarray:
        """Roots of ``A(z)`` (eq. 13): the discrete poles."""
        return np.roots(np.concatenate([[1.0], self.a]))

    def to_control(self):
        """The discrete plant as python-control model.

        Returns
        -------
        control.StateSpace
            Discrete (``dt = Ts`` [s]), zero-order hold, the analog pressure loop closed: input the
            D/A voltage ``v_V`` [V], output ``beta_counts`` [counts].
        """
        import control

        return control.ss(self.Ad, self.Bd, self.Cd, np.zeros((1, 1)), self.Ts, inputs=["v_V"],
                          outputs=["beta_counts"], states=self.state_labels or None, name=self.name)

    @property
    def zeros(self) -> np.ndarray:
        """Roots of ``B(z)`` (eq. 13): the discrete zeros (none for a first-order numerator)."""
        b = np.trim_zeros(self.b, "f")
        return np.roots(b) if len(b) > 1 else np.array([])


def reduced_model(lin: Linearization, Ts: float) -> ReducedModel:
    """Section 5's reduced model at the trim of ``lin``: ``J_hat`` from the acceleration per D/A
    volt (``F = J_hat beta''``) and ``tau`` of the pressure loop (eq. 10)."""
    accel_per_volt = lin.domega_ddp * lin.dp_command_gain * lin.counts_per_rad
    return ReducedModel(J_hat=1.0 / accel_per_volt, tau=lin.tau, Ts=Ts,
                        name=lin.name.replace("plant", "reduced model eq 18", 1))


def discretize(lin: Linearization, Ts: float) -> Discretization:
    """Discretise the controller's plant (pressure loop closed, D/A volts to counts) at ``Ts``."""
    A, B, C = lin.controller_plant()
    Ad, Bd = zoh(A, B, Ts)
    a, b = arma_from_ss(Ad, Bd, C)
    return Discretization(Ts, Ad, Bd, C, a, b, reduced_model(lin, Ts),
                          name=system_name(f"{lin.name}, {1.0 / Ts:.4g} Hz ZOH"), state_labels=lin.state_labels)
