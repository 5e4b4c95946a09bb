"""hdtc-fmu: vehicle performance with a hydrodynamic torque converter, as FMI 2.0 FMUs (docs/api.md).

The public API, imported on first use so that `import hdtc` and `hdtc --help` stay quick:

* `load_scenario(path, **overrides)`, `cosimulate(scenario_or_path, **options)`,
  `reference(scenario_or_path, **options)` → `Run` (`.metrics`, `.series`, `.complete`,
  `.plot_dynamic_factor(ax)`, `.save(folder)`, ...);
* `paper()`, `sweep(path, ...)` → pandas DataFrames; `optimize`, `regress`, `check`, `build`,
  `export`, `match`, `j643`, `shift_map`, `coupling_study`, `libcosim`: the command line's
  other commands;
* `errors`: the exceptions they raise (a bad argument: `ArgumentError`, a ValueError, or
  `ArgumentTypeError`, a TypeError).

Room by room (imports only go down the list): `core` (errors, files, signals, tables),
`fmu` (building and checking the FMU files), `scenarios`, `cosim` (FMU instances and the
master), `results` (runs, result files, plots), `interop` (SSP/OSP, libcosim), `studies`
(paper, regression, sweeps, matching), then `api`, `docs` and `cli`.
"""
from importlib import import_module

_API = ("load_scenario", "overridable", "scenario_files", "cosimulate", "reference", "paper", "paper_cases", "sweep",
        "optimize", "regress", "regen", "check", "build", "export", "match", "j643", "shift_map", "coupling_study",
        "libcosim")
_ELSEWHERE = {"Run": ".results.run", "Scenario": ".scenarios.scenario", "errors": ".core.errors"}
__all__ = list(_API) + list(_ELSEWHERE) + ["__version__"]


def __getattr__(name):
    if name in _API:
        return getattr(import_module(".api", __name__), name)
    if name == "errors":
        return import_module(".core.errors", __name__)
    if name in _ELSEWHERE:
        return getattr(import_module(_ELSEWHERE[name], __name__), name)
    if name == "__version__":
        return import_module(".core.project", __name__).version()
    raise AttributeError(f"module 'hdtc' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
