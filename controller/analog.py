"""Analog pressure (force) loop of section 3.

The digital position controller outputs a voltage ``u`` [V]; the analog board scales it into a
pressure-difference command ``dp_d`` [Pa] and closes a proportional loop around the valve (eq. 8),
which makes ``dp / dp_d`` approximately first order (eq. 11).
"""
from __future__ import annotations

import math

__all__ = ["PressureLoop", "PressureCommand"]


def _positive(name: str, value: float) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0.0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return v


class PressureLoop:
    """Proportional pressure controller, eq. 8: ``x = kp * (dp_d - dp)``.

    Parameters
    ----------
    kp : float
        Gain [V/Pa] from pressure error to valve voltage; ``> 0``. With eq. 10 it sets the time
        constant ``tau = K y (st - y) / (c1 st kp)`` of the closed pressure loop.
    v_sat : float, default 10.0
        Valve-driver saturation [V]; the output is clipped to ``[-v_sat, v_sat]``.
    """

    def __init__(self, kp: float, v_sat: float = 10.0):
        self.kp = _positive("kp", kp)
        self.v_sat = _positive("v_sat", v_sat)

    def voltage(self, dp_d: float, dp: float) -> float:
        """Valve voltage [V] for the command ``dp_d`` [Pa] and the measured ``dp`` [Pa]."""
        x = self.kp * (float(dp_d) - float(dp))
        if math.isnan(x):
            raise ValueError("dp_d and dp must be numbers, got NaN")
        return min(max(x, -self.v_sat), self.v_sat)

    def __repr__(self) -> str:
        return f"PressureLoop(kp={self.kp!r}, v_sat={self.v_sat!r})"


class PressureCommand:
    """Scale from the D/A voltage to the pressure command: ``dp_d = gain_pa_per_v * u``.

    Parameters
    ----------
    gain_pa_per_v : float
        Command scale [Pa/V], nonzero (negative flips the valve direction).
    """

    def __init__(self, gain_pa_per_v: float):
        g = float(gain_pa_per_v)
        if not math.isfinite(g) or g == 0.0:
            raise ValueError(f"gain_pa_per_v must be finite and nonzero, got {gain_pa_per_v!r}")
        self.gain_pa_per_v = g

    def pressure(self, u_volts: float) -> float:
        """Pressure-difference command [Pa] for the controller output ``u_volts`` [V]."""
        return self.gain_pa_per_v * float(u_volts)

    __call__ = pressure

    def __repr__(self) -> str:
        return f"PressureCommand(gain_pa_per_v={self.gain_pa_per_v!r})"
