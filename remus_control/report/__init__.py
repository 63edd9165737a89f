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
import re
import sys
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from ..arguments import file_path
from ..designs import Design, load_design
from ..errors import ArgumentError, DesignError, RemusControlError
from ..fileio import OutputFolder
from ..formatting import format_value
from ..verdicts import CELLS, read_verdicts, verdict_rows
from ..version import __version__
from . import freshness, palette
from .checks import report_checks, report_verdict
from .environment import environment, md_escape

__all__ = ["build_report", "build_all", "ReportResult", "md_escape"]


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
    """What a report build produced (``error`` set when it failed; ``reused``: its inputs were unchanged, nothing rebuilt).

    ``metrics`` is the report's metrics.json as read back; ``curves`` holds, per loop, the
    nonlinear design step (``t``, ``nl``, ``ref``) the comparison page overlays.
    """

    name: str
    path: Path | None
    metrics: dict | None = None
    error: str = ""
    curves: dict | None = None
    reused: bool = False


def _figures(result: dict, jobs: int = 1) -> dict[str, list[dict]]:
    """Every figure of a report, drawn and encoded, on up to ``jobs`` forked workers (the same bytes with any number).

    A failure closes the figures it had opened (no leak in a notebook).
    """
    from ..executors import forked_map
    from . import figures  # matplotlib: only when a report is drawn

    planned = _planned(result, figures)
    before = figures.open_figures()
    try:
        with forked_map(lambda k: figures.png_bytes(planned[k][3]()), len(planned), jobs) as drawn:
            pngs = drawn()
    except BaseException:
        figures.close_opened_since(before)
        raise
    out: dict[str, list[dict]] = {"fins": [], "poles": []}  # the sections in the order the pages had them
    for (key, stem, alt, _), png in zip(planned, pngs):
        out.setdefault(key, []).append({"file": f"{stem}.png", "alt": alt, "png": png, "b64": base64.b64encode(png).decode()})
    return out


def _planned(result: dict, figures) -> list[tuple]:
    """The report's figures in the order they are drawn, each as ``(section, file stem, alt text, function drawing it)``."""
    m, data = result["metrics"], result["data"]
    name = m["design"]["name"]
    plan = []
    for loop, ld in data["loops"].items():
        a, outer, curves = ld["analysis"], ld["outer"], ld["curves"]
        fin, out = m["frequency"][loop]["break_points"]["input"], m["frequency"][loop]["break_points"]["output"]
        unit = "m" if loop == "depth" else "deg"
        c = m["closed_loop"][loop]
        freq = f"freq_{loop}"
        plan += [
            (
                freq,
                f"bode_{loop}",
                f"Bode of the {loop} loop transfer with margins",
                partial(figures.bode, name, loop, a, outer, fin, out),
            ),
            (
                freq,
                f"sensitivity_{loop}",
                f"Sensitivity S and complementary sensitivity T, {loop}",
                partial(figures.sensitivity, name, loop, a),
            ),
            (freq, f"nyquist_{loop}", f"Nyquist plot, {loop} loop", partial(figures.nyquist, name, loop, a)),
            (freq, f"nichols_{loop}", f"Nichols chart, {loop} loop", partial(figures.nichols, name, loop, a, fin)),
            (
                f"time_{loop}",
                f"step_{loop}",
                f"{loop} steps: nonlinear vs linear, with the fin demand",
                partial(figures.steps, name, loop, curves, unit),
            ),
            (
                "poles",
                f"poles_{loop}",
                f"closed-loop poles and zeros, {loop}",
                partial(figures.pole_zero, name, loop, c["poles"], c["zeros"]),
            ),
        ]
    tr = data["run"].trajectory
    limit, rate = m["fins"]["fin_limit_deg"], _num(m["fins"]["fin_rate_limit_deg_s"])
    requirements = {k: _num(v) for k, v in data["design"].requirements.items()}
    return plan + [
        ("fins", "fins", "fin angles and rates vs limits", partial(figures.fins, name, tr, limit, rate)),
        ("fins", "off_axis", "all axes during the manoeuvre", partial(figures.off_axis, name, tr, data["design"].loops)),
        (
            "envelope",
            "envelope",
            "margins and step figures vs speed",
            partial(figures.envelope, name, m["envelope"], requirements, data["design"].speed),
        ),
    ]


def _num(v):
    return {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}.get(v, v) if isinstance(v, str) else v


def build_report(
    design_file: str | Path, out: str | Path | OutputFolder = "reports", rebuild: bool = False, jobs: int = 1
) -> ReportResult:
    """Compute and write the report of one design into ``out/<design name>/`` (atomically).

    The report folder is built beside its target and swapped in when complete; an
    existing folder of that name is replaced only if remus-control made it. An existing
    report whose inputs are unchanged (:mod:`~remus_control.report.freshness`: design,
    vehicle, companion, package source, library versions, compiler) and whose files are
    the bytes it wrote is reused as it is, unless ``rebuild``. ``jobs``: worker processes
    for the report's sets of flights, its envelope margins and its figures (the same bytes
    with any number; :func:`~remus_control.executors.flights_across`).

    Raises
    ------
    RemusControlError
        The design is invalid or its run fails (nothing is written then).
    OutputError
        ``out/<name>`` exists and was not made by remus-control, or cannot be written.
    """
    design = load_design(file_path(design_file, "design_file", "a design file's path"))
    folder = out if isinstance(out, OutputFolder) else OutputFolder(out)
    if not rebuild:
        current = reused_report(design, folder)
        if current is not None:
            return current
    from .compute import compute_report  # python-control and the models: not needed to reuse a report

    with folder.replace_dir(design.name, "report") as tmp:
        result = compute_report(design, jobs)
        m = result["metrics"]
        figs = _figures(result, jobs)
        env = environment()
        generated = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
        params = _flatten(m["summary"]["parameters"])
        verdict = dict(zip(("verdict_passed", "verdict_words"), report_verdict(m)), checks=report_checks(m))
        html = env.get_template("report.html.j2").render(m=m, figs=figs, generated=generated, params=params, **verdict)
        md = env.get_template("report.md.j2").render(m=m, figs=figs, params=params, **verdict)
        metrics_text = json.dumps(m, indent=2, sort_keys=True, allow_nan=False) + "\n"
        (tmp / "index.html").write_text(html, encoding="utf-8")
        (tmp / "report.md").write_text(md, encoding="utf-8")
        (tmp / "metrics.json").write_text(metrics_text, encoding="utf-8")
        for items in figs.values():
            for f in items:
                (tmp / f["file"]).write_bytes(f["png"])
        curves = {loop: ld["curves"]["design_step"] for loop, ld in result["data"]["loops"].items()}
        freshness.record(design, tmp, curves)
    # the comparison page reads what a reused report would give it: metrics.json as written, the curves as recorded
    curves = freshness.comparison_curves(curves)
    return ReportResult(design.name, folder.path / design.name, json.loads(metrics_text), curves=curves)


def reused_report(design: Design, folder: OutputFolder) -> ReportResult | None:
    """The existing report of ``design`` in ``folder`` if remus-control made it and it is current, else None."""
    if not folder.made(design.name, "report"):
        return None
    current = freshness.reusable(design, folder.path / design.name)
    if current is None:
        return None
    metrics, curves = current
    return ReportResult(design.name, folder.path / design.name, metrics, curves=curves, reused=True)


def _row(res: ReportResult) -> dict:
    if res.error:
        return {
            "name": res.name,
            "error": res.error,
            "colour": palette.hex_colour(res.name),
            "dasharray": palette.dasharray(res.name),
        }
    m = res.metrics
    freq = m["frequency"]
    loops = list(freq)
    worst = lambda key: min(_num(freq[lp][key]) for lp in loops)  # noqa: E731
    t = m["time"]
    join = lambda key: " / ".join(format_value(_num(t[lp]["design_step"]["nonlinear"][key]), symbols=True) for lp in loops)  # noqa: E731
    sse = " / ".join(
        f"{format_value(_num(v), symbols=True)} {t[lp]['design_step']['unit']}"
        for lp in loops
        for k, v in t[lp]["design_step"]["nonlinear"].items()
        if k.startswith("steady_state_error")
    )
    reqs = m["requirements"]
    return {
        "name": res.name,
        "error": "",
        "colour": palette.hex_colour(res.name),
        "dasharray": palette.dasharray(res.name),
        "verdict": report_verdict(m)[0],
        "method": m["design"]["method"],
        "loop": m["design"]["loop"],
        "gm": worst("gain_margin_db"),
        "pm": worst("phase_margin_deg"),
        "disk": worst("disk_margin"),
        "delay": worst("delay_margin_s"),
        "bandwidth": min(_num(freq[lp]["tracking_bandwidth_rad_s"]) for lp in loops),
        "rise": join("rise_time_s"),
        "settling": join("settling_time_s"),
        "overshoot": join("overshoot_pct"),
        "error_ss": sse,
        "fin": m["fins"]["peak_fin_deg"],
        "sat": m["fins"]["saturated_time_s"],
        "passed": m["passed"],
        "n_pass": sum(r["passed"] for r in reqs),
        "n_req": len(reqs),
        "steps": m["verification"],
        "envelope": _envelope_cell(m["envelope"]),
    }


def _envelope_cell(rows: list[dict]) -> dict:
    """The envelope verdict of the comparison page: PASS only if every speed trims and passes."""
    counts = {s: sum(r["status"] == s for r in rows) for s in ("PASS", "FAIL", "INFEASIBLE", "ERROR")}
    return {"passed": counts["PASS"] == len(rows), "counts": counts, "speeds": [r["speed_m_s"] for r in rows]}


def build_all(
    folder: str | Path,
    out: str | Path | OutputFolder = "reports",
    progress: bool | None = None,
    jobs: int | None = None,
    verdicts: str | Path | None = None,
    rebuild: bool = False,
) -> list[ReportResult]:
    """A report for every ``*.toml`` design in ``folder`` and the comparison page ``out/index.html``.

    A design that fails is listed on the comparison page with its error; the
    others are still built. Two designs of one name are an error before anything is
    written. If the batch stops early (an error outside the package, Ctrl-C), the
    comparison page is still rewritten to say which designs were not rebuilt.
    Progress is shown on a terminal only. ``jobs`` worker processes build the reports
    side by side (default: one per core, at most one per design); the pages are the
    same bytes whatever the number (each report is computed and drawn whole in one process;
    a report built in this process, when one is stale, puts its sets of flights, its envelope
    margins or its figures on that many workers, default one per core).
    ``verdicts``: a file of ``scripts/verdicts.py --json``; the comparison page then carries
    each design's verification verdicts (steps, default, envelope, worst case, Monte Carlo),
    marked stale where the design file changed since they were computed.
    A report whose inputs are unchanged since it was built is reused (see
    :func:`build_report`) unless ``rebuild``; only the others go to the workers.
    """
    from tqdm import tqdm

    from ..executors import available_cores, process_pool

    source = Path(folder)
    if not source.is_dir():
        raise DesignError("not a folder of design files", where=str(source))
    files = sorted(source.glob("*.toml"))
    if not files:
        raise DesignError("holds no *.toml design files", where=str(source))
    names: dict[str, Path] = {}
    digests: dict[str, str] = {}
    loaded: dict[Path, Design] = {}
    for f in files:
        try:
            d = load_design(f)
        except RemusControlError:
            continue  # listed below as FAILED with its error
        loaded[f] = d
        name = d.name
        digests[name] = d.digest
        if name in names:
            raise DesignError(
                f"two designs are named {name!r}: {names[name]} and {f}; each report is a folder of that name",
                where=str(source),
            )
        names[name] = f
    checks = verdict_rows(read_verdicts(verdicts), digests) if verdicts is not None else None  # read before the work
    target = out if isinstance(out, OutputFolder) else OutputFolder(out)
    target.check("index.html", *names)  # refuse before the first report, not after the last
    palette.set_designs(f.stem for f in files)  # before the workers fork: every page colours a design alike
    if progress is None:
        progress = sys.stderr.isatty()
    flight_jobs = jobs if jobs is not None else available_cores()  # a report built here: its flights' workers
    if jobs is None:
        jobs = min(len(files), available_cores())
    if not (isinstance(jobs, int) and jobs >= 1):
        raise ArgumentError(f"must be an integer >= 1, got {jobs!r}", where="jobs")
    done: dict[Path, ReportResult] = {}
    if not rebuild:
        for f, d in loaded.items():
            current = reused_report(d, target)
            if current is not None:
                done[f] = current
    stale = [f for f in files if f not in done]
    pool = process_pool(min(jobs, len(stale))) if jobs > 1 and len(stale) > 1 else None
    try:
        tasks = [(str(f), str(target.path), target.flag, flight_jobs if pool is None else 1) for f in stale]
        built = pool.imap(_build_one, tasks) if pool is not None else map(_build_one, tasks)
        for f, res in zip(stale, tqdm(built, total=len(stale), desc="reports", unit="design", disable=not progress)):
            done[f] = res
    except BaseException as exc:
        if pool is not None:
            pool.stop(False)  # Ctrl-C or a bug: stop every worker now
        why = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        for f in files:
            done.setdefault(f, ReportResult(f.stem, None, error=f"not rebuilt: the batch stopped ({why})"))
        _write_index(target, [done[f] for f in files], checks)
        raise
    finally:
        if pool is not None:
            pool.stop(True)  # every report is in (or the workers were stopped above)
    results = [done[f] for f in files]
    _write_index(target, results, checks)
    return results


def _build_one(task) -> ReportResult:
    """One design's report, rebuilt (in a worker process or here); an expected failure is a row of the comparison page."""
    path, out, flag, jobs = task
    try:
        return build_report(path, OutputFolder(out, flag), rebuild=True, jobs=jobs)
    except RemusControlError as exc:
        return ReportResult(Path(path).stem, None, error=f"{type(exc).__name__}: {exc}")


#: A figure of the comparison page as written: the digest of its inputs, then the PNG.
_PAGE_FIGURE = re.compile(r'data-inputs="([0-9a-f]{64})" src="data:image/png;base64,([A-Za-z0-9+/=]+)"')


def _comparison_figures(target: OutputFolder, results: list[ReportResult]) -> list[dict]:
    """The comparison page's figures; one whose inputs are those of a figure on the page this package last wrote is reused.

    Each figure's ``inputs`` is the SHA-256 of the data it is drawn from, the designs' colours and dashes,
    the package files and the library versions (:func:`~remus_control.report.freshness.figure_digest`);
    the previous page is read only if the folder's manifest says this package wrote it, unchanged.
    """
    wanted = []
    for loop in ("depth", "heading"):
        entries = [(r.name, r.curves[loop]) for r in results if r.curves and loop in r.curves]
        if entries:
            wanted.append((f"{loop} steps", f"overlaid {loop} step responses", "comparison", (loop, entries)))
    env_entries = [(r.name, r.metrics["envelope"]) for r in results if r.metrics and r.metrics.get("envelope")]
    if env_entries:
        title, alt = "margins and steps vs speed", "margins and design-step figures vs speed, every design"
        wanted.append((title, alt, "envelope_comparison", (env_entries,)))
    page = target.read_own("index.html")
    drawn = dict(_PAGE_FIGURE.findall(page.decode("utf-8", "replace"))) if page is not None else {}
    comp = []
    for title, alt, kind, args in wanted:
        key = freshness.figure_digest(kind, args, [(palette.colour(name), palette.dashes(name)) for name, _ in args[-1]])
        b64 = drawn.get(key)
        if b64 is None:
            from . import comparison_figures, figures  # matplotlib: only when a figure is drawn

            b64 = base64.b64encode(figures.png_bytes(getattr(comparison_figures, kind)(*args))).decode()
        comp.append({"title": title, "alt": alt, "b64": b64, "inputs": key})
    return comp


def _write_index(target: OutputFolder, results: list[ReportResult], checks: list[dict] | None = None) -> Path:
    rows = [_row(r) for r in results]
    comp = _comparison_figures(target, results)
    generated = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    html = (
        environment()
        .get_template("index.html.j2")
        .render(
            rows=rows,
            figs=comp,
            generated=generated,
            version=__version__,
            checks=checks,
            cells=CELLS,
            reused=[r.name for r in results if r.reused],
        )
    )
    return target.write("index.html", html)
