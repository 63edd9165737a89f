"""An output file the user names (``--json PATH``, ``linearize --out FILE``) is written where they meant.

``--json /dev/stdout`` renamed a temporary file onto ``/dev/stdout``: the device node's
symlink itself was replaced by a regular file in ``/dev`` (as root), and a FIFO or a link
the user named was replaced the same way. Now a symlink is kept and its file replaced
(atomically, as before), and a device, FIFO or socket is written through, as ``>`` does.
"""

import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from remus_control.cli import main

ROOT = Path(__file__).resolve().parents[1]
DEPTH_LQR = str(ROOT / "designs" / "depth_lqr.toml")

pytestmark = pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="FIFOs and /dev are POSIX")


def _linearize(out) -> int:
    return main(["linearize", "--speed", "1.5", "--format", "json", "--out", str(out)])


def test_a_symlink_is_kept_and_its_file_replaced(tmp_path, capsys):
    (tmp_path / "real.json").write_text("old\n")
    (tmp_path / "link.json").symlink_to("real.json")
    assert main(["verify", DEPTH_LQR, "--scenarios", "nominal", "--json", str(tmp_path / "link.json")]) == 0
    assert f"wrote {tmp_path / 'link.json'}" in capsys.readouterr().out
    assert (tmp_path / "link.json").is_symlink() and os.readlink(tmp_path / "link.json") == "real.json"
    assert json.loads((tmp_path / "real.json").read_text())["design"] == "depth_lqr"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link.json", "real.json"]  # no temporary file left


def test_a_dangling_symlink_makes_its_file(tmp_path, capsys):
    (tmp_path / "link.json").symlink_to("sub/new.json")
    assert _linearize(tmp_path / "link.json") == 0
    assert (tmp_path / "link.json").is_symlink() and "A" in json.loads((tmp_path / "sub" / "new.json").read_text())


def test_a_device_behind_a_link_is_written_through(tmp_path, capsys):
    """``/dev/null`` reached through a link in the user's folder: the link and the device stay what they were.

    (The link keeps the test's writes in its folder: the old code replaced the link, never /dev.)
    """
    (tmp_path / "null.json").symlink_to(os.devnull)
    assert _linearize(tmp_path / "null.json") == 0
    assert (tmp_path / "null.json").is_symlink() and not Path(os.devnull).is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["null.json"]


def test_a_fifo_is_written_through_to_its_reader(tmp_path, capsys):
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    got = {}
    reader = threading.Thread(target=lambda: got.update(text=fifo.read_text()), daemon=True)
    reader.start()
    assert _linearize(fifo) == 0
    reader.join(60)
    assert "A" in json.loads(got["text"]) and fifo.is_fifo()


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="Linux's /dev/full")
def test_a_full_device_is_one_line(tmp_path, capsys):
    (tmp_path / "full.json").symlink_to("/dev/full")
    assert _linearize(tmp_path / "full.json") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot write the file: No space left on device" in err[0]
    assert (tmp_path / "full.json").is_symlink()


def test_a_terminal_that_cannot_show_a_name_gets_escapes_not_a_failure(tmp_path):
    """An ASCII terminal and a folder named ``out_ä``: the run is written and said, with the letter escaped (exit 0).

    The command printed its work's line last, and the encoding error made it exit 2 after the files were written.
    """
    env = {**os.environ, "PYTHONIOENCODING": "ascii"}
    cmd = [sys.executable, "-m", "remus_control", "run", str(ROOT / "designs" / "heading_pid.toml"), "--out", "out_\u00e4"]
    r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, encoding="ascii", timeout=300)
    assert r.returncode == 0, r.stderr
    assert "wrote out_\\xe4/heading_pid/heading_pid.csv" in r.stdout
    assert (tmp_path / "out_\u00e4" / "heading_pid" / "heading_pid.csv").is_file()


def test_the_command_line_leaves_its_files_whole_when_it_exits_without_sweeping_the_heap(tmp_path):
    """``python -m remus_control`` (the script's :func:`~remus_control.cli.console_main`) freezes the collector before
    the interpreter's exit: a run's files, written just before, are the bytes the same command writes called from
    Python, and its JSON result on stdout is whole."""
    design = str(ROOT / "designs" / "heading_pid.toml")
    cmd = [sys.executable, "-m", "remus_control", "run", design, "--out", "cli"]
    r = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert main(["run", design, "--out", str(tmp_path / "api")]) == 0
    for name in ("heading_pid.csv", "heading_pid.png"):
        assert (tmp_path / "cli" / "heading_pid" / name).read_bytes() == (tmp_path / "api" / "heading_pid" / name).read_bytes()
    out = subprocess.run(
        [sys.executable, "-m", "remus_control", "trim", "--speed", "1.5", "--json"], capture_output=True, timeout=300
    )
    assert out.returncode == 0 and json.loads(out.stdout)["x"]


FREEZE_ON_EXIT = """
import gc, sys
import remus_control.cli as cli
assert cli.main(["trim", "--speed", "1.5"]) == 0
print("main froze:", gc.get_freeze_count() > 0)
sys.argv = ["remus-control", "--help"]
try:
    code = cli.console_main()
except SystemExit as exc:  # argparse's --help
    code = exc.code
print("console_main froze:", gc.get_freeze_count() > 0, "exit", code)
"""


def test_only_the_scripts_entry_point_freezes_the_collector():
    """:func:`~remus_control.cli.main` called from Python leaves the collector as it was; the script's entry point
    (``console_main``, also on argparse's own exit) freezes it on the way out, and the installed script calls it."""
    r = subprocess.run([sys.executable, "-c", FREEZE_ON_EXIT], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "main froze: False" in r.stdout
    assert "console_main froze: True exit 0" in r.stdout
    from importlib.metadata import entry_points

    scripts = {e.name: e.value for e in entry_points(group="console_scripts")}
    assert scripts["remus-control"] == "remus_control.cli:console_main"
