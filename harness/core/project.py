"""Where the project's own files are (the repository this package is installed from) and its version."""
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"
PAPER_DATA = ROOT / "data" / "paper" / "powertrain.toml"
DOCS = ROOT / "docs"
BUILD_DIR = ROOT / "build" / "fmus"


def version() -> str:
    from importlib import metadata

    try:
        return metadata.version("hdtc-fmu")
    except metadata.PackageNotFoundError:  # run from a source tree without installing
        return "0+unknown"


def licence() -> str:
    """The project's licence, as pyproject.toml declares it."""
    import tomllib

    try:
        return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["license"]
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return "see the project's repository"
