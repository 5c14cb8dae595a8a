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

import numpy as np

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


def closest_approach(time: np.ndarray, xy: np.ndarray) -> tuple[float, float, tuple[int, int], np.ndarray]:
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
    """
    xy = np.asarray(xy, dtype=float)
    n_t, n, _ = xy.shape
    if n < 2:
        return float("inf"), 0.0, (0, 0), np.full(n_t, np.inf)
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
