"""Sweep expansion against what it promises (issue 18, mutation shard of ``flatsim/sweep/expansion.py``).

The sweep reference (docs/SWEEPS.md): grid points are the Cartesian product with the first
parameter outermost, each (study, point, repeat) gets its own seed, values are applied in
the order scenario, ``[base]``, ``set``, point, seed keys, runs are numbered across studies,
chunks are consecutive and fingerprinted by everything that changes their rows. Expected
values are built by hand here; the draws are checked by their distribution.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from flatsim import sweep as sw
from flatsim.sweep import expansion as ex
from flatsim.sweep.spec import Study, SweepError, Vary


def _sweep(*studies: Study, **kw) -> sw.Sweep:
    base = sw.from_mapping({"scenario": "thesis", "studies": [{"name": "g", "vary": [
        {"key": "control.epsilon", "values": [0.01]}]}]})
    return dataclasses.replace(base, studies=studies, **kw)


EPS = Vary("eps", ("control.epsilon",), values=(0.01, 0.02))
FILT = Vary("filt", ("control.pid_filter",), values=(50.0, 80.0, 100.0))


def test_grid_points_are_the_product_first_parameter_outermost():
    study = Study("g", (EPS, FILT))
    assert ex.grid_points(study) == [{"eps": a, "filt": b} for a in (0.01, 0.02) for b in (50.0, 80.0, 100.0)]
    assert ex.grid_points(Study("one", (FILT,))) == [{"filt": 50.0}, {"filt": 80.0}, {"filt": 100.0}]


@pytest.mark.parametrize(("study", "n"), [
    (Study("g", (EPS, FILT), repeats=2), 12),
    (Study("g", (EPS,)), 2),
    (Study("r", (Vary("e", ("control.epsilon",), low=0.1, high=1.0),), draws=5, repeats=3), 15),
])
def test_count_runs_is_points_times_repeats_and_equals_the_expansion(study, n):
    assert ex.count_runs(study) == n
    assert len(ex.expand(_sweep(study))) == n


def test_seeds_are_distinct_over_every_coordinate_and_reproducible():
    coords = list(itertools.product(range(3), repeat=4))
    seeds = [ex.run_seed(*c) for c in coords]
    assert len(set(seeds)) == len(coords)  # also distinct under any permutation of the coordinates
    assert all(isinstance(s, int) and 0 <= s < 2**32 for s in seeds)
    assert ex.run_seed(7, 1, 2, 3) == ex.run_seed(7, 1, 2, 3)


def test_runs_are_numbered_across_studies_and_seeded_by_study_point_and_repeat():
    s = _sweep(Study("a", (EPS,), repeats=2), Study("b", (FILT,)), seed=11)
    runs = ex.expand(s)
    assert [r.run for r in runs] == list(range(7))
    assert [(r.study, r.repeat) for r in runs] == [("a", 0), ("a", 1), ("a", 0), ("a", 1), ("b", 0), ("b", 0),
                                                   ("b", 0)]
    assert [r.seed for r in runs] == [ex.run_seed(11, 0, 0, 0), ex.run_seed(11, 0, 0, 1), ex.run_seed(11, 0, 1, 0),
                                      ex.run_seed(11, 0, 1, 1), ex.run_seed(11, 1, 0, 0), ex.run_seed(11, 1, 1, 0),
                                      ex.run_seed(11, 1, 2, 0)]
    assert [r.mapping["control"]["epsilon"] for r in runs[:4]] == [0.01, 0.01, 0.02, 0.02]
    assert [r.mapping["control"]["pid_filter"] for r in runs[4:]] == [50.0, 80.0, 100.0]
    assert [r.point for r in runs[4:]] == [{"filt": 50.0}, {"filt": 80.0}, {"filt": 100.0}]
    runs_from_5 = list(ex.study_runs(s, 1, s.studies[1], 5))
    assert [r.run for r in runs_from_5] == [5, 6, 7] and runs_from_5[0].seed == runs[4].seed


def test_values_apply_in_order_base_set_point_seed_and_do_not_touch_the_sweep():
    study = Study("o", (Vary("eps", ("control.epsilon",), values=(0.03,)),),
                  set={"control.epsilon": 0.5, "control.pid_filter": 70.0, "duration": 2.0},
                  seed_keys=("perturbations.seed",))
    s = _sweep(study, base={"duration": 3.0, "dt": 0.002, "control.pid_filter": 60.0}, controllers=("pid",))
    before = dataclasses.replace(s).scenario_mapping["control"].copy()
    (run,) = ex.expand(s)
    m = run.mapping
    assert m["dt"] == 0.002                                    # base
    assert m["duration"] == 2.0 and m["control"]["pid_filter"] == 70.0  # set over base
    assert m["control"]["epsilon"] == 0.03                     # point over set
    assert m["perturbations"]["seed"] == run.seed              # the run's seed written to its key
    assert m["controllers"] == ["pid"]
    assert s.scenario_mapping["control"] == before and "perturbations" not in s.scenario_mapping  # a copy per run
    (plain,) = ex.expand(_sweep(Study("p", (EPS,), set={}), controllers=None))[:1]
    assert plain.mapping["controllers"] == s.scenario_mapping["controllers"]


def test_a_bad_seed_key_and_a_bad_point_name_the_study_and_the_run():
    bad_seed = Study("s", (EPS,), seed_keys=("followers[9].seed",))
    with pytest.raises(SweepError) as err:
        ex.expand(_sweep(bad_seed))
    assert str(err.value).startswith("sweep.studies[0].seed_keys[0]: ")
    bad_value = Study("v", (Vary("eps", ("control.epsilon",), values=(0.01, -1.0)),
                            Vary("filt", ("control.pid_filter",), values=(50.0,))))
    with pytest.raises(SweepError) as err:
        ex.expand(_sweep(Study("fine", (EPS,)), bad_value))
    assert str(err.value).startswith("sweep.studies[1] (run 3: eps=-1.0, filt=50.0): ")
    assert "epsilon" in str(err.value)


def test_random_points_follow_their_distributions_and_streams():
    n = 4000
    study = Study("r", (Vary("u", ("control.epsilon",), low=2.0, high=4.0),
                        Vary("l", ("control.pid_filter",), low=1.0, high=100.0, distribution="loguniform"),
                        Vary("c", ("duration",), values=(1.0, 2.0, 3.0))), draws=n)
    pts = ex.random_points(study, 5, 0)
    u = np.array([p["u"] for p in pts])
    log_l = np.log10([p["l"] for p in pts])
    c = np.array([p["c"] for p in pts])
    assert len(pts) == n and u.min() >= 2 and u.max() < 4 and log_l.min() >= 0 and log_l.max() < 2
    # uniform on [2, 4]: mean 3, sd 2/sqrt(12); log10 of log-uniform on [1, 100]: uniform on [0, 2], same moments - 2
    se = (2 / math.sqrt(12)) / math.sqrt(n)
    assert abs(u.mean() - 3) < 4 * se and abs(log_l.mean() - 1) < 4 * se
    assert u.std() == pytest.approx(2 / math.sqrt(12), rel=0.05) and log_l.std() == pytest.approx(2 / math.sqrt(12),
                                                                                               rel=0.05)
    counts = np.array([(c == v).sum() for v in (1.0, 2.0, 3.0)])
    assert abs(counts - n / 3).max() < 4 * math.sqrt(n * (1 / 3) * (2 / 3))  # each value a third of the time
    assert isinstance(pts[0]["u"], float) and isinstance(pts[0]["l"], float)
    other_study, other_root = ex.random_points(study, 5, 1), ex.random_points(study, 6, 0)
    assert [p["u"] for p in other_study[:5]] != list(u[:5]) and [p["u"] for p in other_root[:5]] != list(u[:5])
    assert ex.random_points(study, 5, 0) == pts
    assert ex.random_points(dataclasses.replace(study, draws=None), 5, 0) == []


def test_random_studies_expand_their_draws():
    study = Study("r", (Vary("e", ("control.epsilon",), low=0.02, high=0.03),), draws=3, repeats=2)
    runs = ex.expand(_sweep(study, seed=9))
    pts = ex.random_points(study, 9, 0)
    assert [r.point for r in runs] == [pts[0], pts[0], pts[1], pts[1], pts[2], pts[2]]
    assert [r.mapping["control"]["epsilon"] for r in runs[::2]] == [p["e"] for p in pts]


def test_chunks_are_consecutive_and_fingerprint_what_changes_their_rows():
    s = _sweep(Study("a", (Vary("eps", ("control.epsilon",), values=(0.01, 0.02, 0.03, 0.04, 0.05)),)),
               chunk_size=2)
    runs = ex.expand(s)
    cs = ex.chunks(s, runs)
    assert [c.index for c in cs] == [0, 1, 2] and [[r["run"] for r in c.runs] for c in cs] == [[0, 1], [2, 3], [4]]
    assert cs[0].runs[0] == dataclasses.asdict(runs[0])
    assert all(len(c.fingerprint) == 64 and int(c.fingerprint, 16) >= 0 for c in cs)
    assert len({c.fingerprint for c in cs}) == 3
    assert [len(c.runs) for c in ex.chunks(s, runs, 3)] == [3, 2]
    assert [c.fingerprint for c in ex.chunks(s, runs)] == [c.fingerprint for c in cs]  # deterministic
    for change in ({"backend": "numpy"}, {"diverged_above": 5.0}, {"name": "other"}):
        changed = ex.chunks(dataclasses.replace(s, **change), runs)
        assert not {c.fingerprint for c in changed} & {c.fingerprint for c in cs}, change
    edited = [dataclasses.replace(runs[0], seed=runs[0].seed + 1), *runs[1:]]
    again = ex.chunks(s, edited)
    assert again[0].fingerprint != cs[0].fingerprint and again[1].fingerprint == cs[1].fingerprint


def test_code_version_hashes_every_python_file_and_only_those(tmp_path, monkeypatch):
    import flatsim

    pkg, gen = tmp_path / "flatsim", tmp_path / "gen"
    (pkg / "sweep").mkdir(parents=True)
    gen.mkdir()
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "sweep" / "b.py").write_text("y = 2\n")
    (gen / "m.py").write_text("z = 3\n")
    where = {"flatsim.sweep": pkg / "sweep", "flatsim._generated": gen}
    monkeypatch.setattr(ex.resources, "files", lambda name: where[name])
    version = ex.code_version.__wrapped__

    first = version()
    assert first.startswith(flatsim.__version__ + "+") and len(first.split("+")[-1]) == 16
    int(first.split("+")[-1], 16)
    assert version() == first
    (pkg / "notes.txt").write_text("not code")
    assert version() == first
    (gen / "m.py").write_text("z = 4\n")  # generated code counts
    second = version()
    assert second != first
    (pkg / "sweep" / "b.py").rename(pkg / "sweep" / "c.py")  # a moved file counts, same bytes
    third = version()
    assert third not in (first, second)
    (pkg / "a.py").write_text("x = 1\n\n")
    assert version() not in (first, second, third)

    def no_generated(name):
        if name == "flatsim._generated":
            raise ModuleNotFoundError(name)
        return where[name]

    monkeypatch.setattr(ex.resources, "files", no_generated)
    without = version()
    (gen / "m.py").write_text("z = 5\n")
    assert version() == without  # no generated package: the flatsim sources alone
    monkeypatch.delattr(flatsim, "__version__")
    assert version().startswith("unknown+")


@pytest.mark.parametrize(("where", "message"), [
    ("base", "sweep.base.followers[9].l: index [9] out of range (the list has 2 items)"),
    ("set", "sweep.studies[0].set.followers[9].l: index [9] out of range (the list has 2 items)"),
    ("vary", "sweep.studies[0].vary[0].key: followers[9].l: index [9] out of range (the list has 2 items)"),
])
def test_a_bad_key_names_the_table_it_came_from(where, message):
    bad = {"followers[9].l": 1.0}
    if where == "base":
        s = _sweep(Study("s", (EPS,)), base=bad)
    elif where == "set":
        s = _sweep(Study("s", (EPS,), set=bad))
    else:
        s = _sweep(Study("s", (Vary("l", ("followers[9].l",), values=(1.0,)),)))
    with pytest.raises(SweepError) as err:
        list(ex.study_runs(s, 0, s.studies[0], 0))
    assert str(err.value) == message


def test_validate_run_names_the_scenario_by_study_and_run():
    (run,) = ex.expand(_sweep(Study("a", (Vary("eps", ("control.epsilon",), values=(0.02,)),))))
    assert ex.validate_run(dataclasses.replace(run, run=7), "w").source == "a:7"


def test_the_fingerprint_does_not_depend_on_the_order_of_keys():
    s = _sweep(Study("a", (EPS,)))
    runs = ex.expand(s)
    reordered = [dataclasses.replace(r, mapping=dict(reversed(list(r.mapping.items())))) for r in runs]
    assert list(reordered[0].mapping) != list(runs[0].mapping)
    assert [c.fingerprint for c in ex.chunks(s, reordered)] == [c.fingerprint for c in ex.chunks(s, runs)]
