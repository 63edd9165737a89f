"""Verdict records: one design's results on every verification check, traced to its file by SHA-256.

``scripts/verdicts.py`` computes them (the steps, default and envelope sets, a worst-case
search beside a Monte Carlo campaign of the same budget, and a worst-case search with only the
hydrodynamic coefficients uncertain) and writes them with ``--json``;
the README's verdict table and the comparison page of ``remus-control report DIR
--verdicts FILE`` are both made from them. A record whose ``file_sha256`` is not the
design file's as it is now is shown as stale, never as the design's verdict.
"""

from __future__ import annotations

from pathlib import Path

from .errors import ArgumentError
from .inputs import read_json

__all__ = ["CELLS", "FORMAT", "read_verdicts", "verdict_rows"]

#: The file's ``format`` value.
FORMAT = "remus-control verdicts 2"  # 2: the coefficients-only worst case
#: The text cells of a record, in table order, with their column titles.
CELLS = {
    "steps": "steps",
    "default": "default",
    "envelope": "envelope",
    "failed_most": "failed most (default)",
    "worst_case": "worst case",
    "monte_carlo": "Monte Carlo, same budget",
    "worst_case_coefficients": "worst case, coefficients +-20 % only",
}


def read_verdicts(path: str | Path) -> dict[str, dict]:
    """The records of a verdicts file by design name; a malformed file is one :class:`ArgumentError` naming the key."""
    where = str(path)
    data = read_json(Path(path), ArgumentError, "verdicts")
    if data.get("format") != FORMAT:
        raise ArgumentError(f"key 'format' must be {FORMAT!r} (written by scripts/verdicts.py --json)", where=where)
    designs = data.get("designs")
    if not isinstance(designs, list):
        raise ArgumentError("key 'designs' must be a list of records", where=where)
    out = {}
    for i, rec in enumerate(designs):
        if not isinstance(rec, dict):
            raise ArgumentError(f"key 'designs[{i}]' must be an object", where=where)
        for key in ("design", "file_sha256", "budget", *CELLS):
            value = rec.get(key)
            ok = isinstance(value, int) and not isinstance(value, bool) if key == "budget" else isinstance(value, str)
            if not ok:
                kind = "an integer" if key == "budget" else "a string"
                raise ArgumentError(f"key 'designs[{i}].{key}' must be {kind}, got {value!r}", where=where)
        out[rec["design"]] = rec
    return out


def verdict_rows(records: dict[str, dict], designs: dict[str, str]) -> list[dict]:
    """Rows of the comparison page's verification table: one per design of the batch, in its order.

    Parameters
    ----------
    records : dict
        Design name -> record (:func:`read_verdicts`).
    designs : dict
        Design name -> SHA-256 of its file now.

    Returns
    -------
    list of dict
        ``name``, ``status`` (``current``, ``stale``: the file changed since, or ``missing``) and
        the record's cells (empty unless current).
    """
    rows = []
    for name, digest in designs.items():
        rec = records.get(name)
        status = "missing" if rec is None else ("current" if rec["file_sha256"] == digest else "stale")
        cells = {k: rec[k] for k in CELLS} if status == "current" else dict.fromkeys(CELLS, "")
        rows.append({"name": name, "status": status, "budget": rec["budget"] if rec else 0, **cells})
    return rows
