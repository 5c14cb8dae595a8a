"""One benchmark run: every requested section in this process, in a fixed order."""

from __future__ import annotations

import tempfile
import time
from dataclasses import asdict
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from bench.config import Config
from bench.machine import load_average, machine_info
from bench.model_maps import bench_model
from bench.planning import bench_planning
from bench.report import jsonable
from bench.simulation import bench_simulation
from bench.timing import Deadline
from bench.tooling import bench_tooling, default_tooling_commands

#: the sections in the order they run (simulation last: it fills the time left)
SECTIONS = ("planning", "model", "tooling", "simulation")


def run_all(cfg: Config, sections: tuple[str, ...] = SECTIONS) -> dict[str, Any]:
    """Every requested section in this process (simulation last: it fills the time left).

    Returns the results as a JSON-ready dict (the layout of ``bench/results.json``).
    """
    t0 = time.perf_counter()
    deadline = Deadline(cfg.total_budget_s)
    res: dict[str, Any] = {"generated": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"), "machine": machine_info(),
                           "config": jsonable(asdict(cfg)), "section_wall_s": {},
                           "load_average_before": load_average()}
    for name in sorted(sections, key=SECTIONS.index):
        res.setdefault("load_average_at_start", {})[name] = load_average()
        s0 = time.perf_counter()
        if name == "planning":
            res[name] = bench_planning(cfg)
        elif name == "model":
            res[name] = bench_model(cfg)
        elif name == "simulation":
            res[name] = bench_simulation(cfg, deadline)
        elif not cfg.tooling:
            res[name] = {"skipped": "tooling timings off (--quick)"}
        else:
            with tempfile.TemporaryDirectory(prefix="flatsim-bench-derive-") as tmp:
                res[name] = bench_tooling(cfg.tooling_commands or default_tooling_commands(Path(tmp)))
        res["section_wall_s"][name] = time.perf_counter() - s0
        print(f"bench: {name} done in {time.perf_counter() - s0:.1f} s", flush=True)
    res["total_wall_s"] = time.perf_counter() - t0
    res["load_average_after"] = load_average()
    return res
