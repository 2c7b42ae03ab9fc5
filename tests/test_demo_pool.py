"""``pneumo demo`` runs its jobs in worker processes: the results are those of a run in this process."""
from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import pytest

from pneumo_cli.cli import main
from pneumo_cli.commands.demo import scenario_job, study_job


def test_scenario_in_a_worker_writes_the_same_results_bit_for_bit(tmp_path):
    """paper-fig7 (quick: 8 s) alone and in a 'spawn' worker as the demo starts them: results.csv
    and summary.json's numbers identical byte for byte (same code, same seed, fresh interpreter)."""
    alone = scenario_job("paper-fig7", tmp_path / "alone", True)
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as ex:
        pooled = ex.submit(scenario_job, "paper-fig7", tmp_path / "pool", True).result()
    a = (tmp_path / "alone" / "paper-fig7" / "results.csv").read_bytes()
    b = (tmp_path / "pool" / "paper-fig7" / "results.csv").read_bytes()
    assert len(a) > 10000 and a == b
    for key in ("rms_error_before_counts", "rms_error_after_counts", "steady_offset_counts", "verdict"):
        assert alone[key] == pooled[key]


def test_study_in_a_worker_gives_the_same_rows(tmp_path):
    alone = study_job(tmp_path / "alone", True)
    with ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("spawn")) as ex:
        pooled = ex.submit(study_job, tmp_path / "pool", True).result()
    assert alone["rows"] == pooled["rows"]
    assert (tmp_path / "alone" / "study" / "study.csv").read_bytes() == \
        (tmp_path / "pool" / "study" / "study.csv").read_bytes()


@pytest.mark.parametrize("bad", ["-1", "two"])
def test_bad_jobs_is_refused(bad, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        main(["demo", "--jobs", bad, "--out", str(tmp_path)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--jobs" in err and "whole number >= 0" in err
