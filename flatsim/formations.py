"""Formation shapes and leader-follower graphs.

A shape gives each follower a body-frame offset from the leader, ``(forward, left)`` in
metres for a formation moving along the leader's heading; a topology says which robot each
follower references. From both, each follower gets the distance and bearing ``(l, phi)``
to its parent (eq 27 convention: the follower sits at ``p_parent - l [cos(phi + theta),
sin(phi + theta)]``, i.e. body offset ``(-l cos phi, -l sin phi)`` from its parent).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from flatsim.model import FloatArray

SHAPES = ("line", "column", "wedge", "circle", "grid")
TOPOLOGIES = ("leader", "chain", "tree")


def shape_offsets(shape: str, n: int, spacing: float) -> FloatArray:
    """Body-frame offsets ``(n, 2)`` ``[forward, left]`` of ``n`` followers from the leader.

    ``line``: abreast, alternating left and right; ``column``: single file behind;
    ``wedge``: a V opening backwards (arms at 45 degrees); ``circle``: evenly on a circle around the leader with
    neighbours ``spacing`` apart; ``grid``: a square grid behind the leader, leader at
    the front centre.
    """
    if n < 1:
        raise ValueError(f"n_followers: must be >= 1, got {n}")
    if not (math.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing: must be a finite number > 0, got {spacing!r}")
    k = np.arange(1, n + 1)
    rank = np.ceil(k / 2)
    side = np.where(k % 2 == 1, 1.0, -1.0)
    if shape == "line":
        off = np.column_stack([np.zeros(n), side * rank * spacing])
    elif shape == "column":
        off = np.column_stack([-k * spacing, np.zeros(n)])
    elif shape == "wedge":  # arms at 45 degrees behind the leader, neighbours ``spacing`` apart
        arm = rank * spacing / math.sqrt(2)
        off = np.column_stack([-arm, side * arm])
    elif shape == "circle":
        radius = max(spacing, spacing / (2 * math.sin(math.pi / n))) if n > 1 else spacing
        angle = math.pi + 2 * math.pi * (k - 1) / n  # first follower right behind
        off = np.column_stack([radius * np.cos(angle), radius * np.sin(angle)])
    elif shape == "grid":
        cols = math.ceil(math.sqrt(n + 1))
        centre = (cols - 1) // 2
        cells = [(row, col) for row in range(n + 1) for col in range(cols) if (row, col) != (0, centre)][:n]
        off = np.array([[-row * spacing, (col - centre) * spacing] for row, col in cells])
    else:
        raise ValueError(f"shape: unknown shape {shape!r} (expected one of {SHAPES} or an explicit list)")
    return off


def parents(topology: str, n: int) -> list[int]:
    """Parent of each follower ``1..n`` (0 is the leader) for a named topology.

    ``leader``: everyone references the leader; ``chain``: each the one before it;
    ``tree``: a binary tree (followers 1, 2 on the leader, 3, 4 on follower 1, ...).
    """
    if topology == "leader":
        return [0] * n
    if topology == "chain":
        return list(range(n))
    if topology == "tree":
        return [(k - 1) // 2 for k in range(1, n + 1)]
    raise ValueError(f"topology: unknown topology {topology!r} (expected one of {TOPOLOGIES} or a list of parents)")


def check_parents(par: list[int]) -> None:
    """Validate a parent list: indices into ``[leader, follower1, ...]``, one root, no cycles."""
    n = len(par)
    for i, p in enumerate(par, start=1):
        if not isinstance(p, int | np.integer) or not 0 <= p <= n:
            raise ValueError(f"topology[{i - 1}]: parent {p!r} is not 0 (leader) .. {n}")
        if p == i:
            raise ValueError(f"topology[{i - 1}]: follower{i} cannot reference itself")
    for i in range(1, n + 1):  # walk up: must reach the leader within n steps
        seen, j = set(), i
        while j != 0:
            if j in seen:
                raise ValueError(f"topology: cycle through follower{i}")
            seen.add(j)
            j = par[j - 1]


def offsets_to_l_phi(offsets: FloatArray, par: list[int]) -> FloatArray:
    """``(n, 2)`` ``[l, phi]`` of each follower to its parent from body-frame offsets."""
    all_off = np.vstack([[0.0, 0.0], offsets])
    rel = all_off[1:] - all_off[np.asarray(par)]
    l = np.hypot(rel[:, 0], rel[:, 1])  # noqa: E741
    if np.any(l <= 0):
        i = int(np.flatnonzero(l <= 0)[0])
        raise ValueError(f"shape: follower{i + 1} coincides with its parent")
    return np.column_stack([l, np.arctan2(-rel[:, 1], -rel[:, 0])])


def l_phi_to_offsets(l_phi: FloatArray, par: list[int]) -> FloatArray:
    """Inverse of :func:`offsets_to_l_phi` (parents resolved in order)."""
    off = np.zeros((len(par) + 1, 2))
    order = _topological(par)
    for i in order:
        l, phi = l_phi[i - 1]  # noqa: E741
        off[i] = off[par[i - 1]] + [-l * math.cos(phi), -l * math.sin(phi)]
    return off[1:]


def _topological(par: list[int]) -> list[int]:
    order: list[int] = []
    placed = {0}
    while len(order) < len(par):
        for i in range(1, len(par) + 1):
            if i not in placed and par[i - 1] in placed:
                order.append(i)
                placed.add(i)
    return order


def world_poses(offsets: FloatArray, leader_pose: Sequence[float] | FloatArray) -> FloatArray:
    """Poses ``(n, 3)`` of followers at their offsets from a leader pose, same heading."""
    x, y, th = leader_pose
    c, s = math.cos(th), math.sin(th)
    return np.column_stack([x + c * offsets[:, 0] - s * offsets[:, 1], y + s * offsets[:, 0] + c * offsets[:, 1],
                            np.full(len(offsets), th)])
