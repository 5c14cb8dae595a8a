"""flatsim: flatness-based planning, control and simulation of differential-drive teams.

The model comes only from ``generated/`` (emitted by ``make derive`` from ``derive/``).
"""

from flatsim import model
from flatsim.params import RobotParams

__all__ = ["RobotParams", "model"]
__version__ = "0.1.0"
