"""The design-file schema: the top-level keys and sections, and the one generic validator of a table.

A schema maps a key to ``(kind, low, high, default)``; kinds: ``"float"``, ``"float>"``
(the low bound excluded), ``"int"``, ``"bool"``, ``"str"`` or ``"str:a|b"`` (one of the
choices), ``"list:n"`` (n weights, each > low), ``"range"`` (``[low, high]`` within the
bounds, low <= high), ``"table"``. Every number must be finite unless the schema's
default is infinite. Method parameters are declared by each method (the registry);
the rest of a design file is declared here.
"""

from __future__ import annotations

import math

from .errors import DesignError
from .loops import LOOPS
from .parameters import is_number

__all__ = [
    "TOP",
    "ACTUATOR",
    "MANOEUVRE",
    "REFERENCE",
    "ENVELOPE",
    "UNCERTAINTY",
    "OFF_AXIS_DEFAULTS",
    "ROLL_DEFAULT",
    "LIMIT_CYCLE_DEFAULT",
    "check_table",
]

INF = math.inf
DEG = math.pi / 180

# key -> (kind, low, high, default); kind: "float", "float>" (low bound excluded), "int", "bool",
# "str:<choices>", "list:<n>" (n weights, each > low), "table"
TOP = {
    "name": ("str", None, None, None),
    "description": ("str", None, None, ""),
    "vehicle": ("str", None, None, "prestero2001"),
    "speed": ("float", 0.3, 3.0, None),
    "loop": ("str:" + "|".join([*LOOPS, "both"]), None, None, None),
    "method": ("str", None, None, None),  # one of the registry's names (checked against it at load time)
    "sample_time": ("float", 0.01, 2.0, None),
    "plant_dt": ("float", 0.001, 0.1, 0.01),
    **{loop: ("table", None, None, None) for loop in LOOPS},
    "actuator": ("table", None, None, None),
    "manoeuvre": ("table", None, None, None),
    "requirements": ("table", None, None, None),
    "tune": ("table", None, None, None),
    "computation_delay_s": ("float", 0.0, 2.0, 0.0),
    "companion": ("str", None, None, ""),
    "envelope": ("table", None, None, None),
    "uncertainty": ("table", None, None, None),
    "sensors": ("table", None, None, None),
    "estimator": ("str:auto|kalman|none", None, None, "auto"),
    "schedule": ("table", None, None, None),
    "estimator_fin_noise_deg": ("float>", 0.0, 10.0, 1.0),
    "estimator_depth_rate_noise_m_s": ("float", 0.0, 1.0, 0.05),
    "estimator_uses_dvl": ("bool", None, None, False),
    "estimator_depth_rate_bias_m_s": ("float", 0.0, 1.0, 0.0),  # depth: a constant depth rate estimated (0: none)
    "estimator_follows_speed": (
        "bool",
        None,
        None,
        False,
    ),  # the filter designed at every envelope speed, read at the measured one
    "reference": ("table", None, None, None),
}
#: ``[reference]``: the depth command's reference model (autopilots/shaper.py); present = on.
REFERENCE = {
    "depth_rate_m_s": ("float>", 0.0, 3.0, None),
    "depth_bandwidth_rad_s": ("float>", 0.0, 10.0, 0.3),
    "heading_rate_deg_s": ("float", 0.0, 180.0, 0.0),  # 0: the heading command passes unchanged
    "heading_bandwidth_rad_s": ("float>", 0.0, 10.0, 0.5),
    "dive_thrust": ("float", 0.0, 1.0, 0.0),  # propulsion.py: share of the buoyancy's pull in a dive made up by thrust
    "fin_reserve_deg": ("float", 0.0, 10.0, 0.0),  # propulsion.py: a start with less fin left than this flies faster
}
ACTUATOR = {
    "fin_limit_deg": ("float", 0.5, None, None),  # high bound: the vehicle's limit
    "fin_rate_limit_deg_s": ("float", 1.0, INF, INF),
    "servo_time_constant_s": ("float", 0.0, 2.0, 0.0),
}
MANOEUVRE = {
    "depth_step_m": ("float", -50.0, 50.0, 0.0),
    "heading_step_deg": ("float", -180.0, 180.0, 0.0),
    "initial_heading_deg": ("float", -360.0, 360.0, 0.0),
    "duration_s": ("float", 1.0, 1800.0, 60.0),
    "settling_band_pct": ("float", 0.1, 50.0, 5.0),
    "settling_band_m": ("float", 0.0, 10.0, LOOPS["depth"].band),
    "settling_band_deg": ("float", 0.0, 45.0, LOOPS["heading"].band),
    "large_depth_step_m": ("float", -50.0, 50.0, 20.0),
    "large_heading_step_deg": ("float", -180.0, 180.0, 150.0),
}


#: The speed range a design is meant for (defaults: its trim speed +- 0.25 m/s in 0.25 m/s steps).
ENVELOPE = {
    "speed_min_m_s": ("float", 0.3, 3.0, None),
    "speed_max_m_s": ("float", 0.3, 3.0, None),
    "speed_step_m_s": ("float>", 0.0, 1.0, 0.25),
}
#: What Monte Carlo draws and the worst-case search explore, uniform in each range (file units).
#: None: a default that depends on the design (its envelope, the vehicle's net buoyancy, its sample time).
UNCERTAINTY = {
    "speed_m_s": ("range", 0.3, 3.0, None),
    "net_buoyancy_N": ("range", -50.0, 50.0, None),
    "coefficients_pct": ("range", -90.0, 90.0, [-20.0, 20.0]),
    "fin_offset_deg": ("range", -10.0, 10.0, [-2.5, 2.5]),
    "current_m_s": ("range", 0.0, 2.0, [0.0, 0.25]),
    "servo_lag_s": ("range", 0.0, 2.0, [0.0, 0.15]),
    "computation_delay_s": ("range", 0.0, 2.0, None),
    "initial_v_m_s": ("range", -1.0, 1.0, [-0.1, 0.1]),
    "initial_w_m_s": ("range", -1.0, 1.0, [-0.1, 0.1]),
    "initial_q_deg_s": ("range", -45.0, 45.0, [-5.0, 5.0]),
    "initial_r_deg_s": ("range", -45.0, 45.0, [-5.0, 5.0]),
    "initial_roll_deg": ("range", -45.0, 45.0, [-10.0, 10.0]),
    "sensor_noise_scale": ("range", 0.0, 10.0, [0.5, 2.0]),
}
#: Off-axis requirements a design gets unless it says otherwise: the motion of an axis it does not
#: command, during its manoeuvre (flown with its companion holding that axis).
OFF_AXIS_DEFAULTS = {"depth": ("depth_excursion_m_max", 0.5), "heading": ("heading_excursion_deg_max", 5.0)}
#: Roll excursion from trim every manoeuvre is held to unless the design says otherwise (deg): the
#: initial-disturbance scenarios start 10 deg off trim in roll, which must die out, not grow by half.
ROLL_DEFAULT = ("roll_excursion_deg_max", 15.0)
#: Fin limit cycle (peak-to-peak over the run's last quarter) every manoeuvre is held to unless the design says
#: otherwise (deg): fins chattering wider than this once the manoeuvre is over wear the servos and hide an instability.
LIMIT_CYCLE_DEFAULT = ("fin_limit_cycle_deg_max", 5.0)


def check_table(where: str, table: dict, schema: dict, section: str) -> dict:
    """Validate ``table`` against ``schema`` and fill the defaults; a :class:`DesignError` names file, key and range."""
    out = {}
    prefix = f"{section}." if section else ""
    if not isinstance(table, dict):
        raise DesignError(f"[{section}] must be a table, got {table!r}", where=where)
    for key in table:
        if key not in schema:
            raise DesignError(f"unknown key {prefix + str(key)!r} (allowed: {', '.join(sorted(schema))})", where=where)
    for key, (kind, lo, hi, default) in schema.items():
        if key not in table:
            if default is None and kind != "table":
                raise DesignError(f"missing key {prefix}{key!r}", where=where)
            out[key] = default
            continue
        val = table[key]
        name = f"{prefix}{key}"
        if kind == "table":
            if not isinstance(val, dict):
                raise DesignError(f"{name!r} must be a table", where=where)
        elif kind.startswith("str"):
            if not isinstance(val, str):
                raise DesignError(f"key {name!r} must be a string, got {val!r}", where=where)
            if ":" in kind and val not in kind.split(":")[1].split("|"):
                raise DesignError(f"key {name!r} = {val!r}; allowed: {kind.split(':')[1].replace('|', ', ')}", where=where)
        elif kind == "bool":
            if not isinstance(val, bool):
                raise DesignError(f"key {name!r} must be true or false, got {val!r}", where=where)
        elif kind == "range":
            ok = isinstance(val, list) and len(val) == 2 and all(is_number(v) and math.isfinite(v) for v in val)
            if not ok or val[0] > val[1]:
                raise DesignError(f"key {name!r} must be [low, high] with low <= high, got {val!r}", where=where)
            if (lo is not None and val[0] < lo) or (hi is not None and val[1] > hi):
                raise DesignError(f"key {name!r} = {val!r} is outside [{lo}, {hi}]", where=where)
            val = [float(v) for v in val]
        elif kind.startswith("list"):
            n = int(kind.split(":")[1])
            if not isinstance(val, list) or len(val) != n or not all(is_number(v) for v in val):
                raise DesignError(f"key {name!r} must be a list of {n} numbers, got {val!r}", where=where)
            if not all(math.isfinite(v) for v in val):
                raise DesignError(f"key {name!r}: weights must be finite, got {val!r}", where=where)
            if any(not v > lo for v in val):
                raise DesignError(f"key {name!r}: weights must be positive (> 0), got {val!r}", where=where)
            if hi is not None and any(v > hi for v in val):
                raise DesignError(f"key {name!r}: each entry must be <= {hi}, got {val!r}", where=where)
            val = [float(v) for v in val]
        else:
            if kind == "int" and not (isinstance(val, int) and not isinstance(val, bool)):
                raise DesignError(f"key {name!r} must be an integer, got {val!r}", where=where)
            if not is_number(val):
                raise DesignError(f"key {name!r} must be a number, got {val!r}", where=where)
            val = int(val) if kind == "int" else float(val)
            open_low = kind.endswith(">")  # "float>": the lower bound itself is excluded (a weight > 0)
            lo_ok = lo is None or (val > lo if open_low else val >= lo)
            if not math.isfinite(val) and not (val == INF and hi == INF):
                raise DesignError(f"key {name!r} must be a finite number, got {val}", where=where)
            if not lo_ok or (hi is not None and val > hi):
                rng = f"{'(' if open_low else '['}{lo if lo is not None else '-inf'}, {hi if hi is not None else 'inf'}]"
                raise DesignError(f"key {name!r} = {val} is out of range {rng}", where=where)
        out[key] = val
    return out
