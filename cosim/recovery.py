"""Recovery from a timed event, judged against the same scenario run without it (issue 19).

A run with an event (``payload-change``, ``supply-drop``) and the same run without the event are
bit-identical up to the event; after it they differ by the event's effect *and* by the closed
loop's sensitivity (through the 1-count encoder one trajectory moves by a few % with 1e-9
perturbations). So recovery is judged against the no-event run's own error band after the event
time, not against the error before the event (a heavier arm is simply easier to control):

* ``trailing_rms``: the moving RMS of the error over a *trailing* (causal) window, the value at
  ``t`` from the samples in ``(t - window, t]`` only: no look-ahead before the event, no
  zero padding at the end;
* ``peak_after_counts``: ``max |e|`` from the event on, beside the no-event run's over the same
  window;
* ``band_counts``: the largest trailing RMS of the no-event run from ``event + window`` on (the
  error band the loop shows without the event), and ``band_limit_counts`` that plus
  :data:`BAND_TOL` (a fixed lead's error is periodic, its band a line: a 0.3 % lasting change is
  not a failure to recover);
* ``time_back_s``: the time from the event after which the event run's trailing RMS stays within
  that limit to the end (0: the event never lifted it above; ``None``: not back by the end);
* ``rms_ratio_end``: RMS error over the last ``tail_s`` seconds over the no-event run's over the
  same seconds (equal windows).
"""
from __future__ import annotations

import math

import numpy as np

#: trailing window of the moving RMS [s] (two periods of the scenarios' 1 Hz reference)
WINDOW_S = 2.0
#: window of the end-of-run comparison [s]
TAIL_S = 8.0
#: relative margin of the no-event band
BAND_TOL = 0.10


def trailing_rms(e, n: int) -> np.ndarray:
    """Moving RMS of ``e`` over the ``n`` samples up to and including each one (causal); the first
    ``n - 1`` values use the samples there are (no zero padding)."""
    e = np.asarray(e, dtype=float)
    n = max(1, int(n))
    c = np.concatenate(([0.0], np.cumsum(e * e)))
    k = np.arange(1, e.size + 1)
    lo = np.maximum(k - n, 0)
    return np.sqrt(np.maximum(c[k] - c[lo], 0.0) / (k - lo))


def _samples(t, window_s):
    return max(1, int(round(window_s / (t[1] - t[0])))) if len(t) > 1 else 1


def recovery(t, e, t0, e0, t_event: float, window_s: float = WINDOW_S, tail_s: float = TAIL_S) -> dict:
    """Recovery measures (module docstring) of the error ``e`` [counts] of a run with an event at
    ``t_event`` [s] against ``e0`` of the same run without it (time bases ``t``, ``t0``)."""
    t, e, t0, e0 = (np.asarray(x, dtype=float) for x in (t, e, t0, e0))
    n = min(t.size, t0.size)
    if n < 2 or not np.allclose(t[:n], t0[:n]) or not (t[0] <= t_event < t[n - 1] - window_s):
        return {}
    t, e, e0 = t[:n], e[:n], e0[:n]
    w = _samples(t, window_s)
    r, r0 = trailing_rms(e, w), trailing_rms(e0, w)
    after = t >= t_event
    settled = t >= t_event + window_s       # the no-event band: windows wholly after the event time
    band = float(np.max(r0[settled]))
    limit = (1.0 + BAND_TOL) * band
    above = np.flatnonzero(after & (r > limit))
    if above.size == 0:
        back = 0.0
    elif above[-1] == n - 1:
        back = None
    else:
        back = float(t[above[-1] + 1] - t_event)
    tail = t >= t[-1] - tail_s

    def rms(x):
        return float(np.sqrt(np.mean(x * x)))

    peak, peak0 = float(np.max(np.abs(e[after]))), float(np.max(np.abs(e0[after])))
    return {"event_time_s": float(t_event), "window_s": window_s, "tail_s": tail_s,
            "peak_after_counts": peak, "peak_after_no_event_counts": peak0,
            "peak_ratio": peak / peak0 if peak0 > 0 else math.nan,
            "band_counts": band, "band_limit_counts": limit, "max_trailing_rms_after_counts": float(np.max(r[after])),
            "time_back_s": back,
            "rms_end_counts": rms(e[tail]), "rms_end_no_event_counts": rms(e0[tail]),
            "rms_ratio_end": rms(e[tail]) / rms(e0[tail]) if rms(e0[tail]) > 0 else math.nan}
