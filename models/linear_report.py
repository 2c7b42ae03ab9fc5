"""A linearisation and its discretisation as plain Python types: what ``pneumo linearize --json`` prints."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: this module sits below linearize and discretize
    from .discretize import Discretization
    from .linearization import Linearization
    from .parameters import ParameterSet


def report_dict(lin: Linearization, dis: Discretization, params: ParameterSet | None) -> dict:
    ra, rb = dis.reduced.arma()
    return {
        "beta_counts": float(lin.trim.beta_counts),
        "operating_point": {k: float(v) for k, v in lin.trim.x_si.items()},
        "u_trim_V": float(lin.trim.u),
        "dp_trim_Pa": float(lin.trim.dp),
        "state_names": list(lin.state_names),
        "state_units": list(lin.state_units),
        "input": "valve voltage u_valve [V] (A, B, C, D: open loop, SI states)",
        "outputs": ["beta [rad]", "dp [Pa]"],
        "A": lin.A.tolist(),
        "B": lin.B.tolist(),
        "C": lin.C.tolist(),
        "D": lin.D.tolist(),
        "Ts": float(dis.Ts),
        "discrete_input": "D/A voltage [V] with the analog pressure loop closed; output beta [counts]",
        "Ad": dis.Ad.tolist(),
        "Bd": dis.Bd.tolist(),
        "poles_continuous": _complex_list(lin.poles_closed_pressure_loop),
        "poles_open_loop": _complex_list(lin.poles_open_loop),
        "poles_discrete": _complex_list(dis.poles),
        "zeros_discrete": _complex_list(dis.zeros),
        "tau_pressure_loop_s": float(lin.tau),
        "tau_eq10_s": float(lin.tau_eq10),
        "kp_V_per_Pa": float(lin.kp),
        "arma_full": {"a": dis.a.tolist(), "b": dis.b.tolist()},
        "reduced": {
            "J_hat": float(dis.reduced.J_hat),
            "J_hat_unit": "V.s2/count",
            "tau_s": float(dis.reduced.tau),
            "arma": {"a": ra.tolist(), "b": rb.tolist()},
        },
    }


def _complex_list(z) -> list:
    return [[float(np.real(v)), float(np.imag(v))] for v in np.sort_complex(np.asarray(z))]
