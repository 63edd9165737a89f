"""Gain scheduling on the measured surge speed: bumpless, frozen-gain analysis, and what it buys at 2.5 m/s."""

from pathlib import Path

import numpy as np
import pytest

from remus_control.autopilots.schedule import Scheduled, interpolation_weights
from remus_control.campaign import fly, margin_rows
from remus_control.designs import load_design
from remus_control.errors import DesignError
from remus_control.manoeuvre import design_margins
from remus_control.model import STATE_INDEX
from remus_control.scenarios import Scenario

ROOT = Path(__file__).resolve().parents[1]
DESIGNS = ROOT / "designs"
ENVELOPE = "\n[envelope]\nspeed_min_m_s = 1.25\nspeed_max_m_s = 2.5\n"
SCHEDULE = "\n[schedule]\nspeeds_m_s = [1.25, 1.5, 1.75, 2.0, 2.25, 2.5]\nauthority_aware = true\n"


def _pair(tmp_path):
    base = (DESIGNS / "depth_lqr.toml").read_text() + ENVELOPE
    (tmp_path / "fixed.toml").write_text(base)
    (tmp_path / "scheduled.toml").write_text(base + SCHEDULE)
    return load_design(tmp_path / "fixed.toml"), load_design(tmp_path / "scheduled.toml")


def test_weights_are_hat_functions_clamped_to_the_grid():
    grid = [1.25, 1.5, 2.0]
    assert list(interpolation_weights(grid, 1.0)) == [1.0, 0.0, 0.0]
    assert list(interpolation_weights(grid, 1.375)) == pytest.approx([0.5, 0.5, 0.0])
    assert list(interpolation_weights(grid, 1.75)) == pytest.approx([0.0, 0.5, 0.5])
    assert list(interpolation_weights(grid, 3.0)) == [0.0, 0.0, 1.0]


def test_the_scheduled_command_is_continuous_across_a_grid_point(tmp_path):
    """Bumpless: across 1.75 m/s the command changes in proportion to the speed change, though the two
    neighbouring members command visibly different fins there (a switched schedule would jump)."""
    _, d = _pair(tmp_path)
    ap = d.build()
    assert isinstance(ap, Scheduled) and ap.interpolated
    y = ap.trim.x.copy()
    y[STATE_INDEX["z"]] += 0.3  # a depth error, so the fins move
    ref = np.array([ap.trim.x[STATE_INDEX["z"]], 0.0])

    def command(autopilot, u):
        autopilot.reset()
        yy = y.copy()
        yy[STATE_INDEX["u"]] = u
        return autopilot.step(yy, ref)

    def gap(eps):
        return np.max(np.abs(command(ap, 1.75 + eps) - command(ap, 1.75 - eps)))

    # the gap closes in proportion to the speed difference: no step at the grid point
    assert gap(1e-5) == pytest.approx(gap(1e-3) / 100, rel=0.05)
    k = d.schedule.index(1.75)
    jump = np.max(np.abs(command(ap.members[k - 1], 1.75) - command(ap.members[k], 1.75)))
    assert jump > 1000 * gap(1e-5)


def test_frozen_gains_are_the_members_at_grid_points_and_their_mean_between(tmp_path):
    _, d = _pair(tmp_path)
    ap = d.build()
    k = d.schedule.index(2.0)
    assert np.array_equal(ap.frozen(2.0).gains, ap.members[k].gains)
    mid = ap.frozen(2.125).gains
    np.testing.assert_allclose(mid, 0.5 * (ap.members[k].gains + ap.members[k + 1].gains), rtol=1e-12)
    assert ap.frozen(2.125).trim.x[0] == pytest.approx(2.125, abs=0.01)


def test_unscheduled_design_fails_at_the_envelope_edges_where_the_scheduled_one_passes(tmp_path):
    """depth_lqr designed at 1.5 m/s alone: at 2.5 m/s its delay margin falls to 0.06 s (scheduled: 0.15 s)
    and its 5 m dive overshoots three times as much; at 1.25 m/s the dive overshoots ~60 % (scheduled: ~3 %)."""
    fixed, sched = _pair(tmp_path)
    dm_fixed = [r for r in margin_rows(fixed, fixed.build(), [2.5]) if r["metric"] == "delay_margin_s"][0]
    dm_sched = [r for r in margin_rows(sched, sched.build(), [2.5]) if r["metric"] == "delay_margin_s"][0]
    assert not dm_fixed["passed"] and dm_sched["passed"]
    fast = {n: fly(d, d.build_flown(), Scenario("fast", speed=2.5)) for n, d in (("fixed", fixed), ("sched", sched))}
    assert fast["sched"]["status"] == "PASS"
    assert fast["fixed"]["metrics"]["depth_overshoot_pct"] > 2 * fast["sched"]["metrics"]["depth_overshoot_pct"]
    slow = {n: fly(d, d.build_flown(), Scenario("slow", speed=1.25)) for n, d in (("fixed", fixed), ("sched", sched))}
    over = {n: {r["requirement"]: r["passed"] for r in res["rows"]}["depth_overshoot_pct_max"] for n, res in slow.items()}
    assert slow["fixed"]["metrics"]["depth_overshoot_pct"] > 30 and not over["fixed"]
    assert slow["sched"]["metrics"]["depth_overshoot_pct"] < 10 and over["sched"]
    # the dive rate cut by the square root of the fin left (authority_exponent = 0.5) cannot level off there
    (tmp_path / "half.toml").write_text((tmp_path / "scheduled.toml").read_text() + "authority_exponent = 0.5\n")
    half = load_design(tmp_path / "half.toml")
    assert fly(half, half.build_flown(), Scenario("slow", speed=1.25))["metrics"]["depth_overshoot_pct"] > 30


def test_blended_laws_share_one_filter_and_the_difference_of_their_integrators_is_unreachable():
    """depth_heading_hinf blends H-infinity controllers of different order. Until this release every member had its
    own Kalman filter: halfway between two speeds each member's integrator integrated its own filter's depth, their
    difference was a mode of its own (closed-loop eigenvalues 1.0001-1.0003 per sample at the midpoints of
    depth_heading_mpc) and the midpoint margins read -inf. Now the filters (interpolated, one per speed) sit around
    one blend of the laws: the members integrate the same error, the difference of their integrators is unreachable,
    and the frozen blend drops it (slycot's tb01pd) without changing its input-output law."""
    d = load_design(DESIGNS / "depth_heading_hinf.toml")
    ap = d.build()
    assert isinstance(ap, Scheduled) and ap.interpolated  # the filters' numbers interpolated on the speed ...

    def blends(node) -> list:  # through the interpolated layers (the filters, the depth reference model) to the laws
        if isinstance(node, Scheduled) and node.interpolated:
            return [b for m in node.members for b in blends(m.inner)]
        return [node]

    found = blends(ap)
    inner = found[0]
    assert isinstance(inner, Scheduled) and not inner.interpolated  # ... around one blend of the laws
    assert len(found) >= len(ap.members) and all(b is inner for b in found)  # one, shared by every member
    at_mid = design_margins(d, ap, plant_trim=ap.trim_at(1.625))
    assert all(a.closed_loop_stable for a in at_mid.loops.values())
    near_one = lambda sys: int(np.sum(np.abs(np.linalg.eigvals(sys.A) - 1) < 1e-6))  # noqa: E731
    grid = list(d.schedule)
    for mid in [(a + b) / 2 for a, b in zip(grid, grid[1:])]:  # every midpoint (1e-10 as the rank tolerance missed some)
        frozen = inner.frozen(mid)
        assert len(frozen.members) == 2 and abs(sum(frozen.weights) - 1) < 1e-12  # the two neighbours, blended
        lins = [m.linear() for m in frozen.members]
        whole = frozen.weights[0] * lins[0]
        for w, lin in zip(frozen.weights[1:], lins[1:]):
            whole = whole + w * lin
        reduced = frozen.linear()
        assert reduced.nstates < whole.nstates and near_one(reduced) == near_one(whole) - 2, mid  # depth's, heading's
        for wk in (0.01, 0.3, 3.0):
            z = np.exp(1j * wk * whole.dt)
            resp = [s.C @ np.linalg.solve(z * np.eye(s.nstates) - s.A, s.B) + s.D for s in (whole, reduced)]
            np.testing.assert_allclose(resp[1], resp[0], rtol=1e-6, atol=1e-9 * np.max(np.abs(resp[0])))


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ("[schedule]\nspeeds_m_s = [1.25, 1.75]\n", r"must hold the design speed 1.5"),
        ("[schedule]\nspeeds_m_s = [1.5, 1.25]\n", r"must increase"),
        ("[schedule]\nspeeds_m_s = [1.5]\n", r"at least 2 speeds"),
        ("[schedule]\nspeeds_m_s = [1.0, 1.5]\n", r"schedule.speeds_m_s': no trim at 1.0 m/s"),
        ("[schedule]\nspeeds_m_s = [1.5, 2.0]\nauthority_aware = 1\n", r"authority_aware' must be true or false"),
        ("[schedule]\nspeeds = [1.5, 2.0]\n", r"unknown key 'schedule.speeds'"),
        ("[schedule]\nspeeds_m_s = [1.5, 2.0]\nauthority_exponent = 0\n", r"authority_exponent' must be a number in \(0, 2\]"),
    ],
)
def test_schedule_errors_name_the_key(tmp_path, table, message):
    p = tmp_path / "d.toml"
    p.write_text((DESIGNS / "depth_lqr.toml").read_text() + "\n" + table)
    with pytest.raises(DesignError, match=message):
        load_design(p).build()


def test_pressure_scaling_keeps_the_loop_bandwidth(tmp_path):
    """A member at 2.5 m/s weighs the fin force: its crossover stays near the design speed's, where the
    unscaled LQR at 2.5 m/s would cross over ~ (2.5/1.5)^2 faster."""
    fixed, sched = _pair(tmp_path)
    ap = sched.build()
    wc_design = design_margins(sched, ap).loops["depth"].gain_crossover_rad_s
    wc_fast = design_margins(sched, ap, plant_trim=ap.trim_at(2.5)).loops["depth"].gain_crossover_rad_s
    wc_fixed_fast = design_margins(fixed, fixed.build(), plant_trim=ap.trim_at(2.5)).loops["depth"].gain_crossover_rad_s
    assert wc_fast < 1.6 * wc_design < wc_fixed_fast


def test_the_scheduled_lqr_holds_every_margin_at_every_speed_and_midpoint_and_the_force_rule_does_not(tmp_path):
    """depth_heading_lqr's members weigh the depth fin by (u/speed)^7 and the rudder by (u/speed)^5: GM >= 6 dB,
    PM >= 45 deg and a delay margin of two samples hold at each scheduled speed and at the frozen-gain midpoints
    between them. Either loop at the default exponent (4, the fin's force) loses its delay margin at 2.5 m/s:
    the vehicle quickens with speed."""
    from remus_control.trim import trim

    d = load_design(DESIGNS / "depth_heading_lqr.toml")
    assert d.fin_weight_exponent == {"depth": 7.0, "heading": 5.0}
    ap = d.build()
    grid = list(d.schedule)
    speeds = grid + [(a + b) / 2 for a, b in zip(grid, grid[1:])]
    z = ap.trim.x[STATE_INDEX["z"]]
    for s in speeds:
        m = design_margins(d, ap, plant_trim=trim(d.vehicle(), s, depth=z))
        assert m.worst["gain_margin_db"] >= 6.0 and m.worst["phase_margin_deg"] >= 45.0, s
        assert m.worst["delay_margin_s"] >= 2 * d.sample_time, s
    text = (DESIGNS / "depth_heading_lqr.toml").read_text()
    path = tmp_path / "force_rule.toml"
    exponents = "fin_weight_exponent = { depth = 7.0, heading = 5.0 }"
    assert exponents in text
    for loop, n in (("depth", "{ depth = 4.0, heading = 5.0 }"), ("heading", "{ depth = 7.0, heading = 4.0 }")):
        path.write_text(text.replace(exponents, f"fin_weight_exponent = {n}"))
        force = load_design(path)
        m = design_margins(force, force.build(), plant_trim=trim(force.vehicle(), 2.5, depth=z))
        assert m.loops[loop].delay_margin_s < 2 * d.sample_time, loop


def test_one_fin_weight_exponent_serves_both_loops(tmp_path):
    """A number is both loops' exponent; a table leaves the loop it omits at the default 4."""
    text = (DESIGNS / "depth_heading_lqr.toml").read_text()
    exponents = "fin_weight_exponent = { depth = 7.0, heading = 5.0 }"
    for value, want in (("6.0", {"depth": 6.0, "heading": 6.0}), ("{ depth = 6.0 }", {"depth": 6.0, "heading": 4.0})):
        path = tmp_path / "d.toml"
        path.write_text(text.replace(exponents, f"fin_weight_exponent = {value}"))
        assert load_design(path).fin_weight_exponent == want


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("-1.0", r"'schedule\.fin_weight_exponent' must be a number in \[0, 10\], got -1\.0"),
        ("11.0", r"'schedule\.fin_weight_exponent' must be a number in \[0, 10\]"),
        ('"7"', r"'schedule\.fin_weight_exponent' must be a number in \[0, 10\]"),
        ("{ depth = 7.0, heading = 12.0 }", r"'schedule\.fin_weight_exponent\.heading' must be a number in \[0, 10\], got 12\.0"),
        ("{ depth = 7.0, pitch = 4.0 }", r"unknown key 'schedule\.fin_weight_exponent\.pitch' \(allowed: depth, heading\)"),
    ],
)
def test_a_bad_fin_weight_exponent_names_its_key(tmp_path, value, message):
    exponents = "fin_weight_exponent = { depth = 7.0, heading = 5.0 }"
    text = (DESIGNS / "depth_heading_lqr.toml").read_text().replace(exponents, f"fin_weight_exponent = {value}")
    path = tmp_path / "d.toml"
    path.write_text(text)
    with pytest.raises(DesignError, match=message):
        load_design(path)


def test_combined_margins_are_the_full_models_with_the_other_loop_closed(tmp_path):
    """A depth + heading design's loops are broken at their fin on the full 12-state model with the other loop
    closed: the roll mode (4.9 rad/s, damping ratio under 0.01) shows in the heading loop there and not on the
    decoupled yaw model. depth_heading_lqr's previous rudder weight (R 6.5) holds the two-sample delay margin on the
    decoupled model at 2.5 m/s (0.205 s) and misses it on the full one (0.193 s); the shipped 10 holds it on both."""
    from remus_control.analysis import frequency_response
    from remus_control.trim import trim

    path = DESIGNS / "depth_heading_lqr.toml"
    depth, heading = path.read_text().split("[heading]\n")
    assert heading.count("\nR = 10.0\n") == 1
    (tmp_path / "r65.toml").write_text(depth + "[heading]\n" + heading.replace("\nR = 10.0\n", "\nR = 6.5\n"))
    dm = {}
    for label, p in (("shipped", path), ("r65", tmp_path / "r65.toml")):
        d = load_design(p)
        ap = d.build()
        tp = trim(d.vehicle(), 2.5, depth=ap.trim.x[STATE_INDEX["z"]])
        full, decoupled = design_margins(d, ap, plant_trim=tp), design_margins(d, ap, plant_trim=tp, full_model=False)
        dm[label] = (decoupled.loops["heading"].delay_margin_s, full.loops["heading"].delay_margin_s)
        if label == "shipped":
            peak = []
            for m in (decoupled, full):
                a = m.loops["heading"]
                w = np.linspace(4.5, 5.4, 200)
                peak.append(np.max(np.abs(frequency_response(a.L, w, d.sample_time))))
            assert peak[1] > 1.2 * peak[0], peak  # the roll mode's peak is the full model's alone
    assert min(dm["shipped"]) >= 0.2 and dm["r65"][0] >= 0.2 > dm["r65"][1], dm


def test_a_single_loop_designs_margins_are_those_of_its_loop_with_the_companion():
    """heading_lqr flies with a depth companion: its margin rows are its heading loop broken at the rudder on the
    full model with the companion's depth loop closed (delay margin 0.208 s at 1.5 m/s), not the decoupled yaw
    model's (0.223 s)."""
    from remus_control.manoeuvre import design_margins

    d = load_design(DESIGNS / "heading_lqr.toml")
    rows = {r["metric"]: r["value"] for r in margin_rows(d, d.build())}
    flown = design_margins(d, d.build_flown()).loops["heading"]
    decoupled = design_margins(d, d.build()).loops["heading"]
    assert rows["delay_margin_s"] == flown.delay_margin_s and rows["gain_margin_db"] == flown.gain_margin_db
    assert decoupled.delay_margin_s > flown.delay_margin_s + 0.01, (decoupled.delay_margin_s, flown.delay_margin_s)


def test_the_margins_resolve_the_roll_resonance():
    """The roll mode is 0.05 rad/s wide: on the plain 2000-point log grid a crossing on its flank is read off by
    interpolation (depth_heading_lqr's heading delay margin at 1.25 m/s: 0.212 s); the loop's own grid
    (``loop_grid``, the lightly damped modes resolved) gives what a 20,000-point grid gives (0.232 s; 200,000
    points give the same)."""
    from remus_control.analysis import frequency_grid, frequency_response, loop_grid, loop_transfer, margins_from_response
    from remus_control.trim import trim

    d = load_design(DESIGNS / "depth_heading_lqr.toml")
    ap = d.build()
    h = d.sample_time
    L = loop_transfer(d.vehicle(), ap.frozen(1.25), "heading", trim(d.vehicle(), 1.25, depth=ap.trim.x[8]), full_model=True)[0]
    dm = {}
    for label, w in (("plain", frequency_grid(h)), ("loop", loop_grid(L, h)), ("dense", frequency_grid(h, 20_000))):
        dm[label] = margins_from_response(frequency_response(L, w, h), w)["delay_margin_s"]
    assert dm["loop"] == pytest.approx(dm["dense"], abs=1e-4) and abs(dm["plain"] - dm["dense"]) > 0.01, dm
    assert (
        design_margins(d, ap, plant_trim=trim(d.vehicle(), 1.25, depth=ap.trim.x[8])).loops["heading"].delay_margin_s
        == dm["loop"]
    )
