"""Linearisation of a scenario's plant FMU (``pneumo linearize --plant`` and
``pneumo study linearise --plant FILE.toml --vary NAME FROM:TO:STEP``).

A plant file is a TOML document with a ``[plant]`` table exactly as in a scenario (``kind = "fmu"``,
``fmu``, ``fmu_kind``, ``fmi_version``, ``parameters``, ``start``, ``mapping``); a whole scenario
file works too. Its optional ``[analog]`` (``kp``, ``dp_gain``), ``[rates]`` (``control_hz``) and
``[sensor]`` (``counts_per_rev``) tables are used as in a run. Relative FMU paths are relative to
the TOML file.

The plant is opened through its Model Exchange interface (linearisation needs der x; a CS-only FMU
is an error), initialised with the ``start`` values and ``parameters`` (inputs at their start
values), and linearised by :func:`fmu.linearize.linearize_fmu` at that initial state, or at the
steady state :func:`fmu.linearize.trim_fmu` finds with beta held at its initial value (``trim``).

The report has the keys of ``pneumo linearize --json`` where they apply: ``A, B, C, D`` open loop
(input: the mapped input; outputs: the mapped beta, then dp if mapped), ``poles_open_loop``, ``Ts``,
``Ad, Bd`` (zero-order hold) and ``arma_full`` (input -> beta in counts, ``a = [a1..an]``,
``b = [b1..bn]``). For a valve-input plant with a ``dp`` output and known ``kp`` / ``dp_gain`` the
analog pressure loop ``u = kp (dp_gain v - dp)`` is closed before discretising, as the master
does; otherwise the open loop is discretised. ``loop`` says which.
"""
from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from cosim.scenario import PlantSpec


class PlantFileError(ValueError):
    """A plant TOML file is invalid; the message names the key."""


@dataclass
class PlantFile:
    spec: PlantSpec
    origin: str
    kp: float | None = None
    dp_gain: float | None = None
    control_hz: float = 91.0
    counts_per_rev: int = 4000
    extra: dict = field(default_factory=dict)


def _format(exc, origin: str, prefix: str) -> str:
    lines = []
    for err in exc.errors():
        loc = ".".join([prefix] + [str(p) for p in err["loc"]])
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key (check the spelling; see cosim/scenario.py for the keys)"
        lines.append(f"{loc}: {msg}")
    return f"{origin}: invalid plant: " + "; ".join(lines)


def load_plant_file(path) -> PlantFile:
    """Read and validate the ``[plant]`` table (and optional analog/rates/sensor) of ``path``."""
    from pydantic import ValidationError

    from models.tomlfile import read_toml

    from cosim.scenario import Analog, PlantSpec, Rates, Sensor

    path = Path(path)
    doc = read_toml(path, PlantFileError, "plant file")
    if "plant" not in doc or not isinstance(doc["plant"], dict):
        raise PlantFileError(f"{path}: no [plant] table (give kind = \"fmu\", fmu = PATH and a [plant.mapping])")
    try:
        spec = PlantSpec.model_validate(doc["plant"])
    except ValidationError as exc:
        raise PlantFileError(_format(exc, str(path), "plant")) from None
    out = PlantFile(spec=spec, origin=str(path))
    def table(key: str, model):
        try:
            return model.model_validate(doc[key])
        except ValidationError as exc:
            raise PlantFileError(_format(exc, str(path), key)) from None

    if "analog" in doc:
        analog: Analog = table("analog", Analog)
        out.kp, out.dp_gain = analog.kp, analog.dp_gain
    if "rates" in doc:
        rates: Rates = table("rates", Rates)
        out.control_hz = rates.control_hz
    if "sensor" in doc:
        sensor: Sensor = table("sensor", Sensor)
        out.counts_per_rev = sensor.counts_per_rev
    from cosim.scenario import resolve_paths

    resolve_paths(spec, path.parent)
    if spec.kind == "casadi":
        raise PlantFileError(f"{path}: plant.kind = 'casadi' is the CasADi model itself; "
                             "linearise it with 'pneumo linearize --beta COUNTS'")
    return out


# ---------------------------------------------------------------------------------------------


def _plant_path_and_defaults(pf: PlantFile):
    """(FMU path, {parameter: value} defaults for kp/dp_gain of the built-in plant)."""
    spec = pf.spec
    if spec.kind == "builtin":
        from fmu.build import build_fmu
        from models.parameters import ParameterSet

        params = ParameterSet.paper().with_overrides(spec.parameters, **spec.options)
        path = build_fmu(3, "me", ParameterSet.paper().with_overrides(None, **spec.options))
        return path, {"kp": params["kp"], "dp_gain": params["dp_command_gain"]}
    return spec.fmu, {}


def open_plant(pf: PlantFile, overrides: dict | None = None):
    """Open the plant's Model Exchange interface and initialise it; returns (plant, description)."""
    from fmu.describe import describe
    from fmu.errors import FmuUsageError
    from fmu.loader import FmuPlant

    path, _ = _plant_path_and_defaults(pf)
    desc = describe(path)
    if "me" not in desc["interfaces"]:
        raise FmuUsageError("linearisation needs a Model Exchange interface; the FMU offers only Co-Simulation "
                            f"('{path}')")
    spec = pf.spec
    if spec.kind == "fmu" and spec.fmu_kind == "cs":
        raise FmuUsageError("plant.fmu_kind = 'cs': linearisation needs the Model Exchange interface; "
                            "set plant.fmu_kind = 'me' or leave it out")
    kw: dict[str, Any] = {"kind": "me", "fmi_version": spec.fmi_version if spec.kind == "fmu" else None}
    variables = {v["name"]: v for v in desc["variables"]}
    start = dict(spec.start)
    params = dict(spec.parameters)
    # further inputs: held values as given, time tables at their value at t = 0
    from cosim.scenario import InputTable
    from cosim.timetable import TimeTable

    for name, val in getattr(spec, "inputs", {}).items():
        if isinstance(val, InputTable):
            start[name] = float(TimeTable.from_csv(val.table, val.interpolation, columns=[val.column or name])(0.0)[0])
        else:
            start[name] = val
    for name, value in (overrides or {}).items():
        v = variables.get(name)
        if v is None or not _settable(v):
            raise FmuUsageError(_vary_error(name, variables))
        if v["causality"] == "parameter" and name in params:
            params[name] = value
        else:
            start[name] = value
    plant = FmuPlant.open(path, instance_name="linearise", **kw)
    try:
        if params:
            plant.set_parameters(params)
        plant.setup(start_time=0.0, start_values=start)
    except BaseException:
        plant.close()
        raise
    return plant, desc


def linearise_plant(pf: PlantFile, trim: bool = False, overrides: dict | None = None, kp: float | None = None,
                    dp_gain: float | None = None, Ts: float | None = None, method: str = "auto") -> dict:
    """Linearise (and discretise) the plant of ``pf``; returns the JSON report (see module doc)."""
    from fmu.errors import FmuUsageError
    from fmu.linearize import linearize_fmu, trim_fmu
    from models.discretize import zoh

    m = pf.spec.mapping
    _, defaults = _plant_path_and_defaults(pf)
    plant, desc = open_plant(pf, overrides)
    try:
        from cosim.plant_mapping import check_signal

        ins = [m.input] if m.input else []
        if m.input:
            check_signal(plant, "input", m.input)
        check_signal(plant, "beta", m.beta)
        dp = m.dp or ""
        use_dp = bool(dp) and dp.split("[", 1)[0].strip() in plant.vars.by_name
        if m.input_kind == "valve" and dp and not use_dp:
            raise FmuUsageError(f"plant.mapping.dp = '{dp}': the FMU has no such output (the analog pressure "
                                "loop of a valve-input plant needs it; set input_kind = \"command\" or map dp)")
        if use_dp:
            check_signal(plant, "dp", dp)
        outs = [m.beta] + ([dp] if use_dp else [])
        trim_info = None
        if trim:
            if not m.input:
                raise FmuUsageError("--trim needs an input to adjust (plant.mapping.input is empty); "
                                    "linearise at the initial state instead")
            tr = trim_fmu(plant, m.input, m.beta, method=method)
            lin = linearize_fmu(plant, ins, outs, x=tr.x, u=[tr.u], method=method)
            trim_info = tr.as_dict()
        else:
            lin = linearize_fmu(plant, ins, outs, method=method)
    finally:
        plant.close()

    Ts = float(Ts) if Ts else 1.0 / pf.control_hz
    kp = kp if kp is not None else (pf.kp if pf.kp is not None else defaults.get("kp"))
    G = dp_gain if dp_gain is not None else (pf.dp_gain if pf.dp_gain is not None else defaults.get("dp_gain"))
    q = pf.counts_per_rev / (2 * math.pi) if m.beta_unit == "rad" else 1.0
    A, B, C, D = lin.A, lin.B, lin.C, lin.D
    Cb, Db = C[:1] * q, D[:1] * q
    closed = bool(ins) and m.input_kind == "valve" and use_dp and kp is not None and G is not None
    if closed:
        # u = kp (G v - dp), dp = C_dp x + D_dp u  =>  u = g (G v - C_dp x), g = kp / (1 + kp D_dp)
        g = kp / (1.0 + kp * D[1, 0])
        Acl = A - g * np.outer(B[:, 0], C[1])
        Bcl = g * G * B
        Cd = Cb - g * np.outer(Db[:, 0], C[1])
        Dd = g * G * Db
        loop = (f"analog pressure loop closed: {m.input} = kp ({G:g} Pa/V * v - {m.dp}), kp = {kp:g} V/Pa; "
                "input v = D/A voltage [V], output beta [counts]")
    else:
        Acl, Bcl, Cd, Dd = A, B, Cb, Db
        if not ins:
            why = "the plant has no input"
        elif m.input_kind == "valve" and use_dp:
            why = "give --kp and --dp-gain (or [analog] kp and dp_gain) to close the analog pressure loop"
        elif m.input_kind == "valve":
            why = "no dp output is mapped"
        else:
            why = "input_kind = 'command': the input is the D/A voltage"
        loop = f"open loop ({why}); input {m.input or 'none'}, output beta [counts]"
    Ad, Bd = zoh(Acl, Bcl, Ts) if Acl.size else (Acl, Bcl)
    a, b, b0 = _arma(Ad, Bd, Cd, Dd) if ins and Acl.size else (np.zeros(0), np.zeros(0), float(Dd[0, 0]) if ins else 0.0)
    poles_d = (np.roots(np.concatenate([[1.0], a])) if len(a) else np.linalg.eigvals(Ad) if Ad.size else np.array([]))
    # DC gain of the continuous input -> beta path (inf for an integrating plant, D for a static one)
    dc = _dc_gain(A, B, C[:1], D[:1]) if ins else None
    rep = {
        "plant": pf.origin,
        "fmu": str(pf.spec.fmu) if pf.spec.kind == "fmu" else "builtin (FMI 3.0 ME)",
        "operating_point": {n: float(v) for n, v in zip(lin.state_names, lin.x0)},
        "at": "trim (der x = 0, beta at its initial value)" if trim else "initial state",
        "u_op": float(lin.u0[0]) if ins else None,
        "y_op": {n: float(v) for n, v in zip(lin.output_names, lin.y0)},
        "der_x_op": lin.dx0.tolist(),
        "method": lin.method_text,
        "method_check": lin.check,
        "state_names": list(lin.state_names),
        "input": f"{m.input} (A, B, C, D: open loop, FMU units)" if ins else "none (the plant has no input)",
        "outputs": [f"{o}" for o in lin.output_names],
        "A": A.tolist(), "B": B.tolist(), "C": C.tolist(), "D": D.tolist(),
        "poles_open_loop": _complex_list(lin.poles),
        "dc_gain_beta": dc,
        "Ts": Ts,
        "loop": loop,
        "loop_closed": bool(closed),
        "kp_V_per_Pa": kp if closed else None,
        "dp_gain_Pa_per_V": G if closed else None,
        "counts_per_rad": q,
        "Ad": Ad.tolist(), "Bd": Bd.tolist(),
        "poles_continuous": _complex_list(np.linalg.eigvals(Acl)) if Acl.size else [],
        "poles_discrete": _complex_list(poles_d),
        "arma_full": {"a": a.tolist(), "b": b.tolist()},
    }
    if b0:
        rep["arma_full"]["b0"] = b0
    if lin.steps:
        rep["fd_steps"] = lin.steps
    if trim_info:
        rep["trim"] = trim_info
    return rep


def _settable(v: dict) -> bool:
    from fmu.variables import settable_before_init

    return v["causality"] != "structuralParameter" and settable_before_init(v["causality"], v["variability"],
                                                                            v["initial"])


def _vary_error(name: str, variables: dict) -> str:
    import difflib

    from fmu.variables import SETTABLE_TEXT, what_it_is

    pool = sorted(n for n, x in variables.items() if _settable(x))
    close = difflib.get_close_matches(name, pool, n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    if name in variables:
        v = variables[name]
        return (f"--vary {name}: '{name}' is {what_it_is(v['causality'], v['variability'], v['initial'])} and "
                f"cannot be varied; vary one of the {SETTABLE_TEXT}{hint}")
    return f"--vary {name}: the FMU has no parameter, start value or input '{name}'{hint}"


def _arma(Ad, Bd, C, D):
    from scipy.signal import ss2tf

    num, den = ss2tf(Ad, Bd, C, D)
    num, den = np.asarray(num).ravel(), np.asarray(den).ravel()
    b0 = float(num[0] / den[0]) if abs(num[0]) > 0 else 0.0
    return den[1:] / den[0], num[1:] / den[0], b0


def _dc_gain(A, B, C, D) -> float | None:
    """``D - C A^-1 B``: the static gain (``D`` without states; inf for an integrating plant)."""
    if A.size == 0:
        return float(D[0, 0])
    try:
        if np.linalg.cond(A) > 1e14:
            return math.inf
        return float((D - C @ np.linalg.solve(A, B))[0, 0])
    except np.linalg.LinAlgError:
        return math.inf


def _complex_list(z) -> list:
    return [[float(np.real(v)), float(np.imag(v))] for v in np.sort_complex(np.asarray(z))]


def print_report(rep: dict) -> None:
    """Text output in the style of ``pneumo linearize``."""
    print(f"Plant {rep['fmu']} at the {rep['at']} ({rep['method']})")
    for k, v in rep["operating_point"].items():
        print(f"  {k:8s} = {v: .6g}")
    if rep["u_op"] is not None:
        print(f"  input    = {rep['u_op']: .6g}   ({rep['input'].split(' ')[0]})")
    else:
        print("  input    = none (the plant has no input)")
    for k, v in rep["y_op"].items():
        print(f"  {k:8s} = {v: .6g}   (output)")
    if "trim" in rep:
        print(f"  trim: max |der x|/nominal = {rep['trim']['max_rate_residual']:.3g} 1/s "
              f"after {rep['trim']['evaluations']} evaluations")
    print("Open-loop poles [1/s]:")
    for re_, im in rep["poles_open_loop"]:
        print(f"  {re_: .5g} {im:+.5g}j")
    dc = rep["dc_gain_beta"]
    if rep["u_op"] is None:
        print("DC gain input -> beta: none (no input)")
    else:
        print(f"DC gain input -> beta: {'infinite (integrating)' if dc is None or not math.isfinite(dc) else f'{dc:.6g}'}")
    if not rep["state_names"]:
        print("  (static plant: no states; D = " + ", ".join(f"{v:.6g}" for v in np.ravel(rep["D"])) + ")")
    print(f"Loop: {rep['loop']}")
    print(f"Discrete model at Ts = {rep['Ts']:.6g} s, order {len(rep['arma_full']['a'])}:")
    print("  a = " + " ".join(f"{v: .6g}" for v in rep["arma_full"]["a"]))
    print("  b = " + " ".join(f"{v: .6g}" for v in rep["arma_full"]["b"]))


# ---------------------------------------------------------------------------------------------
# study over one parameter or start value


def parse_values(text: str) -> np.ndarray:
    try:
        a, b, c = (float(x) for x in text.split(":"))
    except ValueError:
        raise ValueError(f"--vary: {text!r}: expected FROM:TO:STEP, e.g. 0.01:0.03:0.005") from None
    if not (c > 0) or b < a or not all(math.isfinite(x) for x in (a, b, c)):
        raise ValueError(f"--vary: {text!r}: need FROM <= TO and STEP > 0")
    n = int(math.floor((b - a) / c + 1e-9)) + 1
    if n > 10000:
        raise ValueError(f"--vary: {text!r}: {n} values; use a larger STEP")
    return a + c * np.arange(n)


def run_fmu_study(pf: PlantFile, name: str, values, out_dir, trim: bool = False, kp=None, dp_gain=None,
                  Ts=None, progress: bool = False) -> dict:
    """Linearise at every value of ``name``; writes study.csv, poles.png and study.json to ``out_dir``."""
    import pandas as pd

    from common.atomic import atomic_write_bytes, atomic_write_json

    from fmu.describe import describe

    variables = {v["name"]: v for v in describe(_plant_path_and_defaults(pf)[0])["variables"]}
    if name not in variables or not _settable(variables[name]):
        raise ValueError(_vary_error(name, variables))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    reps, rows = [], []
    it = list(values)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc=name, unit="value")
    for val in it:
        rep = linearise_plant(pf, trim=trim, overrides={name: float(val)}, kp=kp, dp_gain=dp_gain, Ts=Ts)
        reps.append((float(val), rep))
        row = {name: float(val), "dc_gain_beta": rep["dc_gain_beta"],
               "max_pole_real": max((p[0] for p in rep["poles_open_loop"]), default=math.nan),
               "max_pole_abs_discrete": max((math.hypot(*p) for p in rep["poles_discrete"]), default=math.nan)}
        for i, p in enumerate(rep["poles_open_loop"]):
            row[f"pole{i + 1}_re"], row[f"pole{i + 1}_im"] = p
        for i, v in enumerate(rep["arma_full"]["a"]):
            row[f"a{i + 1}"] = v
        for i, v in enumerate(rep["arma_full"]["b"]):
            row[f"b{i + 1}"] = v
        rows.append(row)
    df = pd.DataFrame(rows)
    buf = io.StringIO()
    df.to_csv(buf, index=False)
    atomic_write_bytes(out / "study.csv", buf.getvalue().encode())
    _plot_poles(reps, name, out / "poles.png")
    summary = {"plant": pf.origin, "vary": name, "values": [v for v, _ in reps], "trim": trim,
               "has_input": bool(pf.spec.mapping.input),
               "loop": reps[0][1]["loop"] if reps else "", "Ts": reps[0][1]["Ts"] if reps else None,
               "rows": df.replace({np.nan: None}).to_dict(orient="records"), "plots": ["poles.png"]}
    atomic_write_json(out / "study.json", _finite(summary))
    return summary


def _finite(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, list):
        return [_finite(v) for v in o]
    return o


def _plot_poles(reps, name, path):
    from matplotlib.figure import Figure

    from common.atomic import save_figure

    fig = Figure(figsize=(11, 4.5))
    a1, a2 = fig.subplots(1, 2)
    vals = np.array([v for v, _ in reps])
    import matplotlib

    cmap = matplotlib.colormaps["viridis"]
    span = max(np.ptp(vals), 1e-300) if len(vals) else 1.0
    for v, rep in reps:
        c = cmap((v - vals.min()) / span)
        p = np.array(rep["poles_open_loop"]).reshape(-1, 2)
        a1.plot(p[:, 0], p[:, 1], "x", color=c, ms=6)
        pd_ = np.array(rep["poles_discrete"]).reshape(-1, 2)
        a2.plot(pd_[:, 0], pd_[:, 1], "x", color=c, ms=6)
    th = np.linspace(0, 2 * np.pi, 200)
    a2.plot(np.cos(th), np.sin(th), "0.6", lw=0.8)
    a2.set_aspect("equal")
    a1.set_xscale("symlog", linthresh=1.0)
    a1.set_xlabel("Re [1/s]")
    a1.set_ylabel("Im [1/s]")
    a1.set_title(f"open-loop poles; colour = {name}")
    a2.set_title(f"discrete poles (Ts = {reps[0][1]['Ts']:.4g} s)" if reps else "discrete poles")
    for a in (a1, a2):
        a.grid(True, alpha=0.4)
    if len(vals):
        sm = matplotlib.cm.ScalarMappable(cmap=cmap, norm=matplotlib.colors.Normalize(vals.min(), vals.max()))
        fig.colorbar(sm, ax=[a1, a2], label=name)
    save_figure(fig, path)
