"""Closed-loop simulation: the RK4 plant at its own step, sensors with their own rates,
latencies and noise, a sampled autopilot with zero-order hold, fin servos and a
constant current.

One loop body (compiled once per autopilot structure, see
:mod:`remus_control.codegen`) advances one plant step::

    every plant step:     captured = x + noise where a sensor captures; visible = captured where it releases
    at a sample instant:  (xc, cmd) = autopilot(xc, visible, ref, gains)
    every plant step:     fins' = servo(fins, cmd);  x' = RK4(x, fins + offset -> fins' + offset)

Autopilots whose step is a casadi function run inside the compiled loop: PID, LQR,
H-infinity, and the linear MPC, whose step calls DAQP (an MX function, evaluated only
at sample instants; the loop links casadi's own DAQP). An autopilot without one (the
nonlinear MPC), or whose step calls a solver casadi cannot generate C for (qpOASES), is
stepped from Python once per sample (:func:`loop_step`), the plant between samples
still compiled.
"""

from __future__ import annotations

import math
from functools import cache

import casadi as ca
import numpy as np

from .actuators import ACTUATOR, Actuator, Environment, fin_servo
from .arguments import number, vector
from .codegen import EXPRESSIONS, Loop, generates_c, made_of
from .errors import ArgumentError, SimulationError
from .flights import LoopCall, driven
from .lanes import LaneLoop, LaneParts
from .layout import Layout
from .loops import FIN_NAMES, REFERENCE_NAMES
from .model import INPUT_INDEX, INPUT_NAMES, NPARAM, STATE_NAMES, model_parameters
from .sensors import IDEAL, SensorSuite, capture_flags
from .simulate import THETA_LIMIT, Trajectory, check_trajectory, rk4_step_function
from .vehicle import Vehicle

__all__ = [
    "simulate_closed_loop",
    "closed_loop_flight",
    "lane_loop",
    "lane_parts",
    "calls_solver",
    "solver_in_loop",
    "Reference",
    "SteppedFromPython",
    "loop_step",
    "loop_body",
    "prepare",
    "sequence_template",
]


class Reference:
    """Depth and heading references as functions of time.

    Parameters
    ----------
    depth : float or callable
        z_ref (m, positive down), constant or ``f(t)``.
    heading : float or callable
        psi_ref (rad), constant or ``f(t)``.
    """

    def __init__(self, depth, heading=0.0):
        self.depth = depth
        self.heading = heading

    @staticmethod
    def _eval(v, t):
        return np.asarray(v(t), float) if callable(v) else np.full_like(t, float(v))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """(len(t), 2) array of [z_ref, psi_ref]."""
        return np.column_stack([self._eval(self.depth, t), self._eval(self.heading, t)])


#: A ``sample`` entry above this marks a controller sample instant (the entries are 0 or 1).
SAMPLE_THRESHOLD = 0.5
NX, NFIN, NREF = len(STATE_NAMES), len(FIN_NAMES), len(REFERENCE_NAMES)
#: What changes every plant step: the sample flag, the flag of the instant a delayed command takes
#: effect, the references, which states the sensors capture and release and the capture's noise,
#: an external command.
SEQ = Layout("sample", "apply", ("ref", NREF), ("capture", NX), ("release", NX), ("noise", NX), ("command", NFIN), "X_prop")


def state_layout(nc: int) -> Layout:
    """The carried state: plant, servo fins, sensors (captured, visible), controller state, command in effect, pending."""
    return Layout(("x", NX), ("fins", NFIN), ("captured", NX), ("visible", NX), ("xc", nc), ("cmd", NFIN), ("pending", NFIN))


@cache
def measure_function() -> ca.Function:
    """The sensors over one plant step: ``(captured, visible, x, capture, release, noise) -> (captured', visible')``.

    Flags are 0 or 1 per state; a captured value is the true state plus the capture's
    noise and bias, and becomes the visible one where released (in the same step when
    the channel has no latency).
    """
    c, v, x, cap, rel, nz = (ca.SX.sym(n, NX) for n in ("captured", "visible", "x", "capture", "release", "noise"))
    c_next = cap * (x + nz) + (1 - cap) * c
    v_next = rel * c_next + (1 - rel) * v
    return ca.Function(
        "remus_sensors",
        [c, v, x, cap, rel, nz],
        [c_next, v_next],
        ["captured", "visible", "x", "capture", "release", "noise"],
        ["captured_next", "visible_next"],
    )


def sequence_template(channels: tuple, n: int, n_sub: int, dt: float, m_delay: int) -> np.ndarray:
    """A run's :data:`SEQ` rows before its own entries: sample and apply flags, the sensors' capture and release flags.

    ``n`` plant steps of ``dt`` (s), a sample every ``n_sub``, a command applied ``m_delay``
    steps after its sample (0: at once), sensors ``channels``; the references, noise and
    thrust are left at zero for the run to fill (the noise drawn straight into its columns).
    Made afresh for every run: keeping one per shape saved no measurable time in a campaign
    (0.995 of its CPU without, 160 interleaved rounds, measured once on 2026-12-21) and held 2-4 MB per shape.
    """
    seq = np.zeros((n, SEQ.size))
    seq[::n_sub, SEQ.index("sample")] = 1.0
    if m_delay:
        seq[m_delay::n_sub, SEQ.index("apply")] = 1.0
    seq[:, SEQ.slice("capture")], seq[:, SEQ.slice("release")] = capture_flags(channels, n, n_sub, dt)
    return seq


def fixed_layout(ng: int) -> Layout:
    """What stays fixed through a run: model parameters, current, plant step, propeller torque, servo, delay mode, gains."""
    return Layout(("p", NPARAM), ("current", 3), "dt", "K_prop", ("actuator", ACTUATOR.size), "immediate", ("gains", ng))


def plant_inputs(fins, offset, f: dict):
    """The model's input vector by name: fins plus misalignment, the propeller's thrust and torque (from ``f``)."""
    return ca.vertcat(*[fins[FIN_NAMES.index(n)] + offset[FIN_NAMES.index(n)] if n in FIN_NAMES else f[n] for n in INPUT_NAMES])


def _after_control(st: dict, q: dict, f: dict, sample, xc_next, cmd_new, captured, visible):
    """The body after the autopilot's sample: the command in effect, the servos, the plant's inputs and the rest of
    the carried state (``(u0, u1, rest)``, ``s_next = [x_next; rest]``), in SX or MX alike."""
    fins, cmd, pending = st["fins"], st["cmd"], st["pending"]
    # no computation delay: a sample's command takes effect at once; with one, it waits in
    # ``pending`` until the apply instant (which reads the previous sample's command first)
    immediate = ca.if_else(sample, cmd_new, cmd)
    delayed = ca.if_else(q["apply"] > SAMPLE_THRESHOLD, pending, cmd)
    cmd_next = ca.if_else(f["immediate"] > SAMPLE_THRESHOLD, immediate, delayed)
    pending_next = ca.if_else(sample, cmd_new, pending)
    fins_next = fin_servo(fins, cmd_next, f["actuator"], f["dt"])
    off = ACTUATOR.split(f["actuator"])["offset"]
    prop = {"X_prop": q["X_prop"], "K_prop": f["K_prop"]}  # thrust held over the step (a speed change steps it)
    u0 = plant_inputs(fins, off, prop)
    u1 = plant_inputs(fins_next, off, prop)
    return u0, u1, ca.vertcat(fins_next, captured, visible, xc_next, cmd_next, pending_next)


def loop_body(ctrl: ca.Function | None, nc: int, ng: int, every_step: bool = False) -> ca.Function:
    """Loop body of one plant step; ``ctrl=None``: the command comes in from outside.

    With a controller the body is an MX graph and the controller runs only at a sample
    instant (a short-circuiting ``if_else``). ``every_step=True`` builds the SX body of the
    previous release instead, which evaluated an SX controller at every plant step and kept
    the sample's (same trajectories bit for bit; ``benchmarks/bench_closed_loop.py --bodies``
    times the two).
    """
    S, F = state_layout(nc), fixed_layout(ng)
    kind = ca.SX if ctrl is None or (every_step and ctrl.is_a("SXFunction")) else ca.MX
    s, seq, fixed = kind.sym("s", S.size), kind.sym("seq", SEQ.size), kind.sym("fixed", F.size)
    st, q, f = S.split(s), SEQ.split(seq), F.split(fixed)
    x, xc, cmd = st["x"], st["xc"], st["cmd"]
    captured, visible = measure_function()(st["captured"], st["visible"], x, q["capture"], q["release"], q["noise"])
    sample = q["sample"] > SAMPLE_THRESHOLD
    if ctrl is not None and kind is ca.MX:
        stepped = ca.if_else(sample, ca.vertcat(*ctrl(xc, visible, q["ref"], f["gains"])), ca.vertcat(xc, cmd), True)
        xc_next, cmd_new = stepped[:nc], stepped[nc:]
    elif ctrl is not None:
        xc_new, cmd_new = ctrl(xc, visible, q["ref"], f["gains"])
        xc_next = ca.if_else(sample, xc_new, xc)
    else:
        xc_next, cmd_new = xc, q["command"]
    u0, u1, rest = _after_control(st, q, f, sample, xc_next, cmd_new, captured, visible)
    x_next = rk4_step_function()(x, u0, u1, f["p"], f["current"], f["dt"])
    s_next = ca.vertcat(x_next, rest)
    name = f"remus_cl{'_sx' if every_step else ''}_{ctrl.name() if ctrl is not None else 'external'}"
    return ca.Function(name, [s, seq, fixed], [s_next, kind(0, 1)], ["s", "seq", "fixed"], ["s_next", "y"])


def lane_parts(ctrl: ca.Function, nc: int, ng: int) -> LaneParts:
    """The closed-loop body of :func:`loop_body` in the parts :class:`~remus_control.lanes.LaneLoop` flies side by side.

    The sensors (``sense``) and what follows the autopilot (``act``) are SX, vectorised over the
    runs; the autopilot's step runs on its own for each run at its sample instants (its input
    there is the body's: the state's ``xc``, the sensed ``visible``, the references, the
    gains), and between them its state and command pass through, as the body's short-circuit
    ``if_else`` does; the plant step is :func:`~remus_control.simulate.rk4_step_function`.
    """
    S, F = state_layout(nc), fixed_layout(ng)
    s, seq, fixed = ca.SX.sym("s", S.size), ca.SX.sym("seq", SEQ.size), ca.SX.sym("fixed", F.size)
    st, q, f = S.split(s), SEQ.split(seq), F.split(fixed)
    captured, visible = measure_function()(st["captured"], st["visible"], st["x"], q["capture"], q["release"], q["noise"])
    sense = ca.Function("remus_lane_sense", [s, seq, fixed], [ca.vertcat(captured, visible)])
    cv, stepped = ca.SX.sym("cv", 2 * NX), ca.SX.sym("stepped", nc + NFIN)
    sample = q["sample"] > SAMPLE_THRESHOLD
    u0, u1, rest = _after_control(st, q, f, sample, stepped[:nc], stepped[nc:], cv[:NX], cv[NX:])
    act = ca.Function("remus_lane_act", [s, seq, fixed, cv, stepped], [u0, u1, rest])
    offsets = {
        "REMUS_P": F.slice("p").start,
        "REMUS_VC": F.slice("current").start,
        "REMUS_DT": F.slice("dt").start,
        "REMUS_GAINS": F.slice("gains").start,
        "REMUS_XC": S.slice("xc").start,
        "REMUS_CMD": S.slice("cmd").start,
        "REMUS_SAMPLE": SEQ.index("sample"),
        "REMUS_REF": SEQ.slice("ref").start,
        "REMUS_NC": nc,
        "REMUS_NCMD": NFIN,
        "REMUS_SAMPLE_THRESHOLD": SAMPLE_THRESHOLD,
    }
    return LaneParts(sense, ctrl, act, rk4_step_function(), offsets)


@cache
def _loop(ctrl: ca.Function | None, nc: int, ng: int) -> Loop:
    return Loop(loop_body(ctrl, nc, ng))


@cache
def lane_loop(ctrl: ca.Function, nc: int, ng: int) -> LaneLoop | None:
    """The closed loop of a compiled autopilot step as a :class:`~remus_control.lanes.LaneLoop` (built on first use).

    None when the step calls a solver (its runs go one at a time).
    """
    if calls_solver(ctrl):  # its runs go one at a time
        return None
    return LaneLoop(lambda: lane_parts(ctrl, nc, ng))


def calls_solver(ctrl: ca.Function) -> bool:
    """True when a compiled autopilot step, or a function it calls, is not an expression (an MPC's QP solver)."""
    return not made_of(ctrl, EXPRESSIONS)


def solver_in_loop(autopilot) -> bool:
    """True when an autopilot's compiled step calls a solver (:func:`calls_solver`): its runs go one at a time, each costly."""
    ctrl = loop_step(autopilot)
    return ctrl is not None and calls_solver(ctrl)


class SteppedFromPython:
    """An autopilot the closed loop steps from Python each sample (its compiled step hidden), recording what it saw and said.

    ``y``, ``ref`` and ``cmd`` hold, sample by sample, the measurement and references the
    autopilot was given and the command it returned; every other attribute is the
    autopilot's. For replaying a run (the C export's check) and timing the Python path.
    """

    casadi_step = None
    gains = np.zeros(0)
    xc0 = np.zeros(0)
    n_state = 0

    def __init__(self, autopilot):
        self._ap, self.y, self.ref, self.cmd = autopilot, [], [], []
        self.source = autopilot  # the autopilot stepped (propulsion reads its depth reference model)

    def __getattr__(self, name):
        return getattr(self._ap, name)

    def reset(self) -> None:
        self._ap.reset()

    def step(self, y, ref) -> np.ndarray:
        cmd = self._ap.step(y, ref)
        self.y.append(np.array(y, float))
        self.ref.append(np.array(ref, float))
        self.cmd.append(np.array(cmd, float))
        return cmd


def loop_step(autopilot) -> ca.Function | None:
    """The autopilot's step if it goes inside the compiled loop; None: the loop calls ``autopilot.step`` each sample.

    A step that calls a solver casadi cannot generate C for (qpOASES) runs from Python.
    """
    ctrl = autopilot.casadi_step
    return ctrl if ctrl is not None and generates_c(ctrl) else None


def prepare(autopilot, lanes: bool = False) -> Loop:
    """Build (or load) the compiled closed loop of an autopilot now; forked workers then inherit it.

    ``lanes=True``: its :func:`lane_loop` too (a campaign's runs go side by side).
    """
    ctrl = loop_step(autopilot)
    if lanes and ctrl is not None and (lane := lane_loop(ctrl, autopilot.n_state, len(autopilot.gains))) is not None:
        lane.is_compiled  # noqa: B018 - builds it
    return _loop(ctrl, autopilot.n_state if ctrl is not None else 0, len(autopilot.gains) if ctrl is not None else 0)


def closed_loop_flight(
    vehicle: Vehicle,
    autopilot,
    x0,
    t_final: float,
    reference: Reference,
    *,
    dt: float = 0.01,
    actuator: Actuator | None = None,
    sensors: SensorSuite | None = None,
    environment: Environment | None = None,
    thrust: tuple | None = None,
    fins0=None,
    theta_limit: float = THETA_LIMIT,
    delay: float = 0.0,
):
    """Fly the nonlinear 6-DOF model under an autopilot, as a flight generator.

    It yields its compiled loop's :class:`~remus_control.flights.LoopCall` (none when the
    autopilot is stepped from Python), is sent the call's result and returns the
    :class:`Trajectory` (:func:`~remus_control.flights.drive`; :func:`~remus_control.flights.drive_many`
    flies many, their loops side by side). :func:`simulate_closed_loop` flies it to its end.

    Parameters
    ----------
    vehicle : Vehicle
        The plant (may differ from the vehicle the autopilot was designed on).
    autopilot : Autopilot
        Any autopilot of :mod:`remus_control.autopilots` (``reset()`` is called).
    x0 : array_like, shape (12,)
        Initial state.
    t_final : float
        Duration (s).
    reference : Reference
        Depth and heading references.
    dt : float
        RK4 step of the plant (s); the autopilot's sample time must be a
        multiple of it.
    actuator : Actuator, optional
        Fin limits, rate limit, servo lag, misalignment; default: the vehicle's
        fin limit and rate limit.
    sensors : SensorSuite, optional
        What the autopilot sees (default :data:`~remus_control.sensors.IDEAL`: the state itself).
    environment : Environment, optional
        Constant current.
    thrust : (X_prop, K_prop), optional
        Propeller; default the autopilot's trim thrust and the vehicle's torque. ``X_prop``
        may be a function of time (N; a speed profile's thrust), held over each plant step.
    fins0 : array_like, shape (2,), optional
        Initial fin angles; default the autopilot's trim fins.
    delay : float
        Computation delay (s): a sample's command takes effect this much later, at most
        one sample time, a multiple of ``dt`` (0: at once).

    Returns
    -------
    Trajectory
        (The flight's return value.) With ``extra`` signals ``delta_s_cmd, delta_r_cmd, z_ref, psi_ref``.
    """
    x0 = vector(x0, "x0", (NX,))
    t_final = number(t_final, "t_final", 0.0, 1e6, open_low=True)
    dt = number(dt, "dt", 0.0, 1.0, open_low=True)
    actuator = actuator or Actuator(limit=vehicle.delta_max, rate_limit=vehicle.delta_rate_max)
    sensors = sensors if sensors is not None else IDEAL
    environment = environment or Environment()
    ratio = autopilot.dt / dt
    n_sub = int(round(ratio))
    if n_sub < 1 or abs(ratio - n_sub) > 1e-9:
        raise SimulationError(f"sample time {autopilot.dt} s is not a multiple of the plant step {dt} s")
    delay = number(delay, "delay", 0.0, autopilot.dt + 1e-12)
    m_delay = int(round(delay / dt))
    if abs(m_delay * dt - delay) > 1e-9:
        raise ArgumentError(f"must be a multiple of the plant step {dt} s, got {delay} s", where="delay")
    n_samples = int(math.ceil(t_final / autopilot.dt - 1e-9))
    n = n_samples * n_sub
    t = np.arange(n + 1) * dt
    autopilot.reset()
    trim = autopilot.trim
    if thrust is not None and callable(thrust[0]):
        X_prop, K_prop = np.asarray(thrust[0](t), float), float(thrust[1])
    else:
        X_prop, K_prop = vector(thrust, "thrust", (2,)) if thrust is not None else (trim.u[INPUT_INDEX["X_prop"]], vehicle.K_prop)
        X_prop = np.full(len(t), X_prop)
    fins = np.array([trim.u[INPUT_INDEX[f]] for f in FIN_NAMES]) if fins0 is None else vector(fins0, "fins0", (NFIN,))
    refs = reference(t)
    ctrl = loop_step(autopilot)
    loop = prepare(autopilot)
    gains = autopilot.gains if ctrl is not None else np.zeros(0)
    fixed = fixed_layout(len(gains)).pack(
        p=model_parameters(vehicle),
        current=environment.vector(),
        dt=dt,
        K_prop=K_prop,
        actuator=actuator.vector(dt),
        immediate=1.0 if m_delay == 0 else 0.0,
        gains=gains,
    )
    seq = sequence_template(sensors.channels, n, n_sub, dt, m_delay)
    seq[:, SEQ.slice("ref")] = refs[:-1]
    sensors.noise(n, n_sub, dt, out=seq[:, SEQ.slice("noise")])
    seq[:, SEQ.index("X_prop")] = X_prop[:-1]
    S_layout = state_layout(autopilot.n_state if ctrl is not None else 0)
    xc0 = autopilot.xc0 if ctrl is not None else []
    s0 = S_layout.pack(x=x0, fins=fins, captured=x0, visible=x0, xc=xc0, cmd=fins, pending=fins)
    if ctrl is not None:
        S, _, done = yield LoopCall(loop, lane_loop(ctrl, autopilot.n_state, len(gains)), s0, seq, fixed)
    else:
        S = np.zeros((n, len(s0)))
        s = s0
        done = n
        measure = measure_function()
        for k in range(n_samples):
            a, b = k * n_sub, (k + 1) * n_sub
            _, y = measure(
                s[S_layout.slice("captured")],
                s[S_layout.slice("visible")],
                s[S_layout.slice("x")],
                *(seq[a, SEQ.slice(part)] for part in ("capture", "release", "noise")),
            )
            seq[a, SEQ.slice("command")] = autopilot.step(np.array(y).ravel(), refs[a])
            S[a:b], _, d = loop.run(s, seq[a:b], fixed)
            if d < n_sub:
                done = a + d
                break
            s = S[b - 1]
    x = np.vstack([x0, S[:, S_layout.slice("x")]])
    fin_hist = np.vstack([fins, S[:, S_layout.slice("fins")]])
    cmd = S_layout.slice("cmd")
    cmd_hist = np.vstack([S[0, cmd], S[:, cmd]]) if n else fin_hist
    if done < n:
        x[done + 2 :] = np.nan
    u = np.zeros((n + 1, len(INPUT_NAMES)))
    for k, f in enumerate(FIN_NAMES):
        u[:, INPUT_INDEX[f]] = fin_hist[:, k] + actuator.offset[k]
    u[:, INPUT_INDEX["X_prop"]], u[:, INPUT_INDEX["K_prop"]] = X_prop, K_prop
    extra = {f"{f}_cmd": cmd_hist[:, k] for k, f in enumerate(FIN_NAMES)}
    extra.update({name: refs[:, k] for k, name in enumerate(REFERENCE_NAMES)})
    extra.update({f"{f}_servo": fin_hist[:, k] for k, f in enumerate(FIN_NAMES)})
    check_trajectory(t, x, theta_limit)
    return Trajectory(t=t, x=x, u=u, vehicle=vehicle.name, extra=extra)


simulate_closed_loop = driven(closed_loop_flight, "simulate_closed_loop", "Fly the nonlinear 6-DOF model under an autopilot.")
