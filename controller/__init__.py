"""Digital position controller of Bobrow & Jabbari: quantisers, analog pressure loop, lead,
ARMA model, RLS, lattice, pole placement, adaptive pole placement and MRAC.

Numbers only: this package does not import the plant models, FMUs or the co-simulation. Units
seen by the controller: output ``y`` in encoder counts, input ``u`` in volts (D/A output).

The names below are imported from their modules when first used (PEP 562): a run of the
adaptive pole placement does not import the MRAC, nor the offline identification before the
run's offline analysis (``pneumo run``'s path, issue 24).
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

#: each public name and the module of this package that defines it
_HOME = {
    "AdaptiveConfig": "adaptive", "AdaptivePolePlacement": "adaptive",
    "PressureCommand": "analog", "PressureLoop": "analog",
    "ArmaRegressor": "arma", "arma_simulate": "arma", "reduced_arma": "arma",
    "PolynomialCompensator": "compensator",
    "CommonFactorError": "diophantine", "DiophantineSolver": "diophantine", "desired_polynomial": "diophantine",
    "solve_diophantine": "diophantine", "sylvester_matrix": "diophantine",
    "IdentificationResult": "identification", "identify": "identification",
    "CovarianceLattice": "lattice", "LatticeFilter": "lattice",
    "LeadCompensator": "lead", "design_lead": "lead",
    "MRACConfig": "mrac", "ModelReferenceAdaptive": "mrac",
    "DAC": "quantizers", "Delay": "quantizers", "Encoder": "quantizers",
    "RLS": "rls",
}

__all__ = [
    "AdaptiveConfig", "AdaptivePolePlacement", "PressureCommand", "PressureLoop",
    "ArmaRegressor", "arma_simulate", "reduced_arma", "PolynomialCompensator",
    "CommonFactorError", "DiophantineSolver", "desired_polynomial", "solve_diophantine",
    "sylvester_matrix", "IdentificationResult", "identify", "LatticeFilter", "CovarianceLattice",
    "LeadCompensator", "design_lead", "MRACConfig",
    "ModelReferenceAdaptive", "DAC", "Delay", "Encoder", "RLS",
]

if TYPE_CHECKING:  # at run time through __getattr__
    from .adaptive import AdaptiveConfig, AdaptivePolePlacement
    from .analog import PressureCommand, PressureLoop
    from .arma import ArmaRegressor, arma_simulate, reduced_arma
    from .compensator import PolynomialCompensator
    from .diophantine import (CommonFactorError, DiophantineSolver, desired_polynomial,
                              solve_diophantine, sylvester_matrix)
    from .identification import IdentificationResult, identify
    from .lattice import CovarianceLattice, LatticeFilter
    from .lead import LeadCompensator, design_lead
    from .mrac import MRACConfig, ModelReferenceAdaptive
    from .quantizers import DAC, Delay, Encoder
    from .rls import RLS


def __getattr__(name: str):
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{home}", __name__), name)
    globals()[name] = value  # once: later lookups are plain attribute reads
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOME))
