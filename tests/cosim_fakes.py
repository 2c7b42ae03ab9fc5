"""A scripted plant with the uniform interface, for master tests that must see every call."""
import math

import numpy as np


class FakePlant:
    """Double integrator in counts driven by its input, recording every step.

    ``fail_at``: raise at that time (like an FMU returning fmi2Error); ``nan_at``: return NaN.
    """

    output_names = ["beta", "dp", "p_a", "p_b"]

    def __init__(self, gain=2000.0, fail_at=None, nan_at=None, q=2 * math.pi / 4000):
        self.gain, self.fail_at, self.nan_at, self.q = gain, fail_at, nan_at, q
        self.calls = []  # (t, h, u)
        self.closed = False

    def setup(self, start_time=0.0, start_values=None):
        self.t = start_time
        self.x = np.array([600 * self.q, 0.0])
        self.dp = 0.0
        return self

    def bind(self, inputs, outputs):
        self.idx = [self.output_names.index(o) for o in outputs]
        return self

    def read(self):
        y = np.array([self.x[0], self.dp, 4e5 + self.dp / 2, 4e5 - self.dp / 2])
        if self.nan_at is not None and self.t >= self.nan_at:
            y[0] = math.nan
        return y[self.idx]

    def step(self, h, u_values):
        u = u_values[0]
        if self.fail_at is not None and self.t >= self.fail_at:
            raise RuntimeError(f"fmi2DoStep returned fmi2Error at t = {self.t:.4f}")
        self.calls.append((self.t, h, u))
        self.x = self.x + h * np.array([self.x[1], self.gain * self.q * u])
        self.t += h
        return self.read()

    def close(self):
        self.closed = True
