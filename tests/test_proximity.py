"""flatsim.proximity.closest_approach against an O(N^2) brute force and hand-computed geometry."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flatsim import proximity
from flatsim.proximity import closest_approach


def brute_force(time: np.ndarray, xy: np.ndarray) -> tuple[float, float, tuple[int, int], np.ndarray]:
    """Every pair at every instant in plain Python floats; ties go to the smallest (i, j), then the first instant."""
    minima, best = [], None
    for k in range(xy.shape[0]):
        here = None
        for i, j in itertools.combinations(range(xy.shape[1]), 2):
            dx, dy = float(xy[k, i, 0]) - float(xy[k, j, 0]), float(xy[k, i, 1]) - float(xy[k, j, 1])
            cand = (dx * dx + dy * dy, i, j)
            here = cand if here is None or cand < here else here
        assert here is not None
        minima.append(math.sqrt(here[0]))
        if best is None or here[0] < best[0]:
            best = (here[0], k, here[1], here[2])
    assert best is not None
    return math.sqrt(best[0]), float(time[best[1]]), (best[2], best[3]), np.array(minima)


def assert_identical(got: tuple, want: tuple) -> None:
    assert got[0] == want[0]
    assert got[1] == want[1]
    assert got[2] == want[2]
    assert np.array_equal(got[3], want[3])


#: both searches: the compiled grid (C, every instant in parallel) and the NumPy one
METHODS = ["c", "numpy"] if proximity._compiled() is not None else ["numpy"]
methods = pytest.mark.parametrize("method", METHODS)


# coordinates on a coarse lattice (ties, coincident robots), scaled and offset (cancellation far from 0)
lattice = st.integers(0, 3)
teams = st.tuples(st.integers(2, 9), st.integers(1, 4)).flatmap(
    lambda s: st.tuples(st.lists(st.tuples(lattice, lattice), min_size=s[0] * s[1], max_size=s[0] * s[1]),
                        st.just(s), st.sampled_from([1e-3, 0.3, 1.0, 1e4]), st.sampled_from([0.0, -7.5, 1e6])))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(teams)
def test_identical_to_brute_force_on_lattices_with_ties_and_coincident_robots(team: tuple) -> None:
    points, (n, n_t), scale, offset = team
    xy = np.array(points, dtype=float).reshape(n_t, n, 2) * scale + offset
    time = np.linspace(0.0, 1.0, n_t)
    want = brute_force(time, xy)
    for method in METHODS:
        assert_identical(closest_approach(time, xy, method=method), want)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.integers(2, 40), st.integers(1, 3), st.integers(0, 2**32 - 1))
def test_identical_to_brute_force_on_random_teams(n: int, n_t: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    xy = rng.normal(0.0, 1.0, (n_t, n, 2)) * rng.choice([1e-6, 1.0, 1e3]) + rng.normal(0, 10, 2)
    time = np.arange(n_t) * 0.05
    want = brute_force(time, xy)
    for method in METHODS:
        assert_identical(closest_approach(time, xy, method=method), want)


@methods
def test_clustered_team_takes_the_second_pass_and_stays_exact(method: str) -> None:
    """Two tight squads far apart: the mean spacing is a poor cell, the sorted-neighbour bound is exact."""
    rng = np.random.default_rng(7)
    squads = np.concatenate([rng.uniform(0, 1, (30, 2)), rng.uniform(0, 1, (30, 2)) + 1e3])
    xy = np.stack([squads, squads * [1.0, 1.001]])
    assert_identical(closest_approach(np.array([0.0, 1.0]), xy, method=method), brute_force(np.array([0.0, 1.0]), xy))


@methods
def test_sparse_team_with_no_adjacent_cells_is_exact(method: str) -> None:
    """The four corners of a 1000 m square: at the first cell size (extent / sqrt(N) = 500 m) the robots
    sit in cells (0, 0), (2, 0), (0, 2), (2, 2), none adjacent, so the search coarsens until pairs appear;
    four ties at 1000 m, the smallest pair (0, 1) reported, at the first instant."""
    square = np.array([[0.0, 0.0], [1000.0, 0.0], [0.0, 1000.0], [1000.0, 1000.0]])
    xy = np.stack([square, square])
    d, when, pair, minima = closest_approach(np.array([0.0, 1.0]), xy, method=method)
    assert (d, when, pair) == (1000.0, 0.0, (0, 1))
    assert minima.tolist() == [1000.0, 1000.0]


def test_small_blocks_give_the_same_result(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(3)
    xy = rng.uniform(0, 5, (9, 12, 2))
    time = np.arange(9.0)
    whole = closest_approach(time, xy, method="numpy")
    monkeypatch.setattr(proximity, "CHUNK_POINTS", 25)  # two instants per block
    assert_identical(closest_approach(time, xy, method="numpy"), whole)
    assert_identical(whole, brute_force(time, xy))


@methods
def test_hand_computed_square_and_a_meeting(method: str) -> None:
    """A unit square at t = 0 (four ties at 1, pair (0, 1)); robots 2 and 3 meet at t = 1."""
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    moved = square.copy()
    moved[3] = [1.0, 0.6]  # 0.4 from robot 2
    meet = square.copy()
    meet[3] = [1.0, 1.0]
    d, when, pair, minima = closest_approach(np.array([0.0, 0.5, 1.0]), np.stack([square, moved, meet]), method=method)
    assert (d, when, pair) == (0.0, 1.0, (2, 3))
    assert minima.tolist() == [1.0, math.sqrt(0.4**2), 0.0]


@methods
def test_every_instant_is_searched_in_large_teams(method: str) -> None:
    """A 400-robot lattice (spacing 2) where robots 0 and 399 touch at a single one of 301 instants."""
    grid = np.stack(np.meshgrid(np.arange(20.0), np.arange(20.0)), -1).reshape(-1, 2) * 2.0
    xy = np.repeat(grid[None], 301, axis=0)
    xy[137, 399] = xy[137, 0] + [0.0, 0.25]
    d, when, pair, minima = closest_approach(np.arange(301) * 0.1, xy, method=method)
    assert (d, pair) == (0.25, (0, 399))
    assert when == pytest.approx(13.7, abs=1e-12)
    assert np.count_nonzero(minima == 2.0) == 300


@methods
def test_degenerate_teams(method: str) -> None:
    time = np.array([0.0, 1.0])
    one = closest_approach(time, np.zeros((2, 1, 2)), method=method)
    assert one[:3] == (math.inf, 0.0, (0, 0)) and np.all(np.isinf(one[3]))
    together = closest_approach(time, np.ones((2, 5, 2)), method=method)
    assert together[:3] == (0.0, 0.0, (0, 1)) and together[3].tolist() == [0.0, 0.0]
    xy = np.array([[[0.0, 0.0], [np.nan, 1.0]], [[0.0, 0.0], [3.0, 4.0]]])
    d, when, pair, minima = closest_approach(time, xy, method=method)  # a diverged instant is NaN, not the minimum
    assert (d, when, pair) == (5.0, 1.0, (0, 1)) and math.isnan(minima[0])


def test_unknown_method_is_refused() -> None:
    with pytest.raises(ValueError, match="method"):
        closest_approach(np.array([0.0]), np.zeros((1, 2, 2)), method="kdtree")


def test_team_metrics_rows_equal_the_per_robot_summary() -> None:
    """flatsim.metrics.row_summaries (every robot at once, for large teams) gives the very numbers of
    metrics.summary one robot at a time (itself checked on hand values in test_metrics), on rows that
    settle, never leave the band, and end outside it."""
    from flatsim import metrics

    rng = np.random.default_rng(5)
    t = np.linspace(0.0, 2.0, 201)
    rows = np.vstack([np.exp(-3 * t) * rng.normal(1, 0.2, (20, 1)) + rng.normal(0, 1e-4, (20, 201)),
                      np.zeros((1, 201)), t[None] - 1.0])
    for settle, floor in ((True, 1e-3), (False, 0.0), (True, 0.0)):
        got = metrics.row_summaries(t, rows, settle=settle, floor=floor)
        assert got == [metrics.summary(t, r, settle=settle, floor=floor) for r in rows]
    last = metrics.row_summaries(t, rows[-2:], floor=1e-3)
    assert last[0]["settling_time"] == 0.0  # zero: never outside the 1 mm floor
    assert last[1]["settling_time"] is None  # t - 1 ends at 1.0, outside 2 % of |-1|


def test_a_child_forked_after_a_parallel_search_finishes_it(monkeypatch):
    """GNU OpenMP's thread pool does not survive fork: a child forked after the parent ran the
    search on 2 threads hung forever in its first parallel region (mutmut and fork-based pools
    fork like this); the child now runs on one thread and gives the parent's answer."""
    import os
    import signal

    from flatsim import compiled

    monkeypatch.setenv(compiled.THREADS_ENV, "2")
    rng = np.random.default_rng(7)
    xy = rng.normal(size=(40, 60, 2))
    t = np.arange(40.0)
    expected = proximity.closest_approach(t, xy)[0]
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: bounded by an alarm, reports its distance through the pipe
        signal.alarm(30)
        try:
            os.write(write, repr(proximity.closest_approach(t, xy)[0]).encode())
        finally:
            os._exit(0)
    os.close(write)
    _, status = os.waitpid(pid, 0)
    got = os.read(read, 100).decode()
    os.close(read)
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0, f"child ended with status {status}"
    assert float(got) == expected
