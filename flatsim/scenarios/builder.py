"""``formation(...)``: a scenario of N followers behind the thesis leader, from Python."""

from __future__ import annotations

from typing import Any

from flatsim.scenarios.formation_table import Formation
from flatsim.scenarios.parse import from_mapping, shipped_mapping
from flatsim.scenarios.types import Scenario, ScenarioError

#: ``formation()`` keyword overrides that go into the ``[formation]`` table
FORMATION_KEYS = frozenset({"l_phi", "flatness", "pid", "follow", "models", "model_params"})
#: ``formation()`` keyword overrides that replace top-level scenario fields
TOP_KEYS = frozenset({"duration", "dt", "record_dt", "name", "params", "leader", "control", "safety_radius", "plant",
                      "perturbations"})


def formation(
    n_followers: int,
    shape: str | list[Any] = Formation.shape,
    spacing: float = Formation.spacing,
    topology: str | list[Any] = Formation.topology,
    controller: str | list[str] = "flatness",
    **overrides: Any,
) -> Scenario:
    """A scenario of ``n_followers`` in a formation behind the thesis leader.

    Parameters
    ----------
    n_followers : int
        Number of followers, named ``follower1`` ... ``followerN``.
    shape : {"line", "column", "wedge", "circle", "grid"} or array (n, 2)
        Named shape, or explicit body-frame offsets ``[forward, left]`` from the leader.
    spacing : float
        Distance between neighbours, m.
    topology : {"leader", "chain", "tree"} or list of int
        Which robot each follower references (0 = leader, k = follower k).
    controller : str or list of str
        Follower controller(s) to simulate.
    **overrides
        Top-level scenario fields (``duration``, ``dt``, ``record_dt``, ``name``, ``params``,
        ``leader``, ``control``, ``safety_radius``, ``plant``, ``perturbations``) or formation
        fields (``l_phi``, ``flatness``, ``pid``, ``follow``: ``"pose"`` or ``"reference"``,
        ``models``: a robot model name for every follower or a list of one per follower,
        e.g. ``models=["car", "trailer"]`` for a mixed team, simulated by :mod:`flatsim.sim.mixed`;
        ``model_params``: the models' parameters other than their defaults, by model name for
        every follower of that model, ``model_params={"car": {"L": 0.3}}``, or a list of one
        table per follower, ``[{"L": 0.3}, {}]``).

    Robots start at rest in formation around the leader's Table 4 start (the shipped
    ``thesis`` scenario supplies everything not given).
    """
    for key in overrides:
        if key not in FORMATION_KEYS | TOP_KEYS:
            allowed = sorted(FORMATION_KEYS | TOP_KEYS)
            raise ScenarioError(f"formation: unknown override {key!r} (expected one of {allowed})")
    base = shipped_mapping("thesis")
    base.pop("followers")
    base["name"] = f"formation-{shape if isinstance(shape, str) else 'custom'}-{n_followers}"
    base["controllers"] = [controller] if isinstance(controller, str) else list(controller)
    base["formation"] = {"n_followers": n_followers, "shape": shape, "spacing": spacing, "topology": topology}
    for key, value in overrides.items():
        if key in FORMATION_KEYS:
            base["formation"][key] = value
        else:
            base[key] = value
    return from_mapping(base, source="formation()")
