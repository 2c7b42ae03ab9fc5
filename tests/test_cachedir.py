"""One cache folder for the kernels, the FMU builds and the logs (common.cachedir)."""
from pathlib import Path

from platformdirs import user_cache_dir

from common import ccache
from common.cachedir import cache_root, cache_subdir
from fmu.build import default_cache_dir


def test_pneumo_cache_moves_every_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("PNEUMO_CACHE", str(tmp_path / "c"))
    assert cache_root() == tmp_path / "c"
    assert ccache.cache_dir() == tmp_path / "c" / "kernel"
    assert default_cache_dir() == tmp_path / "c" / "fmu"
    assert cache_subdir("logs") == tmp_path / "c" / "logs"


def test_home_is_expanded_and_unset_means_the_platform_folder(monkeypatch):
    monkeypatch.setenv("PNEUMO_CACHE", "~/pc")
    assert cache_root() == Path.home() / "pc"
    for unset in (monkeypatch.delenv, lambda name: monkeypatch.setenv(name, "")):
        unset("PNEUMO_CACHE")
        assert cache_root() == Path(user_cache_dir("pneumo-cosim", appauthor=False))
        assert ccache.cache_dir().parent == cache_root()


def test_prune_keeps_the_newer_half_of_a_full_value_cache(tmp_path):
    import os

    from common.cachedir import prune

    for i in range(6):
        f = tmp_path / f"{i}.json"
        f.write_text("{}")
        os.utime(f, ns=(i * 10**9, i * 10**9))
    (tmp_path / "other.txt").write_text("kept: another suffix")
    prune(tmp_path, ".json", 7)          # below the bound: nothing goes
    assert len(list(tmp_path.glob("*.json"))) == 6
    prune(tmp_path, ".json", 6)          # at the bound: the older half goes
    assert sorted(p.name for p in tmp_path.glob("*.json")) == ["3.json", "4.json", "5.json"]
    assert (tmp_path / "other.txt").exists()
    prune(tmp_path / "missing", ".json", 1)   # no folder: no error
