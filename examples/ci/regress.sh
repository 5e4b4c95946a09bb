#!/usr/bin/env bash
# The scenario regression of a repository that keeps hdtc scenarios in ./scenarios: what both CI
# examples beside this file run (and what hdtc-fmu's own test suite runs on a copy).
#   usage: regress.sh [RESULTS_FOLDER]     (hdtc on PATH; default folder: results)
# Writes RESULTS_FOLDER/check.json, regress.json, junit.xml (one test case per scenario and
# metric) and runs/<scenario>/cosimulation/ (series, metrics.json, report.md, plots).
# Exits 0 when every metric is within its tolerance, 1 when one is not, 2-5 on other failures.
set -euo pipefail
results="${1:-results}"
mkdir -p "$results"
hdtc --version
hdtc check --json > "$results/check.json"
status=0
hdtc regress --quiet --junit "$results/junit.xml" --out "$results/runs" --json > "$results/regress.json" || status=$?
python3 - "$results/regress.json" <<'PY'
import json, sys
summary = json.load(open(sys.argv[1]))
print(f"{summary['total'] - summary['failures']} of {summary['total']} checks passed")
for check in summary["checks"]:
    if not check["passed"]:
        print(f"FAIL {check['scenario']} {check['metric']}: {check['message']}")
PY
exit "$status"
