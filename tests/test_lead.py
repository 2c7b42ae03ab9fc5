import numpy as np
import pytest

from controller import LeadCompensator, design_lead, reduced_arma
from controller.lead import loop_frequency_response

TS = 1 / 91


@pytest.mark.parametrize("tau", [0.005, 0.01, 0.02, 0.03])
@pytest.mark.parametrize("J", [1e-4, 1e-3])
def test_lead_stabilises_reduced_plant(J, tau):
    lead = design_lead(J, tau, TS, crossover_hz=2.0, phase_margin_deg=45.0)
    a, b = reduced_arma(J, tau, TS)
    # closed loop: A (z - p0) + B K (z - z0) with u = -C e
    den = np.polymul(np.r_[1.0, a], [1.0, -lead.p0])
    num = np.polymul(b, [lead.K, -lead.K * lead.z0])
    char = np.polyadd(den, np.r_[0.0, num])
    assert np.abs(np.roots(char)).max() < 1.0
    wc = 2 * np.pi * 2.0
    L = lead.frequency_response(wc, TS) * loop_frequency_response(a, b, wc, TS)
    assert abs(L) == pytest.approx(1.0, rel=1e-9)
    pm = 180.0 + np.degrees(np.angle(L))
    assert pm == pytest.approx(45.0, abs=1e-6)


def test_lead_step_sign_convention():
    lead = LeadCompensator(0.05, 0.96, 0.6)
    u = lead.step(10.0)  # y above the reference -> push back (u < 0)
    assert u == pytest.approx(-0.5)
    lead.reset()
    assert lead.step(0.0) == 0.0


def test_lead_design_errors():
    with pytest.raises(ValueError, match="crossover_hz"):
        design_lead(1e-4, 0.02, TS, crossover_hz=40.0)
    with pytest.raises(ValueError, match="lead cannot supply"):
        design_lead(1e-4, 0.03, TS, crossover_hz=10.0, phase_margin_deg=60.0)
    with pytest.raises(ValueError, match="p0"):
        LeadCompensator(1.0, 0.9, 1.2)
