"""Scenarios: TOML files validated into a :class:`Scenario`.

``load("thesis")`` loads a scenario shipped with the package; ``load("path/to.toml")``
a user's file; :func:`formation` builds one of N followers from Python. Every problem
raises :class:`ScenarioError` with one line naming the field, e.g.
``scenario.followers[0].phi: expected a finite number, got 'x'``.

Modules: :mod:`~flatsim.scenarios.types` (the dataclasses and the names a field may take),
:mod:`~flatsim.scenarios.parse` (``load``, ``from_mapping``, ``available``),
:mod:`~flatsim.scenarios.formation_table` (the ``[formation]`` table) and
:mod:`~flatsim.scenarios.builder` (``formation()``), :mod:`~flatsim.scenarios.serialize` (``dump``, the
inverse of ``from_mapping``) and :mod:`~flatsim.scenarios.resources` (steps and the memory
estimate checked before a run). Validation is :mod:`flatsim.schema`; the file reference is
``docs/SCENARIOS.md``.
"""

from flatsim.scenarios.builder import formation
from flatsim.scenarios.formation_table import DEFAULT_FLATNESS, DEFAULT_PID, Formation, expand_formation
from flatsim.scenarios.parse import available, from_mapping, load, shipped_mapping, torque_level_from
from flatsim.scenarios.serialize import dump
from flatsim.scenarios.types import (
    CONTROLLERS,
    DEFAULT_DT,
    DISTURBANCES,
    FLATNESS_GAINS,
    FOLLOW_MODES,
    LEADER_CONTROLLERS,
    PID_GAINS,
    PLANTS,
    Follower,
    Leader,
    Perturbations,
    Scenario,
    ScenarioError,
    TorqueLevel,
)

__all__ = [
    "CONTROLLERS", "DEFAULT_DT", "DEFAULT_FLATNESS", "DEFAULT_PID", "DISTURBANCES", "FLATNESS_GAINS", "FOLLOW_MODES",
    "LEADER_CONTROLLERS", "PID_GAINS", "PLANTS", "Follower", "Formation", "Leader", "Perturbations", "Scenario",
    "ScenarioError", "TorqueLevel", "available", "dump", "expand_formation", "formation", "from_mapping", "load",
    "shipped_mapping", "torque_level_from",
]
