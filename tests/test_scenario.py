import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from pneumo_cli.cli import main
from cosim.scenario import ScenarioError, builtin_names, load_scenario, scenario_from_dict

PAPER = ["paper-fig3", "paper-fig4", "paper-fig5", "paper-fig6", "paper-fig7", "paper-order3", "paper-mrac"]


def test_all_paper_builtins_exist_and_validate():
    assert set(PAPER) <= set(builtin_names())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name in PAPER:
            sc = load_scenario(name)
            assert sc.name == name


def test_fig3_warns_about_the_50hz_component_above_nyquist():
    with pytest.warns(UserWarning, match="above the Nyquist limit 45.5 Hz.*41 Hz"):
        load_scenario("paper-fig3")


@pytest.mark.parametrize("doc, path", [
    ({"controller": {"order": "two"}}, "controller.order"),
    ({"controller": {"ordr": 2}}, "controller.ordr: unknown key"),
    ({"controller": {"forgetting": 1.5}}, "controller.forgetting"),
    ({"rates": {"fine_ratio": 0}}, "rates.fine_ratio"),
    ({"reference": {"components": [{"kind": "sine", "amplitude": 1}]}}, "reference.components.0.frequency"),
    ({"reference": {"components": [{"kind": "chirp"}]}}, "reference.components.0"),
    ({"plant": {"kind": "fmu"}}, "plant.fmu"),
    ({"duration": -1}, "duration"),
    ({"bogus": 1}, "bogus: unknown key"),
])
def test_bad_scenarios_name_the_key(doc, path):
    with pytest.raises(ScenarioError) as exc:
        scenario_from_dict(doc, origin="test.toml")
    assert path in str(exc.value)
    assert "test.toml" in str(exc.value)


def test_unknown_name_lists_builtins():
    with pytest.raises(ScenarioError, match="paper-fig7"):
        load_scenario("paper-fig99")


def test_relative_fmu_path_resolves_against_the_scenario_file(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[plant]\nkind = "fmu"\nfmu = "plant.fmu"\n')
    sc = load_scenario(str(f))
    assert Path(sc.plant.fmu) == (tmp_path / "plant.fmu").resolve()


def test_cli_bad_scenario_exit_code_2_without_traceback(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[controller]\norder = 'x'\n")
    exe = Path(sys.executable).with_name("pneumo")
    proc = subprocess.run([str(exe), "run", str(f), "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "controller.order" in proc.stderr and "Traceback" not in proc.stderr
    f.write_text("this is = = not toml")
    proc = subprocess.run([str(exe), "run", str(f), "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert proc.returncode == 2 and "not valid TOML" in proc.stderr


def test_scenarios_command_lists_builtins(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in PAPER:
        assert name in out
