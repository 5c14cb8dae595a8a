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
from flatsim.schema import Table, check, choose, default_of, show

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
    ``"reference"`` for every follower (see :class:`flatsim.scenarios.Follower`); ``models``:
    the robot model of every follower (a name) or of each (a list of ``n_followers`` names;
    issue 16's mixed teams); ``model_params``: model parameters other than the defaults,
    either by model name for every follower of that model (``{car = {L = 0.3}}``) or one
    table per follower (a list of ``n_followers`` tables, ``{}`` for the defaults).
    """

    n_followers: int
    shape: str | list[Any] = "wedge"
    spacing: float = 0.5
    topology: str | list[Any] = "leader"
    l_phi: list[Any] | None = None
    follow: str = "pose"
    models: str | list[str] = "diffdrive"
    model_params: dict[str, Any] | list[Any] | None = None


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
    models = f.get("models", "any", default=default_of(Formation, "models"))
    raw_params = f.get("model_params", "any", default=default_of(Formation, "model_params"))
    f.done()
    if isinstance(models, str):
        models = [models] * n
    if not isinstance(models, list) or len(models) != n:
        raise f.fail("models", f"expected a model name or a list of {n} names (one per follower), got {models!r}")
    per_follower = _model_params(f, raw_params, models)
    par = _parents(f, topology, n)
    if l_phi is not None:
        lp = np.array(_pairs(f, "l_phi", l_phi, n, "pairs [l, phi]"))
    elif isinstance(shape, str):
        choose(shape, fm.SHAPES, f"{f.where}.shape", "shape (or an explicit list)", ScenarioError)
    else:
        explicit = np.array(_pairs(f, "shape", shape, n, "body-frame offsets [forward, left]"))
    try:
        if l_phi is not None:
            offsets = fm.l_phi_to_offsets(lp, par)
        else:
            offsets = fm.shape_offsets(shape, n, spacing) if isinstance(shape, str) else explicit
            lp = fm.offsets_to_l_phi(offsets, par)
    except ValueError as exc:
        raise ScenarioError(f"{f.where}.{exc}") from None
    starts = fm.world_poses(offsets, leader_start)
    names = ["leader", *[f"follower{i}" for i in range(1, n + 1)]]
    return [
        {"name": names[i], "l": float(lp[i - 1, 0]), "phi": float(lp[i - 1, 1]),
         "start": [float(v) for v in starts[i - 1]], "parent": names[par[i - 1]], "flatness": flat, "pid": pid,
         "follow": follow, **({"model": models[i - 1]} if models[i - 1] != "diffdrive" else {}),
         **({"params": per_follower[i - 1]} if per_follower[i - 1] else {})}
        for i in range(1, n + 1)
    ]


def _model_params(f: Table, raw: Any, models: list[Any]) -> list[dict[str, float]]:
    """Each follower's model parameters from ``model_params``: a table by model name, or a list
    of one table per follower (checked by :func:`flatsim.scenarios.parse.model_params`)."""
    from flatsim.scenarios.parse import model_params  # parse imports this module

    where = f"{f.where}.model_params"
    if raw is None:
        return [{} for _ in models]
    if isinstance(raw, list):
        if len(raw) != len(models):
            raise ScenarioError(f"{where}: expected {len(models)} tables (one per follower), got {len(raw)}")
        return [model_params(p, str(m), f"{where}[{i}]") for i, (p, m) in enumerate(zip(raw, models, strict=True))]
    if not isinstance(raw, dict):
        raise ScenarioError(f"{where}: expected a table by model name or a list of {len(models)} tables, got "
                            f"{show(raw)}")
    for name in raw:
        if name not in models:
            known = ", ".join(sorted(set(models)))
            raise ScenarioError(f"{where}.{name}: no follower has this model (models: {known})")
    by_model = {name: model_params(p, name, f"{where}.{name}") for name, p in raw.items()}
    return [dict(by_model.get(m, {})) for m in models]


def _parents(f: Table, topology: Any, n: int) -> list[int]:
    """The parent index of each follower: a named topology, or a list of whole numbers."""
    where = f"{f.where}.topology"
    if isinstance(topology, str):
        choose(topology, fm.TOPOLOGIES, where, "topology (or a list of parents)", ScenarioError)
        par = fm.parents(topology, n)
    else:
        if not isinstance(topology, list) or len(topology) != n:
            size = len(topology) if isinstance(topology, list) else "not a list"
            raise ScenarioError(f"{where}: expected a name or {n} parent indices, got {size}")
        par = [check(p, "int", f"{where}[{i}]", ScenarioError) for i, p in enumerate(topology)]
    try:
        fm.check_parents(par)
    except ValueError as exc:
        raise ScenarioError(f"{f.where}.{exc}") from None
    return par


def _pairs(f: Table, key: str, value: Any, n: int, what: str) -> list[tuple[float, ...]]:
    """``n`` pairs of finite numbers of ``f[key]`` (explicit offsets or ``[l, phi]``)."""
    where = f"{f.where}.{key}"
    if not isinstance(value, list) or len(value) != n:
        raise ScenarioError(f"{where}: expected {n} {what}, got {len(value) if isinstance(value, list) else 'none'}")
    return [check(v, "point", f"{where}[{i}]", ScenarioError) for i, v in enumerate(value)]
