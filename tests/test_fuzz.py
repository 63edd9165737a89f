"""Property-based fuzzing (Hypothesis) of the file loaders: random values, types and keys in design,
vehicle and scenario TOML give a valid object or a RemusControlError, never another exception, and
loading never writes a file."""

from __future__ import annotations

import copy
import math
import os
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from remus_control.designs import load_design
from remus_control.errors import RemusControlError
from remus_control.inputs import tomllib
from remus_control.scenario import load_scenario
from remus_control.vehicle import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
FUZZ = settings(
    max_examples=int(os.environ.get("FUZZ_EXAMPLES", "150")),
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)

scalars = st.one_of(
    st.integers(min_value=-(10**12), max_value=10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=40),
    st.booleans(),
    st.dates(),
)
values = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=6), st.dictionaries(st.text(max_size=12), inner, max_size=4)),
    max_leaves=8,
)
keys = st.one_of(
    st.text(min_size=1, max_size=20), st.sampled_from(["name", "speed", "Q", "R", "B", "W", "free", "fins", "x.y", "../x"])
)


def _paths(d, prefix=()):
    """Every key path of a nested dict (and list entries)."""
    for k, v in d.items():
        yield prefix + (k,)
        if isinstance(v, dict):
            yield from _paths(v, prefix + (k,))
        elif isinstance(v, list):
            for i, item in enumerate(v):
                yield prefix + (k, i)
                if isinstance(item, dict):
                    yield from _paths(item, prefix + (k, i))


@st.composite
def mutated(draw, base: dict):
    """A copy of ``base`` with 1 to 4 random edits: a value replaced by any type, a key added or removed."""
    doc = copy.deepcopy(base)
    for _ in range(draw(st.integers(1, 4))):
        paths = list(_paths(doc))
        action = draw(st.sampled_from(["replace", "replace", "add", "delete"]))
        if not paths:
            action = "add"
        if action == "add":
            target = doc
            for p in draw(st.sampled_from(paths))[:-1] if paths else ():
                target = target[p]
            if isinstance(target, dict):
                target[draw(keys)] = draw(values)
            continue
        path = draw(st.sampled_from(paths))
        parent = doc
        for p in path[:-1]:
            parent = parent[p]
        if action == "delete" and isinstance(parent, dict):
            del parent[path[-1]]
        else:
            parent[path[-1]] = draw(values)
    return doc


def _load_base(path: Path) -> dict:
    return tomllib.loads(path.read_text())


def _check(loader, doc: dict, tmp: Path) -> None:
    try:
        text = tomli_w.dumps(doc)
    except (TypeError, ValueError):
        return  # not representable as TOML: nothing to load
    f = tmp / "fuzzed.toml"
    f.write_text(text)
    before = sorted(os.listdir(tmp))
    try:
        loader(f)
    except RemusControlError as exc:
        assert str(exc) and "\n" not in str(exc).strip()  # one line, saying something
    assert sorted(os.listdir(tmp)) == before  # loading writes nothing


DESIGN_BASES = [_load_base(ROOT / f"designs/{n}.toml") for n in ("depth_mpc", "depth_heading_lqr", "depth_pid", "heading_pid")]


@pytest.mark.parametrize("base", range(len(DESIGN_BASES)))
def test_fuzzed_design_files_load_or_raise_a_package_error(base, tmp_path):
    @FUZZ
    @given(doc=mutated(DESIGN_BASES[base]))
    def run(doc):
        _check(load_design, doc, tmp_path)

    run()


VEHICLE_BASE = _load_base(ROOT / "remus_control/vehicles/prestero2001.toml")


@FUZZ
@given(doc=mutated(VEHICLE_BASE))
def test_fuzzed_vehicle_files_load_or_raise_a_package_error(doc, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("vehicle")

    def loader(p):
        v = load_vehicle(p)
        assert all(math.isfinite(x) or k == "delta_rate_max" for k, x in v.params.items())

    _check(loader, doc, tmp)


SCENARIO_BASE = _load_base(ROOT / "designs/scenarios/pitch_up.toml")


@FUZZ
@given(doc=mutated(SCENARIO_BASE))
def test_fuzzed_scenario_files_load_or_raise_a_package_error(doc, tmp_path_factory):
    _check(load_scenario, doc, tmp_path_factory.mktemp("scenario"))


@FUZZ
@given(overrides=st.dictionaries(st.sampled_from(["B", "W", "Zuuds", "Mqq", "xg", "zg", "g", "Foo"]), values, max_size=3))
@example(overrides={"xg": 2.949058470401224e306})  # found by this test: the mass matrix overflowed, eigvalsh raised
def test_fuzzed_overrides_give_a_vehicle_or_a_parameter_error(overrides):
    try:
        v = load_vehicle("prestero2001", **overrides)
    except RemusControlError:
        return
    assert all(math.isfinite(x) or k == "delta_rate_max" for k, x in v.params.items())
