"""pydantic's plugin loader kept unimported while its plugins are switched off (the console script).

pydantic imports ``pydantic.plugin._loader`` when it builds the first model's validator, and that
module imports ``importlib.metadata`` (with ``email``, ``csv``, ``socket``, ``importlib.resources``
...) at its top, even when ``PYDANTIC_DISABLE_PLUGINS`` says that no plugin is to be loaded, in
which case its ``get_plugins()`` returns ``()`` before it looks at an entry point: ~7 ms of the CPU
time of every ``pneumo`` command that builds the scenario model (issue 24; ``python -X importtime``).

:func:`install` puts a stand-in module in its place. Its ``get_plugins()`` returns ``()`` for the
values with which pydantic's own returns ``()`` at once (read at each call, as pydantic does);
for any other value, and for any other name of the module, the real module is imported (replacing
the stand-in) and answers. Nothing changes for a user who enables plugins: they are loaded as
pydantic loads them.
"""
from __future__ import annotations

import importlib
import importlib.util
import os
import sys
import types

#: the real module's name
LOADER = "pydantic.plugin._loader"
#: the values of ``PYDANTIC_DISABLE_PLUGINS`` with which pydantic's ``get_plugins()`` returns
#: ``()`` without reading any entry point (pydantic 2.6 to 2.14)
ALL_DISABLED = ("__all__", "1", "true")


class _StandIn(types.ModuleType):
    """``pydantic.plugin._loader`` until something needs more than "no plugins"."""

    def get_plugins(self):
        if os.getenv("PYDANTIC_DISABLE_PLUGINS") in ALL_DISABLED:
            return ()
        return _real().get_plugins()

    def __getattr__(self, name: str):
        if name.startswith("__"):  # the import system's probes (``__path__`` ...): a plain module's answers
            raise AttributeError(name)
        return getattr(_real(), name)


class _Finder:
    """Serves the stand-in where the import system would find the real loader, so that its
    package is imported first and gets it as its attribute, as for the real one."""

    def find_spec(self, name, path=None, target=None):
        # a loader by its methods: importlib.abc's base classes would import importlib.resources
        return importlib.util.spec_from_loader(name, self) if name == LOADER else None  # type: ignore[arg-type]

    def create_module(self, spec):
        return _StandIn(spec.name, __doc__)

    def exec_module(self, module) -> None:
        pass


_FINDER = _Finder()


def _real() -> types.ModuleType:
    """The real loader, imported now in the stand-in's place (for good: the finder is removed)."""
    if _FINDER in sys.meta_path:
        sys.meta_path.remove(_FINDER)
    if isinstance(sys.modules.get(LOADER), _StandIn):
        del sys.modules[LOADER]
    return importlib.import_module(LOADER)  # which also sets it as the package's attribute


def install() -> bool:
    """Put the stand-in's finder in place, unless the loader is imported already (or the finder
    is in place); returns whether it was put."""
    if LOADER in sys.modules or _FINDER in sys.meta_path:
        return False
    sys.meta_path.insert(0, _FINDER)
    return True
