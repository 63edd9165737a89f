"""The three checks of a design report and its verdict over them, read from its ``metrics.json`` (no python-control).

A report flies the design manoeuvre against the design's requirements, every step size of the
steps set, and the manoeuvre at each speed of the envelope. The report passes only when all
three do: its headline, the ``report`` command's summary line and the single report's message
say so, naming what failed (a report headlined by the design manoeuvre alone read PASS for
designs that overshoot on other step sizes or fail at the envelope's speeds).
"""

from __future__ import annotations

from ..formatting import format_value

__all__ = ["CHECKS", "report_checks", "report_verdict"]

#: The checks of a report, in page order: key, what a person reads.
CHECKS = {"design_manoeuvre": "design manoeuvre", "every_step_size": "every step size", "speed_envelope": "speed envelope"}


def report_checks(metrics: dict) -> dict[str, dict]:
    """Each check's ``passed`` and ``detail`` (what passed of how many; the speeds that did not) from a report's metrics."""
    reqs = metrics["requirements"]
    steps = metrics["verification"]
    env = metrics["envelope"]
    failing = [f"{format_value(r['speed_m_s'])} m/s {r['status']}" for r in env if r["status"] != "PASS"]
    return {
        "design_manoeuvre": {
            "passed": bool(metrics["passed"]),
            "detail": f"{sum(bool(r['passed']) for r in reqs)}/{len(reqs)} requirements met",
        },
        "every_step_size": {"passed": steps["passed"] == steps["runs"], "detail": f"{steps['passed']}/{steps['runs']} runs pass"},
        "speed_envelope": {
            "passed": not failing,
            "detail": f"{len(env) - len(failing)}/{len(env)} speeds pass" + (f" ({', '.join(failing)})" if failing else ""),
        },
    }


def report_verdict(metrics: dict) -> tuple[bool, str]:
    """``(passed, words)``: PASS when every check passes, else FAIL and the checks that failed with their detail."""
    checks = report_checks(metrics)
    failed = [f"{CHECKS[k]} {c['detail']}" for k, c in checks.items() if not c["passed"]]
    return not failed, "PASS" if not failed else "FAIL: " + "; ".join(failed)
