"""The read-only views every recursive estimator offers (RLS, BCLS, IV): ``theta``, ``P``, ``trace``."""
from __future__ import annotations

import numpy as np


class EstimateViews:
    """``theta`` = ``[a1..an, b1..bn]`` and the covariance-like ``P`` from ``_theta`` and ``_P``."""

    #: set by the estimator: the estimate, its P and the prior's scale P(0) = P0 I
    _theta: np.ndarray
    _P: np.ndarray
    P0: float

    @property
    def theta(self) -> np.ndarray:
        """Current estimate ``[a1..an, b1..bn]`` (internal buffer; copy to keep)."""
        return self._theta

    @property
    def P(self) -> np.ndarray:
        """Current ``P(k)`` (covariance for RLS; for BCLS ``(R - s sigma^2 D)^-1``; not symmetric
        in general for IV)."""
        return self._P

    #: no search range: an unbounded estimate is never "at a bound" (controller/health.py)
    at_bound = False

    @property
    def trace_limit(self) -> float:
        """``trace(P(0)) = 2n P0``: above it the covariance has diverged (wound up past the prior)."""
        return float(self._theta.size * self.P0)

    @property
    def trace(self) -> float:
        """``trace(P)``, the quantity the paper monitored in real time (section 4)."""
        return float(self._P.trace())
