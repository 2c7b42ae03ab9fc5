"""Two-channel least-squares lattice for the ARX model (section 5, Fig. 5).

Two windows of the performance index (eq. 15) are provided. :class:`CovarianceLattice` (used for
Fig. 5 and ``pneumo identify --lattice``) sums the equation errors over ``k = n_max .. N-1``, the
same window for every order, with measured regressors only (covariance / exact-initialised window,
Lee, Morf & Friedlander 1981); it is the order-recursive square-root (QR) form, O(n_max^2) per
sample, exact. :class:`LatticeFilter` below is the O(n_max) recursive lattice of the pre-windowed
problem (zeros assumed before the first sample, window ``k = 0 .. N-1``).

The paper used a variable-order least-squares lattice (Jabbari & Gibson, 1988) to obtain, at every
sample ``k``, the minimum of the performance index of eq. 15,

    J_m(k) = min_theta  sum_{i <= k} lambda^(k-i) (y(i) - theta^T phi_m(i-1))^2,

for every model order ``m`` at once, ``phi_m`` being the regressor of eq. 14 with ``m`` output
lags and ``m`` input lags (``b_0 = 0``). :class:`LatticeFilter` is such a lattice: recursive in
time *and* in order, O(n_max) operations per sample, with per-stage 2 x 2 reflection
coefficients.

Model as a two-channel prediction problem
-----------------------------------------
Let ``x(k) = [y(k), u(k)]^T``. The order-``m`` *forward* prediction of ``x(k)`` from
``x(k-1) .. x(k-m)`` has, in its first (``y``) row, exactly the ARX equation error of eq. 13-14:
the regressor of both rows is ``phi_m(k-1)`` (``y`` and ``u`` lags 1..m, never ``u(k)``), so the
matrix least-squares problem decouples by rows and the ``(1, 1)`` element of the order-``m``
forward error energy matrix ``Xi_f,m(k)`` is ``J_m(k)`` of eq. 15 (``J_0`` = weighted energy of
``y``). No separate joint-process (ladder) section is needed: the ``y`` row of the forward
predictor *is* the ladder for "predict ``y(k)`` from the past of ``x``". The ``u`` row (prediction
of the input from the past) comes for free and is not used.

Recursions (multichannel a-priori LSL with error feedback)
----------------------------------------------------------
Diniz, *Adaptive Filtering*, Alg. 7.1 (a-posteriori LSL) and Alg. 7.3 (error-feedback LSL),
generalised to 2 x 2 blocks as in the multichannel / "ARMA" lattices of Lee, Morf & Friedlander
(1981), Friedlander (1982, "Lattice filters for adaptive processing", Proc. IEEE 70) and
Jabbari & Gibson (1988). Per stage ``m = 0 .. n_max - 1`` the state is: forward and backward error
energy matrices ``Xi_f,m``, ``Xi_b,m`` (2 x 2, symmetric), forward/backward reflection
coefficients ``K_f,m = Xi_b,m(k-1)^-1 Delta_m(k)`` and ``K_b,m = Xi_f,m(k)^-1 Delta_m(k)^T``
(2 x 2; ``Delta_m`` is the forward/backward cross-correlation), the last a-priori backward error
``e_b,m(k-1)`` and the conversion factor (likelihood variable) ``gamma_m(k-1)``. With
a-priori errors ``e`` and a-posteriori errors ``eps = gamma e`` (forward errors of order ``m`` at
time ``k`` convert with ``gamma_m(k-1)``, backward ones with ``gamma_m(k)``), one sample is::

    e_f,0 = e_b,0 = x(k),  gamma_0(k) = 1
    for m = 0 .. n_max:
        Xi_f,m(k)   = lambda Xi_f,m(k-1) + gamma_m(k-1) e_f,m e_f,m^T        -> J_m = Xi_f,m[0, 0]
        (m = n_max: stop)
        e_f,m+1(k)  = e_f,m(k)   - K_f,m(k-1)^T e_b,m(k-1)                    (order update)
        e_b,m+1(k)  = e_b,m(k-1) - K_b,m(k-1)^T e_f,m(k)
        K_f,m(k)    = K_f,m(k-1) + Xi_b,m(k-1)^-1 gamma_m(k-1) e_b,m(k-1) e_f,m+1(k)^T
        K_b,m(k)    = K_b,m(k-1) + Xi_f,m(k)^-1   gamma_m(k-1) e_f,m(k)   e_b,m+1(k)^T
        gamma_m+1(k) = gamma_m(k) / (1 + gamma_m(k) e_b,m(k)^T (lambda Xi_b,m(k-1))^-1 e_b,m(k))
        Xi_b,m(k)   = lambda Xi_b,m(k-1) + gamma_m(k) e_b,m(k) e_b,m(k)^T

The coefficient updates are the exact time recursions of ``Xi_b^-1 Delta`` and ``Xi_f^-1 Delta^T``
(with ``Delta_m(k) = lambda Delta_m(k-1) + gamma_m(k-1) e_b,m(k-1) e_f,m(k)^T``); ``gamma_m+1`` is
the product form of ``gamma_m - eps_b^T Xi_b,m(k)^-1 eps_b`` (matrix determinant lemma). The
energies are kept as 2 x 2 Cholesky factors (``Xi = L L^T``) updated by two Givens rotations per
rank-one term, and applied by triangular solves: during start-up they are nearly singular, and the
Gram form ``[[a, b], [b, d]]`` loses their small eigenvalue to round-off (measured ~1e-5 relative
error in ``J`` instead of ~1e-11). ``J_m = L_f,m[0, 0]^2``. Nothing is obtained by cancellation;
the plain a-posteriori order updates (``Xi_f,m+1 = Xi_f,m - Delta^T Xi_b^-1 Delta``, Diniz
Alg. 7.1) were also measured to be less accurate in start-up.

Start-up, windowing and safeguards
----------------------------------
*Pre-windowed*: ``x(k) = 0`` for ``k < 0`` and every sample contributes its equation error, as in
the batch reference of the tests. Leading all-zero samples are skipped (they change nothing in the
pre-windowed sums). The lattice starts from ``Xi_f,m(-1) = Xi_b,m(-1) = delta I``, all
coefficients zero, ``gamma = 1``: a soft prior which makes every 2 x 2 energy invertible and is
forgotten like the data (``lambda < 1``) or stays as a relative bias ``O(delta)`` (``lambda = 1``).
Each channel is scaled internally by the magnitude of its first non-zero sample (the least-squares
problem is invariant to that scaling), so ``delta = DELTA_REL = 1e-13`` is relative to the data
and the lattice does not depend on units (counts, volts). Measured against batch least squares
(24 cases: 3 seeds, noise 0.05 and 1, channel scales 1/1 and 1e3/1e-3, lambda 1 and 0.97,
n_max = 5): largest relative error in any ``J_m`` from ``k = 2 n_max + 2`` on 1.5e-11 (1e-12:
9e-11, 1e-14: 1e-9); smaller ``delta`` loses accuracy to round-off in start-up, larger ``delta``
biases (error ~ proportional to ``delta``). Safeguards: the diagonal of every Cholesky factor is
floored at ``sqrt(delta)`` (a channel that is identically zero, or whose prior has been forgotten
with ``lambda < 1``, keeps an invertible energy; no division by zero), and ``gamma`` stays in
``(0, 1]`` by construction.

Parameters (eq. 14)
-------------------
:meth:`LatticeFilter.theta` comes from the lattice: the order recursions of the a-posteriori errors
hold for the predictor polynomials, ``F_m+1(k) = [F_m(k); 0] - K_f,m(k)^T [0; G_m(k-1)]`` and
``G_m+1(k) = [0; G_m(k-1)] - K_b,m(k)^T [F_m(k); 0]`` (``F_0 = G_0 = I``), so the reflection
coefficients of the last ``n_max`` samples (a ring buffer, O(n_max) per sample to keep) give the
forward predictor of any order on request (O(order^3)); the ``y`` row of ``F_m`` is
``[1, a_1 .. a_m]`` and ``[0, -b_1 .. -b_m]``.

For the covariance window (nothing assumed before the first sample), see
:class:`CovarianceLattice` (an exact order-recursive QR update, O(n_max^2) per sample).
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

from .arma import check_order

__all__ = ["LatticeFilter", "CovarianceLattice", "WINDOWS"]

#: Data windows of the least-squares J_N: ``"covariance"`` (:class:`CovarianceLattice`, the
#: default of :func:`controller.identification.identify`) and ``"prewindowed"`` (:class:`LatticeFilter`).
WINDOWS = ("covariance", "prewindowed")

#: Initial energy ``delta`` of every stage, relative to the squared first non-zero sample of each
#: channel (see module docstring); ``sqrt(delta)`` also floors the Cholesky diagonals.
DELTA_REL = 1e-13



class LatticeFilter:
    """Least-squares lattice: ``J_m(k)`` of eq. 15 for orders ``0 .. n_max`` at every sample.

    Parameters
    ----------
    n_max : int
        Highest model order (order ``m`` = ``m`` output lags and ``m`` input lags, eq. 14).
    forgetting : float, default 1.0
        Exponential weight ``lambda`` in ``(0, 1]``.

    Notes
    -----
    Two-channel (``x = [y, u]``) a-priori least-squares lattice with error feedback, ``n_max``
    stages of 2 x 2 quantities; recursions, start-up (``delta`` prior, pre-windowing) and
    references in the module docstring. ``J[0]`` is the weighted energy of ``y`` (no model).
    After start-up (``k >= 2 n_max + 1`` with persistently exciting data) the values equal the
    batch pre-windowed weighted least-squares residual sums to ~1e-11 relative (bias ``O(delta)``);
    during start-up the under-determined orders give ``J ~ 0`` (exact fit) up to the prior.

    Per-stage state, in the internal channel scaling, is exposed read-only as
    :attr:`forward_reflection`, :attr:`backward_reflection` (``n_max x 2 x 2``),
    :attr:`forward_energy` (``(n_max + 1) x 2 x 2``), :attr:`backward_energy` and
    :attr:`conversion_factor`.
    """

    def __init__(self, n_max: int, forgetting: float = 1.0):
        self.n_max = check_order(n_max, "n_max")
        lam = float(forgetting)
        if not (0.0 < lam <= 1.0):
            raise ValueError(f"forgetting must be in (0, 1], got {forgetting!r}")
        self.forgetting = lam
        self.reset()

    def reset(self) -> None:
        """Forget all data."""
        N = self.n_max
        sd = self._lfloor = math.sqrt(DELTA_REL)
        self._sqrt_lam = math.sqrt(self.forgetting)
        self._Lf = [(sd, 0.0, sd)] * (N + 1)       # Cholesky (l11, l21, l22) of Xi_f,m(k)
        self._Lb = [(sd, 0.0, sd)] * N             # Cholesky of Xi_b,m(k-1)
        self._kf = [(0.0, 0.0, 0.0, 0.0)] * N      # K_f,m (k00, k01, k10, k11)
        self._kb = [(0.0, 0.0, 0.0, 0.0)] * N      # K_b,m
        self._eb = [(0.0, 0.0)] * N                # a-priori e_b,m(k-1)
        self._gam = [1.0] * (N + 1)                # gamma_m(k-1)
        self._J = [0.0] * (N + 1)
        self._hist: deque[tuple] = deque(maxlen=N)  # (K_f, K_b) of the last N samples, newest last
        self._scale = [0.0, 0.0]                   # |first non-zero| of y, u (0: not seen yet)
        self.n_samples = 0

    def update(self, u: float, y: float) -> np.ndarray:
        """Add the sample ``(u(k) [V], y(k) [counts])`` and return :attr:`J`.

        ``y(k)`` is predicted from the past only (``u(k)`` enters the regressor of ``y(k+1)``).
        """
        u, y = float(u), float(y)
        if not (math.isfinite(u) and math.isfinite(y)):
            raise ValueError(f"u and y must be finite, got u={u!r}, y={y!r}")
        self.n_samples += 1
        sc = self._scale
        if sc[0] == 0.0 and sc[1] == 0.0 and y == 0.0 and u == 0.0:
            return self.J                          # leading zeros: nothing to pre-window
        if sc[0] == 0.0 and y != 0.0:
            sc[0] = abs(y)
        if sc[1] == 0.0 and u != 0.0:
            sc[1] = abs(u)
        ef0 = eb0 = y / sc[0] if sc[0] else 0.0
        ef1 = eb1 = u / sc[1] if sc[1] else 0.0
        lam, N = self.forgetting, self.n_max
        sl, fl = self._sqrt_lam, self._lfloor
        Lf, Lb, kf, kb, ebs, gam, J = self._Lf, self._Lb, self._kf, self._kb, self._eb, \
            self._gam, self._J
        g = 1.0
        for m in range(N + 1):
            gf = gam[m]                            # gamma_m(k-1)
            # Xi_f,m(k) = lambda Xi_f,m(k-1) + gf e_f e_f^T, as a Cholesky update (2 Givens)
            sg = math.sqrt(gf)
            l11, l21, l22 = Lf[m]
            r11, r12, v0, v1 = sl * l11, sl * l21, sg * ef0, sg * ef1
            a11 = math.hypot(r11, v0)
            c, s = r11 / a11, v0 / a11             # a11 >= sqrt(lambda) * floor > 0
            a21 = c * r12 + s * v1
            z1 = c * v1 - s * r12
            a22 = math.hypot(sl * l22, z1)
            if a11 < fl:
                a11 = fl
            if a22 < fl:
                a22 = fl
            Lf[m] = (a11, a21, a22)
            J[m] = a11 * a11
            gam[m] = g                             # gamma_m(k), used at k+1
            if m == N:
                break
            p0, p1 = ebs[m]                        # e_b,m(k-1)
            k00, k01, k10, k11 = kf[m]
            c00, c01, c10, c11 = kb[m]
            nf0 = ef0 - (k00 * p0 + k10 * p1)      # e_f,m+1(k) = e_f,m - K_f^T e_b,m(k-1)
            nf1 = ef1 - (k01 * p0 + k11 * p1)
            nb0 = p0 - (c00 * ef0 + c10 * ef1)     # e_b,m+1(k) = e_b,m(k-1) - K_b^T e_f,m
            nb1 = p1 - (c01 * ef0 + c11 * ef1)
            # K_f += Xi_b,m(k-1)^-1 gf e_b,m(k-1) e_f,m+1^T
            b11, b21, b22 = Lb[m]
            w0 = p0 / b11
            w1 = (p1 - b21 * w0) / b22
            t1 = gf * w1 / b22
            t0 = gf * (w0 - b21 * w1 / b22) / b11
            kf[m] = (k00 + t0 * nf0, k01 + t0 * nf1, k10 + t1 * nf0, k11 + t1 * nf1)
            # K_b += Xi_f,m(k)^-1 gf e_f,m e_b,m+1^T
            w0 = ef0 / a11
            w1 = (ef1 - a21 * w0) / a22
            t1 = gf * w1 / a22
            t0 = gf * (w0 - a21 * w1 / a22) / a11
            kb[m] = (c00 + t0 * nb0, c01 + t0 * nb1, c10 + t1 * nb0, c11 + t1 * nb1)
            # gamma_m+1(k) = gamma_m(k) / (1 + gamma_m(k) e_b^T (lambda Xi_b,m(k-1))^-1 e_b)
            w0 = eb0 / b11
            w1 = (eb1 - b21 * w0) / b22
            gn = g / (1.0 + g * (w0 * w0 + w1 * w1) / lam)
            # Xi_b,m(k) = lambda Xi_b,m(k-1) + gamma_m(k) e_b e_b^T
            sg = math.sqrt(g)
            r11, r12, v0, v1 = sl * b11, sl * b21, sg * eb0, sg * eb1
            a11 = math.hypot(r11, v0)
            c, s = r11 / a11, v0 / a11
            a21 = c * r12 + s * v1
            z1 = c * v1 - s * r12
            a22 = math.hypot(sl * b22, z1)
            Lb[m] = (a11 if a11 > fl else fl, a21, a22 if a22 > fl else fl)
            ebs[m] = (eb0, eb1)
            ef0, ef1, eb0, eb1, g = nf0, nf1, nb0, nb1, gn
        self._hist.append((tuple(kf), tuple(kb)))
        return self.J

    @property
    def J(self) -> np.ndarray:
        """``[J_0, J_1, .., J_nmax]`` at the current time (minimum of eq. 15 per order)."""
        if self._scale[0] == 0.0:                  # no non-zero output yet: J = 0 exactly
            return np.zeros(self.n_max + 1)
        return np.asarray(self._J) * self._scale[0] ** 2

    def theta(self, order: int) -> np.ndarray:
        """Least-squares ``[a1..am, b1..bm]`` (eq. 14) of order ``m = order``, from the lattice."""
        m = check_order(order, "order", self.n_max)
        if self._scale[0] == 0.0 or self._scale[1] == 0.0 or len(self._hist) < 1:
            raise ValueError(f"not enough exciting data yet for order {m}")
        hist = list(self._hist)[::-1]              # hist[h]: reflection coefficients at k - h
        zero = ((0.0,) * 4,) * self.n_max
        I = np.eye(2)
        # F[h], G[h]: predictor polynomials (j + 1 coefficient matrices) of order j at time k - h.
        F = [I[None].copy() for _ in range(m + 1)]
        G = [I[None].copy() for _ in range(m + 1)]
        z = np.zeros((1, 2, 2))
        for j in range(m):
            nF, nG = [], []
            for h in range(m - j):
                kf, kb = (hist[h] if h < len(hist) else (zero, zero))
                Kf = np.array(kf[j]).reshape(2, 2)
                Kb = np.array(kb[j]).reshape(2, 2)
                Fz = np.concatenate((F[h], z))
                Gz = np.concatenate((z, G[h + 1]))
                nF.append(Fz - Kf.T @ Gz)
                nG.append(Gz - Kb.T @ Fz)
            F, G = nF, nG
        Fm = F[0]                                   # (m + 1, 2, 2), Fm[0] = I
        sy, su = self._scale
        a = Fm[1:, 0, 0]
        b = -Fm[1:, 0, 1] * (sy / su)
        return np.concatenate((a, b))

    # ---- read-only per-stage state (internal channel scaling) ----------------------------------
    @property
    def forward_reflection(self) -> np.ndarray:
        """``K_f,m`` for ``m = 0 .. n_max - 1``, shape ``(n_max, 2, 2)``."""
        return np.array(self._kf).reshape(self.n_max, 2, 2)

    @property
    def backward_reflection(self) -> np.ndarray:
        """``K_b,m`` for ``m = 0 .. n_max - 1``, shape ``(n_max, 2, 2)``."""
        return np.array(self._kb).reshape(self.n_max, 2, 2)

    @staticmethod
    def _sym(rows) -> np.ndarray:
        return np.array([[[a * a, a * b], [a * b, b * b + d * d]] for a, b, d in rows])

    @property
    def forward_energy(self) -> np.ndarray:
        """``Xi_f,m(k)`` for ``m = 0 .. n_max``, shape ``(n_max + 1, 2, 2)``."""
        return self._sym(self._Lf)

    @property
    def backward_energy(self) -> np.ndarray:
        """``Xi_b,m(k)`` for ``m = 0 .. n_max - 1``, shape ``(n_max, 2, 2)``."""
        return self._sym(self._Lb)

    @property
    def conversion_factor(self) -> np.ndarray:
        """``gamma_m(k)`` for ``m = 0 .. n_max`` (in ``(0, 1]``)."""
        return np.array(self._gam)


class CovarianceLattice:
    """Order-recursive least squares over the covariance window: ``J_m`` of eq. 15 for every order.

    For data ``x(0) .. x(k)`` (``x = [y, u]``) the performance index of order ``m`` is

        J_m(k) = min_theta  sum_{i = n_max}^{k} lambda^(k-i) (y(i) - theta^T phi_m(i-1))^2,

    the *same* window ``i = n_max .. k`` for every order ``m = 0 .. n_max``: the first equation is
    the first one whose regressor of the highest order is made of measured samples, so nothing is
    assumed about the data before ``x(0)`` (the covariance, or exact-initialised, window of Lee,
    Morf & Friedlander, IEEE TASSP 29, 1981; the pre-windowed window of :class:`LatticeFilter`
    instead charges the jump from the assumed zeros to the first samples to every order).

    Method: the square-root information (QR) form of the two-channel lattice. The joint regressor
    of sample ``i``, ordered by lag, ``z(i) = [y(i-1), u(i-1), y(i-2), u(i-2), .., y(i-n_max),
    u(i-n_max) | y(i)]``, is rotated into an upper-triangular ``R`` (``R^T R`` = weighted Gram
    matrix of the window) by Givens rotations, after scaling ``R`` by ``sqrt(lambda)``. Because
    the first ``2m`` columns of ``z`` are exactly the order-``m`` regressor ``phi_m`` of eq. 14, the
    triangular factor is order-recursive: ``J_m = sum_{j >= 2m} R[j, 2 n_max]^2`` for every ``m`` at
    once (each pair of rows of ``R`` is one lattice stage; the tail sums are the stage-by-stage
    forward error energies of the lattice), and ``theta_m`` solves ``R[:2m, :2m] x = R[:2m, -1]``.
    No prior ``delta``, no pre-windowing, no cancellation: the result equals batch least squares
    on the same window to round-off (tests: ~1e-12 relative), and is independent of the units of
    either channel. O(n_max^2) per sample; the O(n_max) recursions of :class:`LatticeFilter`
    hold for the pre-windowed window only (the covariance form of the recursive lattice needs
    the additional initial-condition recursions of Lee, Morf & Friedlander, not implemented here).

    Parameters
    ----------
    n_max : int
        Highest model order; also the length of the start-up (samples ``0 .. n_max - 1`` enter only
        as regressors).
    forgetting : float, default 1.0
        Exponential weight ``lambda`` in ``(0, 1]``.
    """

    window = "covariance"

    def __init__(self, n_max: int, forgetting: float = 1.0):
        self.n_max = check_order(n_max, "n_max")
        lam = float(forgetting)
        if not (0.0 < lam <= 1.0):
            raise ValueError(f"forgetting must be in (0, 1], got {forgetting!r}")
        self.forgetting = lam
        self.reset()

    def reset(self) -> None:
        """Forget all data."""
        N = self.n_max
        self._R = np.zeros((2 * N + 1, 2 * N + 1))
        self._past = np.zeros(2 * N)          # [y(k-1), u(k-1), .., y(k-N), u(k-N)]
        self.n_samples = 0

    @property
    def n_equations(self) -> int:
        """Equations in the window so far (``max(0, n_samples - n_max)``)."""
        return max(0, self.n_samples - self.n_max)

    def update(self, u: float, y: float) -> np.ndarray:
        """Add the sample ``(u(k) [V], y(k) [counts])`` and return :attr:`J`."""
        u, y = float(u), float(y)
        if not (math.isfinite(u) and math.isfinite(y)):
            raise ValueError(f"u and y must be finite, got u={u!r}, y={y!r}")
        if self.n_samples >= self.n_max:       # equation k: y(k) against the measured past
            R = self._R
            if self.forgetting != 1.0:
                R *= math.sqrt(self.forgetting)
            z = np.concatenate((self._past, (y,)))
            for i in range(z.size):
                zi = z[i]
                if zi == 0.0:
                    continue
                rii = R[i, i]
                r = math.hypot(rii, zi)
                c, s = rii / r, zi / r
                Ri = R[i, i:].copy()
                zt = z[i:].copy()
                R[i, i:] = c * Ri + s * zt
                z[i:] = c * zt - s * Ri
        p = self._past
        if p.size:
            p[2:] = p[:-2].copy()
            p[0], p[1] = y, u
        self.n_samples += 1
        return self.J

    @property
    def J(self) -> np.ndarray:
        """``[J_0, J_1, .., J_nmax]`` over the window ``n_max .. k`` (0 before the first equation)."""
        col2 = self._R[:, -1] ** 2
        tail = np.cumsum(col2[::-1])[::-1]
        return tail[0::2].copy()

    def theta(self, order: int) -> np.ndarray:
        """Least-squares ``[a1..am, b1..bm]`` (eq. 14) of order ``m = order`` over the window."""
        m = check_order(order, "order", self.n_max)
        k = 2 * m
        Rm = self._R[:k, :k]
        d = np.abs(np.diag(Rm))
        if self.n_equations < k or d.size == 0 or d.min() <= 1e-13 * max(d.max(), 1e-300):
            raise ValueError(f"not enough exciting data yet for order {m}")
        x = np.linalg.solve(np.triu(Rm), self._R[:k, -1])
        return np.concatenate((-x[0::2], x[1::2]))
