import pytest

import remus_control as rc


@pytest.fixture(scope="session")
def vehicle():
    return rc.load_vehicle()


@pytest.fixture(scope="session")
def neutral(vehicle):
    return vehicle.replace(B=vehicle.W)
