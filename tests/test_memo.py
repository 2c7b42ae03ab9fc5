"""models.memo: the on-disk memo of trims, linearisations and the stroke.

A hit returns bit for bit what the computation returns (values, shapes, dtypes and Python types);
a changed parameter, option, angle or tolerance misses; a damaged file is a miss, not an error.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

import models.linearization as lz
import models.trim as tm
from models import memo
from models.parameters import ParameterSet
from models.plant import build_plant


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """An empty memo folder of this test, and a record of the computations that really ran."""
    monkeypatch.setenv("PNEUMO_CACHE", str(tmp_path))
    ran: list[str] = []
    for mod, name in ((tm, "_find_trim"), (tm, "_stroke_range_counts"), (lz, "_linearize")):
        real = getattr(mod, name)

        def spy(*a, _real=real, _name=name, **k):
            ran.append(_name)
            return _real(*a, **k)

        monkeypatch.setattr(mod, name, spy)
    return tmp_path / "models", ran


def _bits(x):
    """``x`` as a comparable structure of exact bits and Python types."""
    if isinstance(x, np.ndarray):
        return ("ndarray", x.dtype.str, x.shape, x.tobytes())
    if isinstance(x, float):   # float and numpy.float64
        return (type(x).__name__, float(x).hex())
    if isinstance(x, (list, tuple)):
        return (type(x).__name__, [_bits(v) for v in x])
    if isinstance(x, dict):
        return ("dict", [(k, _bits(v)) for k, v in x.items()])
    if isinstance(x, ParameterSet):
        return ("ParameterSet", _bits(x.values), repr(x.options))
    if hasattr(x, "__dataclass_fields__"):
        return (type(x).__name__, _bits(vars(x)))
    return (type(x).__name__, x)


def test_a_hit_is_bit_identical_to_the_computation(cache):
    folder, ran = cache
    ps = ParameterSet.paper().with_overrides({"control_rate": 91.0})
    first = (tm.find_trim(600.0, ps), lz.linearize(600.0, ps), tm.stroke_range_counts(ps))
    assert "_find_trim" in ran and "_linearize" in ran and "_stroke_range_counts" in ran
    assert sorted(p.name.split("-")[0] for p in folder.iterdir()) == ["linearization", "stroke", "trim"]
    ran.clear()
    again = (tm.find_trim(600.0, ps), lz.linearize(600.0, ps), tm.stroke_range_counts(ps))
    assert ran == []    # all three read back
    assert _bits(again) == _bits(first)
    # the types of the scalars too (numpy.float64 where the computation gives one)
    assert type(again[0].x_si["p_a"]) is np.float64 and type(again[1].domega_ddp) is np.float64
    assert again[1].params is ps   # the caller's parameter set, not a copy
    # and what the uncached computation gives in this process
    fresh = (tm._find_trim(600.0, ps, build_plant(ps.options), 1e-10),
             lz._linearize(600.0, ps, build_plant(ps.options)))
    assert _bits(again[:2]) == _bits(fresh)


@pytest.mark.parametrize("change", [
    {"p_supply": 6.5e5},                  # a parameter value
    {"m_arm": ParameterSet.paper()["m_arm"] * (1 + 2**-52)},  # in its last bit
])
def test_a_changed_parameter_misses(cache, change):
    _, ran = cache
    ps = ParameterSet.paper()
    a = tm.find_trim(600.0, ps)
    ran.clear()
    b = tm.find_trim(600.0, ps.with_overrides(change))
    assert ran.count("_find_trim") == 1
    assert _bits(b) != _bits(a)
    ran.clear()
    tm.find_trim(600.0, ps)   # the first set is still kept
    assert ran == []


def test_other_options_angle_and_tolerance_miss(cache):
    _, ran = cache
    ps = ParameterSet.paper()
    tm.find_trim(600.0, ps)
    for call in (lambda: tm.find_trim(600.0, ps.with_overrides(None, thermo="isothermal")),
                 lambda: tm.find_trim(601.0, ps), lambda: tm.find_trim(600, ps),
                 lambda: tm.find_trim(600.0, ps, tol=1e-9)):
        ran.clear()
        call()
        assert ran.count("_find_trim") == 1
    ran.clear()
    assert type(tm.find_trim(600, ps).beta_counts) is int   # the int angle's own entry
    assert ran == []


def test_an_explicit_model_is_never_cached(cache):
    folder, ran = cache
    ps = ParameterSet.paper()
    model = build_plant(ps.options)
    tm.find_trim(600.0, ps, model)
    tm.find_trim(600.0, ps, model)
    assert ran.count("_find_trim") == 2
    assert not folder.exists() or not any(p.name.startswith("trim-") for p in folder.iterdir())


def test_a_failure_is_not_cached(cache):
    folder, ran = cache
    with pytest.raises(tm.TrimError):
        tm.find_trim(1500.0)
    with pytest.raises(tm.TrimError):
        tm.find_trim(1500.0)
    assert ran.count("_find_trim") == 2
    assert not any(p.name.startswith("trim-") for p in folder.iterdir())


def test_a_damaged_or_foreign_file_is_a_miss(cache):
    folder, ran = cache
    ps = ParameterSet.paper()
    good = tm.find_trim(600.0, ps)
    (path,) = [p for p in folder.iterdir() if p.name.startswith("trim-")]
    doc = json.loads(path.read_text())
    for text in ("{not json", json.dumps({**doc, "key": "another computation"}),
                 json.dumps({**doc, "value": {"t": "nonsense", "v": 1}}),
                 json.dumps({**doc, "value": {"t": "dict", "v": [["z", {"t": "array", "shape": [7], "v": [1.0]}]]}})):
        path.write_text(text)
        ran.clear()
        assert _bits(tm.find_trim(600.0, ps)) == _bits(good)
        assert ran == ["_find_trim"]


def test_an_unwritable_folder_only_costs_the_computation(cache, tmp_path, monkeypatch):
    _, ran = cache
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("PNEUMO_CACHE", str(blocker))   # the cache folder is a file: nothing can be written
    a = tm.find_trim(600.0)
    b = tm.find_trim(600.0)
    assert ran.count("_find_trim") == 2 and _bits(a) == _bits(b)


def test_dump_and_load_keep_values_and_types():
    values = [1.5, np.float64(-0.0), math.nan, math.inf, 3, "x", None, True, (1.0, 2.0),
              {"a": np.arange(6.0).reshape(2, 3), "b": np.zeros((0, 4))}, [np.float64(1e-300)]]
    back = memo.load(memo.dump(values))
    assert _bits(back) == _bits(values)
    f = np.asfortranarray(np.arange(6.0).reshape(2, 3))
    g = memo.load(memo.dump(f))
    assert g.flags.f_contiguous and not g.flags.c_contiguous and np.array_equal(g, f)
    assert memo.load(memo.dump(values[9]["a"])).flags.c_contiguous
    with pytest.raises(TypeError):
        memo.dump(np.arange(3))    # an int array: not kept (its computation runs every time)
    with pytest.raises(TypeError):
        memo.dump({1: 2.0})


def test_the_key_follows_the_model_sources(cache, monkeypatch):
    """An edited model source (the digest of models/*.py) is another key."""
    _, ran = cache
    tm.find_trim(600.0)
    monkeypatch.setattr(memo, "_ENV_DIGEST", ["another model"])
    ran.clear()
    tm.find_trim(600.0)
    assert ran == ["_find_trim", "_stroke_range_counts"]   # the stroke too: its key has the sources as well


def test_casadi_version_is_casadis_own_and_read_back_without_importing_it(cache):
    import subprocess
    import sys
    from pathlib import Path

    import casadi

    folder, _ = cache
    assert memo.casadi_version() == casadi.__version__
    assert any(p.name.startswith("casadi-version-") for p in folder.iterdir())
    root = Path(__file__).resolve().parents[1]
    child = "import sys; from models import memo; v = memo.casadi_version(); print(v, 'casadi' in sys.modules)"
    res = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, cwd=root,
                         env={**__import__("os").environ, "PYTHONPATH": str(root)})
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.split() == [casadi.__version__, "False"]
