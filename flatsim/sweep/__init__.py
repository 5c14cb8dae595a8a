"""Sweeps: one scenario run many times with parameters varied, on one or many machines.

A sweep file (TOML) names a base scenario, the controllers to compare, overrides applied
to every run, and *studies*: each varies one or more dotted keys of the scenario mapping
(the parsed scenario TOML, e.g. ``control.epsilon``, ``followers[*].pid.kp_x``,
``perturbations.disturbance.amplitude``) over a grid, or over seeded random draws::

    name = "smoke"
    scenario = "thesis"                  # shipped scenario, or a path relative to this file
    controllers = ["pid", "flatness"]    # simulated side by side in every run
    seed = 1                             # root of every draw and of every run's seed
    chunk_size = 2                       # runs per chunk (the unit of work and of resume)

    [base]                               # dotted keys set for every run
    duration = 1.5

    [[studies]]
    name = "epsilon"
    set = { "control.pid_filter" = 80.0 }          # fixed for this study
    [[studies.vary]]
    key = "control.epsilon"
    values = [0.01, 0.02]                          # grid; or range = [lo, hi] with draws = N

One run is one :func:`flatsim.simulate.run` of the scenario so built, with every compared
controller as a copy of the team inside that one vectorised simulation. Runs are grouped
into chunks; a chunk runs in process, on local worker processes (``workers``) or as one
task on a ``dask.distributed`` cluster, and is written to ``OUT/chunks/`` when done, so a
sweep that was interrupted resumes without redoing finished chunks. Results are the same
for the same seeds whatever the backend: every value and seed is fixed when the sweep is
expanded, before anything runs.

A run that raises, or whose state goes non-finite or beyond ``diverged_above``, is
recorded (``status`` ``failed`` or ``diverged`` with its ``reason``) and the sweep goes on.

Outputs in ``OUT``: ``results.csv`` and ``results.parquet`` (one row per run, controller
and robot: parameters and metrics), ``figures/STUDY.png`` (metric against the varied
parameter per controller, with spread), ``SUMMARY.md`` and ``sweep.json`` (timings).

Metric columns (:data:`METRICS`; m, s, N m): per robot ``position_error_*`` (against the
reference its controller tracked), ``shape_error_*`` (followers: distance from where its
``(l, phi)`` puts it about its leader's true pose, see :func:`shape_error`),
``distance_error_*`` and ``bearing_error_*`` (eq 27), ``torque_peak`` and
``saturated_time`` (torque plant); per team and controller, repeated on each robot's row,
``formation_error_*`` (the followers' largest ``position_error``),
``formation_shape_error_*`` (their largest ``shape_error``) and ``min_distance``.

Modules, in the order a sweep goes through them: :mod:`~flatsim.sweep.spec` (the validated
form and the column names), :mod:`~flatsim.sweep.parse` (``load``, ``from_mapping``),
:mod:`~flatsim.sweep.keys` (dotted keys), :mod:`~flatsim.sweep.expansion` (runs, seeds,
chunks), :mod:`~flatsim.sweep.execute` (one run -> rows; the executors),
:mod:`~flatsim.sweep.resume` (``run_sweep``), :mod:`~flatsim.sweep.progress`,
:mod:`~flatsim.sweep.table` (CSV, Parquet), :mod:`~flatsim.sweep.analysis` (worst follower,
tolerated ranges), :mod:`~flatsim.sweep.figures`, :mod:`~flatsim.sweep.summary` (Markdown)
and :mod:`~flatsim.sweep.command` (``cli``).
"""

from flatsim.sweep.analysis import (
    PER_ROBOT,
    Tolerance,
    by_value,
    compared,
    describe,
    num_text,
    numeric_vary,
    shown,
    spread,
    study_rows,
    tolerance,
    within,
    worst,
)
from flatsim.sweep.command import cli
from flatsim.sweep.execute import metric_rows, run_chunk, run_one, shape_error
from flatsim.sweep.expansion import Chunk, Run, chunks, expand, grid_points, random_points, run_seed, validate_run
from flatsim.sweep.figures import study_figure
from flatsim.sweep.keys import apply, apply_vary, parse_key, scale_key, set_key
from flatsim.sweep.parse import DEFAULT_MAX_RUNS, available, from_mapping, load, run_limit
from flatsim.sweep.progress import Progress
from flatsim.sweep.resume import Outcome, finished, run_sweep
from flatsim.sweep.spec import (
    DISTRIBUTIONS,
    FORMAT,
    ID_COLUMNS,
    METRICS,
    OPS,
    ROW_COLUMNS,
    Criterion,
    Study,
    Sweep,
    SweepError,
    Vary,
)
from flatsim.sweep.summary import (
    METRIC_LABELS,
    answers,
    head_to_head,
    metric_label,
    order_sentence,
    render_summary,
    study_table,
    write_report,
)
from flatsim.sweep.table import columns, parameter_names, read_csv, table_rows, to_csv, write_outputs, write_parquet

__all__ = [
    "DEFAULT_MAX_RUNS", "DISTRIBUTIONS", "FORMAT", "ID_COLUMNS", "METRICS", "METRIC_LABELS", "OPS", "PER_ROBOT",
    "ROW_COLUMNS", "Chunk", "Criterion", "Outcome", "Progress", "Run", "Study", "Sweep", "SweepError", "Tolerance",
    "Vary", "answers", "apply", "apply_vary", "available", "by_value", "chunks", "cli", "columns", "compared",
    "describe", "expand", "finished", "from_mapping", "grid_points", "head_to_head", "load", "metric_label",
    "metric_rows", "num_text", "numeric_vary", "order_sentence", "parameter_names", "parse_key", "random_points",
    "read_csv", "render_summary", "run_chunk", "run_limit", "run_one", "run_seed", "run_sweep", "scale_key",
    "set_key", "shape_error", "shown", "spread", "study_figure", "study_rows", "study_table", "table_rows", "to_csv",
    "tolerance", "validate_run", "within", "worst", "write_outputs", "write_parquet", "write_report",
]
