"""The tuning cache refuses entries that are valid JSON but not a valid result (issue 21, items 1 and 2):
each is recomputed and replaced, with one warning line on stderr that names the file."""

import json

import pytest

from baselines import tuning
from baselines.tuning import Axis, Grid, tune

GRID = Grid(Axis(400, 800, 3, "kp"), Axis(100, 300, 3, "ki"))


def _tune(path):
    return tune(100.0, grid=GRID, t_end=5.0, cache_path=path, refine=False, published=False)


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    folder = tmp_path_factory.mktemp("cache")
    res = _tune(folder)
    path = next(folder.glob("pi-*.json"))
    return res, path.name, json.loads(path.read_text())


def _entry(good, **changes):
    d = dict(good[2])
    for k, v in changes.items():
        if v is KeyError:
            d.pop(k)
        else:
            d[k] = v
    return d


BAD = {
    "list": lambda g: [],
    "null": lambda g: None,
    "number": lambda g: 3,
    "kp NaN": lambda g: _entry(g, kp=float("nan")),
    "kp string": lambda g: _entry(g, kp="675"),
    "kp negative": lambda g: _entry(g, kp=-1.0),
    "ki missing": lambda g: _entry(g, ki=KeyError),
    "kw bool": lambda g: _entry(g, kw=True),
    "J infinite": lambda g: _entry(g, J=float("inf")),
    "grid_index string": lambda g: _entry(g, grid_index="00"),
    "source unknown": lambda g: _entry(g, source="guess"),
    "unknown key": lambda g: _entry(g, extra=1),
    "n_points negative": lambda g: _entry(g, n_points=-3),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_invalid_cache_entry_is_recomputed_with_one_warning_naming_the_file(case, good, tmp_path, monkeypatch,
                                                                              capsys):
    res, name, _ = good
    path = tmp_path / name
    path.write_text(json.dumps(BAD[case](good)))  # NaN / Infinity written as JSON's extension, as json does
    calls = []
    real = tuning.branch_and_bound
    monkeypatch.setattr(tuning, "branch_and_bound", lambda *a, **k: calls.append(1) or real(*a, **k))
    r = _tune(tmp_path)
    assert calls and not r.from_cache and (r.kp, r.ki, r.J) == (res.kp, res.ki, res.J)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warning: tuning cache entry ") and str(path) in err[0], err
    assert json.loads(path.read_text())["kp"] == res.kp  # replaced by the valid result
    assert _tune(tmp_path).from_cache and capsys.readouterr().err == ""


def test_valid_entry_is_read_without_a_warning(good, tmp_path, capsys):
    res, name, d = good
    (tmp_path / name).write_text(json.dumps(d))
    r = _tune(tmp_path)
    assert r.from_cache and (r.kp, r.ki, r.J) == (res.kp, res.ki, res.J) and capsys.readouterr().err == ""


def test_cache_entry_check_accepts_the_written_entry_and_names_what_is_wrong(good):
    assert tuning._cache_entry_error(good[2]) is None
    assert "kp" in tuning._cache_entry_error(_entry(good, kp="675"))
    assert "object" in tuning._cache_entry_error([])
