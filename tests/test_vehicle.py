"""Parameter files: shipped sets, overrides, validation errors naming file and key."""

import math

import pytest

import remus_control as rc
from remus_control.parameters import PARAMETERS


def test_shipped_sets_load_and_differ():
    names = rc.available_vehicles()
    assert {"prestero2001", "prestero2001-unadjusted", "prestero2001-table8.2"} <= set(names)
    a, b, c = (rc.load_vehicle(n) for n in ("prestero2001", "prestero2001-unadjusted", "prestero2001-table8.2"))
    assert a.Yvv == -1310 and b.Yvv == -131 and c.Zww == -1310
    assert a.Mqq == -188 and c.Mqq == -117.5
    assert a.delta_max == pytest.approx(math.radians(13.6))
    assert a.mass == pytest.approx(299 / 9.81)


def test_vehicle_is_immutable_and_overrides(vehicle):
    with pytest.raises(__import__("dataclasses").FrozenInstanceError):
        vehicle.W = 1.0
    with pytest.raises(TypeError):
        vehicle.params["W"] = 1.0
    n = rc.load_vehicle("prestero2001", B=299.0)
    assert n.B == 299.0 and vehicle.B == 306.0
    # the vector and mass matrix are made once and kept: what a caller gets is its own copy
    vec, M = vehicle.vector(), vehicle.mass_matrix()
    vec[:], M[:] = 0.0, 0.0
    assert vehicle.vector()[list(PARAMETERS).index("W")] == vehicle.W and vehicle.mass_matrix()[0, 0] > 30.0
    again = rc.load_vehicle("prestero2001")
    assert again == vehicle and hash(again) == hash(vehicle) and n != vehicle


def _write(tmp_path, text, name="v.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    "body, match",
    [
        ("Foo = 1.0", "unknown parameter 'Foo'"),
        ('W = "heavy"', "'W' must be a number"),
        ("W = -1.0", "'W' must be > 0"),
        ("Iyy = 0.0", "'Iyy' must be > 0"),
        ("Xudot = 40.0", "mass matrix is not positive definite"),
        ('delta_max = { value = 10, unit = "furlong" }', "'delta_max' has unit 'furlong'"),
    ],
)
def test_bad_parameter_files_name_file_and_key(tmp_path, body, match):
    p = _write(tmp_path, f'base = "prestero2001"\n[parameters]\n{body}\n')
    with pytest.raises(rc.ParameterError, match=match) as err:
        rc.load_vehicle(p)
    assert str(p) in str(err.value)


def test_missing_key(tmp_path):
    p = _write(tmp_path, "[parameters]\nW = 299.0\n")
    with pytest.raises(rc.ParameterError, match="missing parameter"):
        rc.load_vehicle(p)


def test_user_file_with_degrees(tmp_path):
    p = _write(tmp_path, 'base = "prestero2001"\n[parameters]\ndelta_max = { value = 10.0, unit = "deg" }\n')
    v = rc.load_vehicle(p)
    assert v.delta_max == pytest.approx(math.radians(10))
    assert v.Zuuds == -9.64


def test_unknown_override():
    with pytest.raises(rc.ParameterError, match="unknown parameter 'Zzz'"):
        rc.load_vehicle(Zzz=1.0)


def test_unknown_name():
    with pytest.raises(rc.ParameterError, match="unknown vehicle"):
        rc.load_vehicle("remus6000")
