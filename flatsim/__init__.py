"""flatsim: flatness-based planning, control and simulation of differential-drive teams.

The model comes only from ``generated/`` (emitted by ``make derive`` from ``derive/``),
through :mod:`flatsim.model`. Public modules (imported on first use, so ``import flatsim``
stays light):

- :mod:`flatsim.model`: the generated model maps with shape checks (the one entry point).
- :mod:`flatsim.params`: :class:`RobotParams` (Table 3).
- :mod:`flatsim.planning`: flat trajectories, rest-to-rest and optimal planners, limits.
- :mod:`flatsim.control`: the control laws (flatness eqs 49-56/62-66, PID eq 68).
- :mod:`flatsim.scenarios`: scenario files and :func:`~flatsim.scenarios.formation`.
- :mod:`flatsim.simulate`: :func:`~flatsim.simulate.run` a scenario (machinery in :mod:`flatsim.sim`).
- :mod:`flatsim.metrics`, :mod:`flatsim.report`, :mod:`flatsim.plots`, :mod:`flatsim.animate`: results;
  :mod:`flatsim.postprocess`: optional post-steps of a run (plan boundary facts, torque-plant leader).
- :mod:`flatsim.torque_control`: torque-level flatness control on the full dynamic model.
- :mod:`flatsim.formations`, :mod:`flatsim.sweep`, :mod:`flatsim.interop`, :mod:`flatsim.optimal`,
  :mod:`flatsim.integrate`, :mod:`flatsim.angles`, :mod:`flatsim.thesis`, :mod:`flatsim.checks`.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from flatsim.params import RobotParams

__version__ = "0.2.0"

_MODULES = ("angles", "animate", "checks", "control", "formations", "integrate", "interop", "metrics", "model",
            "optimal", "params", "planning", "plots", "postprocess", "report", "scenarios", "sim", "simulate",
            "sweep", "thesis", "torque_control")

__all__ = ["RobotParams", "__version__", *_MODULES]


def __getattr__(name: str) -> ModuleType:
    """Import a public module on first attribute access (``flatsim.planning`` works after ``import flatsim``)."""
    if name in _MODULES:
        return importlib.import_module(f"flatsim.{name}")
    raise AttributeError(f"module 'flatsim' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
