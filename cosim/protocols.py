"""What the master calls on a plant and on a controller: the two interfaces of a co-simulation.

A plant is any object with :class:`Plant`'s methods (:class:`fmu.loader.FmuPlant`,
:class:`cosim.plants.CasadiPlant`, a test's fake); a controller any object with
:class:`Controller`'s (:class:`cosim.controllers.LeadOnly`, the adaptive controllers of
:mod:`controller`). The protocols are structural: nothing derives from them, mypy checks that
what the master is given has these methods.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol


class PlantBinding(Protocol):
    """A plant's driven inputs and read outputs (what :meth:`Plant.bind` returns)."""

    def step(self, h: float, u_values: Sequence[float], /) -> Any:
        """Hold ``u_values`` (in the order of the bound inputs, their units) over a step of
        ``h`` [s]; returns the bound outputs at its end (a float array, their units)."""
        ...

    def read(self) -> Any:
        """The bound outputs now (a float array, in the order given to :meth:`Plant.bind`)."""
        ...


class Plant(Protocol):
    """A plant the master can drive (see the module docstring)."""

    def setup(self, start_time: float = 0.0, start_values: dict | None = None) -> Any:
        """Initialise the plant at ``start_time`` [s] with ``start_values`` (by variable name, SI)."""
        ...

    def bind(self, inputs: Sequence[str], outputs: Sequence[str], /) -> PlantBinding:
        """The binding of the named ``inputs`` (driven by the master) and ``outputs`` (read)."""
        ...

    def close(self) -> None:
        """Release the plant (an FMU's instance and its extracted files)."""
        ...


class Controller(Protocol):
    """A digital controller run at the controller instants (eq. 12 and the adaptive laws)."""

    @property
    def status(self) -> Mapping[str, Any]:
        """Counters and state for ``summary.json`` (e.g. ``n_fallbacks``); may be empty."""
        ...

    def setup(self) -> Any:
        """Reset to the state before the first sample; returns the controller."""
        ...

    def step(self, t: float, y: float, y_ref: float, /) -> float:
        """The output ``u`` [V] at time ``t`` [s] from the measured ``y`` and desired ``y_ref``
        positions [counts]."""
        ...
