"""Input files are read only when they are regular files of a sane size (``remus_control.inputs``).

A design, vehicle, scenario or JSON path naming ``/dev/zero``, a FIFO or a terminal blocked
the command for ever, or read without end while its memory grew (``read_bytes()``). Each case
runs the command in a subprocess with a timeout, so a regression fails instead of hanging CI.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from remus_control.errors import DesignError
from remus_control.inputs import MAX_INPUT_BYTES, NotRegularFileError, read_regular

ROOT = Path(__file__).resolve().parents[1]
HEADING_PID = (ROOT / "designs" / "heading_pid.toml").read_text()

pytestmark = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="FIFOs are POSIX")


def _cli(args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "remus_control", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,  # the bug blocked for ever: this is its failure, not a limit on the command
        stdin=subprocess.DEVNULL,
    )


def _design_with_vehicle(tmp_path, vehicle: str) -> str:
    lines = [f'vehicle = "{vehicle}"' if line.startswith("vehicle = ") else line for line in HEADING_PID.splitlines()]
    (tmp_path / "d.toml").write_text("\n".join(lines) + "\n")
    return "d.toml"


@pytest.mark.parametrize(
    "make, args, words",
    [
        (lambda t: os.mkfifo(t / "f.toml"), ["run", "f.toml"], "bad design (f.toml): is not a regular file"),
        (lambda t: os.symlink("/dev/zero", t / "z.toml"), ["run", "z.toml"], "bad design (z.toml): is not a regular file"),
        (lambda t: _design_with_vehicle(t, "/dev/zero"), ["run", "d.toml"], "key 'vehicle': /dev/zero: is not a regular file"),
        (lambda t: os.mkfifo(t / "v.toml"), ["trim", "--speed", "1.5", "--vehicle", "v.toml"], "(v.toml): is not a regular file"),
        (lambda t: os.mkfifo(t / "s.toml"), ["simulate", "s.toml"], "bad scenario file (s.toml): is not a regular file"),
    ],
    ids=["design-fifo", "design-dev-zero", "vehicle-key-dev-zero", "vehicle-fifo", "scenario-fifo"],
)
def test_a_path_that_is_not_a_regular_file_is_one_line(tmp_path, make, args, words):
    make(tmp_path)
    proc = _cli(args, tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], proc.stderr


def test_at_most_the_limit_is_read(tmp_path):
    """A file longer than the limit is refused after reading one byte past it, whatever size it claims."""
    f = tmp_path / "big.toml"
    f.write_bytes(b" " * 101)
    assert read_regular(f, limit=101) == b" " * 101
    with pytest.raises(NotRegularFileError, match="larger than 100 bytes"):
        read_regular(f, limit=100)
    assert MAX_INPUT_BYTES >= 16 * 1024 * 1024  # a 1000-run verify --json is a few MB
    from remus_control.inputs import read_toml

    with pytest.raises(DesignError, match=r"is larger than 67,108,864 bytes: not a design file"):
        with open(tmp_path / "huge.toml", "wb") as fh:
            fh.truncate(MAX_INPUT_BYTES + 1)  # sparse: no disk used
        read_toml(tmp_path / "huge.toml", DesignError, "design")


@pytest.mark.parametrize("kind", ["toml", "json"])
def test_values_nested_too_deeply_are_bad_input_not_a_bug(tmp_path, kind):
    """100,000 nested arrays parse by recursion: a RecursionError was reported as a bug in remus-control (exit 3)."""
    deep = "[" * 100_000 + "]" * 100_000
    if kind == "toml":
        (tmp_path / "d.toml").write_text(f"x = {deep}\n")
        args, words = ["run", "d.toml"], "bad design (d.toml): not a design file: its TOML is nested too deeply to parse"
    else:
        (tmp_path / "p.json").write_text(f'{{"a": {deep}}}')
        args = ["verify", str(ROOT / "designs" / "depth_lqr.toml"), "--point", "p.json"]
        words = "(p.json): not a worst-case JSON file: its JSON is nested too deeply to parse"
    proc = _cli(args, tmp_path)
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], proc.stderr[-2000:]
