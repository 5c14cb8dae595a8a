"""Closest approach of a team: the minimum distance between any two robots, at every instant.

The safety figure of ``results/metrics.json`` (``min_distance``, ``first_below_safety_radius``),
a check of the formation geometry of eqs 27-28: followers placed by ``(l, phi)`` about their
leaders must not meet. Exact at every recorded instant, in ``O(N log N)`` per instant for the
teams a formation makes, with NumPy only (no spatial-index dependency):

1. An upper bound ``delta`` of the closest distance, from neighbours in the orderings by
   ``x`` and by ``y`` (an actual pair distance, so never below the minimum).
2. A uniform grid of cell ``s >= delta``: every pair closer than ``s`` lies in the same or an
   adjacent cell, so enumerating those pairs finds the closest. The cell is first the
   smaller of ``delta`` and the mean spacing ``extent / sqrt(N)`` (few robots per cell); an
   instant whose closest pair found is not below that cell is searched again with
   ``s = delta``, which is exact by 1.

With a C compiler the same search runs compiled (:data:`SOURCE`, built through the verified
cache of :mod:`flatsim.compiled`, instants spread over the cores with OpenMP): per instant a
counting sort of the robots into cells of the mean spacing ``extent / sqrt(N)``, the pairs of
each cell and half its neighbours, and, as in 2., a second pass with the cell set to the
closest distance found whenever that exceeds the cell (or doubled cells while none is found),
so the result is exact and ``O(N)`` per instant for the teams a formation makes. A uniform grid
in C rather than scipy's ``cKDTree``: scipy is not a runtime dependency, and the grid needs no
tree build per instant. Without a compiler, the NumPy search below:

Every instant is searched at once (keys ``(instant, cell)`` sorted together), in blocks of
:data:`CHUNK_POINTS` positions. The cost is ``O(N log N)`` per instant as long as a grid cell
holds a bounded number of robots: true of lattices, lines, wedges and random placements (where
``delta`` is within a small factor of the closest distance); a team in which the sorted
neighbours are all far apart while a few robots nearly touch costs more, never a wrong answer.

Distances are ``sqrt(dx*dx + dy*dy)`` of the float64 coordinates; among pairs at the same
distance the lexicographically smallest ``(i, j)``, ``i < j``, is reported, and the first
instant of the minimum: the results of a brute-force search over all pairs in that order.
"""

from __future__ import annotations

import ctypes
import functools
from collections.abc import Callable

import numpy as np

from flatsim import compiled
from flatsim.model import FloatArray

#: positions (instants x robots) handled per vectorised block
CHUNK_POINTS = 1 << 20
_W = 1 << 21  # key stride of a cell coordinate; cell coordinates stay below 2**20 + 2
_MIN_CELL = 2.0**-20  # smallest cell, as a fraction of the extent of the team
_MARGIN = 1e-9  # a pair closer than s * (1 - _MARGIN) is never split by rounding of x / s
_HALF = ((0, 0), (1, -1), (1, 0), (1, 1), (0, 1))  # a cell and half its neighbours: each pair once


def _sorted_neighbour_bound(p: FloatArray) -> FloatArray:
    """Squared distance of the closest consecutive pair in the x and y orderings, per instant ``(m,)``."""
    best = np.full(len(p), np.inf)
    for axis in (0, 1):
        order = np.argsort(p[..., axis], axis=1, kind="stable")
        q = np.take_along_axis(p, order[..., None], axis=1)
        d = q[:, 1:] - q[:, :-1]
        best = np.minimum(best, (d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]).min(axis=1))
    return best


def _grid_search(p: FloatArray, cell: FloatArray) -> tuple[FloatArray, np.ndarray]:
    """Closest pair among robots in the same or adjacent cells of side ``cell`` ``(m,)``.

    ``p`` ``(m, n, 2)``. Returns squared distances ``(m,)`` (inf where no pair shares a
    neighbourhood) and pairs ``(m, 2)`` with ``i < j``, lexicographically smallest among ties.
    """
    m, n, _ = p.shape
    lo = p.min(axis=1)
    c = np.floor((p - lo[:, None, :]) / cell[:, None, None]).astype(np.int64)
    keys = ((np.arange(m, dtype=np.int64)[:, None] * _W + c[..., 0]) * _W + c[..., 1]).ravel()
    order = np.argsort(keys, kind="stable")
    ks = keys[order]
    flat = p.reshape(-1, 2)
    pi, pj = [], []
    for dx, dy in _HALF:
        target = ks + (dx * _W + dy)
        start = np.arange(1, len(ks) + 1) if (dx, dy) == (0, 0) else np.searchsorted(ks, target, "left")
        stop = np.searchsorted(ks, target, "right")
        count = np.maximum(stop - start, 0)
        owner = np.repeat(np.arange(len(ks)), count)
        offset = np.arange(owner.size) - np.repeat(np.cumsum(count) - count, count)
        pi.append(order[owner])
        pj.append(order[start[owner] + offset])
    a, b = np.concatenate(pi), np.concatenate(pj)
    d = flat[a] - flat[b]
    d2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    t = a // n
    best = np.full(m, np.inf)
    np.minimum.at(best, t, d2)
    pairs = np.zeros((m, 2), dtype=np.int64)
    if len(d2) == 0:
        return best, pairs
    tie = d2 == best[t]
    ti, i, j = t[tie], np.minimum(a[tie], b[tie]) % n, np.maximum(a[tie], b[tie]) % n
    first = np.lexsort((j, i, ti))
    keep = first[np.r_[True, ti[first][1:] != ti[first][:-1]]]
    pairs[ti[keep]] = np.column_stack([i[keep], j[keep]])
    return best, pairs


def _closest_block(p: FloatArray) -> tuple[FloatArray, np.ndarray]:
    """Squared closest distance ``(m,)`` and pair ``(m, 2)`` at each instant of ``p`` ``(m, n, 2)``."""
    m, n, _ = p.shape
    d2 = np.full(m, np.nan)
    pairs = np.zeros((m, 2), dtype=np.int64)
    pairs[:, 1] = 1
    finite = np.isfinite(p).all(axis=(1, 2))
    extent = np.zeros(m)
    extent[finite] = np.ptp(p[finite], axis=1).max(axis=1)
    together = finite & (extent == 0)  # every robot at one point: the pair (0, 1) at distance 0
    d2[together] = 0.0
    todo = np.flatnonzero(finite & (extent > 0))
    if len(todo) == 0:
        return d2, pairs
    q, ext = p[todo], extent[todo]
    delta = np.sqrt(_sorted_neighbour_bound(q))
    floor = ext * _MIN_CELL
    cell = np.maximum(np.minimum(delta, ext / np.sqrt(n)), floor)
    best, found = _grid_search(q, cell)
    redo = np.flatnonzero(~(np.sqrt(best) <= cell * (1 - _MARGIN)))
    if len(redo):
        cell2 = np.maximum(delta[redo] * (1 + 10 * _MARGIN), floor[redo])
        best[redo], found[redo] = _grid_search(q[redo], cell2)
    d2[todo], pairs[todo] = best, found
    return d2, pairs


SOURCE = r"""
/* flatsim closest approach per instant (flatsim/proximity.py): exact, uniform grid */
#include <math.h>
#include <stdlib.h>
#define MARGIN 1e-9

/* closest pair of p (n x 2) among same and adjacent cells of side s; returns d2 (INFINITY if none) */
static double grid_pass(long long n, const double* p, double minx, double miny, double dx, double dy, double s,
                        long long* cell, long long* order, long long* start, long long* pair) {
  long long gx = (long long)floor(dx / s) + 1, gy = (long long)floor(dy / s) + 1, nc = gx * gy, i, c;
  double best = INFINITY;
  static const int NB[5][2] = {{0, 0}, {1, -1}, {1, 0}, {1, 1}, {0, 1}};
  for (c = 0; c <= nc; ++c) start[c] = 0;
  for (i = 0; i < n; ++i) {
    long long cx = (long long)floor((p[2 * i] - minx) / s), cy = (long long)floor((p[2 * i + 1] - miny) / s);
    if (cx >= gx) cx = gx - 1;
    if (cy >= gy) cy = gy - 1;
    cell[i] = cx * gy + cy;
    start[cell[i] + 1]++;
  }
  for (c = 0; c < nc; ++c) start[c + 1] += start[c];
  for (i = 0; i < n; ++i) order[start[cell[i]]++] = i;  /* robots of a cell in index order */
  for (c = nc; c > 0; --c) start[c] = start[c - 1];
  start[0] = 0;
  for (c = 0; c < nc; ++c) {
    long long cx = c / gy, cy = c % gy, a, b, k;
    for (k = 0; k < 5; ++k) {
      long long ex = cx + NB[k][0], ey = cy + NB[k][1], c2;
      if (ex >= gx || ey < 0 || ey >= gy) continue;
      c2 = ex * gy + ey;
      for (a = start[c]; a < start[c + 1]; ++a) {
        for (b = (k == 0 ? a + 1 : start[c2]); b < start[c2 + 1]; ++b) {
          long long u = order[a], v = order[b], lo = u < v ? u : v, hi = u < v ? v : u;
          double ddx = p[2 * u] - p[2 * v], ddy = p[2 * u + 1] - p[2 * v + 1];
          double d2 = ddx * ddx + ddy * ddy;
          if (d2 < best || (d2 == best && (lo < pair[0] || (lo == pair[0] && hi < pair[1])))) {
            best = d2; pair[0] = lo; pair[1] = hi;
          }
        }
      }
    }
  }
  return best;
}

static void closest_one(long long n, const double* p, double* d2, long long* pair, long long* cell,
                        long long* order, long long* start) {
  double minx = p[0], maxx = p[0], miny = p[1], maxy = p[1], ext, s, best;
  long long i;
  pair[0] = 0; pair[1] = 1;
  for (i = 0; i < n; ++i) {
    double x = p[2 * i], y = p[2 * i + 1];
    if (!isfinite(x) || !isfinite(y)) { *d2 = NAN; return; }
    if (x < minx) minx = x;
    if (x > maxx) maxx = x;
    if (y < miny) miny = y;
    if (y > maxy) maxy = y;
  }
  ext = fmax(maxx - minx, maxy - miny);
  if (ext == 0) { *d2 = 0; return; }
  s = ext / sqrt((double)n);
  for (;;) {
    pair[0] = n; pair[1] = n;
    best = grid_pass(n, p, minx, miny, maxx - minx, maxy - miny, s, cell, order, start, pair);
    if (best < INFINITY) break;
    s *= 2;  /* no two robots in adjacent cells: coarser cells (all adjacent once s >= extent) */
  }
  if (!(sqrt(best) <= s * (1 - MARGIN))) {  /* a closer pair may straddle cells: cells of that size */
    s = sqrt(best) * (1 + 10 * MARGIN);
    pair[0] = n; pair[1] = n;
    best = grid_pass(n, p, minx, miny, maxx - minx, maxy - miny, s, cell, order, start, pair);
  }
  *d2 = best;
}

/* xy (n_t x n x 2, C order) -> d2 (n_t), pairs (n_t x 2); 0, or 1 if out of memory */
int flatsim_closest(long long n_t, long long n, const double* xy, double* d2, long long* pairs, int threads) {
  long long side = (long long)sqrt((double)n) + 3, k;
  int failed = 0;
#pragma omp parallel num_threads(threads) reduction(|:failed)
  {
    long long* cell = malloc(sizeof(long long) * (2 * n + side * side + 1));
    if (!cell) failed = 1;
    else {
#pragma omp for schedule(dynamic, 16)
      for (k = 0; k < n_t; ++k)
        closest_one(n, xy + 2 * n * k, d2 + k, pairs + 2 * k, cell, cell + n, cell + 2 * n);
      free(cell);
    }
  }
  return failed;
}
"""
FLAGS = ("-O3", "-fPIC", "-shared", "-ffp-contract=off")


@functools.lru_cache(maxsize=1)
def _compiled() -> Callable[..., int] | None:
    """The C search (:data:`SOURCE`), or None when no compiler works (the NumPy search then)."""
    if compiled.compiler() is None:
        return None
    for flags in (FLAGS + ("-fopenmp",), FLAGS):
        try:
            path = compiled.build_shared(SOURCE, "flatsim_closest", flags, "the closest-approach search")
        except compiled.CompileError:
            continue
        fn = ctypes.CDLL(str(path)).flatsim_closest
        ll, vp = ctypes.c_longlong, ctypes.c_void_p
        fn.argtypes = [ll, ll, vp, vp, vp, ctypes.c_int]
        fn.restype = ctypes.c_int
        return fn
    return None


def _closest_c(fn: Callable[..., int], xy: FloatArray) -> tuple[FloatArray, np.ndarray]:
    """Squared closest distance ``(n_t,)`` and pair ``(n_t, 2)`` per instant, by the C search."""
    xy = np.ascontiguousarray(xy, dtype=np.float64)
    n_t, n, _ = xy.shape
    d2 = np.empty(n_t)
    pairs = np.empty((n_t, 2), dtype=np.int64)
    if fn(n_t, n, xy.ctypes.data, d2.ctypes.data, pairs.ctypes.data, compiled.threads()) != 0:
        raise MemoryError("closest_approach: out of memory for the grid of one instant")
    return d2, pairs


def closest_approach(time: np.ndarray, xy: np.ndarray, method: str = "auto"
                     ) -> tuple[float, float, tuple[int, int], np.ndarray]:
    """Minimum distance between any two robots over time, searched at every instant.

    Parameters
    ----------
    time : ndarray ``(n_t,)``
        The recorded instants (s).
    xy : ndarray ``(n_t, n_robots, 2)``
        Robot positions (m), robots in the team's order.

    Returns
    -------
    distance : float
        The smallest distance between two robots over all instants (inf for fewer than two
        robots, NaN if no instant has finite positions).
    time : float
        The first instant at which it occurs.
    pair : (int, int)
        Indices ``i < j`` of the two robots (lexicographically smallest among ties).
    minima : ndarray ``(n_t,)``
        The closest distance at each instant (NaN at an instant with a non-finite position).

    ``method``: ``"auto"`` (the C search when a compiler works, else NumPy), ``"c"`` or
    ``"numpy"``; all give identical results.
    """
    xy = np.asarray(xy, dtype=float)
    n_t, n, _ = xy.shape
    if n < 2:
        return float("inf"), 0.0, (0, 0), np.full(n_t, np.inf)
    if method not in ("auto", "c", "numpy"):
        raise ValueError(f"method: expected 'auto', 'c' or 'numpy', got {method!r}")
    fn = None if method == "numpy" else _compiled()
    if method == "c" and fn is None:
        raise compiled.CompileError("closest_approach: no working C compiler for method='c'")
    if fn is not None:
        d2, pairs = _closest_c(fn, xy)
    else:
        d2 = np.empty(n_t)
        pairs = np.empty((n_t, 2), dtype=np.int64)
        block = max(1, CHUNK_POINTS // n)
        for k in range(0, n_t, block):
            d2[k : k + block], pairs[k : k + block] = _closest_block(xy[k : k + block])
    minima = np.sqrt(d2)
    if np.isnan(minima).all():
        return float("nan"), float(time[0]), (0, 1), minima
    best = int(np.nanargmin(minima))
    return float(minima[best]), float(time[best]), (int(pairs[best, 0]), int(pairs[best, 1])), minima
