"""The pneumatic arm plant in CasADi: parameters, valve, chambers, arm, assembly, trim,
linearisation, exact discretisation, reference simulation and the Modelica writer.

``models.linearize(beta_counts, params=None)`` is the linearisation at a trim (a
:class:`~models.linearization.Linearization`: ``.as_dict()`` is ``pneumo linearize --json``,
``.to_control()`` a python-control ``StateSpace``, ``.discrete().to_control()`` the controller's
plant at 91 Hz).

The names are loaded on first use (PEP 562): importing a light submodule such as
``models.tomlfile`` or ``models.parameters`` (every scenario load does) does not import CasADi,
which a run on an already built FMU never needs.
"""
from __future__ import annotations

import importlib

__all__ = ["linearize", "ParameterSet"]

_HOME = {"linearize": ".linearization", "ParameterSet": ".parameters"}


def __getattr__(name: str):
    if name in _HOME:
        value = getattr(importlib.import_module(_HOME[name], __name__), name)
        globals()[name] = value  # later look-ups skip this function
        return value
    raise AttributeError(f"module 'models' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
