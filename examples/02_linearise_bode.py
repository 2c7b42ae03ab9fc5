# %% [markdown]
# # Linearise along the stroke, Bode plots and margins with python-control
# The controller's plant (D/A volts -> encoder counts, the analog pressure loop closed, 91 Hz
# zero-order hold) at three positions, against section 5's reduced third-order model (eq. 18).

# %%
import control
import numpy as np

import models

lins = {beta: models.linearize(beta) for beta in (200, 600, 1000)}
for beta, lin in lins.items():
    rep = lin.as_dict()             # what 'pneumo linearize --beta B --json' prints
    print(f"beta {beta}: tau = {rep['tau_pressure_loop_s'] * 1e3:.2f} ms, "
          f"J_hat = {rep['reduced']['J_hat']:.3g} V s^2/count")

# %%
plants = [lin.discrete().to_control() for lin in lins.values()]
reduced = lins[600].discrete().reduced.to_control()
# each system is named for its angle (legend) and its states carry their units:
print(plants[1].name, plants[1].state_labels)
resp = control.bode_plot(plants + [reduced], omega=2 * np.pi * np.logspace(-1, np.log10(45), 200),
                         Hz=True, dB=True, title="D/A volts to counts, pressure loop closed, ZOH at 91 Hz")
resp.figure.savefig("bode.png")

# %%
# margins of the lead the scenarios use before adaptation (designed at midstroke for 45 deg)
from controller import design_lead  # noqa: E402

r = lins[600].discrete().reduced
lead = design_lead(r.J_hat, r.tau, r.Ts)
C = control.tf(lead.p, lead.l, r.Ts)
for beta, G in zip(lins, plants):
    gm, pm, *_ = control.stability_margins(C * G, method="frd")
    print(f"beta {beta}: gain margin {20 * np.log10(gm):.1f} dB, phase margin {pm:.1f} deg")
