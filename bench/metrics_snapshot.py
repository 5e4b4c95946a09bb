"""Every scenario's metrics, co-simulated at the defaults and by the reference, as one JSON file; or
the differences between two such files. For refactorings that must not change a result:

    .venv/bin/python bench/metrics_snapshot.py before.json          # on the old tree
    .venv/bin/python bench/metrics_snapshot.py after.json           # on the new one
    .venv/bin/python bench/metrics_snapshot.py --compare before.json after.json

`--compare` prints each figure that differs, with its relative difference, and exits 1 if any
does (0: identical, bit for bit, on this machine).
"""
import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "fmu_src"), str(ROOT)]

SCENARIOS = ("scenarios", "examples")
# every coupling scheme at fixed steps, on a paper case, a shifting and a lock-up scenario
SCHEME_RUNS = ("scenarios/paper/fuel100_im1.5.toml", "scenarios/automatic/two_speed.toml",
               "scenarios/automatic/four_speed_lockup.toml")
SCHEMES = ("gauss-seidel", "jacobi", "interface-jacobian", "iterative")


def snapshot() -> dict:
    """{scenario file: {"cosimulation": metrics, "reference": metrics}} for every scenario file."""
    import harness
    from harness.studies.regression import scenario_files

    from harness.scenarios.scenario import load_scenario

    def figures(run) -> dict:
        return {key: value for key, value in sorted(run.metrics.items()) if value is None or isinstance(value, (int, float))}

    found = {}
    for folder in SCENARIOS:
        for path in scenario_files(ROOT / folder):
            name = path.relative_to(ROOT).as_posix()
            runs = {"cosimulation": harness.cosimulate(path), "reference": harness.reference(path)}
            if name in SCHEME_RUNS:
                runs.update({f"cosimulation, {scheme} at 0.05 s": harness.cosimulate(
                    load_scenario(path, scheme=scheme, communication_step=0.05)) for scheme in SCHEMES})
            found[name] = {solver: figures(run) for solver, run in runs.items()}
            print(f"{name}: done", file=sys.stderr)
    return found


def differences(before: dict, after: dict) -> list:
    """Lines naming each scenario, solver and figure whose value differs (or is only on one side)."""
    lines = []
    for name in sorted(set(before) | set(after)):
        for solver in sorted(set(before.get(name, {})) | set(after.get(name, {}))):
            old, new = before.get(name, {}).get(solver, {}), after.get(name, {}).get(solver, {})
            for key in sorted(set(old) | set(new)):
                a, b = old.get(key, "missing"), new.get(key, "missing")
                if a == b:
                    continue
                if isinstance(a, float) and isinstance(b, float) and math.isfinite(a) and a != 0.0:
                    lines.append(f"{name} {solver} {key}: {a!r} -> {b!r} ({(b - a) / abs(a):+.2e})")
                else:
                    lines.append(f"{name} {solver} {key}: {a!r} -> {b!r}")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", help="the snapshot to write, or with --compare the two to compare")
    parser.add_argument("--compare", action="store_true", help="compare two snapshots")
    args = parser.parse_args(argv)
    if args.compare:
        if len(args.files) != 2:
            parser.error("--compare takes two snapshot files")
        before, after = (json.loads(Path(f).read_text()) for f in args.files)
        lines = differences(before, after)
        print("\n".join(lines) if lines else f"identical: {len(after)} scenarios, every solver and scheme, every figure")
        return 1 if lines else 0
    if len(args.files) != 1:
        parser.error("give one file to write the snapshot to")
    Path(args.files[0]).write_text(json.dumps(snapshot(), indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
