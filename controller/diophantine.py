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

import math

import numpy as np

__all__ = [
    "CommonFactorError",
    "sylvester_matrix",
    "solve_diophantine",
    "desired_polynomial",
    "DiophantineSolver",
]

#: Default bound on the 1-norm condition number of the column-equilibrated Sylvester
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


class DiophantineSolver:
    """Preallocated solver of eq. 20 for repeated use (order ``n``), the compiled
    ``pn_dioph_solve`` of controller/c/controller_core.c.

    The ``B`` columns of ``M`` are scaled to the 1-norm of the ``A`` columns before solving:
    with ``y`` in counts the ``b_i`` are ~1e-2 while the ``a_i`` are ~1, and without this
    equilibration the condition number would measure units rather than closeness to a common
    factor. Every column of the equilibrated matrix then has the 1-norm ``1 + sum |a_i|``.

    The system is solved by an LU factorisation with partial pivoting. ``cond`` is the exact
    1-norm condition number of the equilibrated matrix, ``||M||_1 ||M^-1||_1``, with ``M^-1``
    from the same LU (2n <= 16 columns: about the cost of the factorisation). A (near) common
    factor of ``A`` and ``B`` at distance ``delta`` gives ``cond ~ 1/delta``; an exactly zero
    pivot gives ``cond = inf``. Its numpy oracle is :func:`controller.reference.diophantine_reference`.

    Parameters
    ----------
    n : int
        Model order, 1 .. 8 (the compiled core's ``PN_MAXN``).
    cond_max : float, default 1e8
        Above this condition number :class:`CommonFactorError` is raised.
    """

    def __init__(self, n: int, cond_max: float = DEFAULT_COND_MAX):
        from . import kernels

        ffi, lib = kernels.load()
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= lib.PN_MAXN:
            raise ValueError(f"n must be an integer in 1..{lib.PN_MAXN} (the compiled core's PN_MAXN), got {n!r}")
        if not (float(cond_max) > 1.0):
            raise ValueError(f"cond_max must be > 1, got {cond_max!r}")
        self.n = int(n)
        self.cond_max = float(cond_max)
        self._ffi, self._solve = ffi, lib.pn_dioph_solve
        self._state = ffi.new("pn_dioph *")
        lib.pn_dioph_init(self._state, self.n)
        self.last_cond = math.nan

    def solve_coefficients(self, theta, a_star):
        """Eq. 20 for ``theta = [a1..an, b1..bn]`` (the form the adaptive loop uses).

        Parameters
        ----------
        theta : sequence of float, length 2n
            ``[a1..an, b1..bn]``.
        a_star : sequence of float, length 2n
            ``[1, a*1, .., a*_{2n-1}]``.

        Returns
        -------
        l : list of float
            ``[1, l1..l_{n-1}]`` (new list).
        p : list of float
            ``[p0..p_{n-1}]`` [V/count] (new list).
        cond : float
            Exact 1-norm condition number of the equilibrated ``M`` (see the class notes).

        Raises
        ------
        CommonFactorError
            As :meth:`solve`.
        ValueError
            If ``theta`` or ``a_star`` does not have ``2n`` entries.
        """
        n, m = self.n, 2 * self.n
        if len(theta) != m or len(a_star) != m:
            raise ValueError(f"theta and a_star must have 2n = {m} entries, got {len(theta)} and {len(a_star)}")
        st = self._state
        r = self._solve(st, [float(v) for v in theta], [float(v) for v in a_star], self.cond_max)
        cond = st.cond
        self.last_cond = cond
        if r:
            raise self._common_factor(r, cond)
        x, s = st.x, st.s
        return [x[i] for i in range(n)], [s * x[i] for i in range(n, m)], cond

    def _common_factor(self, r: int, cond: float) -> CommonFactorError:
        if r == 1:
            return CommonFactorError("B = 0 (or non-finite): the input has no effect on the model")
        if r == 2:
            return CommonFactorError("A and B have a common factor: Sylvester matrix is singular")
        return CommonFactorError(
            f"A and B (nearly) have a common factor: cond(M) = {cond:.3g} exceeds "
            f"cond_max = {self.cond_max:.3g}; keep the previous compensator or lower the order", cond)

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
            Exact 1-norm condition number of the equilibrated ``M`` (see the class notes).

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
        ``L = [1, l1..l_{n-1}]``, ``P = [p0..p_{n-1}]`` and the exact 1-norm condition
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
