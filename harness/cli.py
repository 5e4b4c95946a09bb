"""The `hdtc` command line (also `python -m harness`). Subcommands are library functions.

Exit codes: 0 success; 1 a check or regression found problems (`check`: their count,
`regress`: the number of failed metrics, both capped at 100); 2 bad input (a scenario, data
file or argument that cannot be used); 3 a simulation stopped on an FMU error (partial results
written, marked incomplete); 4 an FMU build or validation failed.
"""
import argparse
import json
import sys
from pathlib import Path
from typing import List

EXIT_OK, EXIT_PROBLEMS, EXIT_INPUT, EXIT_SIMULATION, EXIT_BUILD = 0, 1, 2, 3, 4
DEFAULT_OUT = Path("out")


def _scenarios(paths: List[str]):
    from .scenario import load_scenario

    return [load_scenario(path) for path in paths]


def _json_entry(record) -> dict:
    return record.summary()


def _emit(args, records, text_lines):
    if args.json:
        print(json.dumps([_json_entry(r) for r in records], indent=2))
    else:
        for line in text_lines:
            print(line)


def _metrics_lines(record, folder) -> List[str]:
    from .report import format_value
    from .results import METRIC_LABELS

    state = "complete" if record.complete else f"INCOMPLETE: {record.error}"
    lines = [f"{record.scenario.name} [{record.solver}] {state}; {record.simulated_time:.2f} s simulated in "
             f"{record.wall_time:.2f} s; results in {folder}"]
    for key, (label, unit) in METRIC_LABELS.items():
        lines.append(f"    {label:<20} {format_value(record.metrics.get(key), 6):>12} {unit}")
    return lines


def command_build(args) -> int:
    from .fmu_build import BuildError, build_all, build_container

    try:
        build_all(Path(args.out), validate=not args.no_validate, out=lambda m: print(m, file=sys.stderr))
        if args.container:
            print(f"built {build_container(Path(args.out))}", file=sys.stderr)
    except BuildError as error:
        print(f"hdtc build: FMU validation failed:\n{error}", file=sys.stderr)
        return EXIT_BUILD
    return EXIT_OK


def _run_records(args, solver_function, solver_name) -> int:
    from .results import write_outputs

    records, lines, failed = [], [], False
    for scenario in _scenarios(args.scenario):
        record = solver_function(scenario)
        folder = Path(args.out) / scenario.name / solver_name
        write_outputs(record, folder, plots=not args.no_plots)
        records.append(record)
        lines += _metrics_lines(record, folder)
        failed |= not record.complete
    _emit(args, records, lines)
    return EXIT_SIMULATION if failed else EXIT_OK


def command_run(args) -> int:
    from dataclasses import replace

    from .runs import cosimulate
    from .scenario import SCHEMES, ScenarioError

    if args.scheme and args.scheme not in SCHEMES:
        raise ScenarioError(f"--scheme {args.scheme}: must be one of {', '.join(SCHEMES)}")

    def run(scenario):
        if args.scheme or args.step:
            coupling = replace(scenario.coupling, scheme=args.scheme or scenario.coupling.scheme,
                               communication_step=args.step or scenario.coupling.communication_step)
            scenario = replace(scenario, coupling=coupling)
        return cosimulate(scenario, progress=not (args.quiet or args.json))

    return _run_records(args, run, "cosimulation")


def command_reference(args) -> int:
    from .runs import solve

    return _run_records(args, solve, "reference")


def command_paper(args) -> int:
    from .paper import comparison_json, comparison_markdown, comparison_text, output_folder, records, run_paper_cases
    from .results import atomic_write, write_outputs

    quiet = args.quiet or args.json
    results = run_paper_cases(progress=not quiet, out=None if quiet else (lambda m: print(m, file=sys.stderr)))
    for record in records(results):
        write_outputs(record, output_folder(Path(args.out), record), plots=not args.no_plots)
    if args.markdown:
        atomic_write(Path(args.markdown), (comparison_markdown(results) + "\n").encode())
    if args.json:
        print(json.dumps(comparison_json(results), indent=2))
    else:
        print(comparison_text(results))
        print(f"results and plots in {Path(args.out).resolve()}")
    incomplete = [r for r in records(results) if not r.complete]
    return EXIT_SIMULATION if incomplete else EXIT_OK


def command_check(args) -> int:
    from .checks import check_all

    problems = check_all([Path(p) for p in args.scenario] or None, out=print)
    return min(problems, 100) if problems else EXIT_OK


def command_regress(args) -> int:
    from .regression import all_scenario_files, regress

    files = [Path(p) for p in args.scenario] or all_scenario_files()
    failures = regress(files, progress=not args.quiet)
    return min(failures, 100)


def command_regen(args) -> int:
    from .regression import regenerate

    for path in args.scenario:
        regenerate(Path(path).resolve())
    return EXIT_OK


def command_j643(args) -> int:
    from hdtc_physics.data import format_j643_file, load_converter_characteristic

    from .results import atomic_write

    characteristic, _ = load_converter_characteristic(args.converter)
    count = int(characteristic.valid_speed_ratio / args.speed_ratio_step + 1e-9)
    ratios = [round(k * args.speed_ratio_step, 12) for k in range(count + 1)]
    source = (f"generated from {Path(args.converter).name} by `hdtc j643` "
              f"(D = {args.diameter:g} m, rho = {args.density:g} kg/m3)")
    text = format_j643_file(characteristic, ratios, unit=args.unit, test_diameter=args.diameter,
                            test_fluid_density=args.density, source=source)
    atomic_write(Path(args.out), text.encode())
    load_converter_characteristic(args.out)  # what was written must load
    print(f"wrote {args.out} ({len(ratios)} rows)")
    return EXIT_OK


def command_coupling_study(args) -> int:
    from .docs import DOCS, regenerate
    from .study import coupling_study, study_markdown, study_plot

    path = Path(args.scenario)
    rows = coupling_study(path, steps=args.steps, repeats=args.repeats, out=lambda m: print(m, file=sys.stderr))
    out = Path(args.out)
    study_plot(rows, out / "coupling_study.png", f"{path.stem}: error against step")
    table = study_markdown(rows)
    if out.resolve() == DOCS.resolve():
        regenerate(DOCS / "coupling.md", names=["coupling-study"], contents={"coupling-study": table})
    print(table)
    return EXIT_OK


def command_export(args) -> int:
    from .export import export
    from .scenario import load_scenario

    for path in export(load_scenario(args.scenario), args.format, Path(args.out)):
        print(f"wrote {path}")
    return EXIT_OK


def command_sweep(args) -> int:
    from .sweep import load_sweep, run_sweep
    from .sweep_plots import write_sweep_plots

    sweep = load_sweep(args.sweep)
    out = Path(args.out)
    rows = run_sweep(sweep, out, solver=args.solver, scheduler=args.scheduler, workers=args.workers,
                     resume=args.resume, progress=not args.quiet)
    failed = [r for r in rows if r["status"] != "ok"]
    print(f"{len(rows)} point(s), {len(failed)} failed; table in {out / (sweep.name + '.parquet')} and .csv")
    for row in failed[:10]:
        print(f"  point {row['point']} failed: {row['error']}")
    for path in write_sweep_plots(sweep, rows, out):
        print(f"plot {path}")
    return EXIT_OK


def command_match(args) -> int:
    from hdtc_physics.data import load_powertrain

    from .matching import match, match_report, matching_chart

    data = load_powertrain(args.data)
    print(match_report(data, match(data, args.fraction, args.fuel), args.fuel))
    chart = matching_chart(data, Path(args.out) / "matching_chart.png")
    print(f"matching chart: {chart}")
    return EXIT_OK


def command_docs(args) -> int:
    from .docs import regenerate_all

    regenerate_all(args.block or None)
    return EXIT_OK


def parser() -> argparse.ArgumentParser:
    main = argparse.ArgumentParser(prog="hdtc", description="Vehicle performance with a hydrodynamic torque "
                                   "converter: FMU build, co-simulation, reference, regression.",
                                   epilog=__doc__.split("\n\n", 1)[1])
    sub = main.add_subparsers(dest="command", required=True)

    build = sub.add_parser("build", help="build and validate build/fmus/Engine.fmu and Vehicle.fmu")
    from .fmu_build import BUILD_DIR

    build.add_argument("--out", default=str(BUILD_DIR), help="output folder (default: %(default)s)")
    build.add_argument("--no-validate", action="store_true", help="skip fmpy validate and fmutool -check")
    build.add_argument("--container", action="store_true",
                       help="also build Powertrain.fmu, both FMUs in one container FMU (fmucontainer)")
    build.set_defaults(func=command_build)

    def outputs(command, json_help=True):
        command.add_argument("--out", default=str(DEFAULT_OUT), help="results folder (default: %(default)s)")
        command.add_argument("--no-plots", action="store_true", help="do not draw the PNG plots")
        command.add_argument("--quiet", action="store_true", help="no progress bar")
        if json_help:
            command.add_argument("--json", action="store_true", help="print only JSON on stdout")

    run = sub.add_parser("run", help="co-simulate scenarios through the FMUs")
    run.add_argument("scenario", nargs="+")
    run.add_argument("--scheme", help="override the coupling scheme")
    run.add_argument("--step", type=float, help="override the communication step [s]")
    outputs(run)
    run.set_defaults(func=command_run)

    reference = sub.add_parser("reference", help="solve scenarios with the monolithic reference only")
    reference.add_argument("scenario", nargs="+")
    outputs(reference)
    reference.set_defaults(func=command_reference)

    paper = sub.add_parser("paper", help="the six paper cases: co-simulation, reference and the paper's Table 5")
    outputs(paper)
    paper.add_argument("--markdown", help="also write the comparison table as Markdown to this file")
    paper.set_defaults(func=command_paper)

    check = sub.add_parser("check", help="validate scenarios, data and FMUs without running")
    check.add_argument("scenario", nargs="*", help="scenario files (default: all under scenarios/)")
    check.set_defaults(func=command_check)

    regress = sub.add_parser("regress", help="co-simulate scenarios and compare with their expected metrics")
    regress.add_argument("scenario", nargs="*", help="scenario files (default: all under scenarios/)")
    regress.add_argument("--quiet", action="store_true", help="no progress bar")
    regress.set_defaults(func=command_regress)

    regen = sub.add_parser("regen", help="regenerate a scenario's expected metrics with the monolithic reference")
    regen.add_argument("scenario", nargs="+")
    regen.set_defaults(func=command_regen)

    study = sub.add_parser("coupling-study", help="metric error against communication step for each coupling scheme")
    study.add_argument("scenario", help="scenario file (e.g. scenarios/paper/fuel100_im1.5.toml)")
    study.add_argument("--steps", type=float, nargs="+", default=[0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5])
    study.add_argument("--repeats", type=int, default=3, help="runs per setting; the wall time is their median")
    study.add_argument("--out", default="docs",
                       help="folder for coupling_study.png (default docs: also updates the table in docs/coupling.md)")
    study.set_defaults(func=command_coupling_study)

    export = sub.add_parser("export", help="write a scenario as an SSP or OSP system structure for other FMI tools")
    export.add_argument("scenario")
    export.add_argument("--format", required=True, choices=["ssp", "osp"])
    export.add_argument("--out", required=True, help="folder to write into")
    export.set_defaults(func=command_export)

    sweep = sub.add_parser("sweep", help="run a design-space sweep on Dask (docs/sweeps.md)")
    sweep.add_argument("sweep", help="sweep file (TOML)")
    sweep.add_argument("--out", default="out/sweeps", help="folder for the result table and plots (default: %(default)s)")
    sweep.add_argument("--solver", choices=["cosimulation", "reference"], default="cosimulation")
    sweep.add_argument("--scheduler", help="address of an existing Dask scheduler (default: a local cluster)")
    sweep.add_argument("--workers", type=int, help="worker processes of the local cluster (default: one per core)")
    sweep.add_argument("--resume", action="store_true", help="keep the points already in the table, run the rest")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")
    sweep.set_defaults(func=command_sweep)

    match = sub.add_parser("match", help="reducer ratio for a target stall speed (eq. 56) and the matching chart")
    match.add_argument("--data", default=str(Path(__file__).resolve().parents[1] / "data" / "paper" / "powertrain.toml"))
    match.add_argument("--fraction", type=float, nargs="+", default=[0.75, 0.8, 0.85],
                       help="target stall speeds as fractions of the max-power speed (default: 0.75 0.8 0.85)")
    match.add_argument("--fuel", type=float, default=1.0, help="fuel supply of the stall point (default 1)")
    match.add_argument("--out", default="out", help="folder for matching_chart.png")
    match.set_defaults(func=command_match)

    docs = sub.add_parser("docs", help="regenerate the generated blocks of docs/*.md (variable tables, paper table)")
    docs.add_argument("--block", action="append", help="only this block (repeatable)")
    docs.set_defaults(func=command_docs)

    j643 = sub.add_parser("j643", help="write a lambda-form converter characteristic as SAE J643 test data")
    j643.add_argument("converter", help="hdtc-converter file in lambda form")
    j643.add_argument("--out", required=True, help="J643 file to write")
    j643.add_argument("--unit", default="rpm/sqrt(N.m)", choices=["rpm/sqrt(N.m)", "rad/s/sqrt(N.m)"])
    j643.add_argument("--diameter", type=float, required=True, help="active diameter D of the converter [m]")
    j643.add_argument("--density", type=float, required=True, help="fluid density [kg/m3]")
    j643.add_argument("--speed-ratio-step", type=float, default=0.05, help="spacing of the rows (default 0.05)")
    j643.set_defaults(func=command_j643)
    return main


def main(argv=None) -> int:
    from hdtc_physics.data import DataError
    from hdtc_physics.parameters import ParameterError

    from .fmus import SimulationError
    from .scenario import ScenarioError

    arguments = parser().parse_args(argv)
    try:
        return arguments.func(arguments)
    except (ScenarioError, DataError, ParameterError) as error:
        print(f"hdtc {arguments.command}: error: {error}", file=sys.stderr)
        return EXIT_INPUT
    except SimulationError as error:
        print(f"hdtc {arguments.command}: simulation error: {error}", file=sys.stderr)
        return EXIT_SIMULATION
    except KeyboardInterrupt:
        print(f"hdtc {arguments.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
