"""Shared fixtures: the paper data set and models built from it."""
import pytest

from hdtc_physics.data import load_powertrain

from support import PAPER_DATA, build_paper_model, built_fmus


@pytest.fixture(scope="session")
def paper_data():
    return load_powertrain(PAPER_DATA)


@pytest.fixture(scope="session")
def model_im1():
    return build_paper_model(1.0)[0]


@pytest.fixture(scope="session")
def model_im15():
    return build_paper_model(1.5)[0]


@pytest.fixture(scope="session")
def fmus():
    """(Engine.fmu, Vehicle.fmu, ShiftControl.fmu) in build/fmus, up to date with the sources."""
    return built_fmus()
