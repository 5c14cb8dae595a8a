"""Fuzzing the scenario validator (issue 15 item 4): no input gives a traceback or a silently wrong scenario.

``from_mapping`` on a mutated thesis mapping either raises ``ScenarioError`` (or, for a run
too large, ``ResourceError``) with one line naming a ``scenario`` field, or returns a
Scenario whose every number is finite and within the documented bound. A CLI-level sample
then checks that hostile files end ``python -m flatsim simulate`` with exit 2 and exactly
one line on stderr, nothing written.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any
from unittest import mock

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from flatsim.scenarios import Scenario, ScenarioError, from_mapping, shipped_mapping
from flatsim.schema import MAX_INT, MAX_MAGNITUDE, ResourceError

ROOT = Path(__file__).resolve().parents[1]
THESIS = shipped_mapping("thesis")

#: dotted places a mutation writes to (existing keys, missing optional ones, unknown ones)
PLACES = [
    ("name",), ("duration",), ("dt",), ("record_dt",), ("safety_radius",), ("controllers",), ("plant",),
    ("max_memory_gb",), ("colour",), ("params", "m"), ("params", "r"), ("params", "d"), ("params", "x"),
    ("leader", "start"), ("leader", "goal"), ("leader", "planner"), ("leader", "plan_start"),
    ("leader", "flatness", "rho0_x"), ("leader", "flatness"), ("control", "epsilon"), ("control", "pid_filter"),
    ("control", "inner_k_v"), ("followers",), ("followers", 0, "name"), ("followers", 1, "name"),
    ("followers", 0, "l"), ("followers", 1, "phi"), ("followers", 0, "start"), ("followers", 1, "parent"),
    ("followers", 0, "pid", "kd_y"), ("followers", 1, "follow"), ("formation",), ("formation", "n_followers"),
    ("formation", "shape"), ("formation", "topology"), ("formation", "spacing"), ("formation", "l_phi"),
    ("perturbations", "seed"), ("perturbations", "leader_delay"), ("perturbations", "torque_limit"),
    ("perturbations", "disturbance", "amplitude"), ("perturbations", "disturbance", "kind"),
    ("perturbations", "noise", "pose"), ("torque_level",), ("torque_level", "poles"), ("torque_level", "dt"),
    ("torque_level", "saturation"),
]

scalars = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 1e-12, 1e-300, 0.3, 0.5, 1.0, 2.5, 15.0, 1e6, 1e9, 1e10, 1e18, 1e308, -1.0]),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.sampled_from([0, 1, 2, 3, 10**18, 2**63, 10**400, -1]),
    st.booleans(),
    st.text(max_size=12),
    st.sampled_from(["", "leader", "follower1", "../x", "a/b", "a\x00b", "x" * 300, "wedge", "chain", "torque",
                     "pose", "reference", "quintic", "flatness", "pid", "random", "clip"]),
    st.none(),
)
values = st.recursive(scalars, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                       st.dictionaries(st.text(max_size=6), inner, max_size=3)),
                      max_leaves=12)
#: values a field may well take, so that a good share of the examples is accepted and checked
plausible = st.one_of(st.sampled_from([0.001, 0.01, 0.02, 0.1, 0.25, 0.5, 1.0, 2.0, 3.0, 5.0, 0, 1, 2, 3]),
                      st.floats(min_value=0.01, max_value=10.0), st.lists(st.floats(-3.0, 3.0), min_size=2, max_size=3))


def _set(mapping: dict, place: tuple, value: Any) -> None:
    """Write ``value`` at ``place``, creating tables on the way; replaces what is in the way."""
    node: Any = mapping
    for i, part in enumerate(place[:-1]):
        nxt = place[i + 1]
        if isinstance(part, int):
            if not isinstance(node, list) or part >= len(node):
                return
            if not isinstance(node[part], dict):
                node[part] = {}
            node = node[part]
            continue
        if not isinstance(node.get(part), (dict, list)) or (isinstance(nxt, int) and not isinstance(node[part], list)):
            node[part] = [] if isinstance(nxt, int) else {}
        node = node[part]
    last = place[-1]
    if isinstance(last, int):
        if isinstance(node, list) and last < len(node):
            node[last] = value
    elif isinstance(node, dict):
        node[last] = value


def _numbers(obj: Any) -> list[float]:
    """Every number inside a Scenario (dataclasses, tuples, dicts)."""
    if dataclasses.is_dataclass(obj):
        return [x for f in dataclasses.fields(obj) for x in _numbers(getattr(obj, f.name))]
    if isinstance(obj, dict):
        return [x for v in obj.values() for x in _numbers(v)]
    if isinstance(obj, (list, tuple)):
        return [x for v in obj for x in _numbers(v)]
    if isinstance(obj, (int, float)) and not isinstance(obj, bool):
        return [obj]
    return []


@settings(derandomize=True, max_examples=600, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(mutations=st.lists(st.tuples(st.sampled_from(PLACES), st.one_of(plausible, values)), min_size=1, max_size=3),
       drop_followers=st.booleans())
def test_from_mapping_rejects_with_one_line_or_returns_a_bounded_scenario(mutations, drop_followers):
    m = copy.deepcopy(THESIS)
    m["duration"] = 1.0  # short, so that most mutated runs fit in the memory limit below
    if drop_followers:
        m.pop("followers")
    for place, value in mutations:
        _set(m, place, copy.deepcopy(value))
    with mock.patch.dict(os.environ, {"FLATSIM_MAX_MEMORY_GB": "2"}):
        try:
            sc = from_mapping(m, source="fuzz.toml")
        except (ScenarioError, ResourceError) as exc:
            text = str(exc)
            assert text.startswith("scenario") and "\n" not in text and len(text) < 1000, text
            event(f"rejected: {type(exc).__name__}")
            return
    event("accepted")
    assert isinstance(sc, Scenario)
    for x in _numbers(sc):
        assert math.isfinite(x) and abs(x) <= (MAX_INT if isinstance(x, int) else MAX_MAGNITUDE), (x, mutations)
    assert sc.dt <= sc.duration and abs(sc.duration / sc.dt - round(sc.duration / sc.dt)) < 1e-6


def _cases(tmp: Path) -> dict[str, Path]:
    text = (ROOT / "flatsim" / "scenarios" / "thesis.toml").read_text()
    files = {
        "escape": text.replace('name = "follower1"', 'name = "a/../../../escaped"'),
        "huge": text.replace("duration = 15.0", "duration = 1e308"),
        "topology": text.split("[[followers]]")[0] + "[formation]\nn_followers = 2\ntopology = [0.5, 0]\n",
        "deep": "x = " + "[" * 1000 + "]" * 1000 + "\n",
        "dt": text.replace("dt = 0.001", "dt = 0.3").replace("duration = 15.0", "duration = 1.0"),
    }
    out = {}
    for name, body in files.items():
        out[name] = tmp / f"{name}.toml"
        out[name].write_text(body)
    out["latin1"] = tmp / "latin1.toml"
    out["latin1"].write_bytes(text.replace('"thesis"', '"th\u00e9sis"').encode("latin-1"))
    out["fifo"] = tmp / "fifo.toml"
    os.mkfifo(out["fifo"])
    out["device"] = Path("/dev/zero")
    return out


@pytest.mark.parametrize("case", ["escape", "huge", "topology", "deep", "dt", "latin1", "fifo", "device"])
@pytest.mark.slow
def test_cli_exits_2_with_one_line_and_writes_nothing(tmp_path, case):
    path = _cases(tmp_path)[case]
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "flatsim", "simulate", "--scenario", str(path), "--out", str(out)],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("error: "), done.stderr
    assert not out.exists() and not (tmp_path.parent / "escaped").exists()
