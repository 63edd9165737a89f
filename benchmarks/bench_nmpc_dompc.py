"""do-mpc's NMPC (IPOPT) against our real-time iteration on the same model, horizon, cost and constraints, in one run.

Run (do-mpc only in the benchmark's environment, it is not a dependency of remus-control):

    python -m venv --system-site-packages /tmp/dompc-env && /tmp/dompc-env/bin/pip install do-mpc==5.1.2
    /tmp/dompc-env/bin/python benchmarks/bench_nmpc_dompc.py

Both controllers get the problem of ``bench_nmpc.py``: the package's casadi model (10
states, thrust at trim), one RK4 step of 0.1 s per interval (do-mpc as a *discrete*
model with that very step: the same discretisation), N = 20, the same stage cost, fin
angle bounds, the 40 deg/s fin rate (do-mpc: the last command as an extra state and a
nonlinear constraint on the move) and the soft +-30 deg pitch limit (do-mpc: its
soft-constraint penalty). do-mpc solves each sample with IPOPT (its default, warm-started
from the previous solution); ours is one real-time iteration (``sqpmethod``, one step, + OSQP,
the prototype scheme of docs/nmpc.md). Manoeuvre: a 5 m dive and a 90 deg turn from the
1.5 m/s trim, 60 s; the plant is the model at 0.01 s RK4 for both.
"""

import math
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_nmpc  # noqa: E402  (the shared problem and our RTI)

from remus_control.autopilots.nmpc import reduced_dynamics  # noqa: E402
from remus_control.model import INPUT_INDEX, STATE_INDEX, model_parameters  # noqa: E402
from remus_control.simulate import rk4_step, rk4_step_function  # noqa: E402
from remus_control.trim import trim  # noqa: E402
from remus_control.vehicle import load_vehicle  # noqa: E402

KEEP, DEG, RATE = bench_nmpc.KEEP, bench_nmpc.DEG, bench_nmpc.RATE_LIMIT


def dompc_closed_loop(N: int = 20, dt: float = 0.1, T: float = 60.0) -> dict:
    import do_mpc

    v = load_vehicle()
    tp = trim(v, 1.5)
    p = model_parameters(v)
    model = do_mpc.model.Model("discrete", "SX")
    xs = model.set_variable("_x", "x", (len(KEEP), 1))
    u_last = model.set_variable("_x", "u_last", (2, 1))
    u = model.set_variable("_u", "u", (2, 1))
    refs = model.set_variable("_tvp", "refs", (2, 1))
    X_prop, K_prop = tp.u[INPUT_INDEX["X_prop"]], v.K_prop

    plant = reduced_dynamics(v)  # the same reduction of the one model as ours
    model.set_rhs("x", rk4_step(lambda xr, uu: plant(xr, uu, X_prop), xs, u, u, dt))
    model.set_rhs("u_last", u)
    iz, ipsi, itheta, iw, iq, ir = (KEEP.index(n) for n in ("z", "psi", "theta", "w", "q", "r"))
    e_psi = ca.atan2(ca.sin(xs[ipsi] - refs[1]), ca.cos(xs[ipsi] - refs[1]))
    u_trim = np.array([tp.u[INPUT_INDEX["delta_s"]], tp.u[INPUT_INDEX["delta_r"]]])
    stage = (xs[iz] - refs[0]) ** 2 + 20.0 * e_psi**2 + 5.0 * xs[iw] ** 2 + 20.0 * xs[iq] ** 2 + 20.0 * xs[ir] ** 2
    stage += ca.sumsqr(u - u_trim)
    model.set_expression("stage", stage)
    model.set_expression("move", u - u_last)
    model.set_expression("pitch_dev", xs[itheta] - tp.x[STATE_INDEX["theta"]])
    model.setup()

    mpc = do_mpc.controller.MPC(model)
    mpc.settings.n_horizon = N
    mpc.settings.t_step = dt
    mpc.settings.store_full_solution = False
    mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"}
    mpc.set_objective(lterm=model.aux["stage"], mterm=ca.DM(0))
    mpc.set_rterm(u=50.0)  # the fin-move weight S of the shared problem
    mpc.bounds["lower", "_u", "u"] = -v.delta_max
    mpc.bounds["upper", "_u", "u"] = v.delta_max
    mpc.set_nl_cons("rate_up", model.aux["move"], ub=RATE * dt)
    mpc.set_nl_cons("rate_down", -model.aux["move"], ub=RATE * dt)
    mpc.set_nl_cons("pitch_up", model.aux["pitch_dev"], ub=30 * DEG, soft_constraint=True, penalty_term_cons=1e4)
    mpc.set_nl_cons("pitch_down", -model.aux["pitch_dev"], ub=30 * DEG, soft_constraint=True, penalty_term_cons=1e4)
    x = tp.x.copy()
    z_ref, psi_ref = x[STATE_INDEX["z"]] + 5.0, x[STATE_INDEX["psi"]] + 90 * DEG
    tvp = mpc.get_tvp_template()

    def tvp_fun(_t):
        for k in range(N + 1):
            tvp["_tvp", k, "refs"] = np.array([z_ref, psi_ref])
        return tvp

    mpc.set_tvp_fun(tvp_fun)
    mpc.setup()
    xr0 = np.concatenate([[x[STATE_INDEX[n]] for n in KEEP], u_trim])
    mpc.x0 = xr0
    mpc.u0 = u_trim
    mpc.set_initial_guess()
    step = rk4_step_function()
    times, fins, rates, thetas = [], [], [], []
    cmd = u_trim.copy()
    for _ in range(int(round(T / dt))):
        xr = np.concatenate([[x[STATE_INDEX[n]] for n in KEEP], cmd])
        t0 = time.perf_counter()
        new = np.asarray(mpc.make_step(xr.reshape(-1, 1))).ravel()
        times.append(time.perf_counter() - t0)
        rates.append(np.max(np.abs(new - cmd)) / dt)
        cmd = new
        uin = np.array([cmd[0], cmd[1], X_prop, K_prop])
        for _ in range(int(round(dt / 0.01))):
            x = np.array(step(x, uin, uin, p, np.zeros(3), 0.01)).ravel()
        fins.append(np.max(np.abs(cmd)))
        thetas.append(abs(x[STATE_INDEX["theta"]] - tp.x[STATE_INDEX["theta"]]))
    t = np.array(times) * 1e3
    psi_err = math.degrees(math.atan2(math.sin(x[STATE_INDEX["psi"]] - psi_ref), math.cos(x[STATE_INDEX["psi"]] - psi_ref)))
    return {
        "median_ms": float(np.median(t)),
        "p99_ms": float(np.percentile(t, 99)),
        "max_ms": float(t.max()),
        "peak_fin_deg": math.degrees(max(fins)),
        "peak_rate_deg_s": math.degrees(max(rates)),
        "peak_pitch_dev_deg": math.degrees(max(thetas)),
        "final_depth_error_m": abs(x[STATE_INDEX["z"]] - z_ref),
        "final_heading_error_deg": abs(psi_err),
    }


def main():
    ours = bench_nmpc.closed_loop("rti-osqp", 20)
    theirs = dompc_closed_loop(20)
    for name, r in (("ours: RTI, sqpmethod + OSQP", ours), ("do-mpc 5.1.2: IPOPT", theirs)):
        print(
            f"{name:<30} median {r['median_ms']:7.2f} ms  p99 {r['p99_ms']:7.2f} ms  max {r['max_ms']:7.2f} ms | "
            f"fin peak {r['peak_fin_deg']:.2f} deg, rate peak {r['peak_rate_deg_s']:.1f} deg/s (limit 40), "
            f"pitch dev {r['peak_pitch_dev_deg']:.1f} deg, final errors {r['final_depth_error_m']:.3f} m / "
            f"{r['final_heading_error_deg']:.2f} deg"
        )
    print(
        f"do-mpc / ours: median {theirs['median_ms'] / ours['median_ms']:.1f}x, p99 {theirs['p99_ms'] / ours['p99_ms']:.1f}x "
        "(same model, discretisation, horizon, cost and constraints; one run, this machine)"
    )
    design = str(Path(__file__).resolve().parents[1] / "designs/depth_heading_nmpc.toml")
    # the shipped scheme: condensed QP on DAQP, step called from Python, its heading unshaped so that the 90 deg step
    # takes the fins to their limits as it does do-mpc's (behind its heading reference model it does not)
    ship = bench_nmpc.shipped(design, "daqp", raw_heading=True)
    print(
        f"do-mpc / the shipped condensed iteration: median {theirs['median_ms'] / ship['median_ms']:.1f}x, "
        f"p99 {theirs['p99_ms'] / ship['p99_ms']:.1f}x (same model, discretisation, horizon and fin limits; the "
        "shipped design's own cost, 20 deg soft pitch, Kalman filter and REMUS sensors; same run)"
    )


if __name__ == "__main__":
    main()
