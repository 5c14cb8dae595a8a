"""``python -m bench --out DIR [--quick]``: flatsim against the tools users would pick instead.

A program of the repository, not of the installed package: it uses flatsim's public API
only and writes ``bench/results.json``, ``bench/BENCH.md`` and ``bench/sim_cost.png``.
Every comparison runs side by side in one process run, so its ratios are measured under
the same conditions; absolute times are for information only.

Modules, one section each: :mod:`bench.planning` (1, the Table 4 move),
:mod:`bench.model_maps` (2, model evaluation), :mod:`bench.simulation` and
:mod:`bench.ivp` (3, team simulation and the ``solve_ivp`` baseline), :mod:`bench.tooling`
(4, ``make derive`` and ``make test``); :mod:`bench.config`, :mod:`bench.timing`,
:mod:`bench.machine`, :mod:`bench.report` and :mod:`bench.run` around them.
"""
