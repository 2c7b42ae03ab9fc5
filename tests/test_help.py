"""Every ``--help`` of the command line reads like help: a description, plain words (no
reStructuredText markup, no issue numbers), the default of every option that has one."""
import argparse
import re

import pytest

from pneumo_cli.cli import build_parser, main

_MARKUP = re.compile(r"``|:(func|mod|class|meth|attr|data)`|\bissue \d+", re.I)


def _walk(parser, path=()):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            seen = set()
            for name, sub in action.choices.items():
                if id(sub) not in seen:  # aliases share a parser
                    seen.add(id(sub))
                    yield from _walk(sub, path + (name,))


def _python_m_parsers():
    """The argparse parsers of the ``python -m studies.<study>`` entry points."""
    from studies import estimator_study, reference_doc, ripple_study

    out = {}
    for mod in (estimator_study, ripple_study, reference_doc):
        captured = {}

        def grab(self, *a, **k):
            captured["p"] = self
            raise SystemExit(0)

        mp = pytest.MonkeyPatch()
        mp.setattr(argparse.ArgumentParser, "parse_args", grab)
        try:
            with pytest.raises(SystemExit):
                mod.main([])
        finally:
            mp.undo()
        out[mod.__name__] = captured["p"]
    return out


PARSERS = {" ".join(("pneumo",) + path): p for path, p in _walk(build_parser())}
PARSERS.update(_python_m_parsers())


def test_every_subcommand_is_walked():
    for name in ("pneumo scenarios", "pneumo params", "pneumo fmu info", "pneumo fmu simulate",
                 "pneumo study linearise", "pneumo study paper", "studies.estimator_study"):
        assert name in PARSERS


@pytest.mark.parametrize("name", sorted(PARSERS))
def test_help_has_a_description_plain_words_and_defaults(name):
    parser = PARSERS[name]
    text = parser.format_help()
    assert parser.description and len(parser.description.split()) >= 3, f"{name}: no description"
    bad = _MARKUP.search(text)
    assert bad is None, f"{name} --help: {bad.group(0)!r} in\n{text}"
    for action in parser._actions:
        if action.option_strings and action.default not in (None, False, [], argparse.SUPPRESS) \
                and action.help is not argparse.SUPPRESS:
            assert "default" in parser._get_formatter()._expand_help(action).lower(), \
                f"{name} {action.option_strings[0]}: default {action.default!r} not shown"


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert re.fullmatch(r"pneumo \d+\.\d+\.\d+\S*\n", capsys.readouterr().out)


def test_study_defaults_are_shown(capsys):
    text = PARSERS["pneumo study linearise"].format_help()
    assert "first angle [counts] (default: 100.0)" in " ".join(text.split())


def test_long_commands_announce_their_steps(tmp_path, monkeypatch, capsys):
    """'pneumo report' and 'pneumo study paper' ask the report for one line per step on stderr."""
    import studies.report
    from studies.steps import Steps

    calls = []

    def fake(out, **kw):
        calls.append(kw)
        step = Steps("report", 2, enabled=kw.get("steps", False))
        step("running paper-fig5")
        step.done()
        return tmp_path / "report.md"

    monkeypatch.setattr(studies.report, "write_report", fake)
    for argv in (["report", "--out", str(tmp_path)], ["study", "paper", "--out", str(tmp_path)]):
        assert main(argv) == 0
    assert [c.get("steps") for c in calls] == [True, True]
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("report [1/2] running paper-fig5 (") and err[1].startswith("report: done in ")


def test_report_quick_mode_is_opt_in(monkeypatch, tmp_path):
    """``report`` / ``study paper`` run the full report unless ``--quick`` or ``PNEUMO_QUICK=1``
    (tests/test_readme.py sets it)."""
    import studies.report
    from pneumo_cli.cli import main

    calls = []
    monkeypatch.setattr(studies.report, "write_report", lambda out, **kw: calls.append(kw.get("quick")) or tmp_path / "r.md")
    monkeypatch.delenv("PNEUMO_QUICK", raising=False)
    for argv in (["report", "--out", str(tmp_path)], ["study", "paper", "--out", str(tmp_path)],
                 ["report", "--out", str(tmp_path), "--quick"], ["study", "paper", "--out", str(tmp_path), "--quick"]):
        assert main(argv) == 0
    monkeypatch.setenv("PNEUMO_QUICK", "1")
    assert main(["report", "--out", str(tmp_path)]) == 0
    assert calls == [False, False, True, True, True]
