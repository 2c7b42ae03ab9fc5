"""The examples in examples/ run as they are (percent-format scripts, also usable as notebooks)."""
import runpy
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).resolve().parent.parent / "examples").glob("*.py"))


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(path), run_name="__main__")
    assert any(p.suffix == ".png" for p in tmp_path.iterdir())


def _cells(path: Path) -> list[str]:
    """The code cells of a percent-format script (markdown cells left out)."""
    cells, cur, markdown = [], [], False
    for line in path.read_text().splitlines():
        if line.startswith("# %%"):
            if cur and not markdown:
                cells.append("\n".join(cur))
            cur, markdown = [], "[markdown]" in line
        else:
            cur.append(line)
    if cur and not markdown:
        cells.append("\n".join(cur))
    return cells


def test_example_01_shows_its_figure_inline_as_a_notebook(tmp_path, monkeypatch):
    """Executed cell by cell in an IPython shell without any %matplotlib magic, as a notebook
    kernel would, example 01 has a cell whose displayed output is a PNG image (the tracking figure)."""
    interactiveshell = pytest.importorskip("IPython.core.interactiveshell")
    from traitlets.config import Config

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("IPYTHONDIR", str(tmp_path / "ipython"))   # no profile or history in ~
    config = Config()
    config.HistoryManager.enabled = False
    shell = interactiveshell.InteractiveShell.instance(config=config)
    try:
        mimes = []
        for code in _cells(EXAMPLES[0]):
            res = shell.run_cell(code, store_history=False)
            assert res.success, res.error_in_exec or res.error_before_exec
            if res.result is not None:
                data, _ = shell.display_formatter.format(res.result)
                mimes.append(set(data))
        assert any("image/png" in m for m in mimes), mimes
        png = shell.display_formatter.format(shell.user_ns["fig"])[0]["image/png"]
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
    finally:
        interactiveshell.InteractiveShell.clear_instance()
