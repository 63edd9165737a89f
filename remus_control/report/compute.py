"""Every number of a design report, computed (nothing typed in): the data behind the pages."""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import casadi
import control
import numpy as np
import scipy

from ..analysis import closed_loop_linear, frequency_response, margins_from_response, minimal_poles, transmission_zeros
from ..designs import Design
from ..errors import DesignError, TrimError
from ..executors import flights_across
from ..fileio import json_ready
from ..linear_quality import coupling_report
from ..linearize import decouple, linearize
from ..loops import LOOPS
from ..manoeuvre import check_design, design_margins, loop_autopilot, run_manoeuvre
from ..metrics import step_figures
from ..requirements import check_requirements, margin_requirements
from ..scenarios import Scenario, scenario_set
from ..sensors import IDEAL
from ..trim import trim
from ..version import __version__

__all__ = ["compute_report"]


def _c(z) -> list:
    return [float(np.real(z)), float(np.imag(z))]


def output_loop(L_parts: dict, out: str, w: np.ndarray, h: float) -> dict:
    """Margins with the loop broken at the measured output ``out`` (the tracked depth or heading).

    ``L_parts`` maps each measured state to the response of ``K_i P_i`` on ``w``;
    with ``u = sum K_i y_i`` the loop at output j is ``-K_j P_j / (1 - sum_{i != j} K_i P_i)``.
    """
    rest = sum(v for k, v in L_parts.items() if k != out)
    Lo = -L_parts[out] / (1 - rest)
    m = margins_from_response(Lo, w)
    keys = ("gain_margin_db", "phase_margin_deg", "gain_crossover_rad_s")
    return {**{k: m[k] for k in keys}, "response": Lo}


def compute_report(design: Design, jobs: int = 1) -> dict:
    """Run everything a report shows; returns ``{"metrics": JSON-ready numbers, "data": arrays for figures}``.

    ``jobs``: worker processes for its sets of flights (the steps set and the envelope) or the
    margins at the envelope speeds (:func:`~remus_control.executors.flights_across`), the
    same results with any number.
    """
    vehicle = design.vehicle()
    ap = design.build(vehicle)
    # as it flies: with its companion holding the other axis (a design without one flies the autopilot it builds)
    flown = ap if design.companion_design() is None else design.build_flown(vehicle)
    envelope = EnvelopePlan.of(design, vehicle, ap, flown)
    steps = scenario_set(design, "steps")
    # on workers, while this process computes the rest: the margins at the envelope speeds, and the two sets'
    # flights when a solver is in the autopilot's step (else they fly here, in SIMD lanes, as the margins go on)
    with flights_across(design, flown, envelope.scenarios + steps, jobs, along=envelope.margin_calls()) as flights:
        metrics, data = analyse(design, vehicle, ap, flown)
        runs, envelope_margins = flights()
    n = len(envelope.scenarios)
    metrics["envelope"] = envelope.rows(runs[:n], envelope_margins)
    metrics["verification"] = steps_verdict(steps, runs[n:])
    data.update(design=design, autopilot=ap, vehicle=vehicle)
    return {"metrics": json_ready(metrics), "data": data}


def analyse(design: Design, vehicle, ap, flown) -> tuple[dict, dict]:
    """All of a report but its envelope and steps set: the metrics (in the page's order) and the figures' arrays."""
    tp = ap.trim
    full = linearize(vehicle, tp)
    pitch, yaw = decouple(full)
    margins = design_margins(design, flown, vehicle)  # the loops it flies: on the full model, the other loop closed
    unstable = [lp for lp, a in margins.loops.items() if not a.closed_loop_stable]
    if unstable:
        raise DesignError(
            f"{design.path}: the linear closed loop of the {' and '.join(unstable)} loop is unstable "
            "at the design trim; no report for an unstable design"
        )
    run = run_manoeuvre(design, autopilot=flown)
    m = design.manoeuvre
    big = run_manoeuvre(
        design,
        autopilot=flown,
        depth_step=LOOPS["depth"].step(m, large=True) if "depth" in design.loops else 0.0,
        heading_step=LOOPS["heading"].step(m, large=True) if "heading" in design.loops else 0.0,
        duration=max(m["duration_s"], 120.0),
    )
    metrics_all = dict(run.metrics)
    metrics_all.update(margins.worst)
    requirements = [{**r, "default": r["requirement"] in design.default_requirements} for r in check_design(design, metrics_all)]
    coupling = coupling_report(full).to_dict()

    plant = {}
    for loop in design.loops:
        spec = LOOPS[loop]
        sys = (pitch if loop == "depth" else yaw).sys
        fin, out = spec.fin, spec.tracked
        zeros = transmission_zeros(sys[sys.find_output(out), 0])
        poles = np.linalg.eigvals(sys.A)
        plant[loop] = {
            "states": list(sys.state_labels),
            "input": fin,
            "A": sys.A.tolist(),
            "B": sys.B.ravel().tolist(),
            "poles": [_c(p) for p in sorted(poles, key=lambda p: (p.real, p.imag))],
            "zeros_to_" + out: [_c(z) for z in sorted(zeros, key=lambda p: (p.real, p.imag))],
            "open_loop_stable": bool(np.all(poles.real < -1e-9)),
            "unstable_poles": int(np.sum(poles.real > 1e-9)),
        }

    freq, time_dom, cl_poles, data = {}, {}, {}, {"loops": {}}
    h = ap.dt
    for loop in design.loops:
        spec = LOOPS[loop]
        sub = ap if len(design.loops) == 1 else loop_autopilot(ap, loop)
        a = margins.loops[loop]
        fin, out = spec.fin, spec.tracked
        parts = {}
        for i, s in enumerate(spec.states):
            Ki = control.ss(a.K.A, a.K.B[:, i : i + 1], a.K.C, a.K.D[:, i : i + 1], h)
            Pi = control.ss(a.P.A, a.P.B, a.P.C[i : i + 1], a.P.D[i : i + 1], h)
            parts[s] = frequency_response(control.ss(Ki * Pi), a.w, h)
        outer = output_loop(parts, out, a.w, h)
        freq[loop] = a.to_dict()
        freq[loop]["output_loop"] = {k: v for k, v in outer.items() if k != "response"}
        freq[loop]["break_points"] = {"input": fin, "output": out}
        cl = closed_loop_linear(vehicle, sub, loop)
        cl_p, hidden = minimal_poles(cl)
        cl_poles[loop] = {
            "poles": [_c(p) for p in sorted(cl_p, key=lambda p: (abs(p), p.imag))],
            "hidden_modes": hidden,
            "max_abs": float(np.max(np.abs(cl_p))) if len(cl_p) else 0.0,
            "zeros": [_c(z) for z in transmission_zeros(cl[list(cl.output_labels).index(out), 0])],
        }
        # time domain: linear closed loop vs nonlinear. The linear loop has no fin limit: a small
        # step that keeps its fin demand within half the authority left at trim is where the two
        # must agree; on the design and large steps its fin demand is drawn against the limit.
        step = run.depth_step if loop == "depth" else run.heading_step
        big_step = big.depth_step if loop == "depth" else big.heading_step
        small_step, demand = small_signal_step(cl, spec, step, h, tp.u[spec.fin_index], design.actuator_model().limit)
        small = run_manoeuvre(  # ideal sensors: this one compares the models, not the noise
            design,
            autopilot=flown,
            depth_step=small_step if loop == "depth" else 0.0,
            heading_step=small_step if loop == "heading" else 0.0,
            sensors=IDEAL,
        )
        idx = spec.tracked_index
        entry = {}
        curves = {}
        for label, res, st in (("small_step", small, small_step), ("design_step", run, step), ("large_step", big, big_step)):
            tr = res.trajectory
            sub_n = int(round(h / design.plant_dt))
            tk = tr.t[::sub_n]
            y_nl = np.unwrap(tr.x[::sub_n, idx]) if spec.wraps else tr.x[::sub_n, idx]
            resp = control.forced_response(cl, tk, np.full(len(tk), st))
            y_lin = np.asarray(resp.outputs[list(cl.output_labels).index(out)]) + y_nl[0]
            fin_lin = np.asarray(resp.outputs[list(cl.output_labels).index(fin)]) + tp.u[spec.fin_index]
            scale = spec.scale
            band_abs = spec.band_si
            f_nl = step_figures(tk, y_nl, y_nl[0], y_nl[0] + st, m["settling_band_pct"], band_abs)
            f_lin = step_figures(tk, y_lin, y_nl[0], y_nl[0] + st, m["settling_band_pct"], band_abs)
            unit = spec.unit
            fix = lambda f, unit=unit, scale=scale: {  # noqa: E731
                "rise_time_s": f["rise_time_s"],
                "settling_time_s": f["settling_time_s"],
                "overshoot_pct": f["overshoot_pct"],
                f"steady_state_error_{unit}": f["final_error"] * scale,
            }
            entry[label] = {
                "step": st * scale,
                "unit": unit,
                "nonlinear": fix(f_nl),
                "linear": fix(f_lin),
                "max_difference": float(np.max(np.abs(y_nl - y_lin))) * scale,
                "max_difference_pct_of_step": float(np.max(np.abs(y_nl - y_lin)) / abs(st) * 100) if st else 0.0,
                "linear_peak_fin_deg": float(np.degrees(np.max(np.abs(fin_lin)))),
                "fin_limit_deg": design.actuator["fin_limit_deg"],
            }
            curves[label] = {
                "t": tk,
                "nl": y_nl * scale,
                "lin": y_lin * scale,
                "ref": (y_nl[0] + st) * scale,
                "fin_lin": np.degrees(fin_lin),
                "fin_nl": np.degrees(tr.signals[f"{fin}_servo"][::sub_n]),
                "fin_limit": design.actuator["fin_limit_deg"],
                "traj": tr,
            }
        entry["small_step"]["fin_demand_per_unit_step_deg"] = float(np.degrees(demand) / scale)
        time_dom[loop] = entry
        data["loops"][loop] = {"analysis": a, "outer": outer, "curves": curves, "cl": cl}

    tr = run.trajectory
    fins = {
        "fin_limit_deg": design.actuator["fin_limit_deg"],
        "fin_rate_limit_deg_s": design.actuator["fin_rate_limit_deg_s"],
        "peak_fin_deg": run.metrics["fin_angle_deg"],
        "peak_fin_rate_deg_s": run.metrics["fin_rate_deg_s"],
        "saturated_time_s": run.metrics["fin_saturated_time_s"],
    }
    off_axis = {
        k: v
        for k, v in run.metrics.items()
        if k in ("heading_excursion_deg", "depth_excursion_m", "roll_excursion_deg", "pitch_deg", "fin_limit_cycle_deg")
    }
    settings = ap.parameters()
    metrics = {
        "versions": {
            "remus_control": __version__,
            "numpy": np.__version__,
            "scipy": scipy.__version__,
            "control": control.__version__,
            "casadi": casadi.__version__,
        },
        "design": {
            "name": design.name,
            "file_sha256": design.digest,
            "method": design.method,
            "loop": design.loop,
            "description": design.description,
        },
        "vehicle": {"name": vehicle.name, "parameters_sha256": vehicle.digest(), "net_buoyancy_N": vehicle.B - vehicle.W},
        "summary": {
            "trim": tp.to_dict(),
            "sample_time_s": design.sample_time,
            "plant_dt_s": design.plant_dt,
            "parameters": settings,
            "actuator": dict(design.actuator),
            "manoeuvre": dict(design.manoeuvre),
            "companion": companion_summary(design, flown),
            "computation_delay_s": design.computation_delay,
            "envelope": dict(design.envelope),
        },
        "plant": plant,
        "coupling": coupling,
        "frequency": freq,
        "time": time_dom,
        "fins": fins,
        "off_axis": off_axis,
        "manoeuvre_metrics": run.metrics,
        "closed_loop": cl_poles,
        "requirements": requirements,
        "passed": all(r["passed"] for r in requirements),
    }
    data.update(run=run, big=big)
    return metrics, data


def small_signal_step(cl, spec, step: float, h: float, trim_fin: float, limit: float) -> tuple[float, float]:
    """A step of the design's sign whose linear fin demand stays within half the authority left at trim.

    Returns the step (SI; at most the design step) and the linear loop's peak fin
    deflection per unit step (rad per m or rad). The authority is the smaller side,
    ``limit - |trim fin|``; the step is rounded down to two significant digits of m or deg.
    """
    t = np.arange(0.0, 60.0 + h / 2, h)
    resp = control.forced_response(cl, t, np.ones(len(t)))
    demand = float(np.max(np.abs(np.asarray(resp.outputs[list(cl.output_labels).index(spec.fin)]))))
    authority = limit - abs(trim_fin)
    size = abs(step) if demand <= 0 else min(abs(step), 0.5 * authority / demand)
    shown = size * spec.scale  # rounded in the unit the report shows (m, deg)
    if shown > 0:
        digits = -int(np.floor(np.log10(shown))) + 1
        shown = float(np.floor(shown * 10**digits) / 10**digits)
    return float(np.copysign(shown / spec.scale, step if step else 1.0)), demand


@dataclass
class EnvelopePlan:
    """The speeds of a design's envelope, each with its trim at the design depth or why none is admissible.

    ``scenarios`` are the manoeuvres to fly, one per trimmed speed; :meth:`margin_calls`
    give the linear margins of the design's gains at each of those trims, and :meth:`rows`
    the envelope's table from both.
    """

    design: Design
    own: object
    speeds: list[float]
    trims: dict
    infeasible: dict

    @classmethod
    def of(cls, design: Design, vehicle, ap, flown) -> EnvelopePlan:
        """Trim the vehicle at every envelope speed, at the design trim's depth."""
        own = flown if len(design.loops) == 1 else ap  # the loops it flies: a single-loop design's with its companion
        z = own.trim.x[LOOPS["depth"].tracked_index]
        speeds = design.envelope_speeds()
        trims, infeasible = {}, {}
        for i, speed in enumerate(speeds):
            try:
                trims[i] = trim(vehicle, speed, depth=z)
            except TrimError as exc:
                infeasible[i] = {"speed_m_s": speed, "status": "INFEASIBLE", "error": f"no admissible trim: {exc.detail}"}
        return cls(design, own, speeds, trims, infeasible)

    @property
    def scenarios(self) -> list[Scenario]:
        """The design manoeuvre at each trimmed speed, in the envelope's order."""
        return [Scenario(f"speed {self.speeds[i]:g} m/s", "envelope", speed=self.speeds[i]) for i in self.trims]

    def margin_calls(self) -> list:
        """Per trimmed speed (in the order of :attr:`scenarios`), a call giving the worst margins of the design's
        gains on that speed's plant."""
        return [partial(worst_margins, self.design, self.own, tp) for tp in self.trims.values()]

    def rows(self, runs: list[dict], margins: list[dict]) -> list[dict]:
        """Per speed: the linear margins at that speed's own trim (design gains) and the nonlinear manoeuvre's
        figures (``runs``, flown from :attr:`scenarios`), or INFEASIBLE with the fin that trim would need."""
        out = [self.infeasible.get(i) for i in range(len(self.speeds))]
        for (i, tp), run, worst in zip(self.trims.items(), runs, margins):
            margin_failed = [
                r["requirement"]
                for r in check_requirements(margin_requirements(self.design.requirements), worst)
                if not r["passed"]
            ]
            out[i] = {
                "speed_m_s": self.speeds[i],
                "status": "FAIL" if margin_failed and run["status"] == "PASS" else run["status"],
                "error": run["error"],
                "delta_s_trim_deg": float(np.degrees(tp.u[0])),
                "margins": {k: worst[k] for k in ("gain_margin_db", "phase_margin_deg", "delay_margin_s") if k in worst},
                "metrics": run["metrics"],
                "failed": [r["requirement"] for r in run["rows"] if not r["passed"]] + margin_failed,
                "bounds": {r["requirement"]: r["bound"] for r in run["rows"]},  # scaled to the speed: what it was judged by
            }
        return out


def worst_margins(design: Design, autopilot, plant_trim) -> dict:
    """The worst of the linear margins of ``autopilot``'s loops on the plant trimmed at ``plant_trim``."""
    return design_margins(design, autopilot, plant_trim=plant_trim).worst


def steps_verdict(scenarios: list[Scenario], runs: list[dict]) -> dict:
    """The ``steps`` scenario set as ``verify`` flies it (``runs``, flown from ``scenarios``): per step,
    its status and what failed."""
    rows = [
        {"scenario": sc.name, "status": r["status"], "failed": [x["requirement"] for x in r["rows"] if not x["passed"]]}
        for sc, r in zip(scenarios, runs)
    ]
    return {"set": "steps", "runs": len(rows), "passed": sum(r["status"] == "PASS" for r in rows), "rows": rows}


def companion_summary(design: Design, flown) -> str:
    """Which design holds the axis a single-loop design leaves free (what the runs were flown with)."""
    if len(design.loops) > 1:
        return "none needed: the design closes both loops"
    comp = design.companion_design()
    if comp is None:
        return 'none: the other axis is flown free (companion = "none")'
    return f"{comp.name} ({comp.method}, {'/'.join(comp.loops)}), designed at this design's trim and sample time"
