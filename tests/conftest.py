"""Session fixtures shared by the test modules: the built-in plant FMUs (tests/fmu_fixtures.py,
built once per session), the small C test FMUs (tests/c_fmus.py) and the plot process's environment."""
from c_fmus import (arm3_2, arm3_2_me, arm3_3, arm3_3_me, ball2, ball2_me, ball3, ball3_me, crashy2,  # noqa: F401
                    linear3, linear3_me, osc2, osc3, ss3, static2, static3)
from fmu_fixtures import all_fmus, fmu_cache, fmu_cs2, fmu_cs3, fmu_me3  # noqa: F401

import os
from pathlib import Path

import pytest


@pytest.fixture
def child_env(monkeypatch, tmp_path):
    """For tests of the plot process (tests/test_plot_worker.py, test_plot_frames.py): the child
    finds tests/_plot_helpers.py; its temporary folder is under tmp_path."""
    tests = Path(__file__).resolve().parent
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(tests), os.environ.get("PYTHONPATH", "")]))
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    return tmp
