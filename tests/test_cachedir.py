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


def test_the_linux_folder_without_platformdirs_is_platformdirs_folder(monkeypatch, tmp_path):
    """cachedir's own answer on Linux (no platformdirs import) equals platformdirs' wherever it
    gives one, and it leaves to platformdirs the cases where versions of it differ."""
    import sys

    from common import cachedir

    monkeypatch.delenv("PNEUMO_CACHE", raising=False)
    monkeypatch.delenv("ANDROID_DATA", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    cases = [(None, str(tmp_path / "home")), ("", str(tmp_path / "home")), (str(tmp_path / "xdg"), str(tmp_path / "h")),
             (str(tmp_path / "xdg") + "/", "/"), (None, "/"), (None, str(tmp_path / "home") + "/")]
    for xdg, home in cases:
        if xdg is None:
            monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
        else:
            monkeypatch.setenv("XDG_CACHE_HOME", xdg)
        monkeypatch.setenv("HOME", home)
        own = cachedir._linux_cache_dir()
        assert own is not None, (xdg, home)
        assert Path(own) == Path(user_cache_dir("pneumo-cosim", appauthor=False)) == cache_root(), (xdg, home)
    # left to platformdirs: a relative XDG_CACHE_HOME, a relative or missing HOME, Android, not Linux
    for xdg, home in [("rel/xdg", "/h"), (None, "rel"), (None, None)]:
        if xdg is None:
            monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
        else:
            monkeypatch.setenv("XDG_CACHE_HOME", xdg)
        if home is None:
            monkeypatch.delenv("HOME", raising=False)
        else:
            monkeypatch.setenv("HOME", home)
        assert cachedir._linux_cache_dir() is None, (xdg, home)
    monkeypatch.setenv("HOME", "/h")
    monkeypatch.setenv("ANDROID_DATA", "/data")
    assert cachedir._linux_cache_dir() is None
    monkeypatch.delenv("ANDROID_DATA")
    monkeypatch.setattr(sys, "platform", "darwin")
    assert cachedir._linux_cache_dir() is None


def test_the_command_finds_its_cache_without_importing_platformdirs(tmp_path):
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("PNEUMO_CACHE", "XDG_CACHE_HOME")}
    env["HOME"] = str(tmp_path)
    code = ("import sys; from common.cachedir import cache_root; print(cache_root()); "
            "print('platformdirs' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1]).stdout.split()
    if sys.platform == "linux":
        assert out == [str(tmp_path / ".cache" / "pneumo-cosim"), "False"]
