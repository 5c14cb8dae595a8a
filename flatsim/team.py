"""A team as one batch of robots: every controller variant of a scenario side by side.

Robots are ordered by level in the leader-follower tree (leaders first), so each level's
parents come earlier in the batch; ``parent`` holds batch indices (-1 for leaders).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flatsim.scenarios import PID_GAINS, Scenario

KIND_OPEN_LOOP, KIND_FLATNESS, KIND_PID = 0, 1, 2
_KINDS = {"open_loop": KIND_OPEN_LOOP, "flatness": KIND_FLATNESS, "pid": KIND_PID, "pid_as_printed": KIND_PID}


@dataclass(frozen=True)
class Team:
    """Per-robot arrays of a batch (length ``n``), ordered by tree level."""

    robot: tuple[str, ...]
    variant: tuple[str, ...]
    kind: np.ndarray
    parent: np.ndarray
    level_slices: tuple[slice, ...]
    l_phi: np.ndarray
    flat_gains: np.ndarray
    pid_gains: np.ndarray
    printed: np.ndarray
    start: np.ndarray

    @property
    def n(self) -> int:
        return len(self.robot)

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
    rows = []
    for level in range(max(depth.values()) + 1):
        for variant in scenario.controllers:
            for name in names:
                if depth[name] == level:
                    rows.append((level, variant, name))
    position = {(v, n): i for i, (_, v, n) in enumerate(rows)}
    kind, parent, l_phi, fg, pg, printed, start = [], [], [], [], [], [], []
    for _, variant, name in rows:
        if name == "leader":
            k = KIND_OPEN_LOOP if variant == "open_loop" else _KINDS[scenario.leader.controller]
            gains = scenario.leader.flatness
            parent.append(-1)
            l_phi.append((0.0, 0.0))
            pid = {}
            start.append(scenario.leader.start)
        else:
            f = by_name[name]
            k = _KINDS[variant]
            gains, pid = f.flatness, f.pid
            parent.append(position[(variant, parent_of[name])])
            l_phi.append((f.l, f.phi))
            start.append(f.start)
        kind.append(k)
        fg.append([gains.get(g, 0.0) for g in ("rho0_x", "rho1_x", "rho0_y", "rho1_y")])
        pg.append([pid.get(g, 0.0) for g in PID_GAINS])
        printed.append(1.0 if variant == "pid_as_printed" else 0.0)
    levels = [lv for lv, _, _ in rows]
    slices = []
    for level in sorted(set(levels)):
        members = [i for i, lv in enumerate(levels) if lv == level]
        slices.append(slice(members[0], members[-1] + 1))
    return Team(
        robot=tuple(n for _, _, n in rows),
        variant=tuple(v for _, v, _ in rows),
        kind=np.array(kind),
        parent=np.array(parent),
        level_slices=tuple(slices),
        l_phi=np.array(l_phi, dtype=float),
        flat_gains=np.array(fg, dtype=float),
        pid_gains=np.array(pg, dtype=float),
        printed=np.array(printed),
        start=np.array(start, dtype=float),
    )
