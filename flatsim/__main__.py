"""Command line: ``flatsim simulate --scenario thesis --out results`` (or ``python -m flatsim ...``).

Subcommands
-----------
simulate   run a scenario, write metrics.json, timeseries.npz, figures, formation.gif, REPORT.md
compare    several result folders side by side in one Markdown report
animate    animate a result folder into a GIF (or MP4 with ffmpeg)
scenarios  list the shipped scenarios
check      compare the generated NumPy and CasADi maps on random inputs
sweep      run a sweep (grid or seeded random) of a scenario: table, plots, summary

Every error in the user's input is one line on stderr naming the field or flag, exit status 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from flatsim.simulate import Result


def save_timeseries(result: Result, path: Path) -> None:
    """Compact time series: one ``.npz`` (float32 beyond 50 robots), written atomically."""
    from flatsim.io import write_atomic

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
    write_atomic(path, lambda p: np.savez_compressed(p, **arrays))


def _simulate(args: argparse.Namespace) -> int:
    from flatsim import metrics, plots, postprocess, report, scenarios, simulate
    from flatsim.io import write_json, write_text

    sc = scenarios.load(args.scenario)  # validate before anything is written
    out = Path(args.out)
    others = report.load_results(args.compare, out, flag="--compare")
    start = time.perf_counter()
    result = postprocess.attach(simulate.run(sc, backend=args.backend))  # + Table 4 at rest, torque plant
    elapsed = time.perf_counter() - start
    figures = [] if args.no_figures else plots.all_figures(result, out)
    write_json(out / "metrics.json", result.metrics)
    save_timeseries(result, out / "timeseries.npz")
    if not args.no_animation:
        from flatsim.animate import animate

        animate(out, out / "formation.gif")
    warnings = metrics.safety_warnings(result.metrics)
    for line in warnings:
        print(line, file=sys.stderr)
    notes = [f"Simulated in {elapsed:.2f} s ({args.backend} backend).", *warnings]
    if not args.no_animation:
        notes.append("Animation: [formation.gif](formation.gif).")
    text = report.render(result, figures, notes)
    if others:
        text += "\n" + report.comparison([(".", result.metrics), *others], out, title="## Side by side: {names}")
    write_text(out / "REPORT.md", text)
    flat = result.metrics["controllers"].get(result.primary, {})
    for robot, m in flat.items():
        print(f"{sc.name} {result.primary} {robot}: max position error {m['position_error']['max']:.4g} m")
    print(f"wrote {out}/metrics.json, REPORT.md, timeseries.npz and {len(figures)} figures in "
          f"{time.perf_counter() - start:.1f} s")
    return 0


def _compare(args: argparse.Namespace) -> int:
    from flatsim import report
    from flatsim.io import write_text

    out = Path(args.out)
    write_text(out, report.comparison(report.load_results(args.dirs, out.parent), out.parent))
    print(f"wrote {out}")
    return 0


def _animate(args: argparse.Namespace) -> int:
    from flatsim.animate import animate

    path = animate(Path(args.result_dir), Path(args.out), args.controller, args.frames)
    print(f"wrote {path}")
    return 0


def _scenarios(args: argparse.Namespace) -> int:
    from flatsim import scenarios

    print("\n".join(scenarios.available()))
    return 0


def _check(args: argparse.Namespace) -> int:
    from flatsim.checks import numpy_vs_casadi

    worst = numpy_vs_casadi(samples=args.samples, seed=args.seed)
    for name, err in worst.items():
        print(f"{name}: max relative difference {err:.2e}")
    bad = [n for n, e in worst.items() if not e <= 1e-12]
    if bad:
        print(f"check: {', '.join(bad)} disagree beyond 1e-12", file=sys.stderr)
        return 1
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from flatsim import sweep

    return sweep.cli(args)


def main(argv: list[str] | None = None) -> int:
    """``flatsim SUBCOMMAND ...``: the exit status (0, 1 for a failed check, 2 for bad input)."""
    parser = argparse.ArgumentParser(prog="flatsim", description="flatness-based team simulation")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("simulate", help="run a scenario")
    p.add_argument("--scenario", default="thesis", help="shipped scenario name or path to a TOML file")
    p.add_argument("--out", default="results", help="output folder")
    p.add_argument("--backend", choices=("casadi", "numpy"), default="casadi")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-animation", action="store_true", help="skip formation.gif")
    p.add_argument("--compare", nargs="*", default=[], metavar="DIR",
                   help="result folders to show side by side in REPORT.md")
    p.set_defaults(func=_simulate)
    p = sub.add_parser("compare", help="several result folders side by side in one report")
    p.add_argument("dirs", nargs="+", metavar="DIR", help="result folders written by `flatsim simulate`")
    p.add_argument("--out", required=True, help="Markdown report to write (torque-plant figures beside it)")
    p.set_defaults(func=_compare)
    p = sub.add_parser("animate", help="animate a result folder")
    p.add_argument("result_dir", help="folder written by simulate")
    p.add_argument("--out", default="formation.gif", help="output .gif (or .mp4 with ffmpeg)")
    p.add_argument("--controller", default=None, help="controller to show (default: the primary one)")
    p.add_argument("--frames", type=int, default=100)
    p.set_defaults(func=_animate)
    p = sub.add_parser("scenarios", help="list shipped scenarios")
    p.set_defaults(func=_scenarios)
    p = sub.add_parser("check", help="generated NumPy against generated CasADi on random inputs")
    p.add_argument("--samples", type=int, default=50)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_check)
    p = sub.add_parser("sweep", help="run a sweep: in process, on --workers N processes or on --dask ADDRESS|local")
    p.add_argument("sweep_file", help="sweep TOML file, or the name of a shipped sweep")
    p.add_argument("--out", required=True, help="output folder (re-running it resumes finished chunks)")
    p.add_argument("--workers", type=int, default=0, help="local worker processes (default: in process)")
    p.add_argument("--dask", default=None, metavar="ADDRESS", help="dask.distributed scheduler, or 'local'")
    p.add_argument("--chunk-size", type=int, default=None, help="runs per chunk (default: from the sweep file)")
    p.add_argument("--max-chunks", type=int, default=None, help="stop after this many new chunks (resume later)")
    p.add_argument("--report", default=None, help="also write the Markdown summary here, figures beside it")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=_sweep)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:  # flatsim.scenarios.ScenarioError and every other input error
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
