import math

import numpy as np
import pytest

from controller import DAC, Delay, Encoder


def test_encoder_truncates_to_floor():
    enc = Encoder()
    q = enc.resolution_rad
    assert q == pytest.approx(2 * math.pi / 4000)
    assert enc.counts(0.0) == 0
    assert enc.counts(0.999 * q) == 0
    assert enc.counts(1.001 * q) == 1
    assert enc.counts(-0.001 * q) == -1
    for c in (-7, 0, 3, 600, 3999):
        assert enc.counts(enc.to_rad(c)) == c


def test_encoder_round_mode_and_noise_mean():
    rng = np.random.default_rng(0)
    beta = rng.uniform(-1, 1, 5000)
    t, r = Encoder(), Encoder(mode="round")
    et = np.array([b / t.resolution_rad - t.counts(b) for b in beta])
    er = np.array([b / r.resolution_rad - r.counts(b) for b in beta])
    assert 0 <= et.min() and et.max() < 1
    assert abs(et.mean() - 0.5) < 0.02 and abs(er.mean()) < 0.02
    assert et.std() == pytest.approx(1 / math.sqrt(12), rel=0.05)


def test_encoder_bad_args():
    with pytest.raises(ValueError, match="counts_per_rev"):
        Encoder(0)
    with pytest.raises(ValueError, match="mode"):
        Encoder(mode="ceil")
    with pytest.raises(ValueError, match="finite"):
        Encoder().counts(float("nan"))


def test_dac_saturates_and_quantises():
    d = DAC()
    assert d.n_levels == 4096 and d.step == 20.0 / 4096
    # offset binary: code 2048 is exactly 0 V; the top level is one step below +10 V
    assert d.code(0.0) == 2048 and d.quantize(0.0) == 0.0
    assert d.quantize(100.0) == 10.0 - 20.0 / 4096 and d.quantize(-100.0) == -10.0
    assert d.code(1e-3) == 2048 and d.code(3e-3) == 2049      # half a step rounds to the next code
    assert abs(d.quantize(1.2345) - 1.2345) <= d.step / 2 + 1e-12
    vals = {d.quantize(v) for v in np.linspace(-10, 10, 20000)}
    assert len(vals) == 4096
    with pytest.raises(ValueError, match="NaN"):
        d.quantize(float("nan"))
    with pytest.raises(ValueError, match="bits"):
        DAC(bits=0)
    with pytest.raises(ValueError, match="v_min"):
        DAC(v_min=1, v_max=0)


def test_delay():
    d = Delay(1)
    assert [d.step(x) for x in (1, 2, 3)] == [0.0, 1.0, 2.0]
    assert Delay(0).step(5) == 5.0
    with pytest.raises(ValueError, match="n_samples"):
        Delay(-1)
