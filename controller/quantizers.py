"""Sensor and actuator quantisation of the digital loop (paper section 4).

The position loop sees the arm angle only through a 4000-count incremental encoder read by an
HCTL-2000 counter, and acts only through a 12-bit D/A converter. Both are modelled here so that a
simulation can reproduce the identification difficulties of section 5 (truncation noise uniform on
[0, 1) count).

Units: :class:`Encoder` maps radians to encoder counts (the controller's output unit ``y``),
:class:`DAC` maps a requested voltage to the voltage actually produced (the controller's input unit
``u``, volts).
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

from common.constants import COUNTS_PER_REV

__all__ = ["Encoder", "DAC", "Delay"]


class Encoder:
    """Incremental quadrature encoder with a hardware counter.

    Parameters
    ----------
    counts_per_rev : int, default 4000
        Counts per revolution after quadrature decoding (1000 lines x 4 in the paper, section 4).
    mode : {"truncate", "round"}, default "truncate"
        ``"truncate"`` returns ``floor(beta / q)``: the counter only changes when an edge is
        crossed, so the reading is the lower edge of the current cell and the error is uniform
        on ``[0, q)`` (section 5: "uniformly distributed between zero and one" count).
        ``"round"`` returns the nearest count (error uniform on ``[-q/2, q/2)``), useful as a
        zero-mean comparison.

    Examples
    --------
    >>> enc = Encoder()
    >>> enc.counts(0.99 * enc.resolution_rad)
    0
    >>> enc.counts(-0.01 * enc.resolution_rad)
    -1
    """

    def __init__(self, counts_per_rev: int = COUNTS_PER_REV, mode: str = "truncate"):
        if not isinstance(counts_per_rev, (int, np.integer)) or counts_per_rev < 1:
            raise ValueError(
                f"counts_per_rev must be a positive integer (e.g. 4000), got {counts_per_rev!r}"
            )
        if mode not in ("truncate", "round"):
            raise ValueError(f"mode must be 'truncate' or 'round', got {mode!r}")
        self.counts_per_rev = int(counts_per_rev)
        self.mode = mode
        self.resolution_rad = 2.0 * math.pi / self.counts_per_rev

    def counts(self, beta_rad: float) -> int:
        """Counter reading [counts] for the arm angle ``beta_rad`` [rad]."""
        x = float(beta_rad)
        if not math.isfinite(x):
            raise ValueError(f"beta_rad must be finite, got {beta_rad!r}")
        # Tiny relative slack so that exact multiples of q (e.g. to_rad(c)) read back as c
        # despite the rounding of c*q in binary floating point.
        c = x / self.resolution_rad
        if self.mode == "truncate":
            return int(math.floor(c + 1e-12 * max(1.0, abs(c))))
        return int(math.floor(c + 0.5))

    def to_rad(self, counts: float) -> float:
        """Angle [rad] of the lower edge of cell ``counts`` (``counts * q``)."""
        return float(counts) * self.resolution_rad

    def __repr__(self) -> str:
        return f"Encoder(counts_per_rev={self.counts_per_rev}, mode={self.mode!r})"


class DAC:
    """Bipolar digital-to-analog converter in offset binary: saturation, then uniform quantisation.

    The paper's 12-bit Metrabyte board (section 4) spans +/-10 V as a bipolar converter of the
    usual kind: ``2**bits`` codes, step ``(v_max - v_min) / 2**bits`` (4.883 mV), code
    ``2**(bits-1)`` (2048) is exactly 0 V, so a zero command gives zero output; the highest level
    is one step below ``v_max`` (+9.9951 V) and ``v_min`` is code 0.

    Parameters
    ----------
    bits : int, default 12
        Resolution.
    v_min, v_max : float, default -10.0, 10.0
        Output range [V] (``v_max`` itself is not reached, as on a real offset-binary converter).
    """

    def __init__(self, bits: int = 12, v_min: float = -10.0, v_max: float = 10.0):
        if not isinstance(bits, (int, np.integer)) or not 1 <= bits <= 32:
            raise ValueError(f"bits must be an integer in 1..32, got {bits!r}")
        if not (math.isfinite(v_min) and math.isfinite(v_max) and v_max > v_min):
            raise ValueError(
                f"need finite v_min < v_max, got v_min={v_min!r}, v_max={v_max!r}"
            )
        self.bits = int(bits)
        self.v_min = float(v_min)
        self.v_max = float(v_max)
        self.n_levels = 2 ** self.bits
        self.step = (self.v_max - self.v_min) / self.n_levels

    def code(self, v: float) -> int:
        """Integer code 0 .. 2**bits - 1 written to the converter for the request ``v`` [V]
        (nearest level; requests beyond the range take the end codes)."""
        x = float(v)
        if math.isnan(x):
            raise ValueError("DAC input v is NaN; the controller must never emit NaN")
        c = math.floor((x - self.v_min) / self.step + 0.5)
        return min(max(c, 0), self.n_levels - 1)

    def quantize(self, v: float) -> float:
        """Voltage [V] actually produced for the request ``v`` [V] (saturate, then quantise)."""
        return self.v_min + self.code(v) * self.step

    def __repr__(self) -> str:
        return f"DAC(bits={self.bits}, v_min={self.v_min}, v_max={self.v_max})"


class Delay:
    """Pure delay of ``n_samples`` samples (e.g. one-sample computation delay).

    The paper's DSI-020 returns u(k) within the same interrupt (section 4, step c), so the default
    loop has no delay; this block lets a simulation test the effect of one.

    Parameters
    ----------
    n_samples : int
        Delay in samples, ``>= 0``; 0 is a pass-through.
    initial : float, default 0.0
        Value output during the first ``n_samples`` steps.
    """

    def __init__(self, n_samples: int, initial: float = 0.0):
        if not isinstance(n_samples, (int, np.integer)) or n_samples < 0:
            raise ValueError(f"n_samples must be an integer >= 0, got {n_samples!r}")
        self.n_samples = int(n_samples)
        self.initial = float(initial)
        self.reset()

    def reset(self) -> None:
        """Fill the line with ``initial``."""
        self._buf = deque([self.initial] * self.n_samples)

    def step(self, x: float) -> float:
        """Push ``x`` and return the value from ``n_samples`` steps ago."""
        if self.n_samples == 0:
            return float(x)
        self._buf.append(float(x))
        return self._buf.popleft()
