"""Flights from several threads of one process: the same trajectories as flown alone.

The compiled loops keep their work arrays (and a linear MPC's kept QP set-up) from one call to the
next, and ctypes lets other threads in while a call runs: before ``codegen.NATIVE_CALLS``, an MPC
design's manoeuvres flown from four threads at once failed with "a QP inside the autopilot".
"""

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import remus_control as rc

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("design", ["depth_mpc.toml", "heading_mpc.toml"])
def test_manoeuvres_flown_from_four_threads_are_those_flown_alone(design):
    path = ROOT / "designs" / design
    alone = rc.run_manoeuvre(path).trajectory
    with ThreadPoolExecutor(4) as pool:
        flown = list(pool.map(lambda _: rc.run_manoeuvre(path).trajectory, range(12)))
    assert all(np.array_equal(t.x, alone.x) and np.array_equal(t.t, alone.t) for t in flown)
