"""Your own hand from Python: the LEAP hand's scene, design space and episodes are the CLI's, and one process
evaluates the built-in hand and a hand file one after the other."""

import json

import mujoco

import dexco
from conftest import ROOT, SMALL, cli_error, rows, run_cli

LEAP = ROOT / "hands" / "leap" / "right_hand.xml"


def test_the_leap_scene_and_design_space_are_the_cli_ones(dexco_bin, tmp_path):
    out = tmp_path / "leap.xml"
    assert run_cli(dexco_bin, "scene", "--hand", str(LEAP), "--object", "prism", "--out", str(out)).returncode == 0
    xml = dexco.scene_xml(object="prism", hand=LEAP)
    assert xml == out.read_text()
    model = mujoco.MjModel.from_xml_string(xml)
    assert (model.nu, model.nkey) == (16, 1)
    # The built-in hand's scene, asked for after the LEAP hand's in the same process, is still the built-in one.
    assert "Allegro" in dexco.scene_xml(object="prism") and "Allegro" not in xml
    why = {p["name"]: p["not_applicable"] for p in rows(dexco.params(hand=LEAP))}
    assert "mesh" in why["tip_length_scale"] and why["kp"] is None
    assert "built-in hand" in why["palm_width_scale"] and "built-in hand" in why["finger_count"]
    assert all(p["not_applicable"] is None for p in rows(dexco.params()))


def test_episodes_on_the_leap_hand_are_the_cli_ones(dexco_bin, tmp_path):
    out = tmp_path / "cli.json"
    args = ["evaluate", "--hand", str(LEAP), "--object", "cube", "--episodes", "1", "--seed", "3", "--out", str(out)]
    for k, v in {**SMALL, "episode.steps": 12}.items():
        args += ["--set", f"{k}={v}"]
    assert run_cli(dexco_bin, *args).returncode == 0
    cli = json.loads(out.read_text())
    leap = dexco.evaluate(None, "cube", [3], 12, settings=SMALL, hand=LEAP, progress=False).report
    allegro = dexco.evaluate(None, "cube", [3], 12, settings=SMALL, progress=False).report
    assert leap["hand"] == cli["hand"] and leap["hand"]["name"] == "right_hand"
    assert allegro["hand"] == {"name": "allegro", "sha256": "builtin:allegro"}
    assert leap["episodes"][0]["rotation_z_rad"] == cli["episodes"][0]["rotation_z_rad"]
    assert leap["episodes"][0]["rotation_z_rad"] != allegro["episodes"][0]["rotation_z_rad"]


def test_a_bad_hand_raises_the_cli_message(dexco_bin, tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body name='palm'></worldbody></mujoco>")
    (tmp_path / "bad.toml").write_text(LEAP.with_suffix(".toml").read_text())
    message = cli_error(dexco_bin, "scene", "--hand", str(bad), "--out", str(tmp_path / "x.xml"))
    try:
        dexco.scene_xml(hand=bad)
    except ValueError as e:
        assert str(e) == message
    else:
        raise AssertionError("a bad hand file raises ValueError")


def test_a_design_the_hand_cannot_take_raises_the_cli_message(dexco_bin):
    message = cli_error(dexco_bin, "evaluate", "--hand", str(LEAP), "--param", "tip_length_scale=1.5")
    try:
        dexco.evaluate(dexco.Design(tip_length_scale=1.5), "cube", [0], 2, hand=LEAP, progress=False)
    except ValueError as e:
        assert str(e) == message
    else:
        raise AssertionError("a fingertip length on mesh tips raises ValueError")


SHADOW = ROOT / "hands" / "shadow_hand" / "right_hand.xml"


def test_a_design_on_the_shadow_hands_own_joints_is_the_clis(dexco_bin, tmp_path):
    out = tmp_path / "shadow.xml"
    args = ["scene", "--hand", str(SHADOW), "--param", "range_expand.rh_FFJ1=0.5", "--param", "tip_length_scale.lf=1.2"]
    assert run_cli(dexco_bin, *args, "--out", str(out)).returncode == 0
    design = dexco.Design(hand=SHADOW, values={"range_expand.rh_FFJ1": 0.5, "tip_length_scale.lf": 1.2})
    assert design.changes() == {"range_expand.rh_FFJ1": 0.5, "tip_length_scale.lf": 1.2}
    assert dexco.scene_xml(design, hand=SHADOW) == out.read_text()
    model = mujoco.MjModel.from_xml_string(out.read_text())
    assert (model.nu, model.ntendon) == (20, 4)
    # A joint of the built-in hand is no parameter of the Shadow hand: the CLI's message.
    message = cli_error(
        dexco_bin, "scene", "--hand", str(SHADOW), "--param", "range_expand.ffj0=0.5", "--out", str(tmp_path / "y.xml")
    )
    try:
        dexco.scene_xml(dexco.Design(**{"range_expand.ffj0": 0.5}), hand=SHADOW)
    except ValueError as e:
        assert str(e) == message
    else:
        raise AssertionError("a joint the hand lacks raises ValueError")


def test_an_include_in_a_hand_file_raises_the_cli_message(dexco_bin, tmp_path):
    bad = tmp_path / "inc.xml"
    bad.write_text(SHADOW.read_text().replace("<compiler", '<include file="/etc/passwd"/>\n<compiler', 1))
    (tmp_path / "inc.toml").write_text(SHADOW.with_suffix(".toml").read_text())
    message = cli_error(dexco_bin, "scene", "--hand", str(bad), "--out", str(tmp_path / "x.xml"))
    assert "<include" in message
    try:
        dexco.scene_xml(hand=bad)
    except ValueError as e:
        assert str(e) == message
    else:
        raise AssertionError("an <include> raises ValueError")
