"""The plant FMUs behave in other tools (issue 10): exported symbols, independence of two FMUs in one
process, strict C99 sources, the glibc versions the binaries need, declared dependencies that match
the model, and the ME FMU refusing misuse with an Error status and a logged message."""
from __future__ import annotations

import ctypes
import platform
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmu.build import build_fmu, fmi_headers_dir, output_dependencies
from fmu.errors import FmuCallError, FmuUsageError
from fmu.loader import FmuPlant
from models.parameters import ParameterSet
from fmu_fixtures import model, trim

ROOT = Path(__file__).resolve().parent.parent
KINDS = ["cs2", "cs3", "me3"]


def _unpack(path, dest: Path) -> Path:
    with zipfile.ZipFile(path) as zf:
        zf.extractall(dest)
    return dest


def _binary(root: Path) -> Path:
    (so,) = root.glob("binaries/*/*.so")
    return so


def _tool(name):
    if shutil.which(name) is None:
        pytest.skip(f"{name} (binutils) is not installed")
    return name


@pytest.mark.parametrize("kind", KINDS)
def test_only_fmi_functions_are_exported(all_fmus, kind, tmp_path):
    so = _binary(_unpack(all_fmus[kind], tmp_path))
    out = subprocess.run([_tool("nm"), "-D", "--defined-only", str(so)], capture_output=True, text=True,
                         check=True).stdout
    names = [line.split()[-1] for line in out.splitlines() if line.strip()]
    prefix = "fmi2" if kind == "cs2" else "fmi3"
    assert names and all(n.startswith(prefix) for n in names), [n for n in names if not n.startswith(prefix)]
    assert f"{prefix}Instantiate" in " ".join(names)


@pytest.mark.parametrize("kind", KINDS)
def test_binaries_load_on_glibc_2_28(all_fmus, kind, tmp_path):
    """glibc 2.29 versioned exp/log/pow anew; nothing newer than 2.28 may be required."""
    so = _binary(_unpack(all_fmus[kind], tmp_path))
    out = subprocess.run([_tool("objdump"), "-T", str(so)], capture_output=True, text=True, check=True).stdout
    versions = {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_([0-9.]+)", out)}
    assert versions, "no glibc symbols found: objdump output changed?"
    assert max(versions) <= (2, 28), f"needs GLIBC_{'.'.join(map(str, max(versions)))}"
    for fn in ("exp", "log", "pow"):   # fmu/c/glibc_compat.h: the SVID-free entry points of 2.15
        for line in out.splitlines():
            if line.split()[-1:] == [fn]:
                assert "GLIBC_2.2.5" in line, line
            if line.split()[-1:] == [f"__{fn}_finite"]:
                assert "GLIBC_2.15" in line, line
    names = {line.split()[-1] for line in out.splitlines() if line.split()}
    assert {"__exp_finite", "__log_finite"} <= names and not {"exp", "log"} & names, sorted(names)


def _libm_pair(name, finite_name, nargs):
    """exp@GLIBC_2.2.5 (the old binding) and __exp_finite@GLIBC_2.15 (glibc_compat.h's) of this libm."""
    libc = ctypes.CDLL(None)
    libc.dlvsym.restype = ctypes.c_void_p
    libc.dlvsym.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_char_p]
    libm = ctypes.CDLL("libm.so.6")
    proto = ctypes.CFUNCTYPE(ctypes.c_double, *([ctypes.c_double] * nargs))
    fns = []
    for sym, ver in ((name, b"GLIBC_2.2.5"), (finite_name, b"GLIBC_2.15")):
        addr = libc.dlvsym(libm._handle, sym, ver)
        if not addr:
            pytest.skip(f"{sym.decode()}@{ver.decode()} not in this C library")
        fns.append(proto(addr))
    return fns


@pytest.mark.skipif(not (sys.platform.startswith("linux") and platform.machine() == "x86_64"),
                    reason="glibc x86_64 only (glibc_compat.h binds nothing elsewhere)")
@pytest.mark.parametrize("fn", ["exp", "log", "pow"])
def test_bound_libm_functions_give_the_old_bindings_bits(fn):
    """glibc_compat.h's __<fn>_finite gives the bits of <fn>@GLIBC_2.2.5 (NaN aside: the old wrapper
    makes the NaN of a log of a negative number positive; NaN is NaN to every check of the FMU)."""
    nargs = 2 if fn == "pow" else 1
    old, new = _libm_pair(fn.encode(), f"__{fn}_finite".encode(), nargs)
    rng = np.random.default_rng(24)
    x = np.concatenate([rng.uniform(-750.0, 750.0, 3000), rng.uniform(-5.0, 5.0, 3000),
                        np.exp(rng.uniform(-700.0, 700.0, 3000)),
                        [0.0, -0.0, 1.0, -1.0, np.inf, -np.inf, np.nan, 5e-324, 709.78, -745.13, 1e308]])
    y = rng.uniform(-3.0, 3.0, x.size)
    if fn == "log":
        x = np.abs(x)
    for i in range(x.size):
        args = (float(x[i]), float(y[i])) if nargs == 2 else (float(x[i]),)
        a, b = old(*args), new(*args)
        assert (np.isnan(a) and np.isnan(b)) or np.float64(a).tobytes() == np.float64(b).tobytes(), (fn, args, a, b)


@pytest.mark.parametrize("kind", KINDS)
def test_fmu_sources_are_strict_c99(all_fmus, kind, tmp_path):
    root = _unpack(all_fmus[kind], tmp_path)
    srcs = sorted((root / "sources").glob("*.c"))
    assert srcs
    for src in srcs:
        res = subprocess.run(["gcc", "-std=c99", "-pedantic-errors", "-c", f"-I{root / 'sources'}",
                              f"-I{fmi_headers_dir()}", str(src), "-o", str(tmp_path / "x.o")],
                             capture_output=True, text=True)
        assert res.returncode == 0, f"{src.name}:\n{res.stderr[-2000:]}"


@pytest.mark.parametrize("src", ["fmu/c/me_driver.c", "cosim/c/fine_loop.c"])
def test_project_c_sources_are_strict_c99(src, tmp_path):
    res = subprocess.run(["gcc", "-std=c99", "-pedantic-errors", "-c", f"-I{ROOT / 'fmu' / 'c'}",
                          f"-I{fmi_headers_dir()}", str(ROOT / src), "-o", str(tmp_path / "x.o")],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-2000:]


def test_two_fmus_with_different_parameters_in_one_process(tmp_path):
    """Loaded with RTLD_GLOBAL, the second FMU must not bind the first one's internals."""
    a = build_fmu(2, "cs", cache_dir=tmp_path / "c")
    b = build_fmu(2, "cs", ParameterSet.paper().with_overrides({"p_supply": 7e5}), cache_dir=tmp_path / "c")
    libs = []
    for i, path in enumerate((a, b)):
        root = _unpack(path, tmp_path / f"u{i}")
        md = ET.parse(root / "modelDescription.xml").getroot()
        libs.append((ctypes.CDLL(str(_binary(root)), mode=ctypes.RTLD_GLOBAL), md.get("guid")))
    (ps,) = [v for v in md.find("ModelVariables") if v.get("name") == "p_supply"]
    vr = (ctypes.c_uint * 1)(int(ps.get("valueReference")))
    got = []
    for lib, guid in libs:
        lib.fmi2Instantiate.restype = ctypes.c_void_p
        lib.fmi2Instantiate.argtypes = [ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p,
                                        ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
        inst = lib.fmi2Instantiate(b"x", 1, guid.encode(), b"", None, 0, 0)
        assert inst
        val = (ctypes.c_double * 1)()
        lib.fmi2GetReal.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
        assert lib.fmi2GetReal(ctypes.c_void_p(inst), vr, 1, val) == 0
        got.append(val[0])
        lib.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
        lib.fmi2FreeInstance(ctypes.c_void_p(inst))
    assert got == [6e5, 7e5]


def _declared(root, kind):
    """{output name: set of input names it depends on directly} from <ModelStructure>."""
    md = ET.parse(root / "modelDescription.xml").getroot()
    variables = list(md.find("ModelVariables"))
    if kind == "cs2":
        by_index = {i + 1: v.get("name") for i, v in enumerate(variables)}
        rows = md.find("ModelStructure").find("Outputs")
        return {by_index[int(u.get("index"))]: {by_index[int(k)] for k in u.get("dependencies").split()}
                for u in rows}
    by_vr = {int(v.get("valueReference")): v.get("name") for v in variables}
    return {by_vr[int(o.get("valueReference"))]: {by_vr[int(k)] for k in o.get("dependencies").split()}
            for o in md.find("ModelStructure").iter("Output")}


@pytest.mark.parametrize("kind", KINDS)
def test_output_dependencies_are_declared_and_true(all_fmus, kind, tmp_path):
    """Every output declares its dependencies (none = no direct feedthrough: dp must not depend on
    u_valve, or a tool sees an algebraic loop in the analog pressure loop), and they agree with
    the model's Jacobian structure and with what the running FMU does when only u changes."""
    root = _unpack(all_fmus[kind], tmp_path)
    declared = _declared(root, kind)
    m = model()
    deps = output_dependencies(m)
    feedthrough = {n for n, d in zip(m.output_names, deps["u"]) if d}
    assert feedthrough and "dp" not in feedthrough and "beta" not in feedthrough
    for name in m.output_names:
        assert ("u_valve" in declared[name]) == (name in feedthrough), name
        if kind == "me3":   # the states are the only other knowns of an ME FMU
            assert declared[name] - {"u_valve"} <= set(m.state_names), name
        else:
            assert declared[name] <= {"u_valve"}, name
    # measured: change only u (no step, no state change) and see which outputs move
    with FmuPlant.open(all_fmus[kind]) as plant:
        plant.setup()
        names = m.output_names
        u0 = trim(600).u
        plant.set({"u_valve": u0 + 0.5})
        y1 = np.array(plant.get(names))
        plant.set({"u_valve": u0 - 0.5})
        y2 = np.array(plant.get(names))
    moved = {n for n, a, b in zip(names, y1, y2) if a != b}
    assert moved == feedthrough


# ---------------------------------------------------------------------------------------------
# Model Exchange: misuse refused with an Error status and a logged message


def _me_open(path):
    return FmuPlant.open(path, kind="me")


def test_me_refuses_nan_input(fmu_me3):
    with _me_open(fmu_me3) as plant:
        plant.setup()
        with pytest.raises((FmuCallError, FmuUsageError, ValueError), match="u_valve"):
            plant.set({"u_valve": float("nan")})
            plant.get(["dp"])


@pytest.mark.parametrize("name, value, fragment", [
    ("p_supply", -1.0, "outside its declared range"),
    ("kappa", 0.0, "outside its declared range"),
    ("T_supply", 0.0, "outside its declared range"),
])
def test_me_refuses_out_of_range_parameters(fmu_me3, name, value, fragment):
    with _me_open(fmu_me3) as plant:
        plant.setup()
        with pytest.raises((FmuCallError, FmuUsageError, ValueError), match=fragment):
            plant.set_parameters({name: value})
            plant.get(["dp"])


def _raw_me(path, tmp_path):
    """The ME binary driven through ctypes, with a logger that records the messages."""
    root = _unpack(path, tmp_path)
    md = ET.parse(root / "modelDescription.xml").getroot()
    lib = ctypes.CDLL(str(_binary(root)))
    msgs = []
    LOG = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)
    logger = LOG(lambda env, st, cat, msg: msgs.append((st, msg.decode())))
    lib.fmi3InstantiateModelExchange.restype = ctypes.c_void_p
    lib.fmi3InstantiateModelExchange.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_char_p,
                                                 ctypes.c_bool, ctypes.c_bool, ctypes.c_void_p, LOG]
    vr = {v.get("name"): int(v.get("valueReference")) for v in md.find("ModelVariables")}
    return lib, md.get("instantiationToken"), logger, msgs, vr


def test_me_refuses_a_bad_token_and_fixed_or_calculated_sets_after_initialisation(fmu_me3, tmp_path):
    lib, token, logger, msgs, vr = _raw_me(fmu_me3, tmp_path)
    assert lib.fmi3InstantiateModelExchange(b"x", b"{not-the-token}", b"", False, False, None, logger) is None
    assert msgs and msgs[-1][0] == 3 and "instantiation token" in msgs[-1][1]
    inst = ctypes.c_void_p(lib.fmi3InstantiateModelExchange(b"x", token.encode(), b"", False, False, None, logger))
    assert inst
    set64 = lib.fmi3SetFloat64
    set64.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_size_t]

    def put(name, value):
        return set64(inst, (ctypes.c_uint * 1)(vr[name]), 1, (ctypes.c_double * 1)(value), 1)

    lib.fmi3EnterInitializationMode.argtypes = [ctypes.c_void_p, ctypes.c_bool, ctypes.c_double,
                                                ctypes.c_double, ctypes.c_bool, ctypes.c_double]
    assert lib.fmi3EnterInitializationMode(inst, False, 0.0, 0.0, False, 0.0) == 0
    assert put("beta_mid_counts", 600.0) == 0        # fixed: fine before initialisation
    lib.fmi3ExitInitializationMode.argtypes = [ctypes.c_void_p]
    assert lib.fmi3ExitInitializationMode(inst) == 0
    for name, fragment in [("beta_mid_counts", "is fixed"), ("p_a_start", "is fixed"), ("beta", "cannot be set"),
                           ("dp", "cannot be set"), ("u_valve", "finite")]:
        n = len(msgs)
        assert put(name, float("nan") if name == "u_valve" else 1.0) == 3, name
        assert len(msgs) == n + 1 and fragment in msgs[-1][1], (name, msgs[-1])
    assert put("p_supply", 7e5) == 0                 # tunable: fine
    lib.fmi3FreeInstance.argtypes = [ctypes.c_void_p]
    lib.fmi3FreeInstance(inst)


def test_me_nominals_are_the_declared_ones(fmu_me3, tmp_path):
    lib, token, logger, msgs, vr = _raw_me(fmu_me3, tmp_path)
    inst = ctypes.c_void_p(lib.fmi3InstantiateModelExchange(b"x", token.encode(), b"", False, False, None, logger))
    nx = model().nx
    nom = (ctypes.c_double * nx)()
    lib.fmi3GetNominalsOfContinuousStates.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
    assert lib.fmi3GetNominalsOfContinuousStates(inst, nom, nx) == 0
    assert list(nom) == [s.scale for s in model().states]
    lib.fmi3FreeInstance.argtypes = [ctypes.c_void_p]
    lib.fmi3FreeInstance(inst)


def test_units_of_derivatives_and_time(fmu_me3, tmp_path):
    md = ET.parse(_unpack(fmu_me3, tmp_path) / "modelDescription.xml").getroot()
    variables = {v.get("name"): v for v in md.find("ModelVariables")}
    assert variables["time"].get("unit") == "s"
    assert variables["der(p_a)"].get("unit") == "Pa/s" and variables["der(omega)"].get("unit") == "rad/s2"
    units = {u.get("name"): u.find("BaseUnit") for u in md.iter("Unit")}
    assert units["Pa"].attrib == {"kg": "1", "m": "-1", "s": "-2"}
    assert units["J/(kg.K)"].attrib == {"m": "2", "s": "-2", "K": "-1"}


def test_cs_wrappers_share_one_core():
    """The FMI 2 and FMI 3 wrappers are thin shims over fmi_instance.c: no state machine of their own."""
    for shim in ("fmi2_functions.c", "fmi3_functions.c"):
        text = (ROOT / "fmu" / "c" / shim).read_text()
        assert "fmi_instance.h" in text
        for word in ("PlantCore *s", "core_step(", "core_set(", "M_STEP"):
            assert word not in text, (shim, word)
