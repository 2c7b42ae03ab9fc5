"""The pneumatic arm plant in CasADi: parameters, valve, chambers, arm, assembly, trim,
linearisation, exact discretisation, reference simulation and the Modelica writer.

``models.linearize(beta_counts, params=None)`` is the linearisation at a trim (a
:class:`~models.linearization.Linearization`: ``.as_dict()`` is ``pneumo linearize --json``,
``.to_control()`` a python-control ``StateSpace``, ``.discrete().to_control()`` the controller's
plant at 91 Hz).
"""
from .linearization import linearize
from .parameters import ParameterSet

__all__ = ["linearize", "ParameterSet"]
