"""Helpers shared by the tests (importable because pytest puts tests/ on sys.path)."""
import dataclasses
from pathlib import Path

from hdtc_physics.assembly import make_powertrain
from hdtc_physics.data import load_powertrain

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data" / "paper"
PAPER_DATA = DATA / "powertrain.toml"


def build_paper_model(planetary_ratio: float = 1.0, **overrides):
    """(Powertrain, PowertrainParameters) of the paper data with parameter overrides (SI)."""
    data = load_powertrain(PAPER_DATA)
    parameters = data.parameters.replaced({"planetary_ratio": planetary_ratio, **overrides}, "test")
    return make_powertrain(dataclasses.replace(data, parameters=parameters)), parameters


def relative_error(got: float, expected: float) -> float:
    return abs(got - expected) / abs(expected)
