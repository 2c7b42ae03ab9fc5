"""Pole-placement design: the Diophantine equation ``L A + B P = A*`` (eq. 19-20).

Degrees (model order ``n``, all polynomials in ``q^-1``):

* ``A = 1 + a1 q^-1 + ... + an q^-n`` (degree n, monic)
* ``B = b1 q^-1 + ... + bn q^-n`` (no ``q^0`` term)
* ``L = 1 + l1 q^-1 + ... + l_{n-1} q^-(n-1)`` (degree n-1, monic: ``l0 = 1``)
* ``P = p0 + p1 q^-1 + ... + p_{n-1} q^-(n-1)`` (degree n-1)
* ``A* = 1 + a*1 q^-1 + ... + a*_{2n-1} q^-(2n-1)`` (degree 2n-1, the ``2n-1`` closed-loop poles)

Equating the coefficients of ``q^0 .. q^-(2n-1)`` gives the ``2n x 2n`` system
``M [l; p] = a*`` of eq. 20, ``M`` being the Sylvester matrix of ``A`` and ``B``. It is nonsingular
iff ``A`` and ``B`` are coprime (Astrom & Wittenmark, *Adaptive Control*); the ``q^0`` row just
returns ``l0 = 1``, so L comes out monic without being imposed.
"""
from __future__ import annotations

import ctypes
import math

import numpy as np

__all__ = [
    "CommonFactorError",
    "sylvester_matrix",
    "solve_diophantine",
    "desired_polynomial",
    "DiophantineSolver",
]

#: Default bound on the (estimated) 1-norm condition number of the column-equilibrated Sylvester
#: matrix, see :class:`DiophantineSolver`.
DEFAULT_COND_MAX = 1e8


class CommonFactorError(ValueError):
    """``A`` and ``B`` (nearly) share a root: eq. 20 is singular or ill-conditioned.

    Attributes
    ----------
    cond : float
        Condition number found (``inf`` if exactly singular).
    """

    def __init__(self, message: str, cond: float = math.inf):
        super().__init__(message)
        self.cond = cond


def _split(a, b):
    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    if a.size == 0 or a.size != b.size:
        raise ValueError(
            f"a = [a1..an] and b = [b1..bn] must have the same length n >= 1, "
            f"got {a.size} and {b.size}"
        )
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("a and b must be finite")
    return a, b


def sylvester_matrix(a, b) -> np.ndarray:
    """Matrix ``M`` of eq. 20 for ``a = [a1..an]``, ``b = [b1..bn]``.

    Column ``j < n`` holds ``q^-j A`` (multiplies ``l_j``), column ``n + j`` holds ``q^-j B``
    (multiplies ``p_j``); row ``i`` is the coefficient of ``q^-i``.

    Returns
    -------
    M : ndarray, shape (2n, 2n)
    """
    a, b = _split(a, b)
    n = a.size
    A = np.concatenate(([1.0], a))
    B = np.concatenate(([0.0], b))
    M = np.zeros((2 * n, 2 * n))
    for j in range(n):
        M[j:j + n + 1, j] = A
        M[j:j + n + 1, n + j] = B
    return M


def _lapack():
    """``(dgetrf, dgecon, dgetrs)``; scipy.linalg is imported on first use (it costs ~0.3 s)."""
    global _LAPACK
    if _LAPACK is None:
        from scipy.linalg import lapack

        _LAPACK = (lapack.dgetrf, lapack.dgecon, lapack.dgetrs)
    return _LAPACK


_LAPACK = None


class DiophantineSolver:
    """Preallocated solver of eq. 20 for repeated use at every sample (order ``n``).

    The ``B`` columns of ``M`` are scaled to the 1-norm of the ``A`` columns before solving:
    with ``y`` in counts the ``b_i`` are ~1e-2 while the ``a_i`` are ~1, and without this
    equilibration the condition number would measure units rather than closeness to a common
    factor. Every column of the equilibrated matrix then has the 1-norm ``1 + sum |a_i|``.

    ``cond`` is the LAPACK estimate of the 1-norm condition number of the equilibrated matrix,
    ``||M||_1 * est(||M^-1||_1)``, from its LU factors with partial pivoting (``dgetrf``, then
    ``dgecon``: Hager's method with Higham's refinement, as in LAPACK ``dlacn2``). The estimate
    never exceeds the exact ``||M||_1 ||M^-1||_1`` (up to round-off), is nearly always equal to
    it and in practice within a factor of 3, so ``cond_max`` keeps its meaning: a (near) common
    factor of ``A`` and ``B`` at distance ``delta`` gives ``cond ~ 1/delta``. An exactly zero
    pivot gives ``cond = inf``.

    The per-sample cost is three LAPACK calls on a matrix filled by one matvec, instead of an
    explicit inverse (``np.linalg.inv`` plus reductions).

    Parameters
    ----------
    n : int
        Model order.
    cond_max : float, default 1e8
        Above this condition number :class:`CommonFactorError` is raised.
    """

    def __init__(self, n: int, cond_max: float = DEFAULT_COND_MAX):
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= 32:
            raise ValueError(f"n must be an integer in 1..32, got {n!r}")
        if not (float(cond_max) > 1.0):
            raise ValueError(f"cond_max must be > 1, got {cond_max!r}")
        self.n = n = int(n)
        self.cond_max = float(cond_max)
        m = 2 * n
        # Placement matrix T with M.ravel(order="F") = T @ [1, a1..an, s b1..s bn]: one matvec
        # fills M, directly in the column-major layout LAPACK wants (no copy in dgetrf).
        T = np.zeros((m * m, 2 * n + 1))
        for j in range(n):
            for i in range(n + 1):
                T[j * m + j + i, i] = 1.0
            for i in range(1, n + 1):
                T[(n + j) * m + j + i, n + i] = 1.0
        self._T = T
        self._v = np.empty(2 * n + 1)
        self._v[0] = 1.0
        self._va = self._v[1:n + 1]
        self._vb = self._v[n + 1:]
        self._vab = self._v[1:]
        self._Mflat = np.empty(m * m)
        self._M = self._Mflat.reshape((m, m), order="F")
        self.last_cond = math.nan
        self._kernel_setup()

    def _kernel_setup(self) -> None:
        """Bind the compiled solve (controller/c/kernels.c), which calls the same LAPACK routines."""
        from . import kernels

        self._kfn = None
        lib = kernels.load()
        if lib is None:
            return
        n, m = self.n, 2 * self.n
        self._kM = np.zeros(m * m)
        self._kpiv = np.zeros(m, dtype=np.intc)
        self._kwork = np.zeros(4 * m)
        self._kiwork = np.zeros(m, dtype=np.intc)
        self._kx = np.zeros(m)
        self._ktheta = (ctypes.c_double * m)()
        getrf, gecon, getrs = kernels.lapack_pointers()
        ctx = kernels.DiophCtx(n=n, M=self._kM.ctypes.data, ipiv=self._kpiv.ctypes.data, work=self._kwork.ctypes.data,
                               iwork=self._kiwork.ctypes.data, x=self._kx.ctypes.data, getrf=getrf, gecon=gecon,
                               getrs=getrs)
        self._kctx = ctx
        self._kctx_addr = ctypes.addressof(ctx)
        self._ktheta_addr = ctypes.addressof(self._ktheta)
        self._kfn = lib.pneumo_dioph_solve
        self._kastar = None
        self._kastar_addr = 0

    def solve_coefficients(self, theta: list, a_star):
        """Hot-path form of :meth:`solve`: eq. 20 for ``theta = [a1..an, b1..bn]`` (a list).

        Parameters
        ----------
        theta : list of float, length 2n
            ``[a1..an, b1..bn]``, e.g. ``rls.theta.tolist()``.
        a_star : ndarray, shape (2n,)
            ``[1, a*1, .., a*_{2n-1}]`` (float64).

        Returns
        -------
        l : list of float
            ``[1, l1..l_{n-1}]`` (new list).
        p : list of float
            ``[p0..p_{n-1}]`` [V/count] (new list).
        cond : float
            Condition-number estimate of the equilibrated ``M`` (see the class notes).

        Raises
        ------
        CommonFactorError
            As :meth:`solve`.
        """
        kfn = self._kfn
        if kfn is not None:
            if a_star is not self._kastar:
                self._kastar = a_star = np.ascontiguousarray(a_star, dtype=float)
                self._kastar_addr = a_star.ctypes.data
            self._ktheta[:] = theta
            r = kfn(self._kctx_addr, self._ktheta_addr, self._kastar_addr, self.cond_max)
            ctx = self._kctx
            cond = ctx.cond
            self.last_cond = cond
            if r:
                raise self._common_factor(r, cond)
            n, s = self.n, ctx.s
            x = self._kx.tolist()
            return x[:n], [s * v for v in x[n:]], cond
        return self._solve_coefficients_py(theta, a_star)

    def _common_factor(self, r: int, cond: float) -> CommonFactorError:
        if r == 1:
            return CommonFactorError("B = 0 (or non-finite): the input has no effect on the model")
        if r == 2:
            return CommonFactorError("A and B have a common factor: Sylvester matrix is singular")
        return CommonFactorError(
            f"A and B (nearly) have a common factor: cond(M) = {cond:.3g} exceeds "
            f"cond_max = {self.cond_max:.3g}; keep the previous compensator or lower the order", cond)

    def _solve_coefficients_py(self, theta: list, a_star):
        """The solve through scipy's LAPACK wrappers: the reference of the compiled kernel."""
        n = self.n
        ta, tb = theta[:n], theta[n:]
        norm_a = 1.0 + sum(map(abs, ta))
        norm_b = sum(map(abs, tb))
        if not (norm_b > 0.0) or not math.isfinite(norm_a + norm_b):
            self.last_cond = math.inf
            raise CommonFactorError("B = 0 (or non-finite): the input has no effect on the model")
        s = norm_a / norm_b
        # v = [1, a1..an, s b1..s bn]; M (column-major) = T v.
        self._vab[:] = ta + [s * x for x in tb]
        np.dot(self._T, self._v, out=self._Mflat)
        getrf, gecon, getrs = _lapack()  # scipy.linalg only when this path runs
        lu, piv, info = getrf(self._M, 1)
        if info != 0:
            self.last_cond = math.inf
            raise CommonFactorError("A and B have a common factor: Sylvester matrix is singular")
        rcond = gecon(lu, norm_a)[0]
        cond = 1.0 / rcond if rcond > 0.0 else math.inf
        self.last_cond = cond
        if not cond <= self.cond_max:
            raise CommonFactorError(
                f"A and B (nearly) have a common factor: cond(M) = {cond:.3g} exceeds "
                f"cond_max = {self.cond_max:.3g}; keep the previous compensator or lower the order",
                cond,
            )
        x = getrs(lu, piv, a_star)[0].tolist()
        return x[:n], [s * v for v in x[n:]], cond

    def solve(self, a, b, a_star):
        """Solve ``L A + B P = A*`` (eq. 20, ``M [l; p] = a*``).

        Parameters
        ----------
        a, b : array_like, shape (n,)
            ``[a1..an]``, ``[b1..bn]``.
        a_star : ndarray, shape (2n,)
            ``[1, a*1, .., a*_{2n-1}]``.

        Returns
        -------
        l : ndarray, shape (n,)
            ``[1, l1..l_{n-1}]``.
        p : ndarray, shape (n,)
            ``[p0..p_{n-1}]`` [V/count].
        cond : float
            Estimated 1-norm condition number of the equilibrated ``M`` (see the class notes).

        Raises
        ------
        CommonFactorError
            If ``cond > cond_max`` or ``M`` is singular (then ``last_cond`` is still set).
        """
        n = self.n
        a = np.asarray(a, dtype=float).ravel()
        b = np.asarray(b, dtype=float).ravel()
        if a.size != n or b.size != n:
            raise ValueError(f"a and b must have n = {n} entries, got {a.size} and {b.size}")
        a_star = np.ascontiguousarray(a_star, dtype=float)
        l, p, cond = self.solve_coefficients(a.tolist() + b.tolist(), a_star)
        return np.array(l), np.array(p), cond


def solve_diophantine(a, b, a_star, cond_max: float = DEFAULT_COND_MAX):
    """Solve eq. 19-20, ``L A + B P = A*``, for the compensator of eq. 12.

    Parameters
    ----------
    a : array_like, shape (n,)
        ``[a1..an]`` of ``A(q^-1)`` (leading 1 implied).
    b : array_like, shape (n,)
        ``[b1..bn]`` of ``B(q^-1)``.
    a_star : array_like, shape (<= 2n,)
        ``[1, a*1, ..]`` of the desired closed-loop polynomial (degree at most 2n-1; shorter
        arrays are zero-padded), e.g. from :func:`desired_polynomial`.
    cond_max : float, default 1e8
        Condition-number bound, see :class:`DiophantineSolver`.

    Returns
    -------
    l, p, cond
        ``L = [1, l1..l_{n-1}]``, ``P = [p0..p_{n-1}]`` and the estimated 1-norm condition
        number of the equilibrated Sylvester matrix (see :class:`DiophantineSolver`).

    Raises
    ------
    CommonFactorError
        If ``A`` and ``B`` (nearly) share a root.
    ValueError
        For inconsistent sizes.
    """
    a, b = _split(a, b)
    n = a.size
    a_star = np.asarray(a_star, dtype=float).ravel()
    if a_star.size == 0 or a_star.size > 2 * n:
        raise ValueError(
            f"a_star must have 1..2n = {2 * n} coefficients [1, a*1, ..], got {a_star.size}"
        )
    if a_star[0] != 1.0:
        raise ValueError(f"a_star[0] must be 1 (monic A*), got {a_star[0]!r}")
    rhs = np.zeros(2 * n)
    rhs[:a_star.size] = a_star
    l, p, cond = DiophantineSolver(n, cond_max).solve(a, b, rhs)
    return l, p, cond


def desired_polynomial(n: int, Ts: float, wn: float, zeta: float, fast_poles=None) -> np.ndarray:
    """Desired closed-loop polynomial ``A*(q^-1)`` of degree ``2n - 1`` (section 6).

    As in the paper, the dominant pair is specified in continuous time,
    ``s = -zeta wn +/- j wn sqrt(1 - zeta^2)``, and mapped with ``z = exp(s Ts)``; the remaining
    ``2n - 3`` roots are real and faster (smaller magnitude).

    Parameters
    ----------
    n : int
        Model order (``n >= 2``; for ``n = 1`` only one pole exists and the dominant pair
        cannot be placed).
    Ts : float
        Sampling interval [s].
    wn : float
        Dominant natural frequency [rad/s], ``0 < wn Ts < pi``.
    zeta : float
        Dominant damping ratio, ``> 0`` (``>= 1`` gives two real poles).
    fast_poles : float or sequence of float, optional
        The ``2n - 3`` remaining real z-plane poles, each in ``(-1, 1)``. A float repeats one
        value. Default: distinct poles ``|z_d| / 2^i, i = 1 .. 2n-3`` (distinct roots keep the
        closed loop well conditioned).

    Returns
    -------
    a_star : ndarray, shape (2n,)
        ``[1, a*1, .., a*_{2n-1}]``.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 2 <= n <= 32:
        raise ValueError(f"n must be an integer in 2..32 for a dominant pair, got {n!r}")
    for name, v in (("Ts", Ts), ("wn", wn), ("zeta", zeta)):
        if not (math.isfinite(float(v)) and float(v) > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    if wn * Ts >= math.pi:
        raise ValueError(
            f"wn * Ts = {wn * Ts:.3g} must be < pi (wn below the Nyquist frequency "
            f"{math.pi / Ts:.4g} rad/s)"
        )
    if zeta < 1.0:
        s = complex(-zeta * wn, wn * math.sqrt(1.0 - zeta * zeta))
        zd = np.exp(s * Ts)
        dom = [zd, zd.conjugate()]
    else:
        r = math.sqrt(zeta * zeta - 1.0)
        dom = [math.exp(-wn * (zeta - r) * Ts), math.exp(-wn * (zeta + r) * Ts)]
    mag = max(abs(z) for z in dom)
    k = 2 * n - 3
    if fast_poles is None:
        fast = [mag / 2.0 ** (i + 1) for i in range(k)]
    else:
        fp = np.atleast_1d(np.asarray(fast_poles, dtype=float)).ravel()
        if fp.size == 1:
            fp = np.repeat(fp, k)
        if fp.size != k:
            raise ValueError(f"fast_poles needs 2n - 3 = {k} values (or one float), got {fp.size}")
        if not np.all(np.abs(fp) < 1.0):
            raise ValueError(f"fast_poles must lie in (-1, 1) (stable), got {fp.tolist()}")
        fast = fp.tolist()
    c = np.real(np.poly(np.array(dom + fast, dtype=complex)))
    return c
