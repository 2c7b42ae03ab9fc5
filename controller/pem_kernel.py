"""The prediction-error estimator (``"pem"``, ``"pem-damped"``) compiled: ``controller/c/pem.c``.

:class:`StructuredPEM` is the estimator runs use: the same settings, interface and arithmetic as
the Python oracle :class:`controller.pem.ReferencePEM` (model and method in :mod:`controller.pem`),
one C call per update instead of some thirty numpy operations on the 1452-point grid of
``"pem-damped"``. The library is reached through :mod:`common.native` (cffi reading
``controller/c/pem.h``); without a prebuilt copy and without a C compiler it raises
:class:`common.ccache.CBuildError` (no Python fallback).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from common import native
from common.constants import TS

from .pem import settings

__all__ = ["StructuredPEM", "load"]

_C = Path(__file__).resolve().parent / "c"
HEADER = _C / "pem.h"
SOURCES = (_C / "pem.c",)

#: pem_init's error codes (pem.h): what the settings check of controller/pem.py let through
_INIT_ERRORS = {"PEM_E_TS": "Ts", "PEM_E_FORGETTING": "forgetting", "PEM_E_P0": "P0", "PEM_E_PRIOR": "tau0 or J0",
                "PEM_E_TAU_BOUNDS": "tau_bounds", "PEM_E_GRID": "grid", "PEM_E_F_C": "f_c",
                "PEM_E_DAMPING": "the damping grid"}


def load():
    """``(ffi, lib)`` of the compiled estimator (built on first use, cached).

    Raises
    ------
    common.ccache.CBuildError
        No prebuilt copy fits and no C compiler can build it (the message says what to install).
    """
    return native.load("controller_pem", HEADER, SOURCES, what="the prediction-error estimator")


class StructuredPEM:
    """Recursive prediction-error estimator of ``(J_hat, tau)`` (and ``a`` with ``damping``),
    compiled; parameters, attributes and results as :class:`controller.pem.ReferencePEM`.

    The grid is at most ``PEM_MAX_TAU`` (256) points of ``tau`` times the damping grid, at most
    ``PEM_MAX_GRID`` (2048) in all (``controller/c/pem.h``).

    Raises
    ------
    ValueError
        A setting out of its range (one line: which, and the range).
    common.ccache.CBuildError
        The C library cannot be built (no compiler and no prebuilt copy).
    """

    reference_lags = 0

    def __init__(self, n: int = 3, Ts: float = TS, forgetting: float = 0.999,
                 P0: float = 1.0, tau0: float = 0.01, J0: float = 2e-4, tau_bounds=None,
                 grid: int = 121, f_c: float = 4.0, damping: bool = False, warmup: int | None = None,
                 min_samples: float | None = None):
        cfg = settings(n, Ts, forgetting, P0, tau0, J0, tau_bounds, grid, f_c, damping, warmup, min_samples)
        ffi, lib = load()
        nx, na = len(cfg.xs), len(cfg.damping_grid)
        if nx > lib.PEM_MAX_TAU or nx * na > lib.PEM_MAX_GRID:
            raise ValueError(f"grid must be <= {min(lib.PEM_MAX_TAU, lib.PEM_MAX_GRID // na)} points for the "
                             f"compiled estimator ({na} damping values; PEM_MAX_TAU, PEM_MAX_GRID in "
                             f"controller/c/pem.h), got {grid!r}")
        c = ffi.new("PemSettings *")
        c.Ts, c.forgetting, c.P0, c.tau0, c.J0 = cfg.Ts, cfg.forgetting, cfg.P0, cfg.tau0, cfg.J0
        c.tau_lo, c.tau_hi = cfg.tau_bounds
        c.grid, c.f_c, c.n_damp = nx, cfg.f_c, na
        c.damp[0:na] = cfg.damping_grid
        c.warmup, c.min_samples = cfg.warmup, cfg.min_samples
        st = ffi.new("PemState *")
        rc = lib.pem_init(st, c)
        if rc != lib.PEM_OK:
            what = next((v for k, v in _INIT_ERRORS.items() if getattr(lib, k) == rc), f"code {rc}")
            raise ValueError(f"the compiled prediction-error estimator rejected {what} (pem_init returned {rc})")
        self.n, self.Ts, self.forgetting, self.P0 = 3, cfg.Ts, cfg.forgetting, cfg.P0
        self.tau_bounds, self.damping, self.f = cfg.tau_bounds, cfg.damping, cfg.f
        self.warmup, self.min_samples = cfg.warmup, cfg.min_samples
        self._ffi, self._lib, self._st, self._G = ffi, lib, st, nx * na
        self._update = lib.pem_update
        self._theta_c = np.frombuffer(ffi.buffer(st.theta), dtype=np.float64)
        self._V_c = [np.frombuffer(ffi.buffer(st.V[r]), dtype=np.float64) for r in range(2)]
        # the caller's regressor array and the cffi view of its buffer (cdata, untyped)
        self._phi: np.ndarray | None = None
        self._phi_c: Any = None
        self._theta = self._theta_c.copy()

    # ------------------------------------------------------------------ model
    def model(self, tau: float, J_hat: float, a: float = 0.0) -> np.ndarray:
        """``theta = [a1, a2, a3, b1, b2, b3]`` (eq. 18 for ``a = 0``, :func:`~controller.pem.damped_arma`)."""
        out = np.empty(6)
        self._lib.pem_model(self.Ts, float(tau), float(J_hat), float(a), self._ffi.from_buffer("double[]", out))
        return out

    def reset(self, theta=None) -> None:
        """Restart from the prior (``theta`` is accepted for the RLS interface and ignored)."""
        self._lib.pem_reset(self._st)
        self._theta = self._theta_c.copy()

    # ------------------------------------------------------------------ update
    def update(self, phi, y_next: float, z=None) -> np.ndarray:
        """Add the pair ``(phi(k), y(k+1))`` (eq. 14's regressor) and re-estimate.

        Parameters
        ----------
        phi : ndarray, shape (6,)
            ``[-y(k), -y(k-1), -y(k-2), u(k), u(k-1), u(k-2)]`` [counts, V].
        y_next : float
            ``y(k+1)`` [counts].
        z : ignored

        Returns
        -------
        ndarray, shape (6,)
            The estimate (a new array when it changed, as the oracle's).
        """
        if phi is not self._phi:
            # the adaptive controller passes the one regressor array it updates in place: its
            # buffer is taken once; any other array is converted to contiguous float64 first
            arr = np.ascontiguousarray(phi, dtype=np.float64)
            if arr.shape != (6,):
                raise ValueError(f"phi must have 6 entries [-y(k), -y(k-1), -y(k-2), u(k), u(k-1), u(k-2)], "
                                 f"got shape {arr.shape}")
            self._phi, self._phi_c = (phi if arr is phi else None), self._ffi.from_buffer("double[]", arr)
        if self._update(self._st, self._phi_c, float(y_next)):
            self._theta = self._theta_c.copy()
        return self._theta

    # ------------------------------------------------------------------ results
    @property
    def theta(self) -> np.ndarray:
        """Current ``[a1, a2, a3, b1, b2, b3]`` on the structured model."""
        return self._theta

    @property
    def tau(self) -> float:
        """Estimated pressure-loop time constant [s]."""
        return self._st.tau

    @property
    def J_hat(self) -> float:
        """Estimated inertia [V s^2 / count]."""
        return self._st.J_hat

    @property
    def damping_rate(self) -> float:
        """Estimated ``a`` [1/s] (0 without ``damping``)."""
        return self._st.damping_rate

    @property
    def at_bound(self) -> bool:
        """The last estimate's grid minimum is on the first or last ``tau`` or the largest ``a``."""
        return bool(self._st.at_bound)

    @property
    def prediction_error(self) -> float:
        """``y(k+1) - theta^T phi(k)`` of the last update, before it [counts]."""
        return self._st.prediction_error

    @property
    def n_updates(self) -> int:
        """Number of updates since the last reset."""
        return int(self._st.n_updates)

    @property
    def grid_index(self) -> int:
        """Flat index ``j * grid + i`` of the last estimate's grid minimum (``-1`` before one)."""
        return int(self._st.grid_index)

    @property
    def V(self) -> np.ndarray:
        """The criterion on the grid at the last estimate (``inf`` where ``g <= 0``; ``nan`` before)."""
        return self._V_c[self._st.v_cur][:self._G].copy()

    @property
    def P(self) -> np.ndarray:
        """Approximate covariance of ``(ln tau, ln J_hat)`` (relative variances; ``P0 I`` before
        data)."""
        return np.diag([self._st.P[0], self._st.P[1]])

    @property
    def trace(self) -> float:
        """``trace(P)``: the sum of the squared relative standard errors of ``tau`` and ``J_hat``."""
        return float(self._st.P[0] + self._st.P[1])

    @property
    def trace_limit(self) -> float:
        """``trace(P)`` above which the estimate is not determined by the data: the prior's."""
        return 2.0 * self.P0
