"""A simulated scenario on disk: what ``flatsim simulate`` writes, and ``Result.save(dir)`` too.

:func:`save` writes ``metrics.json`` (with a ``units`` table), ``timeseries.npz``,
``REPORT.md``, the figures of :func:`flatsim.plots.all_figures` and optionally
``formation.gif``, all into a sibling temporary directory that then replaces the result
directory as a whole (:func:`flatsim.io.staged_directory`): a reader sees the old result or
the new one, never a mix, and a failed or interrupted save leaves the old one untouched.

Before anything is written, :func:`check` refuses a result that cannot be saved faithfully:
robot or scenario names that are not safe file and archive-member names
(:func:`flatsim.io.check_name`) and non-finite states (:func:`divergence`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from flatsim.io import check_name, staged_directory, write_atomic, write_json, write_text

if TYPE_CHECKING:
    from flatsim.scenarios import Scenario
    from flatsim.simulate import Result

__all__ = ["RUNAWAY", "UNITS", "Saved", "check", "check_names", "divergence", "save", "save_timeseries",
           "timeseries_arrays", "worst_robots"]

#: units of the quantities in ``metrics.json`` (stored there as ``metrics["units"]``); keys are
#: the last path component, or ``table.key`` where a name alone would be ambiguous
UNITS: dict[str, str] = {
    "position_error": "m", "distance_error": "m", "bearing_error": "rad",
    "settling_time": "s", "min / max / rms / final / initial": "unit of the error they summarise",
    "torque.max_abs": "N m", "torque.saturated_time": "s",
    "team.safety_radius": "m", "team.formation_error_max": "m", "team.formation_error_rms": "m",
    "team.min_distance": "m", "team.min_distance_time": "s", "team.first_below_safety_radius": "s",
    "corrected.plan.heading / requested_heading / heading_error": "rad", "corrected.plan.v": "m/s",
    "corrected.plan.v_dot": "m/s^2", "corrected.plan.omega": "rad/s", "corrected.leader_final_heading_error": "rad",
    "corrected.torque_level.runs.*_m / *_Nm / *_s / *_rad": "m / N m / s / rad (the key's suffix)",
    "time (timeseries.npz)": "s", "state (timeseries.npz)": "x m, y m, theta rad, v m/s",
    "reference (timeseries.npz)": "m", "inputs (timeseries.npz)": "v m/s, omega rad/s",
}

#: robots drawn in per-robot figures and listed in the stdout summary, see :mod:`flatsim.plots`
WORST_SHOWN = 5


@dataclass
class Saved:
    """What :func:`save` wrote: the directory and the file names in it."""

    directory: Path
    files: list[str] = field(default_factory=list)
    figures: list[tuple[str, str]] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)


#: a position (m) or speed (m/s) beyond this is a runaway run (an implementation choice: far beyond any
#: scenario of this toolkit, far below float overflow)
RUNAWAY = 1e6


def divergence(result: Result) -> str | None:
    """One line naming the first robot whose state is not finite or runs away (``None``: none does).

    Names the robot, the controller and the first recorded time at which a state is
    non-finite or beyond :data:`RUNAWAY` (m, m/s).
    """
    first: tuple[float, str, str] | None = None
    for variant in result.scenario.controllers:
        for robot, st in result.states[variant].items():
            with np.errstate(invalid="ignore"):
                bad = ~np.all(np.isfinite(st), axis=1) | np.any(np.abs(st[:, [0, 1, 3]]) > RUNAWAY, axis=1)
            if bad.any():
                t = float(result.time[int(np.argmax(bad))])
                if first is None or t < first[0]:
                    first = (t, variant, robot)
    if first is None:
        return None
    t, variant, robot = first
    return (f"{result.scenario.name}: {robot} under {variant} diverged (state non-finite or beyond {RUNAWAY:g} "
            f"at t = {t:.4g} s); the step dt = {result.scenario.dt} s is likely too large for the gains")


def check_names(scenario: Scenario) -> None:
    """``ValueError`` naming the field unless every robot, scenario and controller name is safe.

    Safe names (:func:`flatsim.io.check_name`) can be file names and ``.npz`` member names;
    checked before a simulation, so a bad name costs no run.
    """
    check_name(scenario.name, "scenario.name")
    for i, f in enumerate(scenario.followers):
        check_name(f.name, f"scenario.followers[{i}].name")
    for i, variant in enumerate(scenario.controllers):
        check_name(variant, f"scenario.controllers[{i}]")


def check(result: Result) -> None:
    """``ValueError`` naming the field if ``result`` cannot be saved: unsafe names, non-finite states."""
    check_names(result.scenario)
    line = divergence(result)
    if line is not None:
        raise ValueError(f"result: {line}; nothing written")


def timeseries_arrays(result: Result) -> dict[str, Any]:
    """The members of ``timeseries.npz`` (:func:`save_timeseries`) as a dict of arrays.

    ``time``, ``controllers``, ``primary``, ``robots``, ``scenario``, ``plan`` and
    ``<controller>/<robot>/{state, reference, inputs}`` (float32 beyond 50 robots); what
    :func:`flatsim.animate.write_animation` reads, so the animation written by :func:`save`
    is the one ``flatsim animate`` makes of the saved folder.
    """
    sc = result.scenario
    dtype = np.float32 if len(result.states[result.primary]) > 50 else np.float64
    arrays: dict[str, Any] = {
        "time": result.time, "controllers": np.array(sc.controllers), "primary": np.array(result.primary),
        "robots": np.array(list(result.states[result.primary])), "scenario": np.array(sc.name),
        "plan": result.plan.eval(result.time, order=0)[:, 0]}
    for variant in sc.controllers:
        for robot, st in result.states[variant].items():
            arrays[f"{variant}/{robot}/state"] = st.astype(dtype)
            arrays[f"{variant}/{robot}/reference"] = result.references[variant][robot].astype(dtype)
            arrays[f"{variant}/{robot}/inputs"] = result.inputs[variant][robot].astype(dtype)
    return arrays


def save_timeseries(result: Result, path: Path, arrays: dict[str, Any] | None = None) -> None:
    """Time series in one ``.npz`` (float32 beyond 50 robots), written atomically.

    Members: :func:`timeseries_arrays` (or ``arrays``, if already built); names are checked
    by :func:`check`. Stored uncompressed (``numpy.savez``): simulated float64 trajectories
    deflate by about 12 % only, and deflating them took 1-2 s of a thesis run.
    """
    members = timeseries_arrays(result) if arrays is None else arrays
    write_atomic(path, lambda p: np.savez(p, **members))


def worst_robots(metrics: dict[str, Any], controller: str, count: int = WORST_SHOWN) -> list[str]:
    """Lines of a small table: the ``count`` robots of ``controller`` with the largest max position error."""
    robots = metrics["controllers"].get(controller, {})
    ranked = sorted(robots.items(), key=lambda kv: -kv[1]["position_error"]["max"])

    def cell(m: dict[str, Any], key: str) -> str:
        if key not in m:
            return "-"
        return f"{max(abs(m[key]['min']), abs(m[key]['max'])):.4g}"

    width = max([5, *(len(r) for r, _ in ranked[:count])])
    lines = [f"  {'robot':<{width}}  max position error (m)  max |distance error| (m)  max |bearing error| (rad)"]
    for robot, m in ranked[:count]:
        lines.append(f"  {robot:<{width}}  {m['position_error']['max']:>22.4g}  {cell(m, 'distance_error'):>24}  "
                     f"{cell(m, 'bearing_error'):>25}")
    if len(ranked) > count:
        lines.append(f"  ... and {len(ranked) - count} more robots (metrics.json)")
    return lines


def save(result: Result, directory: str | Path, *, figures: bool = True, animation: bool = False,
         notes: Sequence[str] = (), compare: Sequence[tuple[str, dict[str, Any]]] = (),
         flag: str = "directory", timeseries: bool = True, workers: int = 0) -> Saved:
    """Write a simulated scenario into ``directory``, replacing it as a whole.

    Parameters
    ----------
    result : flatsim.simulate.Result
        A simulated scenario (with :func:`flatsim.postprocess.attach` for the Table 4 section).
    directory : str or Path
        The result directory; an existing one may hold only result files
        (:func:`flatsim.io.check_output_dir`) and is replaced, never merged.
    figures : bool
        Draw the figures (:func:`flatsim.plots.all_figures`).
    animation : bool
        Also write ``formation.gif`` (:func:`flatsim.animate.write_animation`).
    notes : sequence of str
        Lines of REPORT.md's Notes section.
    compare : sequence of (str, dict)
        ``[(link, metrics)]`` of other results (:func:`flatsim.report.load_results`, links
        relative to ``directory``) shown side by side in REPORT.md.
    flag : str
        The name of ``directory`` in error messages (the CLI passes ``--out``).
    timeseries : bool
        Write ``timeseries.npz`` (``flatsim simulate --quick`` does not: metrics and report only).
    workers : int
        Figure worker processes (:class:`flatsim.plots.FigureRun`), started first so that they
        draw while this process writes the time series and the animation; 0 draws every
        figure here. From a script, call with ``workers > 0`` under ``if __name__ == "__main__":``.

    Returns
    -------
    Saved
        The directory, the names of the files written and the wall seconds of each part
        (``timings``: ``timeseries``, ``animation``, ``report``, and ``figures`` from the start
        of the save to the last figure, as the workers draw while the rest is written).

    Raises
    ------
    ValueError
        Unsafe names, a diverged result, an unusable directory or one locked by another run;
        nothing is written.
    """
    import time

    from flatsim import report

    check(result)
    metrics = dict(result.metrics)
    metrics["units"] = UNITS
    saved = Saved(Path(directory))
    clock = time.perf_counter
    with staged_directory(directory, flag) as stage:
        saved.directory = stage.parent / Path(directory).resolve().name
        start = clock()
        run = None
        if figures:
            from flatsim.plots import FigureRun

            run = FigureRun(result, stage, workers)  # workers start drawing now
        try:
            lines = list(notes)
            arrays = timeseries_arrays(result) if timeseries or animation else None
            if timeseries:
                begin = clock()
                save_timeseries(result, stage / "timeseries.npz", arrays)
                saved.timings["timeseries"] = clock() - begin
            if animation:
                from flatsim.animate import write_animation

                begin = clock()
                write_animation(arrays or {}, stage / "formation.gif")
                saved.timings["animation"] = clock() - begin
                lines.append("Animation: [formation.gif](formation.gif).")
            if run is not None:
                saved.figures = run.finish()  # with the workers: whatever they have not started
                saved.timings["figures"] = clock() - start  # wall time from the pool's start
        finally:
            if run is not None:
                run.close()
        begin = clock()
        write_json(stage / "metrics.json", metrics)
        text = report.render(result, saved.figures, lines)
        if compare:
            text += "\n" + report.comparison([(".", result.metrics), *compare], stage,
                                             title="## Side by side: {names}", figures=figures)
        write_text(stage / "REPORT.md", text)
        saved.timings["report"] = clock() - begin
        saved.files = sorted(p.name for p in stage.iterdir())
    return saved
