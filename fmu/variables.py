"""Variables of an FMU by name: lookup with suggestions, FMI 3 array shapes, element names, values.

Names
-----
A scenario names a variable as the FMU declares it (``beta``, ``der(x)``), or one element of an
FMI 3 array with 1-based indices as in Modelica: ``y[1]``, ``A[2,1]`` (row-major, as FMI 3
serialises arrays). A one-element array may be named without an index.

Settable before initialisation
------------------------------
FMI lets an importer set, before initialisation, every non-constant parameter, structural
parameter and input, and every other variable (state, output, local) declared with
``initial="exact"`` or ``initial="approx"`` (a start value: the Reference FMUs' BouncingBall ``h``).
``initial="approx"`` variables only before ``EnterInitializationMode`` (an iteration start value),
the others also in initialisation mode. :func:`settable_before_init` is that rule;
:func:`what_it_is` words a variable's kind for messages.

Types
-----
Float64 (FMI 2 ``Real``) and Float32 variables can be set, read and mapped; integer and Boolean
variables are refused with a message, except structural parameters (FMI 3), which are integers by
nature and set in configuration mode.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

from .errors import FmuUsageError, UnknownVariableError

REAL_TYPES = ("Real", "Float64", "Float32")
INTEGER_TYPES = ("Integer", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64")
_ELEMENT = re.compile(r"^(?P<base>.+?)\[(?P<idx>\s*\d+\s*(,\s*\d+\s*)*)\]$")


@dataclass(frozen=True)
class Ref:
    """A resolved name: the FMU variable, its value reference, type, element count and, for an
    element of an array, the 0-based row-major offset of the element."""

    name: str
    var: Any            # fmpy's ModelVariable (FMPy has no type information)
    vr: int
    type: str
    size: int
    offset: int | None = None

    @property
    def is_float32(self) -> bool:
        return self.type == "Float32"

    @property
    def scalar(self) -> bool:
        return self.offset is None and self.size == 1


#: causalities whose (non-constant) variables can always be set before initialisation
SETTABLE_CAUSALITIES = ("parameter", "structuralParameter", "input")
#: the rule in words, for messages
SETTABLE_TEXT = ('parameters, inputs and variables with initial="exact" or "approx" (states and outputs '
                 'with a start value)')


def settable_before_init(causality: str | None, variability: str | None, initial: str | None) -> bool:
    """May a variable be set before initialisation (FMI 2.0 section 2.2.7, FMI 3.0 section 2.4.7)?"""
    if variability == "constant":
        return False
    if causality in SETTABLE_CAUSALITIES:
        return True
    return (causality or "local") in ("output", "local") and initial in ("exact", "approx")


def what_it_is(causality: str | None, variability: str | None, initial: str | None) -> str:
    """``'an output (continuous, initial="calculated": computed by the FMU)'`` and the like."""
    c = causality or "local"
    art = "an" if c[0] in "aeiou" else "a"
    extra = f'initial="{initial}"' if initial else ""
    if initial == "calculated":
        extra += ": computed by the FMU at initialisation"
    if variability == "constant":
        extra = "constant"
    return f"{art} {c} ({variability}{', ' + extra if extra else ''})"


def parse_name(name: str) -> tuple[str, tuple[int, ...] | None]:
    """``"y[2]"`` -> ``("y", (2,))``; ``"A[1, 2]"`` -> ``("A", (1, 2))``; ``"beta"`` -> ``("beta", None)``."""
    m = _ELEMENT.match(name.strip())
    if not m:
        return name, None
    return m.group("base"), tuple(int(i) for i in m.group("idx").split(","))


class Variables:
    """The model variables of a model description, with shapes resolved from structural parameters.

    ``structural`` maps structural parameter names to the values that will be set; shapes use
    them (else the declared start values).
    """

    def __init__(self, md, major: int, model_name: str | None = None):
        self.md = md
        self.major = major
        self.model_name = model_name or md.modelName
        self.by_name = {v.name: v for v in md.modelVariables}
        self.by_vr: dict[tuple[str, int], Any] = {}   # (type in FMI 3, value reference) -> variable
        for v in md.modelVariables:
            self.by_vr.setdefault((v.type if major == 3 else "", v.valueReference), v)
        self.structural: dict[str, int] = {}

    # -- shapes ------------------------------------------------------------------------------
    def shape(self, v) -> tuple[int, ...]:
        dims = getattr(v, "dimensions", None) or []
        out = []
        for d in dims:
            if d.start is not None:
                out.append(int(d.start))
            else:
                sv = d.variable if d.variable is not None else self._var_by_vr(d.valueReference)
                val = self.structural.get(sv.name, sv.start)
                out.append(int(float(val)))
        return tuple(out)

    def _var_by_vr(self, vr):
        for v in self.md.modelVariables:
            if v.valueReference == vr and v.causality == "structuralParameter":
                return v
        for v in self.md.modelVariables:
            if v.valueReference == vr:
                return v
        raise FmuUsageError(f"a Dimension refers to value reference {vr}, which no variable has")

    def size(self, v) -> int:
        return int(math.prod(self.shape(v)))

    def element_names(self, v) -> list[str]:
        """``["y[1]", "y[2]"]`` for an array (``A[1,1]``, ``A[1,2]``... row-major), ``["beta"]`` for a scalar."""
        shape = self.shape(v)
        if not shape:
            return [v.name]
        import itertools

        return [f"{v.name}[{','.join(str(i + 1) for i in idx)}]" for idx in itertools.product(*(range(n) for n in shape))]

    # -- lookup ------------------------------------------------------------------------------
    def settable(self, v) -> bool:
        """Whether ``v`` can be set before initialisation (:func:`settable_before_init`)."""
        return settable_before_init(v.causality, v.variability, v.initial)

    def settable_names(self) -> list[str]:
        return sorted(n for n, v in self.by_name.items() if self.settable(v))

    def start_variable(self, name: str, origin: str = "start value"):
        """The variable ``name`` that a start value (set before initialisation) is for; an unknown
        or unsettable name is an error that says what the variable is and what can be set."""
        v = self.by_name.get(name)
        if v is None:
            base, idx = parse_name(name)
            if idx is not None and base in self.by_name:
                raise FmuUsageError(f"{origin} '{name}': give the whole array '{base}' "
                                    f"(shape {_shape_text(self.shape(self.by_name[base]))}) as a row-major list")
            err = self._unknown(name, "settable", "settable variable")
            raise type(err)(f"{origin} '{name}': {err}")
        if not self.settable(v):
            import difflib  # for the error's hint only: not on a run's path

            close = difflib.get_close_matches(name, self.settable_names(), n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise FmuUsageError(f"{origin} '{name}': '{name}' is {what_it_is(v.causality, v.variability, v.initial)} "
                                f"and cannot be set; FMI lets you set {SETTABLE_TEXT}{hint} "
                                "('pneumo fmu info FILE' shows causality and initial)")
        return v

    def _unknown(self, name, allowed, what):
        if allowed == "settable":
            pool = self.settable_names()
        else:
            pool = sorted(n for n, x in self.by_name.items() if allowed is None or x.causality in allowed)
        import difflib  # for the error's hint only

        close = difflib.get_close_matches(name, pool, n=3)
        hint = f"; did you mean {', '.join(close)}?" if close else ""
        listing = ", ".join(pool[:40]) + (f", ... ({len(pool)} in all)" if len(pool) > 40 else "")
        return UnknownVariableError(f"FMU '{self.model_name}' has no {what} '{name}'{hint} "
                                    f"(available: {listing or 'none'}; 'pneumo fmu info FILE' lists them)")

    def variable(self, name: str, allowed=None, what: str = "variable"):
        """The fmpy variable called ``name`` (no element syntax) with one of the causalities ``allowed``."""
        v = self.by_name.get(name)
        if v is None or (allowed is not None and v.causality not in allowed):
            raise self._unknown(name, allowed, what)
        return v

    def resolve(self, name: str, allowed=None, what: str = "variable", element: bool = True) -> Ref:
        """A :class:`Ref` for ``name`` (``y``, ``y[2]``, ``A[1,2]``); real types only."""
        v = self.by_name.get(name)
        idx = None
        if v is None and element:
            base, idx = parse_name(name)
            if idx is not None:
                v = self.by_name.get(base)
        if v is None or (allowed is not None and v.causality not in allowed):
            raise self._unknown(name, allowed, what)
        self.check_real(v)
        shape = self.shape(v)
        size = int(math.prod(shape))
        if idx is None:
            return Ref(name, v, v.valueReference, _norm_type(v.type), size)
        if not shape:
            raise FmuUsageError(f"'{name}': variable '{v.name}' is a scalar; name it without an index")
        if len(idx) != len(shape):
            raise FmuUsageError(f"'{name}': variable '{v.name}' has {len(shape)} dimension(s) "
                                f"(shape {_shape_text(shape)}); give {len(shape)} 1-based index(es)")
        off = 0
        for i, n in zip(idx, shape):
            if not 1 <= i <= n:
                raise FmuUsageError(f"'{name}': index {i} is outside 1..{n} of variable '{v.name}' "
                                    f"(shape {_shape_text(shape)}; indices are 1-based as in Modelica)")
            off = off * n + (i - 1)
        return Ref(name, v, v.valueReference, _norm_type(v.type), size, off)

    def check_real(self, v) -> None:
        if v.type in REAL_TYPES:
            return
        kind = "an integer" if v.type in INTEGER_TYPES else f"a {v.type}"
        raise FmuUsageError(
            f"variable '{v.name}' is {kind} variable ({v.type}); only Float64 and Float32 variables can be "
            "set, read or mapped by pneumo-cosim (structural parameters excepted)")

    # -- values ------------------------------------------------------------------------------
    def values_for(self, v, value, origin: str) -> list[float]:
        """``value`` (a number or a flat row-major list) checked against the shape of ``v``."""
        n = self.size(v)
        vals = list(value) if isinstance(value, (list, tuple)) else [value]
        try:
            vals = [float(x) for x in vals]
        except (TypeError, ValueError):
            raise FmuUsageError(f"{origin}: the value of '{v.name}' must be a number or a list of numbers, "
                                f"got {value!r}") from None
        if len(vals) != n:
            shape = self.shape(v)
            what = ("is a scalar" if not shape else
                    f"has {n} element(s) (shape {_shape_text(shape)}, row-major as FMI 3 serialises arrays)")
            raise FmuUsageError(f"{origin}: variable '{v.name}' {what}; got {len(vals)} value(s)")
        for x in vals:
            if math.isnan(x):
                raise FmuUsageError(f"{origin}: the value of '{v.name}' is NaN; give a number")
        return vals

    def structural_value(self, v, value, origin: str) -> int:
        try:
            x = float(value)
        except (TypeError, ValueError):
            x = math.nan
        if not (math.isfinite(x) and x == int(x)):
            raise FmuUsageError(f"{origin}: structural parameter '{v.name}' takes an integer, got {value!r}")
        x = int(x)
        if v.type.startswith("UInt") and x < 0:
            raise FmuUsageError(f"{origin}: structural parameter '{v.name}' ({v.type}) cannot be negative")
        for bound, cmp, word in ((v.min, lambda a, b: a < b, "min"), (v.max, lambda a, b: a > b, "max")):
            if bound is not None and cmp(x, float(bound)):
                raise FmuUsageError(f"{origin}: structural parameter '{v.name}' = {x} is outside its declared "
                                    f"range [{v.min}, {v.max}]")
        return x


def _norm_type(t: str) -> str:
    return "Float64" if t == "Real" else t


def _shape_text(shape) -> str:
    return "x".join(str(n) for n in shape) if shape else "scalar"


def start_values(v) -> list[float] | None:
    """The declared start value(s) of ``v`` as floats (arrays: the whitespace-separated list)."""
    s = v.start
    if s is None:
        return None
    if isinstance(s, (int, float)):
        return [float(s)]
    try:
        return [float(x) for x in str(s).split()]
    except ValueError:
        return None
