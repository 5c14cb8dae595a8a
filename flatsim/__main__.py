"""Command line: ``flatsim simulate --scenario thesis --out results/thesis`` (or ``python -m flatsim ...``).

Subcommands
-----------
simulate   run a scenario, write metrics.json, timeseries.npz, figures, formation.gif, REPORT.md
           (``--quick``: metrics.json and REPORT.md only)
compare    several result folders side by side in one Markdown report
animate    animate a result folder into a GIF (or MP4 with ffmpeg)
scenarios  list the shipped scenarios
check      compare the generated NumPy and CasADi maps on random inputs
sweep      run a sweep (grid or seeded random) of a scenario: table, plots, summary
cache      the compiled C backend's cache: ``info`` or ``clear``
export-c   self-contained C of a model's maps and one robot's tracking controller

Exit status: 0 done, 1 a failed check or an internal error, 2 bad input (one line on stderr
naming the field or flag; nothing written), 3 a run that diverged or ran out of resources
(one line; nothing overwritten), 130 interrupted (SIGINT or SIGTERM; temporary files removed,
the previous result kept). Every input is checked before the simulation starts; the result
directory is replaced as a whole (:mod:`flatsim.results`, :mod:`flatsim.io`).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
import warnings
from pathlib import Path
from types import FrameType
from typing import NoReturn

from flatsim import export_c

#: largest scenario file read (a scenario is a few kB; this stops ``/dev/zero`` and the like)
MAX_SCENARIO_BYTES = 1 << 20


class Diverged(Exception):
    """A run that diverged or ran out of resources: exit status 3."""


def _on_sigterm(signum: int, frame: FrameType | None) -> NoReturn:
    raise KeyboardInterrupt


def _check_scenario_arg(text: str) -> str:
    """``--scenario``: a shipped name, or a regular UTF-8 file of at most :data:`MAX_SCENARIO_BYTES`."""
    from flatsim import scenarios

    if text in scenarios.available():
        return text
    path = Path(text)
    if not path.exists():
        return text  # scenarios.load names the unknown scenario or the missing file
    if not path.is_file():
        raise ValueError(f"--scenario: {path} is not a regular file")
    if path.stat().st_size > MAX_SCENARIO_BYTES:
        raise ValueError(f"--scenario: {path} is {path.stat().st_size} bytes, more than a scenario file "
                         f"({MAX_SCENARIO_BYTES} bytes at most)")
    try:
        path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"--scenario: {path} is not UTF-8 text (byte {exc.start}); save it as UTF-8") from None
    except OSError as exc:
        raise ValueError(f"--scenario: cannot read {path}: {exc.strerror}") from None
    return text


def _simulate(args: argparse.Namespace) -> int:
    from flatsim import io, metrics, postprocess, report, results, scenarios, simulate

    workers = _workers(args.workers)  # checked, and the load read, before the run
    sc = scenarios.load(_check_scenario_arg(args.scenario))
    results.check_names(sc)
    args.out = args.out or f"results/{sc.name}"  # a checked name: a safe path component
    out = io.check_output_dir(args.out, "--out")
    others = report.load_results(args.compare, out, flag="--compare")
    with io.output_lock(out, "--out"):
        start = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:  # numerical warnings: one summary line below
            warnings.simplefilter("always", RuntimeWarning)
            try:
                result = simulate.run(sc, backend=args.backend)
            except (FloatingPointError, OverflowError, ZeroDivisionError) as exc:
                raise Diverged(f"{sc.name}: the run overflowed ({exc}); the step dt = {sc.dt} s is likely too "
                               "large for the gains, or a value is out of range; nothing written") from None
        line = results.divergence(result)
        if line is not None:
            raise Diverged(line + f"; {args.out} not touched")
        numeric = [w for w in caught if issubclass(w.category, RuntimeWarning)]
        result = postprocess.attach(result)  # + Table 4 at rest, torque plant
        elapsed = time.perf_counter() - start
        notices = [*result.metrics.get("warnings", []), *metrics.safety_warnings(result.metrics)]
        if numeric:
            notices.append(f"warning: {len(numeric)} numerical warnings during the run (first: {numeric[0].message})")
        notes = [f"Simulated in {elapsed:.2f} s ({args.backend} backend).", *notices]
        quick = args.quick
        saved = results.save(result, out, figures=not (quick or args.no_figures),
                             animation=not (quick or args.no_animation), timeseries=not quick, notes=notes,
                             compare=others, flag="--out", workers=workers)
    for w in notices:
        print(w, file=sys.stderr)
    n_robots = len(result.metrics["controllers"].get(result.primary, {}))
    print(f"{sc.name}, {result.primary} control, {n_robots} robots; worst tracking:")
    print("\n".join(results.worst_robots(result.metrics, result.primary)))
    written = ["metrics.json", "REPORT.md", *(["timeseries.npz"] if "timeseries.npz" in saved.files else []),
               *(["formation.gif"] if "formation.gif" in saved.files else [])]
    phases = ", ".join(f"{name} {seconds:.1f} s" for name, seconds in
                       [("simulation", elapsed), *((k, saved.timings[k]) for k in PHASES if k in saved.timings)])
    print(f"wrote {args.out}: {', '.join(written)} and {len(saved.figures)} figures in "
          f"{time.perf_counter() - start:.1f} s ({phases})")
    return 0


#: the phases of ``flatsim simulate`` after the simulation, as :func:`flatsim.results.save` times them
PHASES = ("timeseries", "animation", "figures", "report")


def _workers(value: int | None) -> int:
    """``--workers``: figure worker processes (default: :func:`flatsim.plots.default_workers`)."""
    if value is None:
        from flatsim.plots import default_workers

        return default_workers()
    if value < 0:
        raise ValueError(f"--workers: a number of processes >= 0, got {value}")
    return value


def _compare(args: argparse.Namespace) -> int:
    from flatsim import io, report

    out = io.check_path(args.out, "--out", directory=False)
    entries = report.load_results(args.dirs, out.parent)
    with io.output_lock(out, "--out"):
        io.write_text(out, report.comparison(entries, out.parent))
    print(f"wrote {args.out}")
    return 0


def _animate(args: argparse.Namespace) -> int:
    from flatsim import io
    from flatsim.animate import animate

    result_dir = Path(args.result_dir)
    out = Path(args.out) if args.out else result_dir / "formation.gif"
    if out.suffix not in (".gif", ".mp4"):
        raise ValueError(f"--out: expected a .gif or .mp4 file name, got {out.name!r}")
    out = io.check_path(out, "--out", directory=False)
    # writing into a result folder: take that folder's lock (a simulate may be replacing it)
    lock = result_dir if out.parent == result_dir.resolve() else out
    with io.output_lock(lock, "--out"):
        path = animate(result_dir, out, args.controller, args.frames)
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
    from flatsim import io, sweep

    out = io.check_path(args.out, "--out", directory=True)
    if args.report:
        io.check_path(args.report, "--report", directory=False)
    with io.output_lock(out, "--out"):
        return sweep.cli(args)


def _cache(args: argparse.Namespace) -> int:
    try:
        from flatsim.compiled import cache_info, clear_cache
    except ImportError:
        print("error: cache: this flatsim has no cache management (flatsim.compiled.clear_cache/cache_info)",
              file=sys.stderr)
        return 1
    if args.action == "clear":
        print(f"removed {clear_cache()} files from the compile cache")
    else:
        for key, value in cache_info().items():
            print(f"{key}: {value}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``flatsim`` (every subcommand shows its defaults in ``--help``)."""
    from flatsim import __version__

    fmt = argparse.ArgumentDefaultsHelpFormatter
    parser = argparse.ArgumentParser(prog="flatsim", description="flatness-based team simulation", formatter_class=fmt)
    parser.add_argument("--version", action="version", version=f"flatsim {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("simulate", help="run a scenario", formatter_class=fmt,
                       description="Run a scenario and write its result folder (replaced as a whole).")
    p.add_argument("--scenario", default="thesis", help="shipped scenario name or path to a TOML file")
    p.add_argument("--out", default=None, help="result folder, new or written by flatsim (default: results/SCENARIO)")
    p.add_argument("--backend", choices=("casadi", "numpy"), default="casadi", help="simulation backend")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--no-animation", action="store_true", help="skip formation.gif")
    p.add_argument("--quick", action="store_true",
                   help="metrics.json and REPORT.md only: no figures, no formation.gif, no timeseries.npz")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="figure worker processes besides this one (0: draw here; default: one per idle core "
                        "beyond the first, by the load average)")
    p.add_argument("--compare", nargs="*", default=[], metavar="DIR",
                   help="result folders to show side by side in REPORT.md")
    p.set_defaults(func=_simulate)
    p = sub.add_parser("compare", help="several result folders side by side in one report", formatter_class=fmt)
    p.add_argument("dirs", nargs="+", metavar="DIR", help="result folders written by `flatsim simulate`")
    p.add_argument("--out", required=True, help="Markdown report to write (torque-plant figures beside it)")
    p.set_defaults(func=_compare)
    p = sub.add_parser("animate", help="animate a result folder", formatter_class=fmt)
    p.add_argument("result_dir", help="folder written by simulate")
    p.add_argument("--out", default=None, help="output .gif (or .mp4 with ffmpeg); default RESULT_DIR/formation.gif")
    p.add_argument("--controller", default=None, help="controller to show (default: the primary one)")
    p.add_argument("--frames", type=int, default=None,
                   help="number of frames (default: 10 per second at the smallest whole speed-up of real time that "
                        "plays the run in at most 8 s)")
    p.set_defaults(func=_animate)
    p = sub.add_parser("scenarios", help="list shipped scenarios", formatter_class=fmt)
    p.set_defaults(func=_scenarios)
    p = sub.add_parser("check", help="generated NumPy against generated CasADi on random inputs", formatter_class=fmt)
    p.add_argument("--samples", type=int, default=50, help="random inputs per map")
    p.add_argument("--seed", type=int, default=0, help="random seed")
    p.set_defaults(func=_check)
    p = sub.add_parser("sweep", help="run a sweep: in process, on --workers N processes or on --dask ADDRESS|local",
                       formatter_class=fmt)
    p.add_argument("sweep_file", help="sweep TOML file, or the name of a shipped sweep")
    p.add_argument("--out", required=True, help="output folder (re-running it resumes finished chunks)")
    p.add_argument("--workers", type=int, default=0, help="local worker processes (0: in process)")
    p.add_argument("--dask", default=None, metavar="ADDRESS", help="dask.distributed scheduler, or 'local'")
    p.add_argument("--chunk-size", type=int, default=None, help="runs per chunk (default: from the sweep file)")
    p.add_argument("--max-chunks", type=int, default=None, help="stop after this many new chunks (resume later)")
    p.add_argument("--report", default=None, help="also write the Markdown summary here, figures beside it")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=_sweep)
    p = sub.add_parser("cache", help="the compiled C backend's cache", formatter_class=fmt)
    p.add_argument("action", choices=("info", "clear"), help="show the cache's location and size, or empty it")
    p.set_defaults(func=_cache)
    export_c.register(sub, fmt)  # issue 16 item 4: `flatsim export-c` (flatsim/export_c.py)
    return parser


def main(argv: list[str] | None = None) -> int:
    """``flatsim SUBCOMMAND ...``: the exit status (0; 1 failed check or internal error; 2 bad input; 3 diverged or
    out of resources; 130 interrupted)."""
    args = build_parser().parse_args(argv)
    os.environ.setdefault("MPLBACKEND", "Agg")  # files only, no window (a user's MPLBACKEND wins)
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return int(args.func(args))
    except KeyboardInterrupt:
        where = f"; {args.out} keeps its previous content" if getattr(args, "out", None) else ""
        print(f"flatsim {args.command}: interrupted, temporary files removed{where}", file=sys.stderr)
        return 130
    except ValueError as exc:  # flatsim.scenarios.ScenarioError and every other input error
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except RecursionError:
        print("error: the input is nested too deeply", file=sys.stderr)
        return 2
    except (Diverged, MemoryError) as exc:
        text = _one_line(exc) if isinstance(exc, Diverged) else "out of memory (reduce the team, duration or dt)"
        print(f"error: {text}", file=sys.stderr)
        return 3
    except Exception as exc:  # noqa: BLE001 -- one line instead of a traceback; FLATSIM_TRACEBACK=1 shows it
        if isinstance(exc, _run_errors()):  # diverged, or the resources are not there
            print(f"error: {_one_line(exc)}", file=sys.stderr)
            return 3
        if os.environ.get("FLATSIM_TRACEBACK"):
            raise
        print(f"error: internal error ({type(exc).__name__}: {_one_line(exc)}); set FLATSIM_TRACEBACK=1 for "
              "the traceback and report it", file=sys.stderr)
        return 1
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run_errors() -> tuple[type[Exception], ...]:
    """Errors of a run that could not complete (exit 3), imported only when one is raised."""
    from flatsim.compiled import CompileError
    from flatsim.schema import ResourceError
    from flatsim.simulate import DivergenceError

    return DivergenceError, ResourceError, CompileError


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())[:2000]


if __name__ == "__main__":
    sys.exit(main())
