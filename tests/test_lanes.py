"""Closed-loop runs side by side in SIMD lanes give, run by run, the bits of each flown alone."""

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shipped import ROOT

from remus_control.codegen import Loop, compiler_available, generate_c
from remus_control.errors import SolverError
from remus_control.flights import LoopCall, drive, drive_many
from remus_control.lanes import LaneLoop, LaneParts, lane_width, vector_lanes

pytestmark = pytest.mark.skipif(compiler_available() is None or lane_width() < 2, reason="no C compiler or not x86-64: no lanes")

NX, NU, NP, NC, NCMD, NG = 3, 2, 2, 1, 2, 2
NS, NQ, NF = NX + NC + NCMD + 1, 4, NP + 2 + NG  # state x, xc, cmd, aux; sequence sample, ref, a0, a1; fixed p, vc, dt, gains
OFFSETS = {
    "REMUS_P": 0,
    "REMUS_VC": NP,
    "REMUS_DT": NP + 1,
    "REMUS_GAINS": NP + 2,
    "REMUS_XC": NX,
    "REMUS_CMD": NX + NC,
    "REMUS_SAMPLE": 0,
    "REMUS_REF": 1,
    "REMUS_NC": NC,
    "REMUS_NCMD": NCMD,
    "REMUS_SAMPLE_THRESHOLD": 0.5,
}


def bits(a, zeros: bool = False) -> np.ndarray:
    """The bits of every entry, NaNs as one value; with ``zeros``, -0.0 as 0.0 too.

    Which NaN an operation on two NaNs returns depends on the order the compiler put its
    operands in (x86 returns the first's), and a run stops at its first non-finite state.
    The same goes for ``fmin``/``fmax`` of -0.0 and 0.0: gcc takes both as commutative and
    glibc returns the second operand of a tie, so the sign of such a zero depends on how each
    library was compiled (the toy ties zeros; the shipped runs below are compared bit for bit).
    """
    a = np.array(a, dtype=float)
    a[np.isnan(a)] = np.nan
    if zeros:
        a[a == 0.0] = 0.0
    return a.view(np.int64)


def toy_parts():
    """A closed loop in the parts the lanes fly (every kind of operation the rewrite treats: vector arithmetic, per-lane
    calls, comparisons, ``if_else``, constants), and the same loop as one MX body with its short-circuit sample."""
    x, u0, u1 = ca.SX.sym("x", NX), ca.SX.sym("u0", NU), ca.SX.sym("u1", NU)
    p, vc, dt = ca.SX.sym("p", NP), ca.SX.sym("vc", 1), ca.SX.sym("dt")
    a = ca.sin(x[0]) * ca.cos(x[1]) - ca.tan(x[2] * 1e-3) / (1.5 + ca.fabs(u0[0]))
    b = ca.if_else(x[0] > u1[1], ca.sqrt(ca.fabs(x[1]) + p[0]), -x[2] * 2.0)
    c = ca.fmin(a, b) + ca.fmax(u0[1], p[1]) * vc[0] - (x[0] < 0.25) + ca.exp(-ca.fabs(x[2])) * ca.atan2(x[1], 1.0 + x[0] ** 2)
    xn = ca.cse(ca.vertcat(x[0] + dt * a, x[1] - dt * c / 3.0, 0.999 * x[2] + dt * (b - u1[0])))
    step = ca.Function("toy_step", [x, u0, u1, p, vc, dt], [xn])
    s, seq, fixed = ca.SX.sym("s", NS), ca.SX.sym("seq", NQ), ca.SX.sym("fixed", NF)
    sense = ca.Function("toy_sense", [s, seq, fixed], [ca.vertcat(s[:NX] * seq[2] + s[NS - 1], ca.sin(s[:NX]) - seq[3])])
    xc, visible, ref, gains = ca.SX.sym("xc", NC), ca.SX.sym("visible", NX), ca.SX.sym("ref"), ca.SX.sym("gains", NG)
    xc_new = xc + gains[0] * (ref - visible[0])
    control = ca.Function(
        "toy_control", [xc, visible, ref, gains], [xc_new, ca.vertcat(ca.fmin(xc_new, gains[1]), ca.tanh(visible[1]))]
    )
    cv, stepped = ca.SX.sym("cv", 2 * NX), ca.SX.sym("stepped", NC + NCMD)
    sample = seq[0] > 0.5
    cmd = ca.if_else(sample, stepped[NC:], s[NX + NC : NX + NC + NCMD])
    rest = ca.vertcat(stepped[:NC], cmd, ca.fmax(s[NS - 1], cv[0]) * 0.5)
    act = ca.Function("toy_act", [s, seq, fixed, cv, stepped], [cmd + s[NS - 1], cmd * seq[2] - cv[NX], rest])
    S, Q, Fx = ca.MX.sym("s", NS), ca.MX.sym("seq", NQ), ca.MX.sym("fixed", NF)
    cvm = sense(S, Q, Fx)
    ctrl = ca.vertcat(*control(S[NX : NX + NC], cvm[NX:], Q[1], Fx[NP + 2 :]))
    stepm = ca.if_else(Q[0] > 0.5, ctrl, S[NX : NX + NC + NCMD], True)
    u0m, u1m, restm = act(S, Q, Fx, cvm, stepm)
    xnm = step(S[:NX], u0m, u1m, Fx[:NP], Fx[NP], Fx[NP + 1])
    whole = ca.Function("toy_body", [S, Q, Fx], [ca.vertcat(xnm, restm), ca.MX(0, 1)])
    return LaneParts(sense, control, act, step, OFFSETS), whole


@pytest.fixture(scope="module")
def toy():
    parts, whole = toy_parts()
    lanes = LaneLoop(lambda: parts)
    loop = Loop(whole)
    assert lanes.is_compiled and loop.is_compiled
    return lanes, loop


values = st.one_of(
    st.floats(-3.0, 3.0),
    st.sampled_from([0.0, -0.0, 5e-324, -2.2e-308, 1e300, -1e300, float("inf"), float("nan")]),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_toy_lanes_match_runs_alone(toy, data):
    lanes, loop = toy
    calls = []
    for _ in range(lanes.width):
        n = data.draw(st.integers(1, 12))
        s0 = np.array(data.draw(st.lists(values, min_size=NS, max_size=NS)))
        seq = np.array(data.draw(st.lists(values, min_size=NQ * n, max_size=NQ * n))).reshape(n, NQ)
        fixed = np.array(data.draw(st.lists(values, min_size=NF, max_size=NF)))
        calls.append(LoopCall(loop, lanes, s0, seq, fixed))
    for call, (S, Y, done) in zip(calls, lanes.run(calls)):
        S1, Y1, done1 = call.run()
        assert done == done1
        assert S.shape == S1.shape and Y.shape == Y1.shape
        assert np.array_equal(bits(S, zeros=True), bits(S1, zeros=True))


def test_rewrite_refuses_what_it_does_not_know():
    step = toy_parts()[0].step
    source = generate_c([ca.Function("remus_lane_step", step.sx_in(), step.call(step.sx_in()))])
    assert vector_lanes(source, "remus_lane_step", 2) is not None
    assert vector_lanes(source, "no_such_function", 2) is None
    marker = "\n  return 0;\n}\n"
    body_end = source.index(marker, source.index("static int casadi_f0("))
    assert vector_lanes(source[:body_end] + "\n  for (i=0; i<2; ++i) a000+=1.;" + source[body_end:], "remus_lane_step", 2) is None
    assert vector_lanes(source[:body_end] + "\n  a000=w[3];" + source[body_end:], "remus_lane_step", 2) is None


@pytest.fixture(scope="module", params=["depth_lqr", "heading_pid"])
def lqr(request):
    from remus_control.closedloop import lane_loop, loop_step, prepare
    from remus_control.designs import load_design
    from remus_control.executors import flown_autopilot, run_campaign
    from remus_control.scenarios import MonteCarlo

    design = ROOT / "designs" / f"{request.param}.toml"
    ap = flown_autopilot(load_design(design))  # the autopilot the campaign flies
    loop = prepare(ap)
    lanes = lane_loop(loop_step(ap), ap.n_state, len(ap.gains))
    with pytest.MonkeyPatch.context() as mp, loop.recorded() as seen:
        mp.setenv("REMUS_CONTROL_NO_LANES", "1")  # every run through loop.run, recorded
        run_campaign(design, MonteCarlo(3 * lane_width() + 3, 0))
    return design, loop, lanes, seen


def test_shipped_runs_side_by_side_are_the_runs_alone(lqr):
    _, loop, lanes, seen = lqr
    assert lanes is not None and lanes.is_compiled
    assert len({len(q) for _, q, _ in seen}) > 1  # runs of different lengths share a lane call
    diverging = list(seen[0])
    diverging[0] = diverging[0].copy()
    diverging[0][0:6] = 1e154  # a state whose squares overflow: non-finite after a step or two
    for group in ([*seen[: lanes.width - 1], tuple(diverging)], seen[-lanes.width :]):
        calls = [LoopCall(loop, lanes, *args) for args in group]
        for call, (S, Y, done) in zip(calls, lanes.run(calls)):
            S1, Y1, done1 = call.run()
            assert done == done1 and np.array_equal(bits(S), bits(S1)) and Y.shape == Y1.shape
    assert loop.run(*diverging)[2] < len(diverging[1])


def test_campaign_in_lanes_is_the_campaign_one_run_at_a_time(lqr, monkeypatch):
    from remus_control.executors import run_campaign
    from remus_control.scenarios import MonteCarlo

    design = lqr[0]
    counted = []
    run = LaneLoop.run
    monkeypatch.setattr(LaneLoop, "run", lambda self, calls: counted.append(len(calls)) or run(self, calls))
    together = run_campaign(design, MonteCarlo(9, 3))
    assert counted, "no runs went side by side"
    monkeypatch.setenv("REMUS_CONTROL_NO_LANES", "1")
    counted.clear()
    alone = run_campaign(design, MonteCarlo(9, 3))
    assert not counted
    assert repr(together) == repr(alone)  # floats' repr is exact: the same bits


class FailingLoop:
    def run(self, s0, seq, fixed):
        raise SolverError("the QP failed", where="compiled loop")


def flight(loop, lanes, n):
    """A flight that says what its loop call did."""
    try:
        S, _, done = yield LoopCall(loop, lanes, np.zeros(NS), np.zeros((n, NQ)), np.zeros(NF))
    except SolverError as exc:
        return f"error: {exc}"
    return done


def test_a_loop_error_is_raised_inside_the_flight(toy, monkeypatch):
    lanes, loop = toy
    assert drive(flight(FailingLoop(), None, 3)).startswith("error:")
    counted = []
    run = LaneLoop.run
    monkeypatch.setattr(LaneLoop, "run", lambda self, calls: counted.append(len(calls)) or run(self, calls))
    lengths = [k + 2 for k in range(lanes.width + 1)]
    out = drive_many([flight(FailingLoop(), None, 3), *(flight(loop, lanes, n) for n in lengths)])
    assert out[0].startswith("error:") and out[1:] == lengths
    assert counted == [lanes.width]  # the first width runs side by side, the last alone
