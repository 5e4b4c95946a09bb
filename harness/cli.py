"""The `hdtc` command line (also `python -m hdtc`). Each subcommand parses its arguments, calls
the Python API (`hdtc.api`) and prints; `main` is the one error boundary.

Exit codes: 0 success; 1 problems found (`check`, `regress`: the count is printed); 2 bad input
(a file, value, argument, path or address that cannot be used); 3 a simulation stopped on an
FMU error (its results are written, marked incomplete), every point of a sweep or trial of an
optimisation failed, or no trial is feasible; 4 an
FMU file could not be built, validated or loaded; 5 an internal error (a bug: rerun with
--debug and report the traceback); 130 interrupted (SIGINT), 143 terminated (SIGTERM); 141 the
reader of stdout went away. Every failure is one line on stderr; `--debug` (or HDTC_DEBUG=1)
adds the traceback.
"""
import argparse
import json
import math
import os
import re
import sys
from collections import Counter
from pathlib import Path
from typing import List

from .core.errors import (
    EXIT_BROKEN_PIPE,
    EXIT_INPUT,
    EXIT_INTERNAL,
    EXIT_OK,
    EXIT_PROBLEMS,
    EXIT_SIMULATION,
    HdtcError,
    InputError,
    StandardOutput,
    describe_os_error,
    one_line,
)

DEFAULT_OUT = "out"
SCHEMES = ("interface-jacobian", "gauss-seidel", "jacobi", "iterative")  # = scenarios.scenario.SCHEMES (tested)


class _Version(argparse.Action):
    """--version, looked up only when asked for (importlib.metadata costs a noticeable start-up)."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser_, namespace, values, option_string=None):
        from .core.project import version

        print(f"hdtc-fmu {version()}")
        parser_.exit()


NEGATIVE_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


class Parser(argparse.ArgumentParser):
    """argparse with its errors on one line (and exit code 2) instead of usage text, and negative
    numbers in exponent form (`--tolerance -1e-5`) read as values, as `-0.5` is: argparse's own
    pattern knows only `-5` and `-.5`, so the value would be taken for an option and reported as
    missing, hiding the range check's message."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBER

    def error(self, message):
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


# -- output -----------------------------------------------------------------------------------------
def _finite(value):
    """JSON has no NaN or infinity: those become null (NumPy scalars become Python numbers)."""
    if hasattr(value, "item") and not isinstance(value, (list, dict)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def _print_json(value) -> None:
    print(json.dumps(_finite(value), indent=2, allow_nan=False))


def _log(message: str) -> None:
    print(message, file=sys.stderr)


def _metrics_lines(run, folder) -> List[str]:
    from hdtc_physics.outputs import shown_metrics

    from .core.tables import format_value

    state = "complete" if run.complete else f"INCOMPLETE: {run.error}"
    lines = [f"{run.name} [{run.solver}] {state}; {run.simulated_time:.2f} s simulated in "
             f"{run.wall_time:.2f} s; results in {folder}"]
    for quantity in shown_metrics(bool(run.shifts)):
        lines.append(f"    {quantity.label:<20} {format_value(run.metrics.get(quantity.name), 6):>12} {quantity.unit}")
    for shift in run.shifts:
        lines.append(f"    shift {shift['from']}->{shift['to']} at {shift['time']:.2f} s, {shift['vehicle_speed'] * 3.6:.1f} "
                     f"km/h, {shift['duration']:.3f} s, clutch heat {shift['clutch_heat'] / 1000.0:.1f} kJ")
    for event in run.lockups:
        lines.append(f"    lock-up {'stuck' if event['event'] == 'lock' else 'released'} at {event['time']:.3f} s")
    if run.lockups or run.metrics.get("locked_time_share"):
        lines.append(f"    locked {100.0 * run.metrics['locked_time_share']:.1f} % of the run")
    return lines


# -- commands ---------------------------------------------------------------------------------------
def command_build(args) -> int:
    from . import api

    api.build(args.out, container=args.container, validate=not args.no_validate, log=_log)
    return EXIT_OK


def _solve_all(args, solve, solver: str, **overrides) -> int:
    from .core.files import check_output_folder, inside
    from .studies.regression import load_unique

    check_output_folder(args.out)
    scenarios = load_unique(args.scenario, **overrides)
    folders = [inside(Path(args.out), scenario.name, solver) for scenario in scenarios]
    entries, lines, failed = [], [], []
    for scenario, folder in zip(scenarios, folders):
        run = solve(scenario)
        run.save(folder, plots=not args.no_plots)
        _warn(args, run)
        entries.append(run.summary())
        lines += _metrics_lines(run, folder)
        if not run.complete:
            failed.append(run)
    if args.json:
        _print_json(entries)
    else:
        print("\n".join(lines))
    return _incomplete(args, failed)


WARNINGS_SHOWN = 5  # per run on stderr; report.md and metrics.json keep them all


def _warn(args, run) -> None:
    """The run's warnings, one line each on stderr (also with --json, whose stdout stays JSON)."""
    distinct = list(dict.fromkeys(run.warnings))
    for warning in distinct[:WARNINGS_SHOWN]:
        _log(f"hdtc {args.command}: warning: {run.name} [{run.solver}]: {one_line(warning)}")
    if len(distinct) > WARNINGS_SHOWN:
        _log(f"hdtc {args.command}: warning: {run.name} [{run.solver}]: {len(distinct) - WARNINGS_SHOWN} more "
             "warning(s) in its report.md")


def _incomplete(args, failed) -> int:
    """Exit code 3 and one line on stderr if runs stopped on an error (their results are written)."""
    if not failed:
        return EXIT_OK
    first = failed[0]
    others = f" (and {len(failed) - 1} more run(s))" if len(failed) > 1 else ""
    _log(f"hdtc {args.command}: simulation error: {first.name} [{first.solver}]: {one_line(first.error)}{others}; "
         "its results are written, marked incomplete")
    return EXIT_SIMULATION


def _coupling_overrides(args) -> dict:
    """The coupling the command line asks for (--scheme, --step, --tolerance), as scenario overrides."""
    options = (("scheme", getattr(args, "scheme", None)), ("communication_step", args.step),
               ("tolerance", args.tolerance))
    return {key: value for key, value in options if value is not None}


def command_run(args) -> int:
    from . import api

    progress = not (args.quiet or args.json)
    return _solve_all(args, lambda s: api.cosimulate(s, progress=progress), "cosimulation", **_coupling_overrides(args))


def command_reference(args) -> int:
    from . import api

    progress = not (args.quiet or args.json)
    return _solve_all(args, lambda s: api.reference(s, progress=progress), "reference")


def command_paper(args) -> int:
    from . import api
    from .core.files import atomic_write, check_output_file, check_output_folder, inside
    from .studies.paper import comparison_json, comparison_markdown, comparison_text, records

    check_output_folder(args.out)
    if args.markdown:
        check_output_file(args.markdown, what="--markdown")
    quiet = args.quiet or args.json
    results = api.paper_cases(progress=not quiet, out=None if quiet else _log, **_coupling_overrides(args))
    for run in records(results):
        run.save(inside(Path(args.out), run.name, run.solver), plots=not args.no_plots)
    figures = []
    if not args.no_plots:
        from .studies.paper_plots import write_paper_figures

        figures = write_paper_figures(results, Path(args.out), {"ms": "m/s", "kmh": "km/h"}[args.speed_unit])
    if args.markdown:
        atomic_write(Path(args.markdown), (comparison_markdown(results) + "\n").encode())
    if args.json:
        _print_json(comparison_json(results))
    else:
        print(comparison_text(results))
        for figure in figures:
            print(f"figure {figure}")
        print(f"results and plots in {Path(args.out).resolve()}")
    return _incomplete(args, [run for run in records(results) if not run.complete])


def command_check(args) -> int:
    from . import api
    from .studies.checks import check_json, check_text

    results = api.check(args.scenario, data_only=args.data_only, **_coupling_overrides(args))
    if args.json:
        _print_json(check_json(results))
    else:
        print(check_text(results))
    problems = sum(len(r.problems) for r in results)
    if problems:
        bad = sum(not r.ok for r in results)
        _log(f"hdtc check: {problems} problem(s) in {bad} of {len(results)} scenario file(s)")
        return EXIT_PROBLEMS
    return EXIT_OK


def command_regress(args) -> int:
    from . import api
    from .core.files import atomic_write, check_output_file, check_output_folder
    from .studies.regression import failures, junit_xml, regression_json, regression_table

    files = api.scenario_files(args.scenario)
    if args.junit:
        check_output_file(args.junit, inputs=files, what="--junit")
    if args.out:
        check_output_folder(args.out)
    checks = api.regress(files, progress=not (args.quiet or args.json), results=args.out, plots=not args.no_plots,
                         **_coupling_overrides(args))
    if args.junit:
        atomic_write(Path(args.junit), junit_xml(checks))
    if args.json:
        _print_json(regression_json(checks))
    else:
        print(regression_table(checks))
    count = failures(checks)
    if count:
        _log(f"hdtc regress: {count} of {len(checks)} check(s) failed")
        return EXIT_PROBLEMS
    return EXIT_OK


def command_regen(args) -> int:
    from . import api

    api.regen(args.scenario, out=print)
    return EXIT_OK


def command_coupling_study(args) -> int:
    from . import api
    from .core.files import check_output_folder
    from .core.project import DOCS
    from .docs import regenerate
    from .studies.coupling_study import DEFAULT_STEPS, study_markdown, study_plot

    path = Path(args.scenario)
    out = check_output_folder(args.out)
    if args.locked:
        from .studies.locked_coupling import STEPS, locked_coupling_study, locked_study_markdown

        rows = locked_coupling_study(path, steps=args.steps or STEPS, out=_log)
        table, block = locked_study_markdown(rows), "locked-study"
    else:
        rows = api.coupling_study(path, steps=args.steps or DEFAULT_STEPS, repeats=args.repeats, out=_log)
        study_plot(rows, out / "coupling_study.png", f"{path.stem}: error against step")
        table, block = study_markdown(rows), "coupling-study"
    if out.resolve() == DOCS.resolve():
        regenerate(DOCS / "coupling.md", names=[block], contents={block: table})
    print(table)
    return EXIT_OK


def command_export(args) -> int:
    from . import api
    from .core.files import check_output_folder

    from .interop.export import host_coupling_note
    from .scenarios.scenario import load_scenario

    check_output_folder(args.out)
    scenario = load_scenario(args.scenario)
    note = host_coupling_note(scenario)
    for path in api.export(scenario, args.format, args.out, note=note):
        print(f"wrote {path}")
    print(note)
    return EXIT_OK


def command_sweep(args) -> int:
    from . import api
    from .core.files import check_output_folder

    check_output_folder(args.out)
    frame = api.sweep(args.sweep, args.out, solver=args.solver, scheduler=args.scheduler, workers=args.workers,
                      resume=args.resume, max_points=args.max_points, timeout=args.timeout,
                      progress=not (args.quiet or args.json), plots=not args.no_plots)
    attrs = frame.attrs
    failed = frame[frame["status"] != "ok"]
    if args.json:
        _print_json({"name": attrs["name"], "points": attrs["points"], "ran": attrs["ran"], "failed": attrs["failed"],
                     "files": attrs["files"],
                     "failures": [{"point": int(r["point"]), "error": r["error"]} for _, r in failed.iterrows()]})
    else:
        done = attrs["points"] - attrs["ran"]
        resumed = (f" ({attrs['ran']} run now, {done} done before and kept)" if done else "")
        print(f"{attrs['points']} point(s){resumed}, {attrs['failed']} failed; table in {attrs['files']['parquet']} "
              f"and {attrs['files']['table']}")
        for _, row in failed.head(10).iterrows():
            print(f"  point {int(row['point'])} failed: {row['error']}")
        for path in attrs["files"].get("plots", []):
            print(f"plot {path}")
    if attrs["points"] and attrs["failed"] == attrs["points"]:
        _log(f"hdtc sweep: error: every one of the {attrs['points']} point(s) failed: "
             f"{failure_reasons(list(failed['error']))}")
        return EXIT_SIMULATION
    return EXIT_OK


def failure_reasons(errors: List[str], shown: int = 3) -> str:
    """The distinct errors of failed points with their counts, the first failure's first:
    '2 × engine stalled; 1 × no solution' (beyond `shown` errors, how many others)."""
    counts = Counter(errors)  # in the order each error first occurs
    reasons = [f"{count} × {error}" for error, count in list(counts.items())[:shown]]
    if len(counts) > shown:
        reasons.append(f"{len(counts) - shown} other error(s)")
    return "; ".join(reasons)


def command_optimize(args) -> int:
    from . import api
    from .core.files import check_output_folder

    check_output_folder(args.out)
    summary = api.optimize(args.optimization, args.out, trials=args.trials, scheduler=args.scheduler,
                           workers=args.workers, resume=args.resume, timeout=args.timeout,
                           progress=not (args.quiet or args.json), plots=not args.no_plots)
    if args.json:
        _print_json(summary)
    else:
        print(optimize_report(summary))
    if summary["evaluations"] and summary["failed"] == summary["evaluations"]:
        _log(f"hdtc optimize: error: every one of the {summary['evaluations']} trial(s) failed: "
             f"{failure_reasons([failure['error'] for failure in summary['failures']])}")
        return EXIT_SIMULATION
    if summary["best"] is None:
        _log(f"hdtc optimize: error: none of the {summary['evaluations']} trial(s) meets the constraints "
             f"({'; '.join(summary['constraints'])})")
        return EXIT_SIMULATION
    return EXIT_OK


def optimize_report(summary: dict) -> str:
    """The optimum against the base scenario, as text."""
    from .studies.optimize import figure_unit

    lines = [f"{summary['evaluations']} trial(s), {summary['failed']} failed; objective {summary['objective']}"
             + (f"; constraints {', '.join(summary['constraints'])}" if summary["constraints"] else "")]
    best, base = summary["best"], summary["base"]
    if best is not None:
        lines.append(f"optimum (trial {best['trial']}): " + ", ".join(f"{k} = {v:.6g}" for k, v in best["parameters"].items())
                     + f"; objective {best['objective']:.6g}"
                     + (f" (base {base['objective']:.6g})" if base["objective"] is not None else ""))
        keys = sorted({*summary["objective"].replace("-", " ").replace("+", " ").split(),
                       *(c.split()[0] for c in summary["constraints"])} & set(best["figures"]))
        for key in keys:
            before = base["figures"].get(key)
            lines.append(f"  {key}: {best['figures'][key]:.6g} {figure_unit(key)}"
                         + (f" (base {before:.6g})" if before is not None else ""))
        lines.append(f"scenario of the optimum: {best['scenario']}")
    for key in ("table", "parquet"):
        lines.append(f"{key}: {summary['files'][key]}")
    lines += [f"plot {p}" for p in summary["files"].get("plots", [])]
    return "\n".join(lines)


def command_match(args) -> int:
    from . import api
    from .core.files import check_output_folder
    from .studies.matching import match_json, match_report, matching_chart

    check_output_folder(args.out)
    data, points = api.match(args.data, args.fraction, args.fuel)
    chart = matching_chart(data, Path(args.out) / "matching_chart.png")
    if args.json:
        _print_json({**match_json(data, points, args.fuel), "chart": str(chart)})
    else:
        print(match_report(data, points, args.fuel))
        print(f"matching chart: {chart}")
    return EXIT_OK


def command_j643(args) -> int:
    from . import api
    from .core.files import check_output_file

    check_output_file(args.out, inputs=[args.converter], what="--out")
    rows = api.j643(args.converter, args.out, diameter=args.diameter, density=args.density, unit=args.unit,
                    speed_ratio_step=args.speed_ratio_step)
    print(f"wrote {args.out} ({rows} rows)")
    return EXIT_OK


def command_shift_map(args) -> int:
    from . import api
    from .core.files import check_output_file

    check_output_file(args.out, inputs=[args.data], what="--out")
    plot = args.plot or str(Path(args.out).with_suffix(".png"))
    check_output_file(plot, inputs=[args.data, args.out], what="--plot")
    schedule = api.shift_map(args.data, args.out, gear_ratios=args.gear_ratios,
                             gear_efficiencies=args.gear_efficiencies, fuel_supplies=args.fuel,
                             downshift_fraction=args.downshift_fraction, plot=plot)
    lines = {"schedule": str(Path(args.out)), "plot": plot, "fuel_supply": list(schedule.fuel_supply),
             "upshift_kmh": [[round(v * 3.6, 4) for v in row] for row in schedule.upshift],
             "downshift_kmh": [[round(v * 3.6, 4) for v in row] for row in schedule.downshift]}
    if args.json:
        _print_json(lines)
        return EXIT_OK
    print("upshift speeds [km/h] at fuel supply " + ", ".join(f"{f:g}" for f in schedule.fuel_supply))
    for pair, row in enumerate(lines["upshift_kmh"], start=1):
        print(f"  {pair}->{pair + 1}: " + ", ".join(f"{v:.1f}" for v in row))
    print(f"wrote {args.out} and {plot}")
    return EXIT_OK


def command_libcosim(args) -> int:
    from . import api
    from .core.files import check_output_file

    check_output_file(args.out, inputs=[args.system], what="--out")
    print(f"wrote {api.libcosim(args.system, args.kind, args.step, args.stop, args.out)}")
    return EXIT_OK


def command_docs(args) -> int:
    from .docs import regenerate_all

    regenerate_all(args.block or None)
    return EXIT_OK


# -- arguments, declared per command ------------------------------------------------------------------
def _step_options(parser_):
    """--step (fixed communication steps) or --tolerance (adaptive ones) for the co-simulation."""
    from .core import arguments

    steps = parser_.add_mutually_exclusive_group()
    steps.add_argument("--step", type=arguments.STEP.parse,
                       help="fixed communication steps of this length [s], for parity with a fixed-step host "
                            "(checked as the scenario's own step is; default: error-controlled steps)")
    steps.add_argument("--tolerance", type=arguments.TOLERANCE.parse,
                       help="error-controlled communication steps under this relative tolerance (the default, "
                            "at the scenario's tolerance, 1e-4 unless it gives one; docs/coupling.md)")


def _outputs(parser_, plots=True):
    parser_.add_argument("--out", default=DEFAULT_OUT, help="results folder (default: %(default)s)")
    if plots:
        parser_.add_argument("--no-plots", action="store_true", help="do not draw the PNG plots")
    parser_.add_argument("--quiet", action="store_true", help="no progress output")
    parser_.add_argument("--json", action="store_true", help="print only JSON on stdout")


def _cluster_options(parser_):
    """Where a study's points run: an existing scheduler or a local cluster of so many workers."""
    from .core import arguments

    parser_.add_argument("--scheduler", help="address of an existing Dask scheduler, tcp://HOST:PORT "
                         "(default: a local cluster)")
    parser_.add_argument("--timeout", type=arguments.TIMEOUT.parse, default=None,
                         help="seconds to wait for the scheduler (default: 10)")
    parser_.add_argument("--workers", type=arguments.WORKERS.parse,
                         help="worker processes of the local cluster (default: one per core)")


def _build_arguments(build):
    from .core.project import BUILD_DIR, ROOT

    build.add_argument("--out", help=f"output folder (default: {BUILD_DIR.relative_to(ROOT)} of the project)")
    build.add_argument("--no-validate", action="store_true", help="skip fmpy validate and fmutool -check")
    build.add_argument("--container", action="store_true",
                       help="also build the container FMUs Powertrain.fmu (Engine and Vehicle) and "
                            "AutomaticPowertrain.fmu (with the ShiftControl), with fmpy's fmucontainer")


def _run_arguments(run):
    run.add_argument("scenario", nargs="+", help="scenario files (TOML)")
    run.add_argument("--scheme", choices=SCHEMES, help="override the coupling scheme (choices: %(choices)s)")
    _step_options(run)
    _outputs(run)


def _reference_arguments(reference):
    reference.add_argument("scenario", nargs="+", help="scenario files (TOML)")
    _outputs(reference)


def _paper_arguments(paper):
    _step_options(paper)
    _outputs(paper)
    paper.add_argument("--markdown", metavar="FILE", help="also write the comparison table as Markdown to FILE")
    paper.add_argument("--speed-unit", choices=["ms", "kmh"], default="ms",
                       help="speed axis of the D(v) figures: m/s or km/h (default: ms)")


def _check_arguments(check):
    check.add_argument("scenario", nargs="*", help="scenario files (default: every one under ./scenarios)")
    check.add_argument("--json", action="store_true", help="print the problems as JSON")
    check.add_argument("--data-only", action="store_true",
                       help="check the scenarios and their data files only, not the FMUs (fast: for an editor's loop)")
    _step_options(check)


def _regress_arguments(regress):
    regress.add_argument("scenario", nargs="*", help="scenario files (default: every one under ./scenarios)")
    regress.add_argument("--junit", metavar="FILE", help="also write a JUnit XML report (one test case per metric)")
    regress.add_argument("--json", action="store_true", help="print the comparisons as JSON")
    regress.add_argument("--quiet", action="store_true", help="no progress output")
    regress.add_argument("--out", help="also write each run's results folder under OUT (default: none)")
    regress.add_argument("--no-plots", action="store_true", help="with --out: do not draw the PNG plots")
    regress.add_argument("--scheme", choices=SCHEMES, help="override the coupling scheme (choices: %(choices)s)")
    _step_options(regress)


def _regen_arguments(regen):
    regen.add_argument("scenario", nargs="+", help="scenario files to rewrite (only their [expected] tables change)")


def _coupling_study_arguments(study):
    from .core import arguments

    study.add_argument("scenario", help="scenario file (e.g. scenarios/paper/fuel100_im1.5.toml)")
    study.add_argument("--steps", type=arguments.STUDY_STEP.parse, nargs="+",
                       help="communication steps to try [s] (default: 0.005 0.01 0.02 0.05 0.1 0.2 0.5; with --locked "
                            "0.025 0.05 0.1 0.2)")
    study.add_argument("--repeats", type=arguments.REPEATS.parse, default=3, help="runs per setting; the wall time is their median")
    study.add_argument("--locked", action="store_true",
                       help="the locked-mode study instead: a scenario that runs with the lock-up stuck, coupled with "
                            "and without the engine's inertia term, plainly, and with a heavy flywheel (r > 1)")
    study.add_argument("--out", default=DEFAULT_OUT,
                       help="folder for coupling_study.png (default: %(default)s; docs also updates docs/coupling.md)")


def _export_arguments(export):
    from .core import arguments

    export.add_argument("scenario", help="scenario file (TOML)")
    export.add_argument("--format", required=True, choices=arguments.FORMATS, help="system structure format")
    export.add_argument("--out", required=True, help="folder to write into")


def _sweep_arguments(sweep):
    from .core import arguments

    sweep.add_argument("sweep", help="sweep file (TOML)")
    sweep.add_argument("--solver", choices=arguments.SOLVERS, default="cosimulation",
                       help="how each point is solved (default: %(default)s)")
    _cluster_options(sweep)
    sweep.add_argument("--resume", action="store_true", help="keep the points already in the journal, run the rest")
    sweep.add_argument("--max-points", type=arguments.MAX_POINTS.parse,
                       help="allow a sweep of more points than the default limit (2000)")
    _outputs(sweep)
    sweep.set_defaults(out="out/sweeps")


def _optimize_arguments(optimize):
    from .core import arguments

    optimize.add_argument("optimization", help="optimisation file (TOML)")
    optimize.add_argument("--trials", type=arguments.TRIALS.parse,
                          help="evaluations in all, those of a resumed study included (default: the file's trials)")
    _cluster_options(optimize)
    optimize.add_argument("--resume", action="store_true",
                          help="continue the study in the journal: its trials are told again, the rest asked")
    _outputs(optimize)
    optimize.set_defaults(out="out/optimize")


def _match_arguments(match):
    from .core import arguments
    from .core.project import PAPER_DATA

    match.add_argument("--data", default=str(PAPER_DATA), help="hdtc-powertrain data file (default: the paper's)")
    match.add_argument("--fraction", type=arguments.SPEED_FRACTION.parse, nargs="+", default=[0.75, 0.8, 0.85],
                       help="target stall speeds as fractions of the max-power speed (default: %(default)s)")
    match.add_argument("--fuel", type=arguments.FUEL.parse, default=1.0, help="fuel supply of the stall point (default 1)")
    match.add_argument("--out", default=DEFAULT_OUT, help="folder for matching_chart.png (default: %(default)s)")
    match.add_argument("--json", action="store_true", help="print the matched ratios as JSON")


def _docs_arguments(docs):
    docs.add_argument("--block", action="append",
                      help=f"only this block (repeatable; default: all): {', '.join(DOC_BLOCKS)}")


def _j643_arguments(j643):
    from hdtc_physics.converter import CAPACITY_FACTOR_UNITS

    from .core import arguments

    j643.add_argument("converter", help="hdtc-converter file in lambda form")
    j643.add_argument("--out", required=True, help="J643 file to write (replaced only if the new one loads)")
    j643.add_argument("--unit", default="rpm/sqrt(N.m)", choices=CAPACITY_FACTOR_UNITS,
                      help="unit of the capacity factor K (default: %(default)s)")
    j643.add_argument("--diameter", type=arguments.DIAMETER.parse, required=True,
                      help=f"active diameter D of the tested converter, {arguments.DIAMETER.accepts}")
    j643.add_argument("--density", type=arguments.DENSITY.parse, required=True,
                      help=f"fluid density of the test, {arguments.DENSITY.accepts}")
    j643.add_argument("--speed-ratio-step", type=arguments.SPEED_RATIO_STEP.parse, default=0.05,
                      help=f"spacing of the rows, {arguments.SPEED_RATIO_STEP.accepts} (default 0.05)")


def _shift_map_arguments(shift_map):
    from .core import arguments

    shift_map.add_argument("data", help="hdtc-powertrain data file")
    shift_map.add_argument("--gear-ratios", type=arguments.GEAR_RATIO.parse, nargs="+",
                           help="ratio of each gear, gear 1 first (default: the data file's gearset)")
    shift_map.add_argument("--gear-efficiencies", type=arguments.GEAR_EFFICIENCY.parse, nargs="+",
                           help="efficiency of each gear (default: the data's planetary efficiency for all)")
    shift_map.add_argument("--fuel", type=arguments.FUEL.parse, nargs="+", default=[0.25, 0.5, 0.75, 1.0],
                           help="fuel supplies of the schedule's lines (default: %(default)s)")
    shift_map.add_argument("--downshift-fraction", type=arguments.DOWNSHIFT_FRACTION.parse, default=0.8,
                           help="downshift speed as a fraction of the upshift speed (default: %(default)s)")
    shift_map.add_argument("--out", required=True, help="schedule file to write (TOML; replaced only when whole)")
    shift_map.add_argument("--plot", help="PNG of every gear's D curve (default: --out with .png)")
    shift_map.add_argument("--json", action="store_true", help="print the schedule as JSON")


def _libcosim_arguments(libcosim):
    from .core import arguments

    libcosim.add_argument("system", help="folder of an OspSystemStructure.xml, or a .ssd/.ssp file")
    libcosim.add_argument("--kind", choices=arguments.FORMATS, required=True, help="system structure format")
    libcosim.add_argument("--step", type=arguments.LIBCOSIM_STEP.parse, required=True, help="communication step [s]")
    libcosim.add_argument("--stop", type=arguments.LIBCOSIM_STOP.parse, required=True, help="stop time [s]")
    libcosim.add_argument("--out", required=True, help="CSV file for the vehicle's trace")


# the generated blocks of the docs (`docs.GENERATORS`, whose import the parser does without)
DOC_BLOCKS = ("engine-variables", "vehicle-variables", "shift-control-variables", "paper-table", "road-test-table",
              "matched-table", "parameter-ranges", "lockup-table")

# (name, function, help, its arguments), in the order `hdtc --help` lists them
COMMANDS = (
    ("build", command_build, "build and validate the FMUs (Engine, Vehicle, ShiftControl) in build/fmus",
     _build_arguments),
    ("run", command_run, "co-simulate scenarios through the FMUs", _run_arguments),
    ("reference", command_reference, "solve scenarios with the monolithic reference only", _reference_arguments),
    ("paper", command_paper, "the six paper cases: co-simulation, reference and the paper's Table 5", _paper_arguments),
    ("check", command_check, "validate scenarios, data and FMUs without running", _check_arguments),
    ("regress", command_regress, "co-simulate scenarios and compare with their expected metrics", _regress_arguments),
    ("regen", command_regen, "regenerate scenarios' expected metrics with the monolithic reference", _regen_arguments),
    ("coupling-study", command_coupling_study, "metric error against communication step for each coupling scheme",
     _coupling_study_arguments),
    ("export", command_export, "write a scenario as an SSP or OSP system structure for other FMI tools",
     _export_arguments),
    ("sweep", command_sweep, "run a design-space sweep on Dask (docs/sweeps.md)", _sweep_arguments),
    ("optimize", command_optimize, "optimise a design with Optuna, evaluating on Dask (docs/optimize.md)",
     _optimize_arguments),
    ("match", command_match, "reducer ratio for a target stall speed (eq. 56) and the matching chart", _match_arguments),
    ("docs", command_docs, "regenerate the generated blocks of docs/*.md (variable tables, paper table)",
     _docs_arguments),
    ("j643", command_j643, "write a lambda-form converter characteristic as SAE J643 test data", _j643_arguments),
    ("shift-map", command_shift_map, "acceleration-optimal shift schedule from the crossings of the gears' D curves",
     _shift_map_arguments),
    ("libcosim", command_libcosim, "run an exported system structure in libcosim (docs/interop.md)",
     _libcosim_arguments),
)


def parser() -> argparse.ArgumentParser:
    """The `hdtc` parser: the options every command has, then each command's own (`COMMANDS`)."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show the traceback of a failure (also HDTC_DEBUG=1)")
    main = Parser(prog="hdtc", parents=[common], description="Vehicle performance with a hydrodynamic torque "
                  "converter: FMU build, co-simulation, reference, regression, studies.",
                  epilog=__doc__.split("\n\n", 1)[1], formatter_class=argparse.RawDescriptionHelpFormatter)
    main.add_argument("--version", action=_Version, help="print the version of hdtc-fmu and exit")
    sub = main.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=Parser)
    for name, function, help_text, declare in COMMANDS:
        command = sub.add_parser(name, parents=[common], help=help_text, description=help_text)
        command.set_defaults(func=function)
        declare(command)
    return main


def main(argv=None) -> int:
    from .core import interrupts

    interrupts.install()
    debug = os.environ.get("HDTC_DEBUG", "") not in ("", "0")
    command = "hdtc"
    stdout = sys.stdout
    if stdout is None:  # started with stdout closed (`>&-`): the output goes nowhere
        stdout = sys.stdout = open(os.devnull, "w")
    sys.stdout = StandardOutput(stdout)
    try:
        try:
            arguments = parser().parse_args(argv)
        except SystemExit as done:  # --help, --version, or a usage error already printed
            return done.code if isinstance(done.code, int) else EXIT_INPUT
        debug = debug or getattr(arguments, "debug", False)
        command = f"hdtc {arguments.command}"
        try:
            os.getcwd()
        except FileNotFoundError:
            raise InputError("the current folder no longer exists (deleted while this shell was in it): "
                             "cd into an existing folder") from None
        code = arguments.func(arguments)
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        # the reader went away (`| head`): say nothing more, and keep Python from complaining at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except interrupts.Interrupted as signal_:
        print(f"{command}: {signal_}", file=sys.stderr)
        return signal_.exit_code
    except KeyboardInterrupt:  # a SIGINT that reached Python before our handler (or through a library)
        print(f"{command}: interrupted", file=sys.stderr)
        return 130
    except Exception as error:
        from hdtc_physics.data import DataError
        from hdtc_physics.equilibrium import NoEquilibriumError
        from hdtc_physics.parameters import ParameterError

        if debug:
            import traceback

            traceback.print_exc()
        if isinstance(error, HdtcError):
            kind, code = ("simulation error" if error.exit_code == EXIT_SIMULATION else "error"), error.exit_code
        elif isinstance(error, (DataError, ParameterError, NoEquilibriumError)):
            kind, code = "error", EXIT_INPUT
        elif isinstance(error, OSError):
            kind, code, error = "error", EXIT_INPUT, describe_os_error(error)
        elif isinstance(error, MemoryError):
            kind, code, error = "error", EXIT_INPUT, "out of memory"
        else:
            kind, code = "internal error", EXIT_INTERNAL
            error = f"{type(error).__name__}: {error} (a bug; rerun with --debug for the traceback and report it)"
        print(f"{command}: {kind}: {one_line(error)}", file=sys.stderr)
        return code
    finally:
        sys.stdout = stdout


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
