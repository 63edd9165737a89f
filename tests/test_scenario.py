"""Scenario files and the simulate CLI."""

import pytest

import remus_control as rc
from remus_control.cli import main

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]

GOOD = """duration = 5.0
dt = 0.01
[initial]
u = 1.54
phi_deg = -5.0
[[fins]]
start = 0.0
delta_s_deg = 2.0
"""


@pytest.mark.parametrize(
    "text, match",
    [
        (GOOD + "colour = 'red'\n", "unknown key 'colour'"),
        (GOOD.replace("duration = 5.0", "duration = -5.0"), "'duration' must be in"),
        (GOOD.replace("delta_s_deg = 2.0", "delta_s_deg = 20.0"), "beyond the fin limit"),
        (GOOD.replace("u = 1.54", "speed = 1.54"), "unknown state 'speed'"),
        (GOOD.replace("[initial]", "[vehicle_overrides]\nW = -1.0\n[initial]"), "'W' must be > 0"),
    ],
)
def test_bad_scenarios(tmp_path, text, match):
    p = tmp_path / "s.toml"
    p.write_text(text)
    with pytest.raises(rc.RemusControlError, match=match) as err:
        rc.load_scenario(p)
    assert str(p) in str(err.value)


def test_shipped_scenarios_load():
    for name in ("horizontal_plane", "pitch_up", "pitch_down"):
        sc = rc.load_scenario(ROOT / f"designs/scenarios/{name}.toml")
        assert sc.vehicle_overrides.get("B") == 299.0
        assert abs(sc.x0[9] + 0.0872665) < 1e-6


def test_simulate_cli_writes_csv_and_png(tmp_path, capsys):
    rc_ = main(["simulate", str(ROOT / "designs/scenarios/pitch_up.toml"), "--out", str(tmp_path)])
    assert rc_ == 0
    assert (tmp_path / "pitch_up" / "pitch_up.csv").stat().st_size > 1000
    assert (tmp_path / "pitch_up" / "pitch_up.png").stat().st_size > 1000
    assert "max_abs_pitch_deg" in capsys.readouterr().out


def test_cli_bad_input_exit_2(tmp_path, capsys):
    p = tmp_path / "s.toml"
    p.write_text(GOOD + "colour = 1\n")
    assert main(["simulate", str(p)]) == 2
    err = capsys.readouterr().err
    assert "unknown key 'colour'" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_cli_diverging_run_is_one_line_and_exit_2(tmp_path, capsys):
    """A diverged run is an expected failure (exit 2, one line); exit 1 is kept for a failed requirement."""
    p = tmp_path / "s.toml"
    text = GOOD.replace("duration = 5.0", "duration = 60.0").replace("2.0", "-13.0")
    p.write_text(text.replace("[initial]", "[vehicle_overrides]\nMuuds = -200.0\n[initial]"))
    assert main(["simulate", str(p), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "diverged at t =" in err and len(err.strip().splitlines()) == 1
