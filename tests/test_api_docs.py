"""The public API (cosim.__all__, models.__all__ and what they return) documents its parameters
and results numpydoc-style (issue 22 item 6)."""
import inspect

import pytest

import cosim
import models
from models.discretize import Discretization
from models.linearization import Linearization

#: the API's objects: what cosim and models export, and the classes their functions return
API = [getattr(cosim, n) for n in cosim.__all__] + [getattr(models, n) for n in models.__all__] + [
    Linearization, Discretization]


def _public(obj):
    """``(qualified name, function or property)`` of the API object and its public methods."""
    if not inspect.isclass(obj):
        yield obj.__name__, obj
        return
    for name, member in vars(obj).items():
        if name.startswith("_"):
            continue
        if isinstance(member, (classmethod, staticmethod)):
            member = member.__func__
        if isinstance(member, property) or inspect.isfunction(member):
            yield f"{obj.__name__}.{name}", member


def _missing(func) -> list[str]:
    if isinstance(func, property):
        return [] if (func.fget.__doc__ or "").strip() else ["a docstring"]
    doc = inspect.getdoc(func) or ""
    sig = inspect.signature(func)
    miss = []
    if [p for p in sig.parameters if p not in ("self", "cls")] and "Parameters\n----------" not in doc:
        miss.append("a Parameters section")
    if sig.return_annotation not in (None, "None") and "Returns\n-------" not in doc:
        miss.append("a Returns section")
    return miss


@pytest.mark.parametrize("obj", API, ids=lambda o: o.__name__)
def test_api_is_documented_numpydoc_style(obj):
    bad = {name: miss for name, f in _public(obj) if (miss := _missing(f))}
    assert not bad, f"give these numpydoc sections (with units): {bad}"


def test_the_check_sees_a_missing_section():
    def f(x: float) -> float:
        """No sections."""
        return x

    assert _missing(f) == ["a Parameters section", "a Returns section"]
