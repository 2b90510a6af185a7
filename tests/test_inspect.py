"""``tsmc inspect`` and the :mod:`tsmc.model` summary on the bundled model and inline MJCF."""

from __future__ import annotations

import json

import mujoco
import pytest
from tsmc.cli.main import main

from tsmc.model.loading import load_default_model, load_model
from tsmc.model.summary import summarize_model
from tsmc.model.summary_text import format_summary

# A chain with a coupled joint (b = 0.5 a), a joint held constant, an inactive coupling,
# a loop closed by a connect constraint, an inactive site weld, a fixed tendon, a motor and
# a site actuator.
COUPLED_MJCF = """\
<mujoco model="coupled">
  <compiler angle="radian"/>
  <option timestep="0.004" integrator="RK4" gravity="0 0 -9.81"/>
  <worldbody>
    <body name="link1">
      <joint name="a" type="hinge" axis="0 1 0" range="-1 1"/>
      <geom type="capsule" size="0.02" fromto="0 0 0 0.3 0 0" mass="1"/>
      <site name="tip1" pos="0.3 0 0"/>
      <site name="mark1" pos="0.1 0 0.02"/>
      <body name="link2" pos="0.3 0 0">
        <joint name="b" type="hinge" axis="0 1 0"/>
        <geom type="capsule" size="0.02" fromto="0 0 0 0.3 0 0" mass="0.5"/>
        <body name="slider" pos="0.3 0 0">
          <joint name="c" type="slide" axis="1 0 0" range="-0.1 0.1"/>
          <joint name="d" type="hinge" axis="0 0 1"/>
          <geom type="sphere" size="0.03" mass="0.25"/>
          <site name="thrust"/>
        </body>
      </body>
    </body>
    <body name="rod" pos="0.6 0 0.3">
      <freejoint name="rod_free"/>
      <geom type="box" size="0.01 0.01 0.1" mass="0.2"/>
      <site name="rod_end" pos="0 0 0.1"/>
    </body>
  </worldbody>
  <equality>
    <joint name="couple_b" joint1="b" joint2="a" polycoef="0 0.5 0 0 0"/>
    <joint name="hold_c" joint1="c" polycoef="0.05 0 0 0 0"/>
    <joint name="spare" joint1="d" joint2="a" active="false"/>
    <connect name="close_loop" body1="rod" body2="slider" anchor="0 0 -0.1"
             solref="0.01 1" solimp="0.95 0.99 0.001 0.5 2"/>
    <weld name="lock" site1="rod_end" site2="tip1" active="false"/>
  </equality>
  <tendon>
    <fixed name="sum_ab">
      <joint joint="a" coef="1"/>
      <joint joint="b" coef="1"/>
    </fixed>
  </tendon>
  <actuator>
    <motor name="drive_a" joint="a" gear="50" ctrlrange="-1 1"/>
    <general name="push" site="thrust" gear="1 0 0 0 0 0"/>
    <muscle name="auto_force" tendon="sum_ab" lengthrange="-1 1"/>
  </actuator>
</mujoco>
"""


@pytest.fixture
def coupled_xml(tmp_path):
    path = tmp_path / "coupled.xml"
    path.write_text(COUPLED_MJCF)
    return path


def _json_of(capsys, argv) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


# ----------------------------------------------------------------------------- bundled model


def test_inspect_default_model_text(capsys):
    assert main(["inspect"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("model arm26 (bundled arm26.xml)")
    assert "total mass 3.399 kg" in out
    assert "integrator implicitfast" in out
    for name in ("r_shoulder_elev", "r_elbow_flex", "r_humerus_m1", "r_hand", "TRIlong_path"):
        assert name in out
    assert "[0.0, 130.0] deg" in out  # elbow range shown in degrees
    assert "BRA" in out and "987.26" in out


def test_inspect_default_model_json_lists_muscles(capsys):
    summary = _json_of(capsys, ["inspect", "--json", "-"])
    muscles = {m["name"]: m for m in summary["muscles"]}
    assert set(muscles) == {"TRIlong", "TRIlat", "TRImed", "BIClong", "BICshort", "BRA"}
    assert muscles["TRIlong"]["max_isometric_force"] == pytest.approx(798.52)
    assert muscles["BICshort"]["max_isometric_force"] == pytest.approx(435.56)
    # derived optimal fibre and tendon slack lengths recover the published values
    assert muscles["BIClong"]["optimal_length"] == pytest.approx(0.1157, rel=1e-4)
    assert muscles["BIClong"]["tendon_slack_length"] == pytest.approx(0.2723, abs=1e-5)
    assert muscles["BRA"]["tau_activation"] == pytest.approx(0.01)
    assert muscles["BRA"]["tau_deactivation"] == pytest.approx(0.04)
    assert summary["actuators"] == [] and summary["equalities"] == []
    assert summary["gravity"] == [0.0, -9.80665, 0.0]
    assert (summary["nq"], summary["nv"], summary["nu"], summary["neq"]) == (2, 2, 6, 0)
    bodies = {b["name"]: b for b in summary["bodies"]}
    assert bodies["r_humerus"]["mass"] == pytest.approx(1.864572)
    assert bodies["r_humerus"]["markers"] == ["r_humerus_m1", "r_humerus_m2", "r_humerus_m3"]
    # the tendon path sites are not markers
    assert not any("_p" in m for b in summary["bodies"] for m in b["markers"])


def test_summary_matches_mujoco_directly():
    model = load_default_model()
    summary = summarize_model(model)
    assert summary.total_mass == pytest.approx(mujoco.mj_getTotalmass(model), abs=1e-12)
    assert len(summary.markers) == 8
    used = {
        int(model.wrap_objid[k])
        for k in range(model.nwrap)
        if model.wrap_type[k] == mujoco.mjtWrap.mjWRAP_SITE
    }
    sided = (int(mujoco.mjtWrap.mjWRAP_CYLINDER), int(mujoco.mjtWrap.mjWRAP_SPHERE))
    used |= {
        int(model.wrap_prm[k])
        for k in range(model.nwrap)
        if int(model.wrap_type[k]) in sided and model.wrap_prm[k] >= 0
    }
    all_sites = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, i) for i in range(model.nsite)}
    path_sites = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, i) for i in used}
    assert set(summary.markers) == all_sites - path_sites
    assert sum(b.path_sites for b in summary.bodies) == len(path_sites)
    for tendon in summary.tendons:
        assert tendon.type == "spatial" and len(tendon.actuators) == 1


def test_json_file_and_text_together(capsys, tmp_path):
    target = tmp_path / "out" / "arm26.json"
    assert main(["inspect", "--json", str(target)]) == 0
    out = capsys.readouterr().out
    assert out.startswith("model arm26")
    written = json.loads(target.read_text())
    assert written == summarize_model(load_default_model(), source="bundled arm26.xml").to_dict()


# ----------------------------------------------------------------------------- inline MJCF


def test_inspect_inline_model_with_equalities(capsys, coupled_xml):
    summary = _json_of(capsys, ["inspect", str(coupled_xml), "--json", "-"])
    assert summary["name"] == "coupled" and summary["source"] == str(coupled_xml)
    assert summary["integrator"] == "rk4" and summary["timestep"] == pytest.approx(0.004)
    assert (summary["nq"], summary["nv"], summary["neq"]) == (4 + 7, 4 + 6, 5)
    joints = {j["name"]: j for j in summary["joints"]}
    assert joints["b"]["dependent"] and joints["b"]["depends_on"] == "a"
    assert joints["b"]["equality"] == "couple_b"
    assert joints["c"]["dependent"] and joints["c"]["depends_on"] is None  # held constant
    assert not joints["d"]["dependent"]  # its coupling is inactive
    assert not joints["a"]["dependent"]
    assert joints["a"]["range"] == [-1.0, 1.0] and joints["b"]["range"] is None
    assert joints["c"]["type"] == "slide" and joints["rod_free"]["type"] == "free"
    assert (joints["rod_free"]["qpos_adr"], joints["rod_free"]["dof_adr"]) == (4, 4)

    equalities = {e["name"]: e for e in summary["equalities"]}
    connect = equalities["close_loop"]
    assert connect["type"] == "connect" and connect["object_type"] == "body"
    assert (connect["object1"], connect["object2"]) == ("rod", "slider")
    assert connect["anchor"] == [0.0, 0.0, -0.1]
    assert connect["solref"] == [0.01, 1.0]
    assert connect["solimp"] == [0.95, 0.99, 0.001, 0.5, 2.0]
    assert equalities["couple_b"]["polycoef"] == [0.0, 0.5, 0.0, 0.0, 0.0]
    assert equalities["hold_c"]["object2"] is None
    assert equalities["spare"]["active"] is False
    lock = equalities["lock"]
    assert (lock["type"], lock["object_type"]) == ("weld", "site")
    assert (lock["object1"], lock["object2"], lock["anchor"]) == ("rod_end", "tip1", None)

    assert summary["tendons"][0]["type"] == "fixed"
    actuators = {a["name"]: a for a in summary["actuators"]}
    assert actuators["drive_a"]["transmission"] == "joint"
    assert actuators["drive_a"]["gear"] == 50.0 and actuators["drive_a"]["ctrl_range"] == [-1, 1]
    assert actuators["push"]["transmission"] == "site" and actuators["push"]["target"] == "thrust"
    # sites used by an actuator or an equality are not markers; the free one is
    bodies = {b["name"]: b for b in summary["bodies"]}
    assert bodies["link1"]["markers"] == ["mark1"] and bodies["link1"]["path_sites"] == 1
    assert bodies["slider"]["markers"] == [] and bodies["slider"]["path_sites"] == 1
    assert bodies["rod"]["markers"] == [] and bodies["rod"]["path_sites"] == 1
    assert summary["total_mass"] == pytest.approx(1.95)


def test_inspect_inline_model_text(capsys, coupled_xml):
    assert main(["inspect", str(coupled_xml)]) == 0
    out = capsys.readouterr().out
    assert "dependent = f(a) via couple_b" in out
    assert "dependent = constant via hold_c" in out
    assert "body rod - slider" in out
    assert "joint c - (constant)" in out


def test_muscle_without_force_uses_scale_over_acc0(coupled_xml):
    model = load_model(coupled_xml)
    (muscle,) = summarize_model(model).muscles
    index = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "auto_force")
    assert model.actuator_gainprm[index, 2] < 0  # force left unset in the MJCF
    assert muscle.max_isometric_force == pytest.approx(
        model.actuator_gainprm[index, 3] / model.actuator_acc0[index]
    )
    assert muscle.max_isometric_force > 0
    # default range 0.75..1.05 over a 2 m length range: L0 = 2 / 0.3
    assert muscle.optimal_length == pytest.approx(2.0 / 0.3)


def test_unnamed_objects_get_labels():
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint name='j'/><geom size='0.1'/><site/></body>"
        "</worldbody><actuator><motor joint='j'/></actuator></mujoco>"
    )
    summary = summarize_model(model)
    assert summary.bodies[0].name == "<body 1>"
    assert summary.bodies[0].markers == ("<site 0>",)
    assert summary.actuators[0].name == "<actuator 0>"
    text = format_summary(summary)
    assert "<body 1>" in text and "equality constraints (0)" in text


# ----------------------------------------------------------------------------- errors


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def test_missing_file(capsys, tmp_path):
    path = tmp_path / "nope.xml"
    assert main(["inspect", str(path)]) == 2
    line = _one_error_line(capsys)
    assert str(path) in line and "no such file" in line


def test_directory_is_not_a_model(capsys, tmp_path):
    assert main(["inspect", str(tmp_path)]) == 2
    assert "not a file" in _one_error_line(capsys)


def test_not_xml(capsys, tmp_path):
    path = tmp_path / "notes.xml"
    path.write_text("this is not XML\n")
    assert main(["inspect", str(path)]) == 2
    line = _one_error_line(capsys)
    assert line.startswith(f"tsmc: error: {path}:1: MuJoCo cannot load this MJCF model")
    assert "XML_ERROR" in line


def test_invalid_mjcf_names_line(capsys, tmp_path):
    path = tmp_path / "bad.xml"
    path.write_text(
        "<mujoco>\n  <worldbody>\n    <body>\n      <joint/>\n      <geom size='0.1'/>\n"
        "    </body>\n  </worldbody>\n  <actuator>\n    <motor joint='missing'/>\n"
        "  </actuator>\n</mujoco>\n"
    )
    assert main(["inspect", str(path)]) == 2
    line = _one_error_line(capsys)
    assert f"{path}:9:" in line and "missing" in line


def test_opensim_model_is_converted(capsys, data_dir):
    """``tsmc inspect`` takes an ``.osim`` as every ``--model`` does (converted)."""
    path = data_dir / "gait2354" / "subject01_simbody.osim"
    summary = _json_of(capsys, ["inspect", str(path), "--json", "-"])
    assert summary["source"] == str(path)
    assert len(summary["muscles"]) == 54


def test_malformed_opensim_model_is_one_error_line(capsys, tmp_path):
    path = tmp_path / "arm.osim"
    path.write_text(
        '<?xml version="1.0"?>\n<OpenSimDocument Version="40000">\n'
        '<Model name="arm"/>\n</OpenSimDocument>\n'
    )
    assert main(["inspect", str(path)]) == 2
    line = _one_error_line(capsys)
    assert line.startswith(f"tsmc: error: {path}:3:") and "missing <BodySet>" in line


def test_help_shows_examples(capsys):
    assert main(["inspect", "--help"]) == 0
    out = capsys.readouterr().out
    assert "example:" in out
    assert "tsmc inspect models/arm26.xml --json out/inspect/arm26.json" in out
