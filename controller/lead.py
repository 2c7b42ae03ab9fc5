"""Fixed-gain lead compensator used before adaptation starts (sections 5 and 6).

``u = -C(q) e`` with ``e = y - y_d`` [counts] (sign convention of eq. 12) and
``C(z) = K (z - z0) / (z - p0)``; in the form of eq. 12 this is ``L = 1 - p0 q^-1``,
``P = K (1 - z0 q^-1)``, so the lead is a first-order :class:`PolynomialCompensator` and the
switch to a second-order pole-placement compensator is bumpless.
"""
from __future__ import annotations

import math

import numpy as np

from .arma import reduced_arma
from .compensator import PolynomialCompensator

__all__ = ["LeadCompensator", "design_lead", "loop_frequency_response"]


class LeadCompensator:
    """Discrete first-order lead ``C(z) = K (z - z0) / (z - p0)``, ``u = -C(q) e``.

    Parameters
    ----------
    K : float
        Gain [V/count], ``> 0`` for a plant with positive gain (counts per volt).
    z0, p0 : float
        Zero and pole in ``(-1, 1)``; a lead has ``z0 > p0``.
    u_limit : float, optional
        Output clip [V].
    crossover_hz, phase_margin_deg, lead_phase_deg : float, optional
        What :func:`design_lead` designed it for: crossover [Hz], phase margin [deg] and the
        phase the lead supplies there [deg]; None for a lead given by ``K, z0, p0``.
    """

    def __init__(self, K: float, z0: float, p0: float, u_limit: float | None = None, *,
                 crossover_hz: float | None = None, phase_margin_deg: float | None = None,
                 lead_phase_deg: float | None = None):
        vals = dict(K=K, z0=z0, p0=p0)
        for name, v in vals.items():
            if not math.isfinite(float(v)):
                raise ValueError(f"{name} must be finite, got {v!r}")
        if not (-1.0 < p0 < 1.0):
            raise ValueError(f"p0 must lie in (-1, 1) for a stable compensator, got {p0!r}")
        self.K, self.z0, self.p0 = float(K), float(z0), float(p0)
        self.crossover_hz, self.phase_margin_deg, self.lead_phase_deg = crossover_hz, phase_margin_deg, lead_phase_deg
        self._comp = PolynomialCompensator(self.l, self.p, u_limit=u_limit)

    @property
    def l(self) -> np.ndarray:
        """``L(q^-1) = [1, -p0]`` of eq. 12."""
        return np.array([1.0, -self.p0])

    @property
    def p(self) -> np.ndarray:
        """``P(q^-1) = [K, -K z0]`` of eq. 12 [V/count]."""
        return np.array([self.K, -self.K * self.z0])

    def step(self, e: float) -> float:
        """``u(k)`` [V] from the position error ``e(k) = y(k) - y_d(k)`` [counts]."""
        return self._comp.step(e)

    def reset(self) -> None:
        """Zero the compensator state."""
        self._comp.reset()

    def frequency_response(self, w, Ts: float) -> np.ndarray:
        """``C(e^{j w Ts})`` for angular frequencies ``w`` [rad/s]."""
        z = np.exp(1j * np.asarray(w, dtype=float) * Ts)
        return self.K * (z - self.z0) / (z - self.p0)

    def __repr__(self) -> str:
        return f"LeadCompensator(K={self.K!r}, z0={self.z0!r}, p0={self.p0!r})"


def loop_frequency_response(a, b, w, Ts):
    """Plant ``B/A`` of eq. 13 at ``z = e^{j w Ts}`` (``a = [a1..an]``, ``b = [b1..bn]``)."""
    z = np.exp(1j * np.asarray(w, dtype=float) * Ts)
    num = np.polyval(np.asarray(b, float), z)           # b1 z^{n-1} + ... + bn
    den = np.polyval(np.concatenate(([1.0], a)), z)    # z^n + a1 z^{n-1} + ... + an
    return num / den


def design_lead(J_hat: float, tau: float, Ts: float, crossover_hz: float = 2.0,
                phase_margin_deg: float = 45.0, u_limit: float | None = None) -> LeadCompensator:
    """Design the lead for the reduced third-order plant of section 5.

    The plant is ``counts'' = u / J_hat`` behind the pressure loop ``1/(tau s + 1)``, sampled
    with a zero-order hold (eq. 18, :func:`~controller.arma.reduced_arma`). The design uses the
    exact discrete frequency response, so the sampling and hold lag are included:

    1. phase of ``G(e^{j wc Ts})`` at the crossover ``wc``;
    2. lead phase needed for the requested margin, ``phi = PM - 180 deg - arg G``;
    3. continuous lead of maximum phase ``phi`` at the prewarped frequency
       ``(2/Ts) tan(wc Ts / 2)``, mapped with Tustin (which preserves that phase at ``wc``);
    4. gain ``K`` so that ``|C G| = 1`` at ``wc``.

    Parameters
    ----------
    J_hat : float
        Inertia [V s^2 / count].
    tau : float
        Pressure-loop time constant [s].
    Ts : float
        Sampling interval [s].
    crossover_hz : float, default 2.0
        Loop-gain crossover [Hz], below a quarter of the sampling rate.
    phase_margin_deg : float, default 45.0
        Requested phase margin [deg], in ``(0, 90)``.
    u_limit : float, optional
        Output clip [V] of the returned compensator.

    Returns
    -------
    LeadCompensator
        With its design's ``crossover_hz``, ``phase_margin_deg`` and ``lead_phase_deg`` set.

    Raises
    ------
    ValueError
        If the crossover is too fast for the sampling rate, or the lead phase required exceeds
        75 deg (lower the crossover or the phase margin).
    """
    a, b = reduced_arma(J_hat, tau, Ts)
    if not (0.0 < phase_margin_deg < 90.0):
        raise ValueError(f"phase_margin_deg must be in (0, 90), got {phase_margin_deg!r}")
    if not (crossover_hz > 0 and crossover_hz < 0.25 / Ts):
        raise ValueError(
            f"crossover_hz must be in (0, {0.25 / Ts:.4g}) Hz (a quarter of the sampling "
            f"rate 1/Ts), got {crossover_hz!r}"
        )
    wc = 2.0 * math.pi * crossover_hz
    G = complex(loop_frequency_response(a, b, wc, Ts))
    approx = -math.pi - math.atan(wc * tau) - wc * Ts / 2.0
    ph = math.atan2(G.imag, G.real)
    ph += 2.0 * math.pi * round((approx - ph) / (2.0 * math.pi))
    phi = math.radians(phase_margin_deg) - math.pi - ph
    if not (0.0 < phi <= math.radians(75.0)):
        raise ValueError(
            f"a single lead cannot supply {math.degrees(phi):.1f} deg at {crossover_hz} Hz "
            f"(allowed 0..75 deg): lower crossover_hz or phase_margin_deg"
        )
    sphi = math.sin(phi)
    alpha = (1.0 - sphi) / (1.0 + sphi)
    wa = 2.0 / Ts * math.tan(wc * Ts / 2.0)
    wz, wp = wa * math.sqrt(alpha), wa / math.sqrt(alpha)
    z0 = (1.0 - wz * Ts / 2.0) / (1.0 + wz * Ts / 2.0)
    p0 = (1.0 - wp * Ts / 2.0) / (1.0 + wp * Ts / 2.0)
    zc = complex(math.cos(wc * Ts), math.sin(wc * Ts))
    K = 1.0 / (abs(G) * abs((zc - z0) / (zc - p0)))
    return LeadCompensator(K, z0, p0, u_limit=u_limit, crossover_hz=float(crossover_hz),
                           phase_margin_deg=float(phase_margin_deg), lead_phase_deg=math.degrees(phi))
