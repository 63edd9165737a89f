"""Design reports: one self-contained HTML page, Markdown with PNG figures, and metrics.json.

``build_report(design_file, out)`` writes ``out/<design>/``; ``build_all(folder, out)``
writes a report per design plus ``out/index.html``, the comparison page. Each
report is built in a temporary folder and moved into place only when complete.
"""

from __future__ import annotations

import base64
import datetime
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import jinja2

from .. import __version__
from ..designs import load_design
from ..errors import RemusControlError
from ..fileio import atomic_dir, atomic_write
from . import figures
from .compute import compute_report

__all__ = ["build_report", "build_all", "ReportResult"]


def _fmt(v, digits: int = 4) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, str):
        return {"inf": "∞", "-inf": "-∞", "nan": "never"}.get(v, v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "never"
        if math.isinf(v):
            return "∞" if v > 0 else "-∞"
        return f"{v:.{digits}g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x, digits) for x in v) + "]"
    return str(v)


def _complex_list(values) -> str:
    out = []
    for re, im in values:
        out.append(_fmt(re) if abs(im) < 1e-12 else f"{_fmt(re)}{'+' if im >= 0 else '-'}{_fmt(abs(im))}j")
    return ", ".join(out) or "none"


def _env() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("remus_control.report", "templates"),
        autoescape=jinja2.select_autoescape(["html"]),
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
    )
    env.filters["f"] = _fmt
    env.filters["r"] = lambda v: _fmt(v, 6)
    env.filters["cl"] = _complex_list
    return env


def _flatten(d: dict, prefix: str = "") -> list[tuple[str, object]]:
    out = []
    for k, v in d.items():
        if isinstance(v, dict):
            out += _flatten(v, f"{prefix}{k}.")
        else:
            out.append((f"{prefix}{k}", v))
    return out


@dataclass
class ReportResult:
    """What a report build produced (``error`` set when it failed)."""

    name: str
    path: Path | None
    metrics: dict | None = None
    error: str = ""
    curves: dict | None = None


def _figures(result: dict) -> dict[str, list[dict]]:
    m, data = result["metrics"], result["data"]
    name = m["design"]["name"]
    figs: dict[str, list] = {"fins": [], "poles": []}
    for loop, ld in data["loops"].items():
        a, outer, curves = ld["analysis"], ld["outer"], ld["curves"]
        fin, out = m["frequency"][loop]["break_points"]["input"], m["frequency"][loop]["break_points"]["output"]
        unit = "m" if loop == "depth" else "deg"
        figs[f"freq_{loop}"] = [
            (f"bode_{loop}", f"Bode of the {loop} loop transfer with margins", figures.bode(name, loop, a, outer, fin, out)),
            (f"sensitivity_{loop}", f"Sensitivity S and complementary sensitivity T, {loop}", figures.sensitivity(name, loop, a)),
            (f"nyquist_{loop}", f"Nyquist plot, {loop} loop", figures.nyquist(name, loop, a)),
        ]
        figs[f"time_{loop}"] = [(f"step_{loop}", f"{loop} step: linear vs nonlinear", figures.steps(name, loop, curves, unit))]
        c = m["closed_loop"][loop]
        figs["poles"].append(
            (f"poles_{loop}", f"closed-loop poles and zeros, {loop}", figures.pole_zero(name, loop, c["poles"], c["zeros"]))
        )
    tr = data["run"].trajectory
    figs["fins"] = [
        (
            "fins",
            "fin angles and rates vs limits",
            figures.fins(name, tr, m["fins"]["fin_limit_deg"], _num(m["fins"]["fin_rate_limit_deg_s"])),
        ),
        ("off_axis", "all axes during the manoeuvre", figures.off_axis(name, tr, data["design"].loops)),
    ]
    out = {}
    for key, items in figs.items():
        out[key] = []
        for stem, alt, fig in items:
            png = figures.png_bytes(fig)
            out[key].append({"file": f"{stem}.png", "alt": alt, "png": png, "b64": base64.b64encode(png).decode()})
    return out


def _num(v):
    return {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}.get(v, v) if isinstance(v, str) else v


def build_report(design_file: str | Path, out: str | Path = "reports") -> ReportResult:
    """Compute and write the report of one design into ``out/<design name>/`` (atomically).

    Raises
    ------
    RemusControlError
        The design is invalid or its run fails (nothing is written then).
    """
    design = load_design(design_file)
    result = compute_report(design)
    m = result["metrics"]
    figs = _figures(result)
    env = _env()
    generated = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    params = _flatten(m["summary"]["parameters"])
    html = env.get_template("report.html.j2").render(m=m, figs=figs, generated=generated, params=params)
    md = env.get_template("report.md.j2").render(m=m, figs=figs, params=params)
    target = Path(out) / design.name
    with atomic_dir(target) as tmp:
        (tmp / "index.html").write_text(html, encoding="utf-8")
        (tmp / "report.md").write_text(md, encoding="utf-8")
        (tmp / "metrics.json").write_text(json.dumps(m, indent=2, sort_keys=True, allow_nan=False) + "\n", encoding="utf-8")
        for items in figs.values():
            for f in items:
                (tmp / f["file"]).write_bytes(f["png"])
    curves = {loop: ld["curves"]["design_step"] for loop, ld in result["data"]["loops"].items()}
    return ReportResult(design.name, target, m, curves=curves)


def _row(res: ReportResult) -> dict:
    if res.error:
        return {"name": res.name, "error": res.error, "colour": _hex(res.name)}
    m = res.metrics
    freq = m["frequency"]
    loops = list(freq)
    worst = lambda key: min(_num(freq[lp][key]) for lp in loops)  # noqa: E731
    t = m["time"]
    join = lambda key: " / ".join(_fmt(_num(t[lp]["design_step"]["nonlinear"][key])) for lp in loops)  # noqa: E731
    sse = " / ".join(
        f"{_fmt(_num(v))} {t[lp]['design_step']['unit']}"
        for lp in loops
        for k, v in t[lp]["design_step"]["nonlinear"].items()
        if k.startswith("steady_state_error")
    )
    reqs = m["requirements"]
    return {
        "name": res.name,
        "error": "",
        "colour": _hex(res.name),
        "method": m["design"]["method"],
        "loop": m["design"]["loop"],
        "gm": worst("gain_margin_db"),
        "pm": worst("phase_margin_deg"),
        "disk": worst("disk_margin"),
        "delay": worst("delay_margin_s"),
        "bandwidth": min(_num(freq[lp]["bandwidth_rad_s"]) for lp in loops),
        "rise": join("rise_time_s"),
        "settling": join("settling_time_s"),
        "overshoot": join("overshoot_pct"),
        "error_ss": sse,
        "fin": m["fins"]["peak_fin_deg"],
        "sat": m["fins"]["saturated_time_s"],
        "passed": m["passed"],
        "n_pass": sum(r["passed"] for r in reqs),
        "n_req": len(reqs),
    }


def _hex(name: str) -> str:
    r, g, b = figures.colour(name)
    return f"#{int(r * 255):02x}{int(g * 255):02x}{int(b * 255):02x}"


def build_all(folder: str | Path, out: str | Path = "reports", progress: bool | None = None) -> list[ReportResult]:
    """A report for every ``*.toml`` design in ``folder`` and the comparison page ``out/index.html``.

    A design that fails is listed on the comparison page with its error; the
    others are still built. Progress is shown on a terminal only.
    """
    from tqdm import tqdm

    files = sorted(Path(folder).glob("*.toml"))
    figures.set_designs(f.stem for f in files)
    if progress is None:
        progress = sys.stderr.isatty()
    results = []
    for f in tqdm(files, desc="reports", unit="design", disable=not progress):
        try:
            results.append(build_report(f, out))
        except RemusControlError as exc:
            results.append(ReportResult(f.stem, None, error=f"{type(exc).__name__}: {exc}"))
    rows = [_row(r) for r in results]
    comp = []
    for loop in ("depth", "heading"):
        entries = [(r.name, r.curves[loop]) for r in results if r.curves and loop in r.curves]
        if entries:
            png = figures.png_bytes(figures.comparison(loop, entries))
            comp.append(
                {"title": f"{loop} steps", "alt": f"overlaid {loop} step responses", "b64": base64.b64encode(png).decode()}
            )
    generated = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    html = _env().get_template("index.html.j2").render(rows=rows, figs=comp, generated=generated, version=__version__)
    atomic_write(Path(out) / "index.html", lambda fh: fh.write(html))
    return results
