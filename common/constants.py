"""The rig's fixed numbers, defined once (Bobrow & Jabbari, section 4).

Defaults only: a scenario may set another controller rate (``timing.control_hz``) or encoder
(``sensor.counts_per_rev``); the plant parameters ``control_rate`` and ``counts_per_rev``
(models/parameters.py) take these values too.
"""

#: the digital position controller's sampling rate [Hz] (the paper: 91 Hz)
CONTROL_RATE_HZ = 91.0
#: its sampling interval [s]
TS = 1.0 / CONTROL_RATE_HZ
#: encoder resolution [counts/rev] (the paper: 1000 lines, x4 decoding)
COUNTS_PER_REV = 4000
