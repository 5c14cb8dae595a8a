"""The benchmark's task (Table 4) and the sizes and repeat counts of one run."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from flatsim import thesis

#: Table 4: rest-to-rest from (0, 0, 0) to (1.5, 0.5, 0) in T = 15 s, as ``[x, y, theta, v, omega]``
START = np.array([*thesis.TABLE4["start"], 0.0, 0.0])
GOAL = np.array([*thesis.TABLE4["goal"], 0.0, 0.0])
DURATION = float(thesis.TABLE4["duration"])
STATE_NAMES = ("x", "y", "theta", "v", "omega")


@dataclass(frozen=True)
class Config:
    """Sizes and repeat counts of one benchmark run (defaults: the full ``make bench``)."""

    plan_instants: int = 1501
    plan_repeats: int = 21
    pc_repeats: int = 5
    ipopt_intervals: int = 1500
    ipopt_repeats: int = 3
    model_batches: tuple[int, ...] = (1, 1_000, 100_000)
    model_budget_s: float = 0.3
    #: the per-robot CasADi loop costs ~0.1 ms a call: one sample at batches above this
    loop_single_above: int = 10_000
    sim_followers: tuple[int, ...] = (3, 10, 100, 1000)
    #: the NumPy backend (the reference, stepping in Python) is run up to this many followers
    numpy_max_followers: int = 10
    sim_duration: float = DURATION
    #: a case whose first run is shorter than this is repeated, ``sim_repeats`` runs in all
    sim_repeats: int = 3
    sim_repeat_below_s: float = 12.0
    ivp_followers: tuple[int, ...] = (3, 10)
    ivp_rtol: float = 1e-6
    ivp_atol: float = 1e-9
    #: a simulation case whose linear-in-N estimate from the last size measured exceeds this
    #: (or the time left) is not run and is reported as skipped, never extrapolated
    sim_case_budget_s: float = 240.0
    #: wall-clock budget of the whole run (make bench must finish in about 10 minutes)
    total_budget_s: float = 600.0
    #: time kept back for the remaining cases and writing the outputs
    reserve_s: float = 20.0
    #: throughput rows (section 3b): followers (robots = followers + 1), the simulated seconds of
    #: the integration-alone rows, the largest N of the mapaccum row, the one-thread row's largest N
    throughput_followers: tuple[int, ...] = (2, 99, 999, 9_999, 99_999)
    throughput_duration: float = 3.0
    throughput_mapaccum_max: int = 999
    throughput_single_thread_max: int = 9_999
    #: the NumPy rows (flatsim's NumPy backend, the fused step in NumPy: baselines) run up to this many followers
    throughput_numpy_max: int = 99
    #: integration-alone rows to run (``--rows``), of :data:`bench.throughput.ROWS`
    throughput_rows: tuple[str, ...] = ("kernel", "kernel_1_thread", "mapaccum_c", "numpy_backend", "numpy_fused")
    #: whole runs of the kernel backend in a child process (followers, simulated seconds)
    full_runs: tuple[tuple[int, float], ...] = ((2, DURATION), (99, DURATION), (999, DURATION), (9_999, DURATION),
                                                (99_999, 5.0))
    tooling: bool = True
    tooling_commands: dict[str, list[str]] = field(default_factory=dict)

    def throughput_record_dt(self, n_followers: int) -> float:
        """Recording step of a throughput case: 10 ms, 100 ms beyond 50 000 robots (memory)."""
        return 0.01 if n_followers < 50_000 else 0.1

    def with_sizes(self, robots: tuple[int, ...]) -> Config:
        """This configuration restricted to teams of ``robots`` robots (leader + followers) in the
        simulation and throughput rows (``python -m bench --sizes``)."""
        keep = set(robots)
        return dataclasses.replace(
            self, sim_followers=tuple(n for n in self.sim_followers if n + 1 in keep),
            ivp_followers=tuple(n for n in self.ivp_followers if n + 1 in keep),
            throughput_followers=tuple(n for n in self.throughput_followers if n + 1 in keep),
            full_runs=tuple(r for r in self.full_runs if r[0] + 1 in keep))

    @classmethod
    def quick(cls) -> Config:
        """Tiny sizes for the smoke test and ``--quick`` (a few seconds in all)."""
        return cls(plan_instants=51, plan_repeats=3, pc_repeats=2, ipopt_intervals=100, ipopt_repeats=2,
                   model_batches=(1, 50), model_budget_s=0.01, loop_single_above=10, sim_followers=(2,),
                   sim_duration=0.5, sim_repeats=2, ivp_followers=(2,), ivp_rtol=1e-4, ivp_atol=1e-7, tooling=False,
                   throughput_followers=(2, 29), throughput_duration=0.2, throughput_mapaccum_max=2,
                   throughput_single_thread_max=29, throughput_numpy_max=29, full_runs=((2, 0.2), (29, 0.2)))
