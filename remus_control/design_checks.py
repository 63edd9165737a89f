"""Validators of the sections of a design file that are not method parameters.

Each takes the table as read and the few design values it depends on, and returns the
checked table with its defaults; every error is a :class:`DesignError` naming the file,
the key and the allowed range.
"""

from __future__ import annotations

import math

from .errors import DesignError
from .loops import LOOPS
from .parameters import is_number
from .schema import ENVELOPE, LIMIT_CYCLE_DEFAULT, OFF_AXIS_DEFAULTS, REFERENCE, ROLL_DEFAULT, UNCERTAINTY, check_table

__all__ = ["design_requirements", "check_envelope", "check_uncertainty", "check_tune", "check_schedule", "check_reference"]


#: Default ``[schedule] authority_exponent``: the dive rate scaled by the fin left itself. 0.5 (measured
#: on the four authority-aware shipped designs) passes more: default set LQR 49 -> 51, PID 47 -> 48, MPC
#: 33 -> 44, H-infinity 39 -> 41 of 54; Monte Carlo 200 passed LQR 142 -> 156, PID 53 -> 69, MPC 86 -> 96,
#: H-infinity 33 -> 35 (the dives from 1.3 to 1.45 m/s settle in time), but at 1.25 m/s, with 1.4 deg of
#: fin left, the faster dive cannot level off: depth_lqr scheduled overshoots 58 % there instead of 3.5 %.
#: An overshoot near the seabed is the worse failure; 1 stays the default.
AUTHORITY_EXPONENT = 1.0
#: Default ``[schedule] fin_weight_exponent``: LQR/MPC fin weights scale with (u / speed)^4, the fin force squared.
FIN_WEIGHT_EXPONENT = 4.0


def design_requirements(where: str, loops: tuple, sample_time: float, delay: float, given: dict) -> tuple[dict, tuple]:
    """The file's requirements plus the defaults a reviewer expects: off-axis motion, roll, fin limit cycle, delay margin."""
    defaults = {}
    for loop in LOOPS:
        if loop not in loops:
            key, bound = OFF_AXIS_DEFAULTS[loop]
            defaults[key] = bound
    defaults[ROLL_DEFAULT[0]] = ROLL_DEFAULT[1]
    defaults[LIMIT_CYCLE_DEFAULT[0]] = LIMIT_CYCLE_DEFAULT[1]
    least = sample_time + delay  # one sample of extra delay on top of the declared one
    given_dm = given.get("delay_margin_s_min")
    if given_dm is not None and given_dm < least - 1e-12:
        raise DesignError(
            f"key 'requirements.delay_margin_s_min' = {given_dm} s is below the least a reviewer accepts: "
            f"sample_time + computation_delay_s = {least:g} s",
            where=where,
        )
    defaults["delay_margin_s_min"] = least
    out = {**{k: v for k, v in defaults.items() if k not in given}, **given}
    return out, tuple(k for k in defaults if k not in given)


def check_envelope(where: str, table, speed: float) -> dict:
    """The ``[envelope]`` table: defaults around the design speed, which it must contain."""
    schema = dict(ENVELOPE, speed_min_m_s=("float", 0.3, 3.0, round(max(0.3, speed - 0.25), 10)))
    schema["speed_max_m_s"] = ("float", 0.3, 3.0, round(min(3.0, speed + 0.25), 10))
    e = check_table(where, table, schema, "envelope")
    if not e["speed_min_m_s"] <= speed <= e["speed_max_m_s"]:
        raise DesignError(
            f"[envelope] {e['speed_min_m_s']}..{e['speed_max_m_s']} m/s must contain the design speed {speed} m/s", where=where
        )
    return e


def check_uncertainty(where: str, table, envelope: dict, sample_time: float, net: float) -> dict:
    """The ``[uncertainty]`` table; defaults: the envelope's speeds, the net buoyancy +- 2 N, up to one sample of delay."""
    schema = dict(UNCERTAINTY)
    schema["speed_m_s"] = ("range", 0.3, 3.0, [envelope["speed_min_m_s"], envelope["speed_max_m_s"]])
    schema["net_buoyancy_N"] = ("range", -50.0, 50.0, [round(net - 2.0, 9), round(net + 2.0, 9)])
    schema["computation_delay_s"] = ("range", 0.0, sample_time, [0.0, sample_time])
    u = check_table(where, table, schema, "uncertainty")
    return u


def check_tune(where: str, table: dict, params: dict) -> dict:
    """The ``[tune]`` table: free parameters (which must exist in ``params``) and their ranges, objective, budget."""
    if not isinstance(table, dict):
        raise DesignError("[tune] must be a table", where=where)
    if not table:
        return {}
    allowed = {"free", "objective", "max_evaluations"}
    for key in table:
        if key not in allowed:
            raise DesignError(f"unknown key {'tune.' + key!r} (allowed: {', '.join(sorted(allowed))})", where=where)
    free = table.get("free", {})
    if not isinstance(free, dict) or not free:
        raise DesignError("'tune.free' must be a table of parameter = [low, high]", where=where)
    out = {}
    for key, rng in free.items():
        loop, _, name = key.partition(".")
        base, bracket, index = name.partition("[")
        if loop not in params or base not in params[loop]:
            raise DesignError(f"{'tune.free.' + key!r}: no such parameter of this design", where=where)
        value = params[loop][base]
        if bracket:
            n = len(value) if isinstance(value, list) else 0
            if not (index.endswith("]") and index[:-1].isdigit() and int(index[:-1]) < n):
                raise DesignError(f"{'tune.free.' + key!r}: index out of range (the list has {n} entries)", where=where)
        elif not is_number(value):
            raise DesignError(
                f"{'tune.free.' + key!r}: not a number (a whole list is tuned entry by entry, e.g. Q[2])", where=where
            )
        ok = isinstance(rng, list) and len(rng) == 2 and all(is_number(v) and math.isfinite(v) for v in rng)
        if not (ok and rng[0] < rng[1]):
            raise DesignError(f"{'tune.free.' + key!r} must be [low, high] with low < high, got {rng!r}", where=where)
        out[key] = (float(rng[0]), float(rng[1]))
    objective = table.get("objective", "settling_time")
    if objective not in ("settling_time", "overshoot", "fin_usage"):
        raise DesignError(f"'tune.objective' = {objective!r}; allowed: settling_time, overshoot, fin_usage", where=where)
    n = table.get("max_evaluations", 60)
    if not (isinstance(n, int) and not isinstance(n, bool) and 5 <= n <= 5000):
        raise DesignError(f"'tune.max_evaluations' must be an integer in [5, 5000], got {n!r}", where=where)
    return {"free": out, "objective": objective, "max_evaluations": n}


def _fin_weight_exponents(where: str, value) -> dict:
    """``schedule.fin_weight_exponent``: one number for both loops, or a table with one per loop."""
    table = value if isinstance(value, dict) else {"depth": value, "heading": value}
    for loop in table:
        if loop not in ("depth", "heading"):
            raise DesignError(f"unknown key 'schedule.fin_weight_exponent.{loop}' (allowed: depth, heading)", where=where)
    out = {}
    for loop in ("depth", "heading"):
        n = table.get(loop, FIN_WEIGHT_EXPONENT)
        if not (is_number(n) and math.isfinite(n) and 0.0 <= n <= 10.0):
            key = "schedule.fin_weight_exponent" + (f".{loop}" if isinstance(value, dict) else "")
            raise DesignError(f"key '{key}' must be a number in [0, 10], got {n!r}", where=where)
        out[loop] = float(n)
    return out


def check_schedule(where: str, table, speed: float) -> tuple[tuple, float, dict]:
    """The ``[schedule]`` table: ``speeds_m_s`` (increasing, within [0.3, 3.0] m/s, holding the design
    speed), ``authority_aware`` (default false), ``authority_exponent`` (default 1, within (0, 2]) and
    ``fin_weight_exponent`` (default 4, within [0, 10]: one number, or a table ``{ depth = .., heading = .. }``
    with one per loop, a loop it leaves out at the default); returns the speeds, the authority exponent (0:
    not authority-aware) and the fin-weight exponent of each loop (a dict)."""
    if table is None:
        return (), 0.0, {"depth": FIN_WEIGHT_EXPONENT, "heading": FIN_WEIGHT_EXPONENT}
    if not isinstance(table, dict):
        raise DesignError("[schedule] must be a table", where=where)
    for key in table:
        if key not in ("speeds_m_s", "authority_aware", "authority_exponent", "fin_weight_exponent"):
            raise DesignError(
                f"unknown key 'schedule.{key}' (allowed: authority_aware, authority_exponent, fin_weight_exponent, speeds_m_s)",
                where=where,
            )
    exponents = _fin_weight_exponents(where, table.get("fin_weight_exponent", FIN_WEIGHT_EXPONENT))
    aware = table.get("authority_aware", False)
    if not isinstance(aware, bool):
        raise DesignError(f"key 'schedule.authority_aware' must be true or false, got {aware!r}", where=where)
    power = table.get("authority_exponent", AUTHORITY_EXPONENT)
    if not (is_number(power) and math.isfinite(power) and 0.0 < power <= 2.0):
        raise DesignError(f"key 'schedule.authority_exponent' must be a number in (0, 2], got {power!r}", where=where)
    speeds = table.get("speeds_m_s")
    ok = isinstance(speeds, list) and len(speeds) >= 2 and all(is_number(v) and math.isfinite(v) for v in speeds)
    if not ok:
        raise DesignError(f"key 'schedule.speeds_m_s' must be a list of at least 2 speeds (m/s), got {speeds!r}", where=where)
    speeds = [float(v) for v in speeds]
    if any(b <= a for a, b in zip(speeds, speeds[1:])) or not (0.3 <= speeds[0] and speeds[-1] <= 3.0):
        raise DesignError(f"key 'schedule.speeds_m_s' = {speeds} must increase within [0.3, 3.0] m/s", where=where)
    if not any(abs(s - speed) < 1e-9 for s in speeds):
        raise DesignError(f"key 'schedule.speeds_m_s' = {speeds} must hold the design speed {speed} m/s", where=where)
    return tuple(speeds), float(power) if aware else 0.0, exponents


def check_reference(where: str, table, loops: tuple) -> dict:
    """The ``[reference]`` table (the depth command's reference model), checked; empty when absent."""
    if table is None:
        return {}
    if "depth" not in loops:
        raise DesignError("table [reference] shapes the depth command; this design has no depth loop", where=where)
    return check_table(where, table, REFERENCE, "reference")


def estimator_options(where: str, top: dict, envelope_speeds: list, scheduled: bool, ground_referenced: tuple) -> dict:
    """The Kalman filter's options from the design's top-level ``estimator_*`` keys (SI).

    ``estimator_follows_speed``: the filter is designed at every envelope speed too and read at the
    measured one (``Estimated(speeds=...)``); a gain schedule's members have their own filters, so the
    key is for a law that is not scheduled.
    """
    if top["estimator_follows_speed"] and scheduled:
        raise DesignError(
            "key 'estimator_follows_speed' is for a law that is not scheduled: each [schedule] member has its own filter",
            where=where,
        )
    out = {
        "fin_noise": math.radians(top["estimator_fin_noise_deg"]),
        "ground_referenced": () if top["estimator_uses_dvl"] else ground_referenced,
    }
    out |= {k: top[f"estimator_{k}_m_s"] for k in ("depth_rate_noise", "depth_rate_bias")}
    if top["estimator_follows_speed"]:
        out["speeds"] = tuple(envelope_speeds)
    return out
