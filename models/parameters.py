"""Physical parameters of the pneumatic arm, with units, descriptions and sources.

Every value is SI. The default set ``"paper"`` reproduces what Bobrow & Jabbari report (91 Hz control,
4000 counts/rev encoder, midstroke at beta = 600 counts, tau(200) about 55 % of tau(600)); what the
paper does not give is taken from the pneumatic literature or chosen, and each entry says which.

Two kinds of settings live here:

* :class:`Parameter` -- a real number that may change without rebuilding a model (it becomes a
  tunable FMU parameter and a Modelica ``parameter``);
* :class:`ModelOptions` -- structural choices (thermodynamic mode, spool dynamics order) that change
  the number of states.

Parameter sets load from and save to TOML::

    [parameters]
    p_supply = 6.0e5
    [options]
    thermo = "full"
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

from common.atomic import atomic_write_bytes
from common.constants import CONTROL_RATE_HZ, COUNTS_PER_REV

from .errors import ParameterError
from .tomlfile import read_toml

THERMO_MODES = ("full", "adiabatic", "isothermal", "polytropic")

_RH2000 = "Richer & Hurmuzlu, ASME JDSMC 122(3):416-425, 2000"
_PAPER = "Bobrow & Jabbari (paper)"


@dataclass(frozen=True)
class Parameter:
    """One physical parameter.

    Parameters
    ----------
    name : str
        Identifier used in TOML files, FMUs and Modelica.
    value : float
        Default value in SI units.
    unit : str
        SI unit string (Modelica/FMI style, e.g. ``"Pa"``, ``"kg.m2"``).
    description : str
        What the parameter is.
    source : str
        Where the value comes from: the paper, a cited reference, or "assumed because ...".
    lo, hi : float
        Allowed range; ``lo_open``/``hi_open`` make the bound strict.
    role : {"plant", "controller"}
        ``"controller"``: a setting of the controller or the analog loop that the plant equations
        never use; it stays in :class:`ParameterSet` for the master but is not a variable of the
        plant FMUs or the Modelica model.
    fixed : bool
        True when changing the value mid-run would move the geometry under the running simulation
        (the FMUs declare it ``variability="fixed"``: settable only before initialisation).
    """

    name: str
    value: float
    unit: str
    description: str
    source: str
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    role: str = "plant"
    fixed: bool = False

    def fmi_bounds(self) -> tuple[float | None, float | None]:
        """``(min, max)`` for an FMU or Modelica declaration, which are inclusive: a strict bound
        becomes the next representable double inside the range; an infinite bound is ``None``."""
        lo = None if math.isinf(self.lo) else (math.nextafter(self.lo, math.inf) if self.lo_open else self.lo)
        hi = None if math.isinf(self.hi) else (math.nextafter(self.hi, -math.inf) if self.hi_open else self.hi)
        return lo, hi

    def check(self, value: float) -> None:
        """Raise :class:`ParameterError` when ``value`` is outside the allowed range."""
        ok_lo = value > self.lo if self.lo_open else value >= self.lo
        ok_hi = value < self.hi if self.hi_open else value <= self.hi
        if not (math.isfinite(value) and ok_lo and ok_hi):
            raise ParameterError(
                f"parameter '{self.name}' = {value!r} {self.unit} is outside its allowed range "
                f"{self.range_text()} ({self.description})"
            )

    def range_text(self) -> str:
        left = "(" if self.lo_open else "["
        right = ")" if self.hi_open else "]"
        return f"{left}{self.lo:g}, {self.hi:g}{right}"


def _p(name, value, unit, description, source, lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False,
       role="plant", fixed=False):
    return Parameter(name, float(value), unit, description, source, lo, hi, lo_open, hi_open, role, fixed)


POS = dict(lo=0.0, lo_open=True)
NONNEG = dict(lo=0.0)

# Geometry (l2..l5, stroke) was chosen by a small optimisation so that the cylinder spans
# beta ~ -48..1160 counts with midstroke exactly at 600 counts and the moment arm r(beta) never falls
# below 0.6 of its midstroke value; with the 1 mm dead lengths below, the linearised full model gives
# tau(200)/tau(600) ~ 0.54, the paper's "about 55 percent". The arm is nearly balanced (l1, l3
# small): with the lead's low DC gain an unbalanced arm would sag by hundreds of counts, whereas the
# paper reports a modest "steady-state offset ... mainly due to gravity".
PAPER_PARAMETERS: tuple[Parameter, ...] = (
    # --- gas and supply
    _p("R_gas", 287.05, "J/(kg.K)", "specific gas constant of air (the paper's 'R')", _RH2000, **POS),
    _p("kappa", 1.4, "1", "ratio of specific heats cp/cv of air", _RH2000, lo=1.0, lo_open=True, hi=1.67),
    _p("p_supply", 6.0e5, "Pa", "absolute valve supply pressure",
       "assumed because the paper gives none: 5 bar gauge shop air", lo=1.0e5, lo_open=True),
    _p("p_atm", 1.01325e5, "Pa", "absolute exhaust (atmospheric) pressure", "standard atmosphere", **POS),
    _p("T_supply", 293.15, "K", "supply air temperature (the paper's T_s)", "assumed room temperature", **POS),
    _p("T_atm", 293.15, "K", "exhaust air temperature (used for reverse exhaust flow)",
       "assumed room temperature", **POS),
    _p("T_wall", 293.15, "K", "cylinder wall temperature", "assumed equal to room temperature", **POS),
    _p("h_wall", 20.0, "W/(m2.K)", "heat-transfer coefficient air-to-wall (eq. 2's Q)",
       "assumed: free-convection order of magnitude for cylinder air, cf. " + _RH2000, **NONNEG),
    # --- servovalve
    _p("Cf", 0.7, "1", "orifice discharge coefficient", "assumed: sharp-edged orifice", lo=0.0, lo_open=True, hi=1.0),
    _p("valve_area_max", 5.0e-6, "m2", "port area at full spool opening",
       "assumed: 5 mm2, a small proportional servovalve (e.g. FESTO MPYE-5-M5 class)", **POS),
    _p("valve_underlap", 0.01, "1",
       "spool underlap as a fraction of full opening (null flow); negative: an overlap, i.e. a dead band "
       "|valve_underlap| wide on each side of null in which all four metering edges are closed",
       "assumed: 1 % underlap so that the model linearises meaningfully at null; an overlap (dead band) "
       "of 1-3 % of opening is the order of spool-sleeve valves without null-cut matching, cf. the "
       "critical/over/underlapped edges of " + _RH2000, lo=-0.2, hi=0.5),
    _p("valve_leak_area", 0.0, "m2", "constant leakage area per port in parallel with the spool",
       "assumed zero: underlap models the null flow; with an overlap it is the radial-clearance "
       "leakage of " + _RH2000, **NONNEG),
    _p("valve_u_max", 10.0, "V", "valve voltage at full opening (input saturates here)",
       "assumed +/-10 V servo-amplifier range", **POS),
    _p("spool_bandwidth", 30.0, "Hz", "spool bandwidth when spool dynamics are enabled",
       _PAPER + ": servovalve bandwidth about 30 Hz", **POS),
    _p("spool_damping", 0.7, "1", "damping ratio of second-order spool dynamics", "assumed", **POS),
    _p("flow_reg_ratio", 0.999, "1",
       "pressure ratio above which the orifice flow is regularised towards laminar (finite slope at 1)",
       "assumed, like Simscape/MapleSim's laminar band at 0.995-0.999", lo=0.9, hi=1.0, hi_open=True),
    # --- cylinder
    _p("A_a", 8.0425e-4, "m2", "piston area on the chamber A side",
       "assumed: 32 mm bore (ISO 6432 size); equal areas as the paper assumes", **POS),
    _p("A_b", 8.0425e-4, "m2", "piston area on the chamber B side", "equal to A_a as in the paper", **POS),
    _p("stroke", 0.10, "m", "cylinder stroke (the paper's st)", "chosen with the geometry (see module)", **POS),
    _p("x_dead_a", 0.001, "m", "dead volume of chamber A over A_a (ports and tubing)",
       "chosen: 1 % of stroke (valve mounted on the cylinder), the order of " + _RH2000, **POS),
    _p("x_dead_b", 0.001, "m", "dead volume of chamber B over A_b", "as x_dead_a", **POS),
    _p("friction_viscous", 20.0, "N.s/m", "viscous friction coefficient at the piston",
       "assumed, order of " + _RH2000, **NONNEG),
    _p("friction_coulomb", 2.0, "N", "Coulomb friction force at the piston", "assumed", **NONNEG),
    _p("friction_v_s", 0.02, "m/s", "velocity scale of the tanh-smoothed Coulomb friction",
       "assumed: smoothing so that the Jacobian exists at rest", **POS),
    _p("friction_static_ratio", 1.0, "1",
       "static (breakaway) friction over Coulomb friction: the Stribeck peak "
       "F_c*(1 + (ratio - 1)*exp(-(v/v_str)^2)) at low speed; 1 switches the Stribeck term off",
       "default 1: no Stribeck effect (the paper's model); the exponential Stribeck curve of "
       "Armstrong-Helouvry, Dupont & Canudas de Wit, Automatica 30(7):1083-1138, 1994 and Olsson et al., "
       "Eur. J. Control 4(3):176-195, 1998; 1.5-2 assumed for a lip-sealed pneumatic cylinder", lo=1.0, hi=10.0),
    _p("friction_stribeck_velocity", 0.01, "m/s", "Stribeck velocity v_str at which the static excess decays",
       "assumed: 10 mm/s, the mm/s-to-cm/s range of Armstrong-Helouvry et al. 1994 for lubricated seals; "
       "acts only when friction_static_ratio > 1", **POS),
    _p("stop_stiffness", 1.0e8, "N/m", "end-stop contact stiffness", "assumed: steel end cap", **POS),
    _p("stop_damping", 1.0e5, "N.s/m", "end-stop contact damping", "assumed: damping ratio ~0.4", **NONNEG),
    # --- arm (eq. 1)
    _p("J", 0.2, "kg.m2", "arm inertia about the pivot O",
       "assumed: arm with payload, about 1.5 kg at 0.35 m", **POS),
    _p("m_arm", 1.5, "kg", "arm mass", "assumed", **NONNEG),
    _p("g", 9.81, "m/s2", "gravitational acceleration", "standard", **NONNEG),
    _p("l1", 0.02, "m", "pivot to centre of gravity along the arm (eq. 1)",
       "assumed: arm counterbalanced so that gravity leaves the modest offset the paper reports", lo=-10, hi=10),
    _p("l2", 0.06174, "m", "geometry offset l2 (eq. 1)", "chosen (see module)", lo=-10, hi=10),
    _p("l3", 0.0005, "m", "geometry offset l3 (eq. 1; also the centre of gravity's offset across the arm)",
       "chosen (see module)", lo=-10, hi=10),
    _p("l4", 0.11780, "m", "geometry offset l4 (eq. 1)", "chosen (see module)", lo=-10, hi=10),
    _p("l5", -0.10280, "m", "geometry offset l5 (eq. 1)", "chosen (see module)", lo=-10, hi=10),
    _p("cyl_offset", 0.0, "m",
       "c in x_piston = c - y(beta); 0 means 'computed so that beta_mid is midstroke'",
       "derived", lo=-10, hi=10),
    # --- sensor, actuator and control boundary
    # counts_per_rev and beta_mid_counts place the cylinder (cyl_offset = 0 puts midstroke at
    # beta_mid_counts): fixed, because tuning them mid-run would teleport the piston.
    _p("counts_per_rev", COUNTS_PER_REV, "1", "encoder counts per revolution", _PAPER + ": 1000 lines, x4 decoding",
       **POS, fixed=True),
    _p("beta_mid_counts", 600, "1", "arm angle at cylinder midstroke, in encoder counts", _PAPER, lo=0, hi=4000,
       fixed=True),
    _p("control_rate", CONTROL_RATE_HZ, "Hz", "digital controller sampling rate", _PAPER, **POS, role="controller"),
    _p("kp", 1.5e-5, "V/Pa", "analog pressure-loop gain (eq. 8)",
       "chosen so that tau(600) ~ 15 ms, slow enough against the 30 Hz valve", **POS, role="controller"),
    _p("dp_command_gain", 4.0e4, "Pa/V", "pressure-difference command per D/A volt",
       "assumed: +/-10 V maps to +/-4 bar", **POS, role="controller"),
)

#: The parameters of the plant equations, in model order: the parameter variables of the FMUs and
#: of the Modelica model (the controller settings are left out).
PLANT_PARAMETERS: tuple[Parameter, ...] = tuple(p for p in PAPER_PARAMETERS if p.role == "plant")

_BY_NAME = {p.name: p for p in PAPER_PARAMETERS}


@dataclass(frozen=True)
class ModelOptions:
    """Structural options (they change the state vector).

    Parameters
    ----------
    thermo : {"full", "adiabatic", "isothermal", "polytropic"}
        Chamber model: energy balance with wall heat transfer (eq. 2 generalised), the same
        without heat transfer, isothermal at the supply temperature, or Richer & Hurmuzlu's
        polytropic pressure equation (alpha_in, alpha_out, alpha).
    spool_order : {0, 1, 2}
        Spool dynamics: none (the paper's choice), first or second order at ``spool_bandwidth``.
    """

    thermo: str = "full"
    spool_order: int = 0
    alpha_in: float = 1.4
    alpha_out: float = 1.0
    alpha: float = 1.2

    def __post_init__(self):
        if self.thermo not in THERMO_MODES:
            raise ParameterError(
                f"option 'thermo' = {self.thermo!r} is not one of {', '.join(THERMO_MODES)}"
            )
        if self.spool_order not in (0, 1, 2):
            raise ParameterError(f"option 'spool_order' = {self.spool_order!r} must be 0, 1 or 2")
        for name in ("alpha_in", "alpha_out", "alpha"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.9 <= v <= 1.67):
                raise ParameterError(f"option '{name}' = {v!r} must lie in [0.9, 1.67]")


@dataclass
class ParameterSet:
    """Values for every :data:`PAPER_PARAMETERS` entry plus the :class:`ModelOptions`.

    Use :meth:`paper` for the defaults and :meth:`with_overrides`, :meth:`load` to change them.
    """

    values: dict[str, float] = field(default_factory=lambda: {p.name: p.value for p in PAPER_PARAMETERS})
    options: ModelOptions = field(default_factory=ModelOptions)

    # -- construction
    @classmethod
    def paper(cls) -> "ParameterSet":
        """The default set described in the module docstring.

        Returns
        -------
        ParameterSet
            The paper's rig (section 4) with the model's default options.
        """
        return cls()

    def with_overrides(self, overrides: Mapping[str, object] | None = None, **options) -> "ParameterSet":
        """A copy with some parameter values (and options) replaced, validated.

        Parameters
        ----------
        overrides : mapping of str to float, optional
            Parameter values by name, in the units of :data:`PAPER_PARAMETERS` (SI: Pa, m, kg, s,
            except ``*_counts`` in encoder counts); ``pneumo params`` lists them.
        **options
            Model options (:class:`ModelOptions`: ``thermo``, ``spool_order`` ...).

        Returns
        -------
        ParameterSet
            The new set (this one is unchanged).

        Raises
        ------
        ParameterError
            An unknown name, a value outside its range or a failed cross-parameter check.
        """
        values = dict(self.values)
        for name, value in (overrides or {}).items():
            if name not in _BY_NAME:
                raise ParameterError(_unknown(name))
            values[name] = _as_float(name, value)
        opts = dataclasses.replace(self.options, **options) if options else self.options
        new = ParameterSet(values, opts)
        new.validate()
        return new

    @classmethod
    def load(cls, path: str | os.PathLike) -> "ParameterSet":
        """Read a TOML file with optional ``[parameters]`` and ``[options]`` tables over the defaults.

        Parameters
        ----------
        path : str or path
            The TOML file (values in the units of :data:`PAPER_PARAMETERS`).

        Returns
        -------
        ParameterSet

        Raises
        ------
        ParameterError
            The file cannot be read or parsed, or a table, name or value is wrong.
        """
        doc = read_toml(path, ParameterError, "parameter file")
        return cls.from_dict(doc, origin=str(path))

    @classmethod
    def from_dict(cls, doc: Mapping[str, object], origin: str = "parameters") -> "ParameterSet":
        """The set of a parsed parameter file: ``[parameters]`` and ``[options]`` over the defaults.

        Parameters
        ----------
        doc : mapping
            ``{"parameters": {name: value}, "options": {name: value}}``, both optional; values in
            the units of :data:`PAPER_PARAMETERS`.
        origin : str
            Where ``doc`` came from, for the error messages.

        Returns
        -------
        ParameterSet

        Raises
        ------
        ParameterError
            An unknown table, option or parameter, or a value outside its range.
        """
        unknown_tables = set(doc) - {"parameters", "options"}
        if unknown_tables:
            raise ParameterError(
                f"{origin}: unknown table(s) {sorted(unknown_tables)}; allowed: [parameters], [options]"
            )
        params = doc.get("parameters", {})
        opts = doc.get("options", {})
        if not isinstance(params, Mapping) or not isinstance(opts, Mapping):
            raise ParameterError(f"{origin}: [parameters] and [options] must be tables")
        allowed_opts = {f.name for f in dataclasses.fields(ModelOptions)}
        bad = set(opts) - allowed_opts
        if bad:
            raise ParameterError(f"{origin}: unknown option(s) {sorted(bad)}; allowed: {sorted(allowed_opts)}")
        try:
            return cls().with_overrides(params, **opts)
        except ParameterError as exc:
            raise ParameterError(f"{origin}: {exc}") from None

    def save(self, path: str | os.PathLike) -> None:
        """Write all values and options to ``path`` as TOML, atomically.

        Parameters
        ----------
        path : str or path
            The TOML file; :meth:`load` reads it back.
        """
        doc = {"parameters": dict(self.values), "options": dataclasses.asdict(self.options)}
        import tomli_w  # only for writing: not imported by every run

        atomic_write_bytes(Path(path), tomli_w.dumps(doc).encode())

    # -- access
    def __getitem__(self, name: str) -> float:
        try:
            return self.values[name]
        except KeyError:
            raise ParameterError(_unknown(name)) from None

    @property
    def names(self) -> list[str]:
        """The parameter names in the order of :data:`PAPER_PARAMETERS`."""
        return [p.name for p in PAPER_PARAMETERS]

    def vector(self) -> list[float]:
        """The model's parameter vector.

        Returns
        -------
        list of float
            The values in the order of :data:`PAPER_PARAMETERS`, in their units.
        """
        return [self.values[n] for n in self.names]

    @property
    def Ts(self) -> float:
        """Controller sampling interval in s."""
        return 1.0 / self.values["control_rate"]

    @property
    def rad_per_count(self) -> float:
        """The encoder's resolution [rad/count]: ``2 pi / counts_per_rev``."""
        return 2.0 * math.pi / self.values["counts_per_rev"]

    def validate(self) -> None:
        """Check every value against its range and a few cross-parameter constraints."""
        for p in PAPER_PARAMETERS:
            p.check(self.values[p.name])
        v = self.values
        if v["p_supply"] <= v["p_atm"]:
            raise ParameterError(
                f"parameter 'p_supply' = {v['p_supply']:g} Pa must be above 'p_atm' = {v['p_atm']:g} Pa"
            )


def describe(name: str) -> Parameter:
    """Metadata of parameter ``name``."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ParameterError(_unknown(name)) from None


def _unknown(name: str) -> str:
    import difflib

    close = difflib.get_close_matches(name, list(_BY_NAME), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return f"unknown parameter '{name}'{hint} (known: {', '.join(_BY_NAME)})"


def _as_float(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"parameter '{name}' must be a number, got {value!r}")
    return float(value)
