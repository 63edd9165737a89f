import pytest

import remus_control as rc
from remus_control.reproducibility import one_blas_thread

# the command line's BLAS thread count: the tests compute the bytes it prints, and no OpenBLAS threads spin
# beside the other xdist worker (each worker process reads this file and sets it for itself)
one_blas_thread()


@pytest.fixture(scope="session")
def vehicle():
    return rc.load_vehicle()


@pytest.fixture(scope="session")
def neutral(vehicle):
    return vehicle.replace(B=vehicle.W)
