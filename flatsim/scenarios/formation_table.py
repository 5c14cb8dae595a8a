"""The ``[formation]`` table: N followers placed by a named shape and topology.

Instead of listing ``[[followers]]``, a scenario may give ``[formation]``; it expands into
follower tables named ``follower1..N`` that start at rest in formation around the
leader's start pose, with the thesis gains of follower 1 unless overridden.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from flatsim import formations as fm
from flatsim import thesis
from flatsim.scenarios.types import FOLLOW_MODES, ScenarioError
from flatsim.schema import Table, default_of

#: follower gains of a formation unless overridden (follower 1 of sections 5.2.2.1-5.2.2.2)
DEFAULT_FLATNESS: dict[str, float] = dict(thesis.FLATNESS_GAINS["follower1"])
DEFAULT_PID: dict[str, float] = dict(thesis.PID_GAINS["follower1"])


@dataclass(frozen=True)
class Formation:
    """The keys of ``[formation]`` and their defaults.

    ``shape``: a name of :func:`flatsim.formations.shape_offsets` or explicit body-frame
    offsets ``[forward, left]`` per follower; ``spacing`` (m) between neighbours;
    ``topology``: a name of :func:`flatsim.formations.parents` or the parent index of each
    follower (0 = leader); ``l_phi``: explicit ``[l, phi]`` per follower (eq 27) instead
    of a shape; ``flatness`` and ``pid``: gains of every follower; ``follow``: ``"pose"`` or
    ``"reference"`` for every follower (see :class:`flatsim.scenarios.Follower`).
    """

    n_followers: int
    shape: str | list[Any] = "wedge"
    spacing: float = 0.5
    topology: str | list[Any] = "leader"
    l_phi: list[Any] | None = None
    follow: str = "pose"


def expand_formation(f: Table, leader_start: tuple[float, float, float]) -> list[dict[str, Any]]:
    """``[formation]`` table -> follower tables (names follower1..N, starts in formation)."""
    n = f.get("n_followers", "count", required=True)
    shape = f.get("shape", "any", default=default_of(Formation, "shape"))
    spacing = f.get("spacing", "positive", default=default_of(Formation, "spacing"))
    topology = f.get("topology", "any", default=default_of(Formation, "topology"))
    l_phi = f.get("l_phi", "any", default=default_of(Formation, "l_phi"))
    flat = f.get("flatness", "any", default=DEFAULT_FLATNESS)
    pid = f.get("pid", "any", default=DEFAULT_PID)
    follow = f.choice("follow", FOLLOW_MODES, "follow mode", default_of(Formation, "follow"))
    f.done()
    try:
        par = fm.parents(topology, n) if isinstance(topology, str) else [int(p) for p in topology]
        if len(par) != n:
            raise ValueError(f"topology: expected {n} parents, got {len(par)}")
        fm.check_parents(par)
        if l_phi is not None:
            lp = np.asarray(l_phi, dtype=float)
            if lp.shape != (n, 2):
                raise ValueError(f"l_phi: expected {n} pairs [l, phi], got shape {lp.shape}")
            offsets = fm.l_phi_to_offsets(lp, par)
        else:
            offsets = (fm.shape_offsets(shape, n, spacing) if isinstance(shape, str)
                       else np.asarray(shape, dtype=float))
            if offsets.shape != (n, 2):
                raise ValueError(f"shape: expected {n} body-frame offsets [forward, left], got shape {offsets.shape}")
            lp = fm.offsets_to_l_phi(offsets, par)
    except (ValueError, TypeError) as exc:
        raise ScenarioError(f"{f.where}.{exc}") from None
    starts = fm.world_poses(offsets, leader_start)
    names = ["leader", *[f"follower{i}" for i in range(1, n + 1)]]
    return [
        {"name": names[i], "l": float(lp[i - 1, 0]), "phi": float(lp[i - 1, 1]),
         "start": [float(v) for v in starts[i - 1]], "parent": names[par[i - 1]], "flatness": flat, "pid": pid,
         "follow": follow}
        for i in range(1, n + 1)
    ]
