"""Verdict records: read strictly, shown on the comparison page only while the design file is unchanged."""

import json
from pathlib import Path

import pytest

from remus_control.designs import load_design
from remus_control.errors import ArgumentError
from remus_control.report.environment import environment
from remus_control.verdicts import CELLS, FORMAT, read_verdicts, verdict_rows

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "docs" / "verdicts.json"


def _record(name, digest, **cells):
    rec = {"design": name, "file_sha256": digest, "budget": 200, **dict.fromkeys(CELLS, "FAIL 1/2")}
    rec.update(cells)
    return rec


def _write(tmp_path, designs):
    path = tmp_path / "v.json"
    path.write_text(json.dumps({"format": FORMAT, "designs": designs}))
    return path


def test_records_are_current_stale_or_missing_by_the_design_files_digest(tmp_path):
    records = read_verdicts(_write(tmp_path, [_record("a", "1" * 64, steps="PASS 29/29"), _record("b", "2" * 64)]))
    rows = verdict_rows(records, {"a": "1" * 64, "b": "3" * 64, "c": "4" * 64})
    assert [(r["name"], r["status"]) for r in rows] == [("a", "current"), ("b", "stale"), ("c", "missing")]
    assert rows[0]["steps"] == "PASS 29/29"
    assert rows[1]["steps"] == ""  # a stale record's verdict is never shown as the design's


@pytest.mark.parametrize(
    "designs, message",
    [
        ("x", "key 'designs' must be a list"),
        (["x"], r"key 'designs\[0\]' must be an object"),
        ([{"design": "a", "file_sha256": "1", "budget": "200"}], r"designs\[0\]\.budget' must be an integer"),
        ([_record("a", "1", steps=3)], r"designs\[0\]\.steps' must be a string"),
    ],
)
def test_a_malformed_verdicts_file_names_its_key(tmp_path, designs, message):
    with pytest.raises(ArgumentError, match=message):
        read_verdicts(_write(tmp_path, designs))


def test_the_comparison_page_escapes_the_cells_and_says_what_is_stale(tmp_path):
    records = read_verdicts(_write(tmp_path, [_record("a", "1", steps="PASS <b>29</b>/29"), _record("b", "2")]))
    html = (
        environment()
        .get_template("index.html.j2")
        .render(
            rows=[],
            figs=[],
            generated="now",
            version="x",
            checks=verdict_rows(records, {"a": "1", "b": "9"}),
            cells=CELLS,
            reused=[],
        )
    )
    assert 'id="verification"' in html
    assert "PASS &lt;b&gt;29&lt;/b&gt;/29" in html and "<b>29</b>" not in html
    assert html.count("stale: the design file changed") == 1


def test_the_shipped_verdicts_file_is_the_readme_table_of_the_design_files_as_they_are():
    """docs/verdicts.json (scripts/verdicts.py --json) holds one record per shipped design, computed on the
    file as it is now (SHA-256), with the cells the README's table shows."""
    records = read_verdicts(SHIPPED)
    designs = {load_design(p).name: load_design(p).digest for p in sorted((ROOT / "designs").glob("*.toml"))}
    assert sorted(records) == sorted(designs)
    assert all(row["status"] == "current" for row in verdict_rows(records, designs))
    text = (ROOT / "README.md").read_text()
    table = text.split("<!-- verdicts:start -->")[1].split("<!-- verdicts:end -->")[0]
    for name, rec in records.items():
        line = next(ln for ln in table.splitlines() if ln.startswith(f"| {name} |"))
        assert [c.strip() for c in line.strip("|").split("|")][1:] == [rec[k] for k in CELLS], name


def test_the_readme_summary_under_the_verdict_table_says_what_the_records_say():
    """The README's "What the table says" restates the table in words: each claim it makes of the shipped records,
    checked against docs/verdicts.json, so the words cannot outlive the table they sum up."""
    records = read_verdicts(SHIPPED)
    text = (ROOT / "README.md").read_text()
    summary = text.split("**What the table says**")[1].split("The single-loop designs are the teaching examples")[0]
    combined = [n for n in records if n.startswith("depth_heading_")]
    assert len(combined) == 5 and all(f"`{n}`" in summary for n in combined)
    for name in combined:  # steps, default and envelope sets all pass, margins too; nothing fails within +-20 %
        rec = records[name]
        assert (rec["steps"], rec["default"], rec["envelope"]) == ("PASS 29/29", "PASS 54/54", "PASS 6/6"), name
        assert rec["worst_case_coefficients"].startswith("PASS"), name
    box = {n: records[n]["worst_case"].split()[0] for n in combined}  # the whole box: who passes the search
    assert box == {
        "depth_heading_pid": "PASS",
        "depth_heading_mpc": "PASS",
        "depth_heading_nmpc": "PASS",
        "depth_heading_lqr": "FAIL",
        "depth_heading_hinf": "FAIL",
    }
    for name in ("depth_heading_lqr", "depth_heading_hinf"):  # they fail it on a fin limit cycle
        assert "fin_limit_cycle" in records[name]["worst_case"], name
    assert records["depth_heading_mpc"]["monte_carlo"].startswith("1/200 failed")  # the search is not a proof
    heading = [n for n in records if n.startswith("heading_")]
    assert len(heading) == 3
    for name in heading:  # steps and envelope pass; the box finds the companion's depth wandering off
        rec = records[name]
        assert rec["steps"].startswith("PASS") and rec["envelope"].startswith("PASS"), name
        assert rec["worst_case"].startswith("FAIL") and "depth_excursion_m_max" in rec["worst_case"], name
    assert [n for n in heading if not records[n]["default"].startswith("PASS")] == ["heading_lqr", "heading_pid"]
    assert all(records[n]["default"].endswith("36/37") for n in ("heading_lqr", "heading_pid"))  # one run of the set
    single = [n for n in records if n.startswith("depth_") and not n.startswith("depth_heading_")] + ["prestero_ch9_pd"]
    assert all(not records[n]["steps"].startswith("PASS") or not records[n]["default"].startswith("PASS") for n in single)
