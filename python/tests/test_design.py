"""The design space, designs and scenes: what the CLI gives, and its messages for bad input."""

import mujoco
import pytest

import dexco
from conftest import cli_error, rows, run_cli


def test_the_design_space_is_the_cli_table(dexco_bin):
    # Both tables, the paper's parameters then the morphology families, without their headers.
    lines = run_cli(dexco_bin, "params").stdout.splitlines()
    table = [l for l in lines if l.startswith("| ") and not l.startswith("| name |")]
    cli = [[c.strip() for c in line.strip("|").split("|")] for line in table]
    ours = rows(dexco.params())
    assert [c[0] for c in cli] == [p["name"] for p in ours]
    for c, p in zip(cli, ours):
        lo, hi = c[1].split(" – ")
        assert (float(lo), float(hi), c[2], float(c[3])) == (p["lo"], p["hi"], p["unit"], p["baseline"])
    paper = {p["name"]: p["baseline"] for p in rows(dexco.params("paper"))}
    assert paper["joint_damping"] == 1.0 and paper["armature"] == 0.0


def test_designs_from_keywords_mappings_and_files(tmp_path):
    d = dexco.Design(tip_friction=0.7, values={"tip_length_scale.th": 1.5})
    assert d.changes() == {"tip_friction": 0.7, "tip_length_scale.th": 1.5}
    assert d["tip_friction"] == 0.7 and d["kp"] == 10.0
    f = tmp_path / "hand.toml"
    f.write_text(d.to_toml())
    assert dexco.Design(f) == d
    assert dexco.Design(f, kp=20) != d
    assert dexco.Design(preset="paper")["joint_damping"] == 1.0


@pytest.mark.parametrize(
    "params, file_text",
    [
        ({"kp": 500}, None),
        ({"tip_fricton": 0.5}, None),
        ({"kp": "high"}, None),
        ({}, 'kp = "high"\n'),
        ({}, "kp = = 3\n"),
        ({}, "tip_length_scale = 9\n"),
    ],
)
def test_bad_designs_raise_the_cli_message(dexco_bin, tmp_path, params, file_text):
    args = ["evaluate"]
    file = None
    if file_text is not None:
        file = tmp_path / "bad.toml"
        file.write_text(file_text)
        args += ["--design", str(file)]
    for k, v in params.items():
        args += ["--param", f"{k}={v}"]
    expected = cli_error(dexco_bin, *args)
    with pytest.raises(ValueError) as e:
        dexco.Design(file, **params)
    assert str(e.value) == expected


def test_bad_objects_and_settings_raise_the_cli_message(dexco_bin):
    for args, call in [
        (["evaluate", "--object", "sphere"], lambda: dexco.evaluate(object="sphere")),
        (["evaluate", "--object", "set10:99"], lambda: dexco.evaluate(object=["cube", "set10:99"])),
        (["evaluate", "--set", "mppi.samples=0"], lambda: dexco.evaluate(settings={"mppi.samples": 0})),
        (["evaluate", "--set", "mppi.sampels=3"], lambda: dexco.evaluate(settings={"mppi.sampels": 3})),
        (["scene", "--object", "cube:edge=1", "--out", "/dev/null/x.xml"], lambda: dexco.scene_xml(None, "cube:edge=1")),
    ]:
        expected = cli_error(dexco_bin, *args)
        with pytest.raises(ValueError) as e:
            call()
        assert str(e.value) == expected


def test_the_scene_is_the_cli_scene_and_loads_in_mujoco(dexco_bin, tmp_path):
    d = dexco.Design(tip_length_scale=1.6)
    out = tmp_path / "scene.xml"
    spec = "cylinder:radius=0.028,friction=0.4"
    assert run_cli(dexco_bin, "scene", "--param", "tip_length_scale=1.6", "--object", spec, "--out", str(out)).returncode == 0
    xml = dexco.scene_xml(d, spec)
    assert xml == out.read_text()
    model = mujoco.MjModel.from_xml_string(xml)
    assert (model.nu, model.nkey) == (16, 1)
    assert dexco.objects("set10")[:2] == ["set10:0", "set10:1"]
