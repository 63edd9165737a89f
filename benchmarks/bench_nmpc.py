"""Nonlinear MPC on the package's casadi model: per-sample solve time and constraints, a 5 m dive plus a 90 deg turn.

Run: python benchmarks/bench_nmpc.py [--horizon 20] [--schemes rti-qrqp,rti-osqp,ipopt] [--qp-solvers osqp,daqp] [--long-horizon]
Target (issue 13): median <= 5 ms, p99 <= 20 ms per sample for N = 20 at 0.1 s, constraints active.

A prototype for the ``nmpc`` method, not a shipped autopilot. Prediction model: the one
casadi model (``model.symbolic()``), x and y dropped (nothing depends on them: 10
states), thrust held at the trim's, one RK4 step of 0.1 s per shooting interval;
multiple shooting over N intervals; decision variables the states, the fin angles and
one slack of the pitch limit per node. Hard: fin angle and fin rate. Soft: pitch within
+-30 deg of trim. Cost: depth and wrapped heading error, w/q/r, fin and fin-move weights.
Schemes: ``rti-*`` is a real-time iteration (casadi ``sqpmethod`` with ``max_iter`` 1,
exact Hessian, warm-started from the shifted previous solution and multipliers) with the
named QP solver; ``ipopt`` solves each sample to convergence, warm-started. The plant is
the same model at 0.01 s RK4 (the simulator's step). Every figure is printed, not asserted.
"""

import argparse
import math
import time
from pathlib import Path

import casadi as ca
import numpy as np

from remus_control.autopilots.nmpc import PREDICTED, reduced_dynamics
from remus_control.model import INPUT_INDEX, NPARAM, STATE_INDEX, model_parameters
from remus_control.simulate import rk4_step, rk4_step_function
from remus_control.trim import trim
from remus_control.vehicle import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
KEEP = PREDICTED  # x, y do not enter the dynamics
DEG = math.pi / 180
#: Fin rate limit of the shipped designs' servo (deg/s in their files), rad/s.
RATE_LIMIT = 40 * DEG


def build(vehicle, tp, N: int, dt: float, scheme: str):
    nx, nu = len(KEEP), 2
    X_prop = tp.u[INPUT_INDEX["X_prop"]]

    xs, us = ca.SX.sym("x", nx), ca.SX.sym("u", nu)

    plant = reduced_dynamics(vehicle)  # the method's reduction of the one model
    F = ca.Function("F", [xs, us], [rk4_step(lambda xr, u: plant(xr, u, X_prop), xs, us, us, dt)])

    opti_x = ca.SX.sym("X", nx, N + 1)
    opti_u = ca.SX.sym("U", nu, N)
    slack = ca.SX.sym("s", N)
    par = ca.SX.sym("par", nx + nu + 2)  # x0, last command, z_ref, psi_ref
    x0, u_last, z_ref, psi_ref = par[:nx], par[nx : nx + nu], par[nx + nu], par[nx + nu + 1]
    iz, ipsi, itheta = KEEP.index("z"), KEEP.index("psi"), KEEP.index("theta")
    iw, iq, ir = KEEP.index("w"), KEEP.index("q"), KEEP.index("r")
    theta0 = tp.x[STATE_INDEX["theta"]]
    u_trim = np.array([tp.u[INPUT_INDEX["delta_s"]], tp.u[INPUT_INDEX["delta_r"]]])
    J = 0
    g, lbg, ubg = [opti_x[:, 0] - x0], [0] * nx, [0] * nx
    rate = RATE_LIMIT * dt
    for k in range(N):
        xk, uk = opti_x[:, k + 1], opti_u[:, k]
        g.append(opti_x[:, k + 1] - F(opti_x[:, k], uk))
        lbg += [0] * nx
        ubg += [0] * nx
        du = uk - (u_last if k == 0 else opti_u[:, k - 1])
        g.append(du)
        lbg += [-rate] * nu
        ubg += [rate] * nu
        g.append(xk[itheta] - theta0 - slack[k])
        lbg += [-30 * DEG]
        ubg += [30 * DEG]
        e_psi = ca.atan2(ca.sin(xk[ipsi] - psi_ref), ca.cos(xk[ipsi] - psi_ref))
        J += 1.0 * (xk[iz] - z_ref) ** 2 + 20.0 * e_psi**2 + 5.0 * xk[iw] ** 2 + 20.0 * xk[iq] ** 2 + 20.0 * xk[ir] ** 2
        J += 1.0 * ca.sumsqr(uk - u_trim) + 50.0 * ca.sumsqr(du) + 1e4 * slack[k] ** 2 + 1e2 * slack[k]
    w = ca.vertcat(ca.vec(opti_x), ca.vec(opti_u), slack)
    lim = vehicle.delta_max
    lbw = np.concatenate([np.full(nx * (N + 1), -np.inf), np.full(nu * N, -lim), np.zeros(N)])
    ubw = np.concatenate([np.full(nx * (N + 1), np.inf), np.full(nu * N, lim), np.full(N, np.inf)])
    nlp = {"x": w, "p": par, "f": J, "g": ca.vertcat(*g)}
    if scheme == "ipopt":
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.warm_start_init_point": "yes", "ipopt.sb": "yes"}
        solver = ca.nlpsol("nmpc", "ipopt", nlp, opts)
    else:
        qp = scheme.split("-", 1)[1]
        qp_opts = {"qrqp": {"print_iter": False, "print_header": False, "error_on_fail": False}}.get(
            qp, {"verbose": False, "error_on_fail": False} if qp == "osqp" else {"error_on_fail": False}
        )
        if qp == "osqp":
            qp_opts = {"osqp": {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6}, "error_on_fail": False}
        opts = {
            "qpsol": qp,
            "qpsol_options": qp_opts,
            "max_iter": 1,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "print_time": False,
            "error_on_fail": False,
            "convexify_strategy": "regularize",
        }
        solver = ca.nlpsol("nmpc", "sqpmethod", nlp, opts)
    return solver, F, lbw, ubw, np.array(lbg, float), np.array(ubg, float), nx, nu


def closed_loop(scheme: str, N: int, T: float = 60.0, dt: float = 0.1):
    v = load_vehicle()
    tp = trim(v, 1.5)
    solver, F, lbw, ubw, lbg, ubg, nx, nu = build(v, tp, N, dt, scheme)
    step = rk4_step_function()
    p = model_parameters(v)
    assert len(p) == NPARAM
    x = tp.x.copy()
    z_ref, psi_ref = x[STATE_INDEX["z"]] + 5.0, x[STATE_INDEX["psi"]] + 90 * DEG
    u = np.array([tp.u[INPUT_INDEX["delta_s"]], tp.u[INPUT_INDEX["delta_r"]]])
    xr = np.array([x[STATE_INDEX[n]] for n in KEEP])
    w0 = np.concatenate([np.tile(xr, N + 1), np.tile(u, N), np.zeros(N)])
    lam_x, lam_g = np.zeros(len(w0)), np.zeros(len(lbg))
    times, fins, rates, thetas, z_hist, psi_hist = [], [], [], [], [], []
    for _k in range(int(round(T / dt))):
        xr = np.array([x[STATE_INDEX[n]] for n in KEEP])
        par = np.concatenate([xr, u, [z_ref, psi_ref]])
        t0 = time.perf_counter()
        sol = solver(x0=w0, p=par, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg, lam_x0=lam_x, lam_g0=lam_g)
        times.append(time.perf_counter() - t0)
        wopt = np.array(sol["x"]).ravel()
        lam_x, lam_g = np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel()
        U = wopt[nx * (N + 1) : nx * (N + 1) + nu * N].reshape(N, nu)
        u_new = np.clip(U[0], -v.delta_max, v.delta_max)
        rates.append(np.max(np.abs(u_new - u)) / dt)
        u = u_new
        # shift the guess one interval
        Xo = wopt[: nx * (N + 1)].reshape(N + 1, nx)
        w0 = np.concatenate([np.vstack([Xo[1:], Xo[-1:]]).ravel(), np.vstack([U[1:], U[-1:]]).ravel(), np.zeros(N)])
        uin = np.array([u[0], u[1], tp.u[INPUT_INDEX["X_prop"]], v.K_prop])
        for _ in range(int(round(dt / 0.01))):
            x = np.array(step(x, uin, uin, p, np.zeros(3), 0.01)).ravel()
        fins.append(np.max(np.abs(u)))
        thetas.append(abs(x[STATE_INDEX["theta"]] - tp.x[STATE_INDEX["theta"]]))
        z_hist.append(x[STATE_INDEX["z"]] - z_ref)
        psi_hist.append(
            math.degrees(math.atan2(math.sin(x[STATE_INDEX["psi"]] - psi_ref), math.cos(x[STATE_INDEX["psi"]] - psi_ref)))
        )
    t = np.array(times) * 1e3
    return {
        "median_ms": float(np.median(t)),
        "p99_ms": float(np.percentile(t, 99)),
        "max_ms": float(np.max(t)),
        "peak_fin_deg": math.degrees(max(fins)),
        "fin_limit_deg": math.degrees(v.delta_max),
        "peak_rate_deg_s": math.degrees(max(rates)),
        "rate_limit_deg_s": math.degrees(RATE_LIMIT),
        "peak_pitch_dev_deg": math.degrees(max(thetas)),
        "final_depth_error_m": float(abs(z_hist[-1])),
        "final_heading_error_deg": float(abs(psi_hist[-1])),
        "saturated_samples": int(sum(f >= v.delta_max - 1e-9 for f in fins)),
    }


def timed(cls):
    """``cls`` (SteppedFromPython) whose every step is timed (s, in ``times``)."""

    class Timed(cls):
        def __init__(self, autopilot):
            super().__init__(autopilot)
            self.times = []

        def step(self, y, ref):
            t0 = time.perf_counter()
            cmd = super().step(y, ref)
            self.times.append(time.perf_counter() - t0)
            return cmd

    return Timed


def shipped(path: str, qp_solver: str, raw_heading: bool = False) -> dict:
    """The shipped method as it flies (Kalman filter, REMUS sensors, the same manoeuvre) with the given QP solver.

    ``raw_heading``: without its heading reference model (``[reference] heading_rate_deg_s = 0``), so the 90 deg
    step reaches the law at once and the fin angle and rate limits are active (behind the reference model they are
    not on this manoeuvre): the target's "constraints active" case, the same law.

    osqp: the sparse Gauss-Newton iteration stepped from Python (per-sample times of the iteration).
    daqp: the condensed iteration, one casadi function: its per-sample time called from Python, and the
    whole closed loop compiled (per sample all-in: the step in C plus ten plant steps).
    """
    from remus_control.closedloop import SteppedFromPython, loop_step, prepare
    from remus_control.designs import load_design
    from remus_control.manoeuvre import run_manoeuvre

    Timed = timed(SteppedFromPython)
    changes = {"depth.qp_solver": qp_solver} | ({"reference.heading_rate_deg_s": 0.0} if raw_heading else {})
    d = load_design(path).with_params(changes)
    ap = d.build_flown()
    kw = {"depth_step": 5.0, "heading_step": 90 * DEG}
    stepped = Timed(ap)
    res = run_manoeuvre(d, autopilot=stepped, **kw)  # every sample's step (filter, reference model, NMPC) from Python
    t = np.array(stepped.times) * 1e3
    compiled = ""
    if loop_step(ap) is not None:
        prepare(ap)
        t0 = time.perf_counter()
        res_c = run_manoeuvre(d, autopilot=ap, **kw)
        wall = time.perf_counter() - t0
        diff = float(np.nanmax(np.abs(res_c.trajectory.x - res.trajectory.x)))
        compiled = (
            f"; compiled closed loop {wall / len(t) * 1e3:.3f} ms per sample all-in "
            f"(state difference to the Python-stepped run {diff:.2g})"
        ) + rewrites_ratio(prepare(ap), lambda: run_manoeuvre(d, autopilot=ap, **kw), len(t))
    n = int(round(d.sample_time / d.plant_dt))
    cmd = np.column_stack([res.trajectory.extra["delta_s_cmd"][::n], res.trajectory.extra["delta_r_cmd"][::n]])
    lim = math.radians(d.actuator["fin_limit_deg"])
    theta = np.abs(res.trajectory.x[:, STATE_INDEX["theta"]] - ap.trim.x[STATE_INDEX["theta"]])
    label = f"shipped {qp_solver}" + (" (heading unshaped)" if raw_heading else "")
    print(
        f"{label:<13} median {np.median(t):7.2f} ms  p99 {np.percentile(t, 99):7.2f} ms  "
        f"max {t.max():7.2f} ms | "
        f"fin peak {math.degrees(np.abs(cmd).max()):.2f}/{math.degrees(lim):.1f} deg "
        f"({int(np.sum(np.abs(cmd).max(axis=1) >= lim - 1e-9))} samples at the limit), "
        f"rate peak {math.degrees(np.abs(np.diff(cmd, axis=0)).max() / d.sample_time):.1f}/"
        f"{d.actuator['fin_rate_limit_deg_s']:.0f} deg/s, pitch dev {math.degrees(theta.max()):.1f} deg, "
        f"final errors {res.metrics['depth_error_m']:.3f} m / {res.metrics['heading_error_deg']:.2f} deg{compiled}"
    )
    return {"median_ms": float(np.median(t)), "p99_ms": float(np.percentile(t, 99)), "max_ms": float(t.max())}


def rewrites_ratio(loop, fly, samples: int, rounds: int = 15) -> str:
    """The compiled loop alone on one flight's inputs (``fly()``), as shipped against casadi's sparse product as it
    wrote it and against casadi's C as it is, in turn (``codegen.REWRITES``): ms a sample, and whether the bits agree."""
    import statistics

    from _timing import replay_in_turn, round_ratio

    from remus_control.codegen import Loop
    from remus_control.qp_setup import keep_setup

    with loop.recorded() as seen:
        fly()
    loops = {"shipped": loop, "product as is": Loop(loop.body, rewrites=(keep_setup,)), "as is": Loop(loop.body, rewrites=())}
    times, same = replay_in_turn(loops, seen, rounds)
    per = {k: statistics.median(v) / samples * 1e3 for k, v in times.items()}
    return (
        f"; the loop alone {per['shipped']:.3f} ms CPU a sample (median of {rounds} rounds in turn), "
        f"{per['product as is']:.3f} with casadi's sparse product ({round_ratio(times, 'product as is', 'shipped')}), "
        f"{per['as is']:.3f} with casadi's C as it is ({round_ratio(times, 'as is', 'shipped')}); the same bits: {same}"
    )


def long_horizon(path: str) -> None:
    """The shipped design with 4 s of prediction (``steps_per_interval = 2``) on DAQP: per-sample time on the
    dive-and-turn (step called from Python) and the small depth steps' overshoot (docs/nmpc.md)."""
    from remus_control.closedloop import SteppedFromPython
    from remus_control.designs import load_design
    from remus_control.manoeuvre import check_design, run_manoeuvre

    d = load_design(path).with_params({"depth.qp_solver": "daqp", "depth.steps_per_interval": 2})
    stepped = timed(SteppedFromPython)(d.build_flown())
    run_manoeuvre(d, autopilot=stepped, depth_step=5.0, heading_step=90 * DEG)
    t = np.array(stepped.times) * 1e3
    cells = []
    for step in (0.25, 0.5, -1.0):
        r = run_manoeuvre(d, depth_step=step, heading_step=0.0)
        failed = [x["metric"] for x in check_design(d, r.metrics) if not x["passed"]]
        cells.append(
            f"{step:g} m: overshoot {r.metrics['depth_overshoot_m']:.3f} m{' FAIL ' + ','.join(failed) if failed else ''}"
        )
    print(
        f"{'4 s horizon':<13} median {np.median(t):7.2f} ms  p99 {np.percentile(t, 99):7.2f} ms  max {t.max():7.2f} ms | "
        + "; ".join(cells)
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizon", type=int, default=20)
    ap.add_argument("--schemes", default="rti-qrqp,rti-osqp,ipopt")
    ap.add_argument("--design", default=str(ROOT / "designs/depth_heading_nmpc.toml"), help="also time this shipped nmpc design")
    ap.add_argument("--qp-solvers", default="osqp,daqp", help="the shipped design with each of these QP solvers")
    ap.add_argument("--long-horizon", action="store_true", help="also the shipped design with 4 s of prediction on DAQP")
    args = ap.parse_args(argv)
    print(f"NMPC, N = {args.horizon} at 0.1 s, 10-state casadi model, 5 m dive + 90 deg turn at 1.5 m/s, 60 s")
    for scheme in filter(None, args.schemes.split(",")):  # --schemes "": the shipped design alone
        r = closed_loop(scheme, args.horizon)
        print(
            f"{scheme:<10} median {r['median_ms']:7.2f} ms  p99 {r['p99_ms']:7.2f} ms  max {r['max_ms']:7.2f} ms | "
            f"fin peak {r['peak_fin_deg']:.2f}/{r['fin_limit_deg']:.1f} deg ({r['saturated_samples']} samples at the limit), "
            f"rate peak {r['peak_rate_deg_s']:.1f}/{r['rate_limit_deg_s']:.0f} deg/s, "
            f"pitch dev {r['peak_pitch_dev_deg']:.1f} deg, "
            f"final errors {r['final_depth_error_m']:.3f} m / {r['final_heading_error_deg']:.2f} deg"
        )
    if args.design:
        for qp_solver in args.qp_solvers.split(","):
            shipped(args.design, qp_solver)
            shipped(args.design, qp_solver, raw_heading=True)
        if args.long_horizon:
            long_horizon(args.design)
    print("target: median <= 5 ms, p99 <= 20 ms")


if __name__ == "__main__":
    main()
