"""``pneumo fmu info|simulate``, ``pneumo linearize --plant`` and ``pneumo study linearise --plant``
(run in-process through pneumo_cli.cli.main)."""
from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from pneumo_cli.cli import main


def _exact(t, u, tau, J, gain=1.0):
    """beta(t) of tau P' = gain u - P, J omega' = P, beta' = omega from rest, u constant."""
    t = np.asarray(t, dtype=float)
    k = gain * u / J
    return k * (t * t / 2 - tau * t + tau * tau * (1 - np.exp(-t / tau)))


def _arm3_zoh(tau, J, gain, h):
    from models.discretize import zoh

    A = np.array([[-1 / tau, 0, 0], [1 / J, 0, 0], [0, 1, 0]])  # states P, omega, beta
    B = np.array([[gain / tau], [0], [0]])
    return zoh(A, B, h)


# ------------------------------------------------------------------------------------ info


def test_info_text_and_json(arm3_3, capsys):
    assert main(["fmu", "info", str(arm3_3)]) == 0
    out = capsys.readouterr().out
    assert "FMI version    3.0" in out and "Co-Simulation" in out and "Model Exchange" in out
    assert "[plant.mapping]" in out and 'input = "u"' in out and 'beta = "beta"' in out
    assert main(["fmu", "info", str(arm3_3), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["fmi_version"] == "3.0" and set(doc["interfaces"]) == {"cs", "me"}
    assert sorted(doc["state_names"]) == ["P", "beta", "omega"]
    assert doc["suggested_mapping"]["input_kind"] == "command" and doc["suggested_mapping"]["dp"] is None
    import tomllib

    from cosim.scenario import PlantSpec

    spec = PlantSpec.model_validate(tomllib.loads(doc["suggested_toml"])["plant"])
    assert spec.mapping.input == "u" and spec.mapping.beta == "beta"


@pytest.mark.parametrize("entry, fragment", [("../evil.txt", "has '..'"), ("/abs/evil.txt", "absolute path"),
                                             ("resources/link", "symbolic link")])
def test_info_warns_of_traversal_and_symlink_members(arm3_3, tmp_path, capsys, entry, fragment):
    """``fmu info`` describes a hostile archive (it reads only modelDescription.xml) with a warning line
    naming the member; a clean FMU has none; ``run`` / ``fmu simulate`` refuse the traversal ones."""
    import stat
    import zipfile

    assert main(["fmu", "info", str(arm3_3)]) == 0
    assert "warning" not in capsys.readouterr().out
    bad = tmp_path / "bad.fmu"
    with zipfile.ZipFile(arm3_3) as src, zipfile.ZipFile(bad, "w") as dst:
        for info in src.infolist():
            dst.writestr(info, src.read(info))
        extra = zipfile.ZipInfo(entry)
        if "link" in entry:
            extra.external_attr = (stat.S_IFLNK | 0o777) << 16
        dst.writestr(extra, "/etc/passwd" if "link" in entry else "x")
    assert main(["fmu", "info", str(bad)]) == 0
    warn = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("warning")]
    assert len(warn) == 1 and f"'{entry}'" in warn[0] and fragment in warn[0], warn
    assert main(["fmu", "info", str(bad), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["warnings"]) == 1 and entry in doc["warnings"][0]
    if "link" not in entry:
        assert main(["fmu", "simulate", str(bad), "--isolate", "never", "--out", str(tmp_path / "r.csv")]) == 2
        assert "unsafe entry" in capsys.readouterr().err


# ------------------------------------------------------------------------------------ simulate


@pytest.mark.parametrize("kind", ["cs", "me"])
def test_simulate_arm3_against_exact(arm3_2, tmp_path, kind, capsys):
    out = tmp_path / "deep" / "r.csv"  # a missing folder is created
    tau, J, u = 0.02, 0.3, 2.0
    assert main(["fmu", "simulate", str(arm3_2), "--kind", kind, "--stop-time", "0.5", "--step", "0.001",
                 "--set", f"tau={tau}", "--set", f"J_hat={J}", "--set", f"u={u}", "--out", str(out)]) == 0
    assert "500 steps" in capsys.readouterr().out
    df = pd.read_csv(out)
    assert list(df.columns) == ["time", "beta", "omega", "P"]  # every real output, in order
    assert len(df) == 501 and df.time.iloc[0] == 0.0 and df.time.iloc[-1] == pytest.approx(0.5)
    ref = _exact(df.time.to_numpy(), u, tau, J)
    err = np.max(np.abs(df.beta - ref)) / np.max(np.abs(ref))
    assert err < (1e-12 if kind == "cs" else 1e-6), err  # CS: exact per step; ME: the loader's integrator
    assert df.P.iloc[-1] == pytest.approx(u * (1 - math.exp(-0.5 / tau)), rel=1e-6)


@pytest.mark.parametrize("hold", [True, False])
def test_simulate_with_input_table(arm3_3, tmp_path, hold):
    tau, J, gain, h = 0.015, 0.15, 1.0, 0.001
    table = tmp_path / "u.csv"
    if hold:
        table.write_text("time,u\n0,0\n0.1,2\n")          # step at 0.1 s
    else:
        table.write_text("time,u\n0,0\n0.2,1\n0.3,-1\n")  # ramp up, then down, then held
    out = tmp_path / "r.csv"
    argv = ["fmu", "simulate", str(arm3_3), "--kind", "cs", "--stop-time", "0.4", "--step", str(h),
            "--input", str(table), "--outputs", "beta,P", "--out", str(out)] + (["--hold"] if hold else [])
    assert main(argv) == 0
    df = pd.read_csv(out)
    assert list(df.columns) == ["time", "beta", "P"]
    t = df.time.to_numpy()
    if hold:
        ref = np.where(t > 0.1, _exact(np.maximum(t - 0.1, 0), 2.0, tau, J, gain), 0.0)
        assert np.max(np.abs(df.beta - ref)) < 1e-12 * max(1, np.max(np.abs(ref)))
    else:
        # inputs are the table interpolated at the step starts, held over each step (exact ZOH)
        Ad, Bd = _arm3_zoh(tau, J, gain, h)
        x = np.zeros(3)
        beta = [0.0]
        for tk in t[:-1]:
            x = Ad @ x + Bd[:, 0] * np.interp(tk, [0, 0.2, 0.3], [0, 1, -1])
            beta.append(x[2])
        np.testing.assert_allclose(df.beta, beta, rtol=1e-9, atol=1e-13)


def test_simulate_array_outputs_and_array_set(linear3_me, tmp_path):
    out = tmp_path / "lin.csv"
    assert main(["fmu", "simulate", str(linear3_me), "--stop-time", "0.1", "--step", "0.01",
                 "--set", "x0=1,0", "--set", "A=0,1,-4,-0.8", "--out", str(out)]) == 0
    df = pd.read_csv(out)
    assert list(df.columns)[:3] == ["time", "x[1]", "x[2]"] and "y" in df.columns
    from scipy.linalg import expm

    A = np.array([[0, 1], [-4, -0.8]])
    ref = np.array([expm(A * tk) @ [1, 0] for tk in df.time])
    np.testing.assert_allclose(df[["x[1]", "x[2]"]].to_numpy(), ref, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("extra, fragment", [
    (["--set", "tau"], "expected NAME=VALUE"),
    (["--set", "tua=1"], "did you mean tau"),
    (["--set", "beta=1"], "and cannot be set; FMI lets you set"),
    (["--set", "tau=fast"], "not a number"),
    (["--set", "tau=1,2"], "is a scalar"),
    (["--outputs", "bta"], "did you mean beta"),
    (["--step", "0"], "--step"),
    (["--stop-time", "-1"], "--stop-time"),
    (["--fmi", "2"], "the FMU is FMI 3.0"),
])
def test_simulate_bad_input(arm3_3, tmp_path, extra, fragment, capsys):
    assert main(["fmu", "simulate", str(arm3_3), "--out", str(tmp_path / "r.csv")] + extra) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1 and "Traceback" not in err
    assert not (tmp_path / "r.csv").exists()


def test_simulate_bad_files(arm3_3_me, fmu_cs2, tmp_path, capsys):
    cases = [
        (["fmu", "simulate", str(tmp_path / "none.fmu"), "--out", str(tmp_path / "r.csv")], "does not exist"),
        (["fmu", "simulate", str(arm3_3_me), "--kind", "cs", "--out", str(tmp_path / "r.csv")],
         "no Co-Simulation interface"),
        (["fmu", "simulate", str(arm3_3_me), "--input", str(tmp_path / "none.csv"), "--out", str(tmp_path / "r.csv")],
         "none.csv"),
        (["fmu", "simulate", str(arm3_3_me), "--out", str(tmp_path)], "is a folder; give a file name"),
        (["fmu", "info", str(tmp_path / "none.fmu")], "does not exist"),
        (["fmu"], "give an action"),
    ]
    bad_col = tmp_path / "bad.csv"
    bad_col.write_text("time,v\n0,1\n")
    cases.append((["fmu", "simulate", str(arm3_3_me), "--input", str(bad_col), "--out", str(tmp_path / "r.csv")],
                  "column 'v' is not an input"))
    for argv, fragment in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert fragment in err and "Traceback" not in err, (argv, err)


def test_simulate_builtin_default_experiment(fmu_cs2, tmp_path):
    out = tmp_path / "b.csv"
    assert main(["fmu", "simulate", str(fmu_cs2), "--stop-time", "0.01", "--outputs", "beta,dp",
                 "--out", str(out)]) == 0
    df = pd.read_csv(out)
    # step from the DefaultExperiment: 1/9100 s
    assert df.time.iloc[1] == pytest.approx(1 / 9100) and len(df) == 92


# ------------------------------------------------------------------------------------ linearize --plant


def _plant_toml(tmp_path, fmu, mapping: str, extra: str = "", name="plant.toml"):
    p = tmp_path / name
    p.write_text(f'[plant]\nkind = "fmu"\nfmu = "{fmu}"\n{extra}\n[plant.mapping]\n{mapping}\n')
    return p


ARM_MAP = 'input = "u"\ninput_kind = "command"\nbeta = "beta"\ndp = ""\np_a = ""\np_b = ""'


def test_linearize_plant_arm3(arm3_3, tmp_path, capsys):
    import shutil

    shutil.copy(arm3_3, tmp_path / "arm.fmu")
    toml = _plant_toml(tmp_path, "arm.fmu", ARM_MAP, '[plant.start]\ntau = 0.02\nJ_hat = 0.3\nbeta0 = 0.5')
    assert main(["linearize", "--plant", str(toml), "--json"]) == 0  # relative FMU path: next to the TOML
    doc = json.loads(capsys.readouterr().out)
    for k in ("state_names", "A", "B", "C", "D", "poles_open_loop", "Ts", "Ad", "Bd", "arma_full", "loop"):
        assert k in doc
    assert doc["Ts"] == pytest.approx(1 / 91)
    assert doc["loop"].startswith("open loop") and doc["loop_closed"] is False
    i = {n: doc["state_names"].index(n) for n in ("P", "omega", "beta")}
    A = np.array(doc["A"])
    assert A[i["P"], i["P"]] == pytest.approx(-50.0, rel=1e-9)
    assert A[i["omega"], i["P"]] == pytest.approx(1 / 0.3, rel=1e-9)
    assert doc["operating_point"]["beta"] == 0.5
    # ARMA of the exact ZOH model (input u -> beta in counts): eq. 18 of the paper for J_hat, tau
    from models.discretize import ReducedModel

    q = 4000 / (2 * math.pi)
    red = ReducedModel(J_hat=0.3 / q, tau=0.02, Ts=1 / 91)
    a, b = red.arma()
    np.testing.assert_allclose(doc["arma_full"]["a"], a, rtol=1e-8)
    np.testing.assert_allclose(doc["arma_full"]["b"], b, rtol=1e-6)
    assert main(["linearize", "--plant", str(toml), "--trim", "--rate", "100"]) == 0
    out = capsys.readouterr().out
    assert "at the trim" in out and "Ts = 0.01 s" in out and "infinite" in out


def test_linearize_plant_builtin_matches_linearize_json(fmu_me3, tmp_path, capsys):
    m = 'input = "u_valve"\nbeta = "beta"\ndp = "dp"'
    toml = _plant_toml(tmp_path, fmu_me3, m, "fmi_version = 3\n[analog]\nkp = 1.5e-5\ndp_gain = 40000")
    assert main(["linearize", "--plant", str(toml), "--json"]) == 0
    a = json.loads(capsys.readouterr().out)
    assert main(["linearize", "--beta", "600", "--json"]) == 0
    b = json.loads(capsys.readouterr().out)
    assert a["loop_closed"] is True
    for k in ("A", "B", "C", "D", "Ad", "Bd"):
        x, y = np.array(a[k]), np.array(b[k])
        assert np.max(np.abs(x - y)) <= 1e-9 * np.max(np.abs(y)), k
    np.testing.assert_allclose(a["arma_full"]["a"], b["arma_full"]["a"], rtol=1e-8)
    np.testing.assert_allclose(a["arma_full"]["b"], b["arma_full"]["b"], rtol=1e-6, atol=1e-12)
    # without kp/dp_gain: open loop, and the document says so
    toml2 = _plant_toml(tmp_path, fmu_me3, m, name="p2.toml")
    assert main(["linearize", "--plant", str(toml2), "--json"]) == 0
    assert "open loop" in json.loads(capsys.readouterr().out)["loop"]
    assert main(["linearize", "--plant", str(toml2), "--json", "--kp", "1.5e-5", "--dp-gain", "4e4"]) == 0
    assert json.loads(capsys.readouterr().out)["loop_closed"] is True


def test_linearize_plant_errors(fmu_cs2, arm3_3, tmp_path, capsys):
    cs = _plant_toml(tmp_path, fmu_cs2, 'input = "u_valve"', name="cs.toml")
    bad_key = _plant_toml(tmp_path, arm3_3, ARM_MAP + '\nbogus = 1', name="bad.toml")
    bad_type = _plant_toml(tmp_path, arm3_3, ARM_MAP, 'fmu_kind = "xx"', name="badtype.toml")
    bad_map = _plant_toml(tmp_path, arm3_3, ARM_MAP.replace('beta = "beta"', 'beta = "bta"'), name="badmap.toml")
    no_plant = tmp_path / "none.toml"
    no_plant.write_text("[analog]\nkp = 1e-5\n")
    cases = [
        (["linearize", "--plant", str(cs)], "linearisation needs a Model Exchange interface; the FMU offers only Co-Simulation"),
        (["linearize", "--plant", str(bad_key)], "plant.mapping.bogus: unknown key"),
        (["linearize", "--plant", str(bad_type)], "plant.fmu_kind"),
        (["linearize", "--plant", str(bad_map)], "plant.mapping.beta = 'bta'"),
        (["linearize", "--plant", str(no_plant)], "no [plant] table"),
        (["linearize", "--plant", str(tmp_path / "missing.toml")], "does not exist"),
        (["linearize", "--plant", str(bad_map), "--beta", "600"], "--beta does not apply"),
        (["linearize", "--beta", "600", "--trim"], "--trim needs --plant"),
    ]
    for argv, fragment in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert fragment in err and "Traceback" not in err, (argv, err)


# ------------------------------------------------------------------------------------ study --plant


def test_study_plant_vary(arm3_3, tmp_path, capsys):
    toml = _plant_toml(tmp_path, arm3_3, ARM_MAP)
    out = tmp_path / "st"
    assert main(["study", "linearise", "--plant", str(toml), "--vary", "tau", "0.01:0.03:0.01",
                 "--out", str(out)]) == 0
    df = pd.read_csv(out / "study.csv")
    assert list(df.tau) == pytest.approx([0.01, 0.02, 0.03])
    # the lag pole is -1/tau; the double integrator's two poles stay at 0
    re = np.sort(df[[c for c in df.columns if c.startswith("pole") and c.endswith("_re")]].to_numpy(), axis=1)
    np.testing.assert_allclose(re[:, 0], -1 / df.tau.to_numpy(), rtol=1e-8)
    np.testing.assert_allclose(re[:, 1:], 0, atol=1e-9)
    assert {"a1", "a2", "a3", "b1", "b2", "b3", "dc_gain_beta"} <= set(df.columns)
    assert (out / "poles.png").stat().st_size > 1000
    assert json.loads((out / "study.json").read_text())["vary"] == "tau"
    assert main(["study", "linearise", "--plant", str(toml), "--vary", "tua", "1:2:1", "--out", str(out)]) == 2
    assert "did you mean tau" in capsys.readouterr().err
    assert main(["study", "linearise", "--plant", str(toml), "--out", str(out)]) == 2
    assert "--vary" in capsys.readouterr().err
    assert main(["study", "linearise", "--plant", str(toml), "--vary", "tau", "3:1:1", "--out", str(out)]) == 2
    assert "FROM <= TO" in capsys.readouterr().err
