import json
import subprocess
import sys
from pathlib import Path

import pytest

from pneumo_cli.cli import main

KEYS = {"beta_counts", "operating_point", "A", "B", "C", "D", "Ts", "Ad", "Bd", "poles_continuous",
        "tau_pressure_loop_s", "arma_full", "reduced"}


def test_json_has_documented_keys(capsys):
    assert main(["linearize", "--beta", "600", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert KEYS <= set(doc)
    assert set(doc["reduced"]) >= {"J_hat", "tau_s", "arma"}
    assert len(doc["arma_full"]["a"]) == len(doc["arma_full"]["b"]) == 6
    assert doc["operating_point"]["beta"] == pytest.approx(600 * 2 * 3.141592653589793 / 4000)
    assert doc["Ts"] == pytest.approx(1 / 91)


def test_table_output(capsys):
    assert main(["linearize", "--beta", "300"]) == 0
    out = capsys.readouterr().out
    assert "tau =" in out and "Reduced third-order model" in out


def test_sweep_writes_plot(tmp_path, capsys):
    png = tmp_path / "sweep.png"
    assert main(["linearize", "--sweep", "200:1000:400", "--plot", str(png)]) == 0
    assert png.stat().st_size > 1000
    assert "600" in capsys.readouterr().out


@pytest.mark.parametrize("argv, fragment", [
    (["linearize", "--beta", "5000"], "outside the usable stroke"),
    (["linearize", "--sweep", "1:2"], "FROM:TO:STEP"),
    (["linearize"], "--beta"),
])
def test_bad_input_exit_code_2(argv, fragment, capsys):
    assert main(argv) == 2
    assert fragment in capsys.readouterr().err


def test_bad_params_file_from_the_shell(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[parameters]\nA_a = -1.0\n")
    exe = Path(sys.executable).with_name("pneumo")
    proc = subprocess.run([str(exe), "linearize", "--beta", "600", "--params", str(bad)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "'A_a'" in proc.stderr and "Traceback" not in proc.stderr


def test_params_command_lists_and_writes_an_editable_file(tmp_path, capsys):
    assert main(["params"]) == 0
    out = capsys.readouterr().out
    assert "p_supply" in out and "Pa" in out and "Bobrow" in out
    f = tmp_path / "p.toml"
    assert main(["params", "--out", str(f)]) == 0
    text = f.read_text().replace("kp = 1.5e-05", "kp = 2.5e-05")
    f.write_text(text)
    assert main(["linearize", "--beta", "600", "--params", str(f), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out.split("\n", 1)[1])
    assert doc["kp_V_per_Pa"] == pytest.approx(2.5e-5)
