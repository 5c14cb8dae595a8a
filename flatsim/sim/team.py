"""A team as one batch of robots: every controller variant of a scenario side by side.

Robots are ordered by level in the leader-follower tree (leaders first), so each level's
parents come earlier in the batch, and within a level robots that others follow come
first; ``parent`` holds batch indices (-1 for leaders). ``groups`` are the contiguous runs
of one level and one "has followers" flag: the closed loop is evaluated group by group.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from flatsim.control import FLAT_GAINS, PID_GAINS
from flatsim.scenarios import Scenario
from flatsim.sim.layout import KIND_FLATNESS, KIND_OPEN_LOOP, KIND_PID, P

if TYPE_CHECKING:
    from flatsim.model import FloatArray

_KINDS = {"open_loop": KIND_OPEN_LOOP, "flatness": KIND_FLATNESS, "pid": KIND_PID, "pid_as_printed": KIND_PID}


@dataclass(frozen=True)
class Group:
    """A contiguous run of robots on one tree level; ``has_children``: someone follows them."""

    robots: slice
    level: int
    has_children: bool


@dataclass(frozen=True)
class Team:
    """Per-robot arrays of a batch (length ``n``), ordered by tree level."""

    robot: tuple[str, ...]
    variant: tuple[str, ...]
    kind: npt.NDArray[np.int_]
    parent: npt.NDArray[np.int_]
    groups: tuple[Group, ...]
    l_phi: FloatArray
    flat_gains: FloatArray  # (n, 4) in FLAT_GAINS order
    pid_gains: FloatArray  # (n, 6) in PID_GAINS order
    printed: FloatArray
    start: FloatArray
    follow_reference: FloatArray  # 1.0 where a follower builds its reference on its parent's reference

    @property
    def n(self) -> int:
        return len(self.robot)

    def param_matrix(self) -> FloatArray:
        """``(n, P.size)`` per-robot parameter rows laid out as :data:`flatsim.sim.layout.P`."""
        out = np.zeros((self.n, P.size))
        out[:, P.masks] = np.column_stack([self.kind == k for k in (KIND_OPEN_LOOP, KIND_FLATNESS, KIND_PID)])
        out[:, P.flat_gains] = self.flat_gains
        out[:, P.pid_gains] = self.pid_gains
        out[:, P.printed] = self.printed
        out[:, P.l_phi] = self.l_phi
        out[:, P.follow_reference] = self.follow_reference
        return out

    @property
    def open_loop(self) -> npt.NDArray[np.intp]:
        """Batch indices of the open-loop robots (they take precomputed nominal signals)."""
        return np.flatnonzero(self.kind == KIND_OPEN_LOOP)

    def index(self, variant: str, robot: str) -> int:
        for i, (v, r) in enumerate(zip(self.variant, self.robot, strict=True)):
            if v == variant and r == robot:
                return i
        raise KeyError(f"no robot {robot!r} in variant {variant!r}")


def build_team(scenario: Scenario) -> Team:
    """Lay out every (controller variant, robot) pair of ``scenario`` as one batch."""
    depth = {"leader": 0}
    parent_of = {}
    for f in scenario.followers:
        depth[f.name] = depth[f.parent] + 1
        parent_of[f.name] = f.parent
    by_name = {f.name: f for f in scenario.followers}
    names = ["leader", *[f.name for f in scenario.followers]]
    parent_names = {f.parent for f in scenario.followers}
    has_children = {name: name in parent_names for name in names}
    rows = []
    for level in range(max(depth.values()) + 1):
        for parents_first in (True, False):  # within a level: robots with followers first
            for variant in scenario.controllers:
                for name in names:
                    if depth[name] == level and has_children[name] == parents_first:
                        rows.append((level, variant, name))
    position = {(v, n): i for i, (_, v, n) in enumerate(rows)}
    kind, parent, l_phi, fg, pg, printed, start, follow = [], [], [], [], [], [], [], []
    for _, variant, name in rows:
        if name == "leader":
            k = KIND_OPEN_LOOP if variant == "open_loop" else _KINDS[scenario.leader.controller]
            gains = scenario.leader.flatness
            parent.append(-1)
            l_phi.append((0.0, 0.0))
            pid = {}
            start.append(scenario.leader.start)
            follow.append(0.0)
        else:
            f = by_name[name]
            k = _KINDS[variant]
            gains, pid = f.flatness, f.pid
            parent.append(position[(variant, parent_of[name])])
            l_phi.append((f.l, f.phi))
            start.append(f.start)
            follow.append(1.0 if f.follow == "reference" else 0.0)
        kind.append(k)
        fg.append([gains.get(g, 0.0) for g in FLAT_GAINS])
        pg.append([pid.get(g, 0.0) for g in PID_GAINS])
        printed.append(1.0 if variant == "pid_as_printed" else 0.0)
    keys = [(lv, has_children[name]) for lv, _, name in rows]
    groups: list[list[int]] = []  # [start, stop, level, has_children]
    for i, key in enumerate(keys):
        if i == 0 or key != keys[i - 1]:
            groups.append([i, i + 1, key[0], key[1]])
        else:
            groups[-1][1] = i + 1
    return Team(
        robot=tuple(n for _, _, n in rows),
        variant=tuple(v for _, v, _ in rows),
        kind=np.array(kind),
        parent=np.array(parent),
        groups=tuple(Group(slice(a, b), lv, bool(ch)) for a, b, lv, ch in groups),
        l_phi=np.array(l_phi, dtype=float),
        flat_gains=np.array(fg, dtype=float),
        pid_gains=np.array(pg, dtype=float),
        printed=np.array(printed),
        start=np.array(start, dtype=float),
        follow_reference=np.array(follow, dtype=float),
    )
