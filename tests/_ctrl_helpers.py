"""Shared closed-loop simulation for the controller tests (eq. 18 plant, lead, truncation)."""
import math

import numpy as np

from controller import design_lead, reduced_arma

TS = 1.0 / 91.0


def closed_loop_lead(J, tau, N, seed, truncate=True, fast_amp=5.0, fast_hz=10.0, dither=0.0):
    """Lead-controlled eq. 18 plant tracking 70 sin(2 pi 2 t) + fast sine (like Fig. 3)."""
    a, b = reduced_arma(J, tau, TS)
    lead = design_lead(J, tau, TS)
    rng = np.random.default_rng(seed)
    ph = rng.uniform(0, 2 * np.pi, 2)
    yt = np.zeros(N + 3)
    u = np.zeros(N + 3)
    ym = np.zeros(N)
    for k in range(N):
        j = k + 3
        yt[j] = -a @ yt[j - 3:j][::-1] + b @ u[j - 3:j][::-1]
        ym[k] = math.floor(yt[j]) if truncate else yt[j]
        t = k * TS
        r = 70 * math.sin(2 * math.pi * 2 * t + ph[0]) + fast_amp * math.sin(
            2 * math.pi * fast_hz * t + ph[1])
        u[j] = lead.step(ym[k] - r) + dither * rng.standard_normal()
    return u[3:], ym, a, b
