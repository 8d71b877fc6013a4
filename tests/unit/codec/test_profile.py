"""Logged-vehicle profiles load, and every bad input names file, key/line and what the DBC has."""

from __future__ import annotations

import shutil

import pytest

from bench.codec.profile import VehicleProfile, load_profile
from bench.core.errors import ProfileError


def test_shipped_profiles_load(root):
    el = load_profile(root / "dbc" / "c30_electric.yaml")
    di = load_profile(root / "dbc" / "c30_diesel.yaml")
    assert isinstance(el, VehicleProfile) and el.kind == "electric" and di.kind == "diesel"
    assert el.mass_kg == 1890 and el.wheel_radius_m == pytest.approx(0.3067)
    assert el.gear_ratio == pytest.approx(9.3) and 0.9 < el.trans_eff < 1
    assert di.gear_ratios == (3.727, 2.048, 1.258, 0.919, 0.738, 0.622) and di.final_drive == pytest.approx(3.611)
    assert di.mass_kg == pytest.approx(1490)
    assert el.signals["motor_torque"].cycle_s == pytest.approx(0.010)
    assert el.signals["speed"].frame_id == 0x130 and el.signals["soc"].cycle_s == pytest.approx(1.0)
    assert di.signals["prop_torque"].message == "ECM_PropTrq"
    assert {"speed", "brake_pressure", "prop_torque", "clutch", "fuel"} <= set(di.signals)
    with pytest.raises(ProfileError, match="no signal for role 'fuel'"):
        el.ref("fuel")


@pytest.fixture
def edit(tmp_path, root):
    """Copy the electric profile and its DBC to tmp, apply a text edit, return the path."""
    shutil.copy(root / "dbc" / "c30_electric.dbc", tmp_path / "c30_electric.dbc")
    # the loss maps are named relative to the profile: point the copy at the repository's
    text = (root / "dbc" / "c30_electric.yaml").read_text().replace("../plants/", f"{root}/plants/")

    def _edit(old: str, new: str):
        assert old in text
        p = tmp_path / "p.yaml"
        p.write_text(text.replace(old, new, 1))
        return p

    return _edit


def _lineno(path, needle):
    """Line of the first line containing ``needle`` (a leading newline: the line starts with it)."""
    if needle.startswith("\n"):
        return next(i for i, line in enumerate(path.read_text().splitlines(), 1) if line.startswith(needle[1:]))
    return next(i for i, line in enumerate(path.read_text().splitlines(), 1) if needle in line)


def test_unknown_key_names_file_line_and_allowed(edit):
    p = edit("trans_eff: 0.965", "trans_eff: 0.965\nfinal_drive: 3.6")
    with pytest.raises(
        ProfileError, match=rf"p.yaml:{_lineno(p, 'final_drive')}: unknown key 'final_drive'.*allowed: "
    ):
        load_profile(p)


def test_missing_signal_lists_the_messages_signals(edit):
    p = edit("ABS_VehSpd.VehSpd", "ABS_VehSpd.VehicleSpeed")
    with pytest.raises(
        ProfileError,
        match=rf"p.yaml:{_lineno(p, 'VehicleSpeed')}: key 'signals.speed': signal "
        r"'VehicleSpeed' not in ABS_VehSpd .*signals: VehSpd, VehSpdQF, LongAccel",
    ):
        load_profile(p)


def test_missing_message_lists_the_dbc_messages(edit):
    p = edit("MCU_Torque.EmTrq", "EM_Torque.EmTrq")
    with pytest.raises(
        ProfileError,
        match=r"key 'signals.motor_torque': message 'EM_Torque' not in c30_electric.dbc; "
        r"messages: ABS_Brake, ABS_VehSpd",
    ):
        load_profile(p)


@pytest.mark.parametrize(
    "old,new,msg",
    [
        ("\nmass_kg: 1890", "\nmass_kg: .nan", r"key 'mass_kg': nan is not a finite number"),
        ("\nmass_kg: 1890", "\nmass_kg: -5", r"key 'mass_kg': -5 outside"),
        ("\nmass_kg: 1890", "\nmass_kg: heavy", r"key 'mass_kg': 'heavy' is not a finite number"),
        ("gear_ratio: 9.3\n", "", r"missing key 'gear_ratio'"),
        ("kind: electric", "kind: hydrogen", r"key 'kind': 'hydrogen', expected one of electric, diesel"),
        ("format: xev-bench-profile/1", "format: 2", r"key 'format'"),
        ("  motor_torque: MCU_Torque.EmTrq\n", "", r"needs roles motor_torque"),
        ("  soc: BMS_Soc.BattSOC", "  soc: MCU_Torque.EmSpd", r"MCU_Torque.EmSpd is in 'rpm', role soc needs '%'"),
        ("  soc: BMS_Soc.BattSOC", "  state: BMS_Soc.BattSOC", r"key 'signals.state': unknown role"),
        ("  soc: BMS_Soc.BattSOC", "  soc: BattSOC", r"expected MESSAGE.SIGNAL"),
        ("dbc: c30_electric.dbc", "dbc: nope.dbc", r"key 'dbc': .*nope.dbc does not exist"),
        ("mass_kg: 1890", "mass_kg: 1890\nmass_kg: 1900", r"key 'mass_kg' given twice"),
        ("signals:", "signals: [\n", r"invalid YAML"),
        ("  wheels: 3.6\n", "  wheels: -1\n", r"key 'inertia_kgm2'.wheels: -1 is not a number in \[0, 100\]"),
        ("  wheels: 3.6\n", "  gearbox_input: 0.01\n", r"key 'inertia_kgm2': a mapping of wheels, drive \[kg m\^2\]"),
    ],
)
def test_bad_values_are_named(edit, old, new, msg):
    p = edit(old, new)
    with pytest.raises(ProfileError, match=msg) as exc:
        load_profile(p)
    assert "p.yaml" in str(exc.value)


def test_cycle_ms_override_and_missing_file(edit, tmp_path):
    p = edit("  soc: BMS_Soc.BattSOC", "  soc: {message: BMS_Soc, signal: BattSOC, cycle_ms: 500}")
    assert load_profile(p).signals["soc"].cycle_s == pytest.approx(0.5)
    with pytest.raises(ProfileError, match="no such profile"):
        load_profile(tmp_path / "absent.yaml")


def test_bad_dbc_is_a_profile_error(edit, tmp_path):
    p = edit("mass_kg: 1890", "mass_kg: 1890")
    # two overlapping signals: loads leniently, but not with strict=True
    (tmp_path / "c30_electric.dbc").write_text(
        'VERSION ""\nBU_: Y\nBO_ 1 X: 8 Y\n SG_ A : 0|8@1+ (1,0) [0|255] "" Y\n SG_ B : 4|8@1+ (1,0) [0|255] "" Y\n'
    )
    with pytest.raises(ProfileError, match="key 'dbc': .*does not load"):
        load_profile(p)


# ---- optional corrections: drag, push-out, efficiency curve, torque gain, loss maps


def test_shipped_profiles_carry_the_cars_corrections_but_no_gain(root):
    el = load_profile(root / "dbc" / "c30_electric.yaml")
    di = load_profile(root / "dbc" / "c30_diesel.yaml")
    assert el.brake_pushout_bar == pytest.approx(0.3) and di.brake_pushout_bar == pytest.approx(0.3)
    assert el.driveline_drag.at(100.0) == pytest.approx(3.8) and el.driveline_drag.at(0.0) == 0.0
    assert di.driveline_drag.at(50.0) == pytest.approx(1.5 + 0.02 * 50.0)
    assert di.gearbox_drag.at(250.0) == pytest.approx(0.5 + 0.002 * 250.0)
    assert el.trans_eff_curve.at(0.0) == pytest.approx(0.912) and el.gearbox_drag is None
    assert set(el.loss_maps) == {"motor", "inverter"} and all(p.is_file() for p in el.loss_maps.values())
    # a gain must come from the log (self-calibration) or a dyno, never be committed from elsewhere
    assert el.torque_gain == 1.0 and di.torque_gain == 1.0
    assert not el.torque_gain_given and not di.torque_gain_given
    assert (
        "torque_gain"
        not in (root / "dbc" / "c30_electric.yaml").read_text().split("\nsignals:")[0].replace("# ", "#").split("#")[0]
    )


def test_profile_without_the_optional_keys_has_no_corrections(edit):
    p = edit("\nbrake_pushout_bar: 0.3\n", "\n")
    text = p.read_text()
    for key in ("trans_eff_curve", "driveline_drag", "loss_maps"):
        start = text.index(f"\n{key}:")
        end = text.index("\n", text.index("\n  ", start) + 1)
        while text[end + 1 : end + 3] == "  ":
            end = text.index("\n", end + 1)
        text = text[:start] + text[end:]
    p.write_text(text)
    prof = load_profile(p)
    assert prof.brake_pushout_bar == 0.0 and prof.driveline_drag is None and prof.trans_eff_curve is None
    assert prof.loss_maps is None and prof.torque_gain == 1.0


def test_curve_scalar_and_array_agree():
    import numpy as np

    from bench.codec.profile import Curve

    c = Curve((0.0, 10.0, 30.0), (1.0, 2.0, 4.0))
    xs = [-5.0, 0.0, 5.0, 10.0, 20.0, 30.0, 99.0]
    assert [c.at(x) for x in xs] == pytest.approx([1.0, 1.0, 1.5, 2.0, 3.0, 4.0, 4.0])
    np.testing.assert_allclose(c.over(np.array(xs)), [c.at(x) for x in xs])


@pytest.mark.parametrize(
    "old,new,msg",
    [
        ("\nbrake_pushout_bar: 0.3", "\nbrake_pushout_bar: -0.1", r"key 'brake_pushout_bar': -0.1 outside"),
        ("\nbrake_pushout_bar: 0.3", "\nbrake_pushout_bar: 0.3\ntorque_gain: 1.5", r"key 'torque_gain': 1.5 outside"),
        (
            "  torque_nm: [0.0, 1.01,",
            "  torque_nm: [1.01,",
            r"key 'driveline_drag': wheel_speed_radps has 14 points, torque_nm 13",
        ),
        ("  torque_nm: [0.0, 1.01,", "  torque_nm: [-1.0, 1.01,", r"key 'driveline_drag'.torque_nm: -1.0 outside"),
        ("  torque_nm: [0.0, 1.01,", "  drag_nm: [0.0, 1.01,", r"key 'driveline_drag': a mapping with exactly"),
        ("  efficiency: [0.912,", "  efficiency: [1.2,", r"key 'trans_eff_curve'.efficiency: 1.2 outside"),
        (
            "\nbrake_pushout_bar: 0.3",
            "\nbrake_pushout_bar: 0.3\ngearbox_drag: {input_speed_radps: [0, 1], torque_nm: [0, 1]}",
            r"unknown key 'gearbox_drag' for a electric profile",
        ),
        ("  motor: ", "  motor: nope.yaml #", r"key 'loss_maps.motor': .*nope.yaml does not exist"),
        ("  motor: ", "  engine: ", r"key 'loss_maps': a mapping with 'motor' and 'inverter'"),
    ],
)
def test_bad_correction_keys_are_named(edit, old, new, msg):
    p = edit(old, new)
    with pytest.raises(ProfileError, match=msg) as exc:
        load_profile(p)
    assert "p.yaml:" in str(exc.value)


def test_curve_axis_must_increase(edit):
    p = edit(
        "wheel_speed_radps: [0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0, 110.0, 120.0, 130.0]\n"
        "  torque_nm",
        "wheel_speed_radps: [0.0, 10.0, 5.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0, 90.0, 100.0, 110.0, 120.0, 130.0]\n"
        "  torque_nm",
    )
    line = _lineno(p, "\ndriveline_drag")
    with pytest.raises(
        ProfileError,
        match=rf"p.yaml:{line}: key 'driveline_drag'.wheel_speed_radps: "
        r"must start at >= 0 and increase strictly",
    ):
        load_profile(p)


def test_a_shipped_profile_loads_by_name_and_an_unknown_name_lists_them():
    from bench.codec.profile import resolve_profile
    from bench.core.resources import data_dir

    assert resolve_profile("c30_diesel") == data_dir("dbc") / "c30_diesel.yaml"
    assert load_profile("c30_electric").kind == "electric"
    with pytest.raises(ProfileError, match=r"unknown profile 'c40'.*c30_diesel, c30_electric"):
        load_profile("c40")
    with pytest.raises(ProfileError, match="no such profile"):
        load_profile("missing.yaml")


def test_a_given_torque_gain_is_marked(edit):
    p = edit("\nbrake_pushout_bar: 0.3", "\nbrake_pushout_bar: 0.3\ntorque_gain: 1.03")
    prof = load_profile(p)
    assert prof.torque_gain == 1.03 and prof.torque_gain_given
