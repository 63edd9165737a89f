"""Campaigns of the shipped designs flown once per test session and shared by the tests that judge them.

The README-table test and the target tests ask the same questions of the same files (the steps, default
and envelope sets; 100 Monte Carlo runs of seed 0): each is flown once here and the result reused, so the
suite stays within its time budget. Every result is a :class:`~remus_control.campaign.CampaignResult`;
the margins of the ``default`` and ``envelope`` sets are those at every envelope speed, as ``verify`` has them.
"""

import sys
from functools import cache
from pathlib import Path

import pytest

from remus_control.campaign import CampaignResult, margin_rows
from remus_control.designs import load_design
from remus_control.executors import flown_autopilot, run_campaign
from remus_control.scenarios import MonteCarlo

ROOT = Path(__file__).resolve().parents[1]

#: Mark on every test that reads these campaigns: the suite's workers (pytest-xdist, ``--dist loadgroup``)
#: run them all in one process, so each campaign is still flown once per session, not once per worker.
shares_campaigns = pytest.mark.xdist_group("shipped-campaigns")


def design_path(name: str) -> Path:
    """The shipped design file of that name."""
    return ROOT / "designs" / f"{name}.toml"


@cache
def scenario_campaign(name: str, set_name: str) -> CampaignResult:
    """The shipped design ``name`` flown through the named scenario set on two workers (once per session).

    Flown by ``scripts/verdicts.py``'s own ``campaign``, the one that writes the README's verdicts.
    """
    if str(ROOT / "scripts") not in sys.path:
        sys.path.insert(0, str(ROOT / "scripts"))
    import verdicts

    return verdicts.campaign(design_path(name), set_name, 2)


@cache
def monte_carlo(name: str, runs: int, seed: int = 0) -> CampaignResult:
    """``runs`` Monte Carlo runs of the shipped design ``name`` (the default uncertainty, that seed; once per session)."""
    d = load_design(design_path(name))
    flown = run_campaign(d.path, MonteCarlo(runs, seed).draw(d, 0, runs), jobs=2)
    return CampaignResult(
        design=d,
        label=f"monte carlo, {runs} runs, seed {seed}",
        runs=flown,
        margins=margin_rows(d, flown_autopilot(d)),
        monte_carlo=True,
        seed=seed,
    )
