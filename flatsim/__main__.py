"""Command line: ``python -m flatsim simulate --scenario thesis --out results``.

Subcommands
-----------
simulate   run a scenario, write metrics.json, timeseries.npz, figures, formation.gif, REPORT.md
animate    animate a result folder into a GIF (or MP4 with ffmpeg)
scenarios  list the shipped scenarios
check      compare the generated NumPy and CasADi maps on random inputs
sweep      run a sweep (grid or seeded random) of a scenario: table, plots, summary
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np


def save_timeseries(result, path: Path) -> None:
    """Compact time series: one ``.npz`` (float32 beyond 50 robots), written atomically."""
    from flatsim.io import write_atomic

    sc = result.scenario
    dtype = np.float32 if len(result.states[result.primary]) > 50 else np.float64
    arrays = {"time": result.time, "controllers": np.array(sc.controllers), "primary": np.array(result.primary),
              "robots": np.array(list(result.states[result.primary])), "scenario": np.array(sc.name),
              "plan": result.plan.eval(result.time, order=0)[:, 0]}
    for variant in sc.controllers:
        for robot, st in result.states[variant].items():
            arrays[f"{variant}/{robot}/state"] = st.astype(dtype)
            arrays[f"{variant}/{robot}/reference"] = result.references[variant][robot].astype(dtype)
            arrays[f"{variant}/{robot}/inputs"] = result.inputs[variant][robot].astype(dtype)
    write_atomic(path, lambda p: np.savez_compressed(p, **arrays))


def _simulate(args) -> int:
    from flatsim import metrics, plots, report, scenarios, simulate
    from flatsim.io import write_json, write_text

    sc = scenarios.load(args.scenario)  # validate before anything is written
    start = time.perf_counter()
    result = simulate.run(sc, backend=args.backend)
    elapsed = time.perf_counter() - start
    out = Path(args.out)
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
    if args.compare:
        text += _comparison(result.metrics, out, [Path(d) for d in args.compare])
    write_text(out / "REPORT.md", text)
    flat = result.metrics["controllers"].get(result.primary, {})
    for robot, m in flat.items():
        print(f"{sc.name} {result.primary} {robot}: max position error {m['position_error']['max']:.4g} m")
    print(f"wrote {out}/metrics.json, REPORT.md, timeseries.npz and {len(figures)} figures in "
          f"{time.perf_counter() - start:.1f} s")
    return 0


def _comparison(metrics: dict, out: Path, others: list[Path]) -> str:
    """A side-by-side section of this result and other result folders (``--compare``)."""
    import json

    from flatsim import corrected, scenarios

    entries = [(".", metrics)]
    for d in others:
        path = d / "metrics.json"
        if not path.exists():
            raise scenarios.ScenarioError(f"--compare: {path} does not exist (simulate that scenario first)")
        rel = os.path.relpath(d.resolve(), out.resolve())
        entries.append((Path(rel).as_posix(), json.loads(path.read_text())))
    text = corrected.side_by_side(entries).replace("# Results:", "## Side by side:", 1)
    for _, m in entries[1:]:
        name = f"{m.get('scenario', 'scenario')}_torque_plant.png"
        if corrected.torque_figure(m, out / name):
            text += f"\n### {m.get('scenario')}: leader on the torque plant\n\n![torque plant]({name})\n"
    return "\n" + text


def _animate(args) -> int:
    from flatsim.animate import animate

    path = animate(Path(args.result_dir), Path(args.out), args.controller, args.frames)
    print(f"wrote {path}")
    return 0


def _scenarios(args) -> int:
    from flatsim import scenarios

    print("\n".join(scenarios.available()))
    return 0


def _check(args) -> int:
    from flatsim.checks import numpy_vs_casadi

    worst = numpy_vs_casadi(samples=args.samples, seed=args.seed)
    for name, err in worst.items():
        print(f"{name}: max relative difference {err:.2e}")
    bad = [n for n, e in worst.items() if not e <= 1e-12]
    if bad:
        print(f"check: {', '.join(bad)} disagree beyond 1e-12", file=sys.stderr)
        return 1
    return 0


def _sweep(args) -> int:
    from flatsim import sweep

    return sweep.cli(args)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m flatsim", description="flatness-based team simulation")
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
    from flatsim.scenarios import ScenarioError

    try:
        return args.func(args)
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
