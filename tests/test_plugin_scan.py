"""pneumo_cli.plugin_scan: pydantic's plugin loader (and importlib.metadata) not imported by the
command while plugins are off; the real loader answers as soon as they may be on."""
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(code: str, **env) -> list[str]:
    import os

    e = {k: v for k, v in os.environ.items() if k != "PYDANTIC_DISABLE_PLUGINS"}
    e.update(env)
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=e, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return r.stdout.split()


BUILD = ("import sys; from pneumo_cli import plugin_scan; print(plugin_scan.install()); "
         "from cosim.scenario import load_scenario; sc = load_scenario('paper-fig7'); print(sc.name); "
         "print('importlib.metadata' in sys.modules); "
         "print(type(sys.modules['pydantic.plugin._loader']).__name__); ")


def test_with_plugins_off_the_scenario_model_is_built_without_importlib_metadata():
    assert _run(BUILD, PYDANTIC_DISABLE_PLUGINS="__all__") == ["True", "paper-fig7", "False", "_StandIn"]


@pytest.mark.parametrize("value", ["", "some_plugin"])
def test_with_plugins_on_the_real_loader_is_imported_and_answers(value):
    code = BUILD + ("from pydantic.plugin import _loader; print(type(_loader).__name__); "
                    "import pydantic.plugin; print(pydantic.plugin._loader is _loader); "
                    "print(type(_loader.get_plugins()).__name__)")
    out = _run(code, PYDANTIC_DISABLE_PLUGINS=value)
    # the loader was imported when the first model was built: the real one, as without the stand-in
    assert out[:4] == ["True", "paper-fig7", "True", "module"]
    assert out[4:6] == ["module", "True"]


def test_any_other_name_of_the_loader_is_the_real_modules():
    code = ("import sys; from pneumo_cli import plugin_scan; plugin_scan.install(); "
            "import pydantic.plugin._loader as m; print(type(m).__name__); print(m.PYDANTIC_ENTRY_POINT_GROUP); "
            "print(type(sys.modules['pydantic.plugin._loader']).__name__); print(plugin_scan.install())")
    assert _run(code, PYDANTIC_DISABLE_PLUGINS="__all__") == ["_StandIn", "pydantic", "module", "False"]


def test_the_values_it_answers_for_are_those_pydantics_own_loader_answers_without_entry_points(monkeypatch):
    """Checked against the installed pydantic: for each value of ALL_DISABLED its get_plugins()
    returns () without reading an entry point."""
    import pydantic.plugin._loader as real

    from pneumo_cli.plugin_scan import ALL_DISABLED

    def no_scan(**kw):
        raise AssertionError("entry points read")

    monkeypatch.setattr(real, "entry_points", no_scan)
    monkeypatch.setattr(real, "_plugins", None)
    for value in ALL_DISABLED:
        monkeypatch.setenv("PYDANTIC_DISABLE_PLUGINS", value)
        assert tuple(real.get_plugins()) == ()
    monkeypatch.setenv("PYDANTIC_DISABLE_PLUGINS", "")
    with pytest.raises(AssertionError, match="entry points read"):
        real.get_plugins()


def test_the_console_script_installs_it_before_the_command_runs():
    code = ("import sys; from pneumo_cli import cli, plugin_scan\n"
            "def main():\n"
            "    print(plugin_scan._FINDER in sys.meta_path, 'pydantic' in sys.modules)\n"
            "    return 0\n"
            "cli.main = main; cli.script()")
    assert _run(code) == ["True", "False"]
