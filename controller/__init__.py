"""Digital position controller of Bobrow & Jabbari: quantisers, analog pressure loop, lead,
ARMA model, RLS, lattice, pole placement, adaptive pole placement and MRAC.

Numbers only: this package does not import the plant models, FMUs or the co-simulation. Units
seen by the controller: output ``y`` in encoder counts, input ``u`` in volts (D/A output).
"""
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

__all__ = [
    "AdaptiveConfig", "AdaptivePolePlacement", "PressureCommand", "PressureLoop",
    "ArmaRegressor", "arma_simulate", "reduced_arma", "PolynomialCompensator",
    "CommonFactorError", "DiophantineSolver", "desired_polynomial", "solve_diophantine",
    "sylvester_matrix", "IdentificationResult", "identify", "LatticeFilter", "CovarianceLattice",
    "LeadCompensator", "design_lead", "MRACConfig",
    "ModelReferenceAdaptive", "DAC", "Delay", "Encoder", "RLS",
]
