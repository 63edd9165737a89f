"""glibc keeps the memory a run frees (remus_control/allocator.py): repeated runs do not fault their arrays in again."""

import os
import subprocess
import sys

import pytest

from remus_control.allocator import glibc_allocator

glibc_only = pytest.mark.skipif(not glibc_allocator(), reason="the thresholds are glibc's")

# Five 60 s closed-loop runs of depth_lqr after one to warm up: the median of their minor page faults, and whether
# the thresholds are in force. Without them each run faulted in about 1,300 pages (its 2-3 MB arrays, freshly mapped).
# The median, not the mean: once, in a full clean-clone CI run, the five averaged 54 faults where they take 0.2-4
# (not reproduced alone, under a campaign's load, or with the CI's environment variables: a one-off in some run);
# the regression this guards against faults in every run, about 1,200 times.
FAULTS = """
import resource
from pathlib import Path
import remus_control
from remus_control.allocator import freed_memory_kept
from remus_control.closedloop import Reference, simulate_closed_loop
from remus_control.designs import load_design
d = load_design(Path({root!r}) / "designs/depth_lqr.toml")
ap, v = d.build(), d.vehicle()
ref = Reference(ap.trim.x[8] + 5.0, 0.5)
simulate_closed_loop(v, ap, ap.trim.x, 60.0, ref)
faults = []
for _ in range(5):
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    simulate_closed_loop(v, ap, ap.trim.x, 60.0, ref)
    faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0)
print(freed_memory_kept(), sorted(faults)[2])
"""


def _run(**env) -> tuple[str, float]:
    base = {k: v for k, v in os.environ.items() if not k.startswith("MALLOC_") and k != "GLIBC_TUNABLES"}
    code = FAULTS.format(root=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    out = subprocess.run([sys.executable, "-c", code], env=base | env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    kept, faults = out.stdout.split()
    return kept, float(faults)


@glibc_only
def test_repeated_runs_reuse_the_memory_the_last_one_freed():
    kept, faults = _run()
    assert kept == "True"
    assert faults < 50, f"{faults} page faults per run: the freed arrays were given back and faulted in again"


@glibc_only
def test_the_users_own_malloc_settings_are_left_alone():
    kept, faults = _run(MALLOC_TRIM_THRESHOLD_="1048576")
    assert kept == "False"
    assert (
        faults > 500
    )  # with the user's 1 MB trim threshold every run is faulted in again: the first test's bound tells the two apart
