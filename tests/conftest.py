import pytest


@pytest.fixture(scope="session")
def estimator_fmu(tmp_path_factory):
    """CollisionEstimator.fmu built from the working tree into a temporary folder."""
    from dobguard.build import build

    return build("CollisionEstimator", tmp_path_factory.mktemp("fmu"))


@pytest.fixture(scope="session")
def plant_fmu(tmp_path_factory):
    """BallScrewAxis.fmu built from the working tree into a temporary folder."""
    from dobguard.build import build

    return build("BallScrewAxis", tmp_path_factory.mktemp("fmu_plant"))
