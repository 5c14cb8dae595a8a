"""The thesis scenario simulated by :mod:`flatsim.simulate`, optionally with scaled follower gains."""

from __future__ import annotations

import tomllib
from functools import cache
from importlib import resources
from typing import Any

from flatsim import scenarios, simulate


@cache
def thesis_run(gain_scale: float = 1.0) -> dict[str, Any]:
    """Metrics, states, inputs and time of the thesis scenario.

    ``gain_scale`` multiplies every follower PID and flatness gain (for the claim about
    raising gains); the scenario is otherwise the shipped ``thesis.toml``.
    """
    if gain_scale == 1.0:
        sc = scenarios.load("thesis")
    else:
        data = tomllib.loads(resources.files("flatsim.scenarios").joinpath("thesis.toml").read_text())
        for follower in data["followers"]:
            for law in ("pid", "flatness"):
                follower[law] = {k: g * gain_scale for k, g in follower[law].items()}
        sc = scenarios.from_mapping(data, source=f"thesis (follower gains x{gain_scale:g})")
    result = simulate.run(sc)
    return {"metrics": result.metrics, "states": result.states, "inputs": result.inputs, "time": result.time}
