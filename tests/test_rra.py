"""``tsmc rra``: setup readers, OpenSim's FIR filter, the adjustment formulas against a
hand-built static case, the per-interval target, the adjusted model files, and the run on
gait2354 walk1 against OpenSim's RRA (its shipped results, and OpenSim 4.6 as oracle)."""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy import optimize
from tsmc.cli.main import main as cli_main

from tsmc.errors import FileFormatError, InputError, UnknownNameError
from tsmc.io.fir import lowpass_fir, reflect_pad
from tsmc.io.rra_setup import read_control_constraints, read_rra_setup
from tsmc.io.storage import read_storage
from tsmc.pipelines.rra import rra_inputs, run_rra, write_rra
from tsmc.pipelines.rra.adjusted_model import (
    adjusted_mjcf_text,
    adjusted_mjmodel,
    adjusted_osim_text,
)
from tsmc.pipelines.rra.adjustment import com_adjustment, time_average
from tsmc.pipelines.rra.averages import inverse_dynamics_forces, wrench_averages
from tsmc.pipelines.rra.config import RraConfig
from tsmc.pipelines.rra.dynamics import ActuatorMatrix
from tsmc.pipelines.rra.problem import prepare_rra
from tsmc.pipelines.rra.target import ForceTarget, solve_target
from tsmc.plant import Plant

G = 9.80665
_TRANSLATIONS = {"pelvis_tx", "pelvis_ty", "pelvis_tz"}  # gait2354's slide coordinates

# --------------------------------------------------------------------- setup readers


def _setup_xml(body: str = "torso", adjust: str = "true", extra: str = "") -> str:
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<OpenSimDocument Version="20302"><RRATool name="trial_RRA">
  <model_file> model.osim </model_file>
  <force_set_files> acts.xml </force_set_files>
  <initial_time> 0.5 </initial_time><final_time> 1.0 </final_time>
  <external_loads_file> grf.xml </external_loads_file>
  <desired_kinematics_file> sub/ik.mot </desired_kinematics_file>
  <task_set_file> tasks.xml </task_set_file>
  <constraints_file> constraints.xml </constraints_file>
  <lowpass_cutoff_frequency> 8 </lowpass_cutoff_frequency>
  <cmc_time_window> 0.002 </cmc_time_window>
  <adjust_com_to_reduce_residuals> {adjust} </adjust_com_to_reduce_residuals>
  <adjusted_com_body> {body} </adjusted_com_body>
  <output_model_file> adjusted.osim </output_model_file>{extra}
</RRATool></OpenSimDocument>
"""


def test_rra_setup_reader_resolves_paths_and_reads_the_adjustment(tmp_path):
    path = tmp_path / "setup.xml"
    path.write_text(_setup_xml())
    setup = read_rra_setup(path)
    assert setup.name == "trial_RRA"
    assert setup.model_file == tmp_path / "model.osim"
    assert setup.desired_kinematics_file == tmp_path / "sub" / "ik.mot"
    assert setup.force_set_files == (tmp_path / "acts.xml",)
    assert (setup.initial_time, setup.final_time) == (0.5, 1.0)
    assert setup.cmc_time_window == 0.002 and setup.lowpass_cutoff_frequency == 8.0
    assert setup.adjust_com_to_reduce_residuals and setup.adjusted_com_body == "torso"
    assert setup.initial_time_for_com_adjustment == -1.0  # OpenSim's default
    assert setup.output_model_file == tmp_path / "adjusted.osim"


def test_rra_setup_reader_reads_the_shipped_setup(data_dir):
    setup = read_rra_setup(data_dir / "gait2354" / "subject01_Setup_RRA.xml")
    assert setup.adjusted_com_body == "torso" and setup.cmc_time_window == 0.001
    assert (setup.initial_time, setup.final_time, setup.lowpass_cutoff_frequency) == (
        0.75, 1.25, 6.0)
    assert setup.task_set_file.name == "gait2354_RRA_Tasks.xml"


@pytest.mark.parametrize(("text", "match"), [
    (_setup_xml(adjust="true", body=""), "adjusted_com_body"),
    (_setup_xml().replace("<final_time> 1.0 </final_time>",
                          "<final_time> 0.1 </final_time>"), "before initial_time"),
    (_setup_xml().replace("<desired_kinematics_file> sub/ik.mot </desired_kinematics_file>",
                          ""), "desired_kinematics_file"),
    (_setup_xml().replace("0.002", "-1"), "positive"),
    (_setup_xml().replace("RRATool", "CMCTool"), "RRATool"),
])
def test_rra_setup_reader_rejects_malformed_setups(tmp_path, text, match):
    path = tmp_path / "setup.xml"
    path.write_text(text)
    with pytest.raises(FileFormatError, match=match):
        read_rra_setup(path)


def _controls(body: str) -> str:
    return ('<?xml version="1.0"?><OpenSimDocument><ControlSet name="c"><objects>'
            + body + "</objects></ControlSet></OpenSimDocument>")


def test_control_constraints_reader(tmp_path, data_dir):
    shipped = read_control_constraints(data_dir / "gait2354" /
                                       "gait2354_RRA_ControlConstraints.xml")
    by_name = {b.name: b for b in shipped}
    assert (by_name["FX"].lower, by_name["FX"].upper) == (-20.0, 20.0)
    assert (by_name["MZ"].lower, by_name["hip_flexion_r"].upper) == (-50.0, 1.0)
    path = tmp_path / "c.xml"
    for body, match in [
        ('<ControlLinear name="a"><default_min>2</default_min><default_max>1</default_max>'
         "</ControlLinear>", "greater than"),
        ('<ControlLinear name="a"/><ControlLinear name="a.excitation"/>', "twice"),
        ('<ControlLinear name="a"><min_nodes><ControlLinearNode/></min_nodes>'
         "</ControlLinear>", "not supported"),
    ]:
        path.write_text(_controls(body))
        with pytest.raises(FileFormatError, match=match):
            read_control_constraints(path)


# --------------------------------------------------------------------- FIR filter


def _fir_by_loops(x: np.ndarray, order: int, step: float, cutoff: float) -> np.ndarray:
    """OpenSim's Signal::LowpassFIR written out term by term (second implementation)."""
    s = reflect_pad(x, order)
    w = 2.0 * math.pi * cutoff
    out = np.zeros(x.size)
    for n in range(x.size):
        total = norm = 0.0
        for k in range(-order, order + 1):
            arg = k * w * step
            sinc = 1.0 if abs(arg) < 1e-8 else math.sin(arg) / arg
            coef = sinc * step * w / math.pi * (0.54 + 0.46 * math.cos(k * math.pi / order))
            total += coef * s[order + n - k]
            norm += coef
        out[n] = total / norm
    return out


def test_fir_matches_a_term_by_term_implementation_and_keeps_lines():
    rng = np.random.default_rng(3)
    t = np.arange(80) / 60.0
    x = np.sin(2 * math.pi * 1.5 * t) + 0.1 * rng.standard_normal(t.size)
    padded_t, filtered = lowpass_fir(t, x, 6.0, order=20, pad=30)
    np.testing.assert_allclose(padded_t[30:-30], t, atol=1e-12)
    np.testing.assert_allclose(filtered, _fir_by_loops(reflect_pad(x, 30), 20, t[1], 6.0),
                               rtol=0, atol=1e-12)
    # point reflection keeps a line's value and slope, and the filter has unit DC gain
    _, line = lowpass_fir(t, 2.0 - 3.0 * t, 6.0)
    np.testing.assert_allclose(line[60:-60], 2.0 - 3.0 * t, atol=1e-9)


def test_fir_rejects_bad_input():
    t = np.arange(100) / 60.0
    with pytest.raises(InputError, match="Nyquist"):
        lowpass_fir(t, np.zeros(100), 30.0)
    with pytest.raises(InputError, match="uniformly"):
        lowpass_fir(t ** 1.1, np.zeros(100), 6.0)
    with pytest.raises(InputError, match="at least"):
        lowpass_fir(t[:20], np.zeros(20), 6.0)


# --------------------------------------------------------------------- formulas


def test_com_adjustment_formula_by_hand():
    # M̄z = −W δx moves the COM by +δx; M̄x = +W δz by +δz; F̄y = 4.9 N → Δm = −0.4997 kg
    adj = com_adjustment("torso", 10.0, np.array([0.1, 0.3, 0.0]),
                         np.array([1.0, 4.9, 0.0]), np.array([10 * G * 0.02, 7.0,
                                                               -10 * G * 0.03]),
                         np.array([0.0, -G, 0.0]), {"pelvis": 30.0, "torso": 10.0})
    np.testing.assert_allclose(adj.shift, [0.03, 0.0, 0.02], atol=1e-12)
    np.testing.assert_allclose(adj.com_after, [0.13, 0.3, 0.02], atol=1e-12)
    assert adj.mass_change_total == pytest.approx(-4.9 / G, rel=1e-12)
    changes = {name: change for name, _, change in adj.mass_change}
    assert changes["pelvis"] == pytest.approx(0.75 * adj.mass_change_total, rel=1e-12)
    # OpenSim's 0.1 m limit per component
    big = com_adjustment("torso", 1.0, np.zeros(3), np.zeros(3), np.array([0, 0, -5.0]),
                         np.array([0.0, -G, 0.0]), {"torso": 1.0})
    assert big.shift[0] == pytest.approx(0.1)


def test_time_average_is_the_trapezoidal_mean():
    t = np.array([0.0, 1.0, 3.0])
    np.testing.assert_allclose(time_average(t, np.array([[0.0], [2.0], [2.0]])), [5.0 / 3.0])


_STATIC_MJCF = """<mujoco><option gravity="0 -9.80665 0"/><worldbody>
  <body name="pelvis" pos="0 1 0">
    <joint name="pelvis_tx" type="slide" axis="1 0 0"/>
    <joint name="pelvis_ty" type="slide" axis="0 1 0"/>
    <joint name="pelvis_tz" type="slide" axis="0 0 1"/>
    <joint name="pelvis_tilt" type="hinge" axis="0 0 1"/>
    <joint name="pelvis_list" type="hinge" axis="1 0 0"/>
    <joint name="pelvis_rotation" type="hinge" axis="0 1 0"/>
    <inertial pos="0.01 0 0.02" mass="10" diaginertia="0.1 0.1 0.1"/>
    <body name="torso" pos="0 0.1 0">
      <joint name="lumbar" type="hinge" axis="0 0 1"/>
      <inertial pos="-0.02 0.3 0.01" mass="30" diaginertia="1 1 1"/>
    </body>
  </body></worldbody></mujoco>"""

_RESIDUALS = """<?xml version="1.0"?><OpenSimDocument><ForceSet name="r"><objects>
{points}{torques}
<CoordinateActuator name="lumbar"><coordinate>lumbar</coordinate>
<optimal_force>100</optimal_force></CoordinateActuator>
</objects></ForceSet></OpenSimDocument>"""


def _static_case(tmp_path: Path, grf_point: np.ndarray, grf_y: float) -> Path:
    """Files of a motionless model on one vertical ground force (motion, loads, actuators,
    tasks); returns the folder."""
    axes = {"X": "1 0 0", "Y": "0 1 0", "Z": "0 0 1"}
    points = "".join(
        f'<PointActuator name="F{a}"><body>pelvis</body><point>0 0 0</point>'
        f"<point_is_global>false</point_is_global><direction>{d}</direction>"
        f"<force_is_global>true</force_is_global><optimal_force>4</optimal_force>"
        "</PointActuator>" for a, d in axes.items())
    torques = "".join(
        f'<TorqueActuator name="M{a}"><bodyA>pelvis</bodyA><bodyB>ground</bodyB>'
        f"<axis>{d}</axis><torque_is_global>true</torque_is_global>"
        "<optimal_force>2</optimal_force></TorqueActuator>" for a, d in axes.items())
    (tmp_path / "acts.xml").write_text(_RESIDUALS.format(points=points, torques=torques))
    names = ["pelvis_tx", "pelvis_ty", "pelvis_tz", "pelvis_tilt", "pelvis_list",
             "pelvis_rotation", "lumbar"]
    times = np.arange(121) / 60.0
    rows = "\n".join("\t".join(f"{v:.8f}" for v in [t] + [0.0] * 7) for t in times)
    (tmp_path / "still.mot").write_text(
        f"still\nversion=1\nnRows={times.size}\nnColumns=8\ninDegrees=yes\nendheader\n"
        + "\t".join(["time", *names]) + "\n" + rows + "\n")
    grf_rows = "\n".join("\t".join(f"{v:.10f}" for v in [t, 0.0, grf_y, 0.0, *grf_point,
                                                           0.0, 0.0, 0.0])
                         for t in times)
    columns = ["time", "v_x", "v_y", "v_z", "p_x", "p_y", "p_z", "m_x", "m_y", "m_z"]
    (tmp_path / "grf.mot").write_text(
        f"grf\nversion=1\nnRows={times.size}\nnColumns=10\ninDegrees=no\nendheader\n"
        + "\t".join(columns) + "\n" + grf_rows + "\n")
    (tmp_path / "grf.xml").write_text(
        '<?xml version="1.0"?><OpenSimDocument><ExternalLoads name="l"><objects>'
        '<ExternalForce name="plate"><applied_to_body>pelvis</applied_to_body>'
        "<force_expressed_in_body>ground</force_expressed_in_body>"
        "<point_expressed_in_body>ground</point_expressed_in_body>"
        "<force_identifier>v_</force_identifier><point_identifier>p_</point_identifier>"
        "<torque_identifier>m_</torque_identifier></ExternalForce></objects>"
        "<datafile>grf.mot</datafile></ExternalLoads></OpenSimDocument>")
    return tmp_path


def test_adjustment_of_a_static_model_moves_the_com_over_the_load(tmp_path):
    """Independent derivation: motionless, the residual wrench balances gravity m g at the
    whole-body COM c and a vertical ground force F at p; the residual forces act at the
    pelvis origin o, so with r = p − o, s = c − o the residual moments are
    M̄z = −(r_x F − s_x m g) and M̄x = r_z F − s_z m g, the torso's COM moves by
    (−M̄z, 0, M̄x) / (m_torso g) (with F = m g: (m / m_torso) (p − c), the whole-body
    COM over p), and F̄y = m g − F asks for the mass change (F − m g) / g."""
    plant = Plant.from_xml_string(_STATIC_MJCF)
    model, data = plant.model, plant.data
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    com = data.subtree_com[1].copy()
    total = float(np.sum(model.body_mass))
    delta = np.array([0.03, 0.0, -0.02])
    load = total * G + 5.0
    folder = _static_case(tmp_path, com + delta, load)
    problem = prepare_rra(folder / "still.mot", plant,
                          config=RraConfig(t0=0.5, t1=1.5, com_body="torso", filter_hz=None),
                          external_loads=folder / "grf.xml", actuators=folder / "acts.xml")
    forces = inverse_dynamics_forces(problem, plant)
    force_avg, moment_avg = wrench_averages(problem.cmc.actuators, problem.frames, forces)
    b = model.body("torso").id
    masses = {model.body(i).name: float(model.body_mass[i]) for i in range(1, model.nbody)}
    adj = com_adjustment("torso", float(model.body_mass[b]), model.body_ipos[b], force_avg,
                         moment_avg, model.opt.gravity, masses)
    np.testing.assert_allclose(force_avg, [0.0, -5.0, 0.0], atol=1e-8)
    r, s = com + delta - data.xpos[1], com - data.xpos[1]
    weight = total * G
    moment_z, moment_x = -(r[0] * load - s[0] * weight), r[2] * load - s[2] * weight
    np.testing.assert_allclose(moment_avg[[0, 2]], [moment_x, moment_z], atol=1e-8)
    np.testing.assert_allclose(adj.shift, np.array([-moment_z, 0.0, moment_x]) / (30.0 * G),
                               atol=1e-10)
    assert adj.mass_change_total == pytest.approx(5.0 / G, rel=1e-9)
    # with F = m g the whole-body COM moves over p and the moments vanish
    balanced = _static_case(tmp_path, com + delta, weight)
    problem = prepare_rra(balanced / "still.mot", plant,
                          config=RraConfig(t0=0.5, t1=1.5, com_body="torso", filter_hz=None),
                          external_loads=balanced / "grf.xml", actuators=balanced / "acts.xml")
    forces = inverse_dynamics_forces(problem, plant)
    shift = com_adjustment("torso", 30.0, model.body_ipos[b], *wrench_averages(
        problem.cmc.actuators, problem.frames, forces), model.opt.gravity, masses).shift
    np.testing.assert_allclose(shift, total / 30.0 * np.array([delta[0], 0, delta[2]]),
                               atol=1e-10)
    after = inverse_dynamics_forces(problem, Plant(adjusted_mjmodel(model, "torso", shift)))
    np.testing.assert_allclose(wrench_averages(problem.cmc.actuators, problem.frames,
                                               after)[1], 0.0, atol=1e-8)


def test_actuator_matrix_against_mujocos_applied_wrenches(tmp_path):
    """B's residual columns against MuJoCo's ``mj_applyFT`` of each actuator's unit force
    (along its ground direction at its point) or unit torque (about its ground axis), and
    unit columns for the coordinate actuators, at a random pose."""
    plant = Plant.from_xml_string(_STATIC_MJCF)
    folder = _static_case(tmp_path, np.zeros(3), 1.0)
    problem = prepare_rra(folder / "still.mot", plant, config=RraConfig(filter_hz=None),
                          actuators=folder / "acts.xml")
    acts = problem.cmc.actuators
    rng = np.random.default_rng(5)
    plant.set_state(rng.uniform(-0.5, 0.5, plant.nq), np.zeros(plant.nv))
    B = ActuatorMatrix(plant, acts)(plant)  # noqa: N806
    model, data = plant.model, plant.data
    for j, spec in enumerate(acts.specs):
        expected = np.zeros(plant.nv)
        if spec.kind == "coordinate":
            expected[acts.dofs[j]] = 1.0
        else:
            force = np.array(spec.direction if spec.kind == "point" else (0.0, 0.0, 0.0))
            torque = np.array(spec.axis if spec.kind == "torque" else (0.0, 0.0, 0.0))
            point = data.xpos[1] + data.xmat[1].reshape(3, 3) @ np.zeros(3)
            mujoco.mj_applyFT(model, data, force, torque, point, 1, expected)
        np.testing.assert_allclose(B[:, j], expected, atol=1e-12, err_msg=spec.name)


def test_target_closed_form_and_bounds_against_scipy():
    rng = np.random.default_rng(7)
    A = rng.standard_normal((6, 4))  # noqa: N806
    target = ForceTarget(A, rng.standard_normal(6), rng.standard_normal(6),
                         rng.uniform(1, 50, 6), np.array([4.0, 2.0, 300.0, 100.0]),
                         np.full(4, -np.inf), np.full(4, np.inf))
    rows = np.vstack([np.sqrt(target.weight)[:, None] * A, np.diag(1 / target.optimal_force)])
    values = np.concatenate([np.sqrt(target.weight) * (target.desired - target.a0),
                             np.zeros(4)])
    free = solve_target(target)
    np.testing.assert_allclose(free.force, np.linalg.lstsq(rows, values, rcond=None)[0],
                               rtol=1e-9, atol=1e-12)
    assert not free.bounded
    j = int(np.argmax(np.abs(free.force)))
    lower, upper = np.full(4, -np.inf), np.full(4, np.inf)
    (upper if free.force[j] > 0 else lower)[j] = 0.5 * free.force[j]
    tight = solve_target(ForceTarget(A, target.a0, target.desired, target.weight,
                                     target.optimal_force, lower, upper))
    reference = optimize.minimize(
        lambda f: float(np.sum((rows @ f - values) ** 2)), free.force * 0.5,
        bounds=list(zip(lower, upper, strict=True)), method="L-BFGS-B",
        options={"ftol": 1e-15, "gtol": 1e-12}).x
    assert tight.bounded
    np.testing.assert_allclose(tight.force, reference, atol=1e-5 * np.max(np.abs(reference)))


# --------------------------------------------------------------------- model files


_OSIM = """<OpenSimDocument Version="40000"><Model name="m"><BodySet><objects>
  <Body name="pelvis"><mass>10</mass><mass_center>0 0 0</mass_center></Body>
  <!-- a comment that must stay -->
  <Body name="torso">
    <mass>30</mass>
    <mass_center>-0.02 0.3 0.01</mass_center>
  </Body>
</objects></BodySet></Model></OpenSimDocument>
"""


def test_adjusted_osim_text_changes_only_the_adjusted_values():
    text = adjusted_osim_text(_OSIM, "torso", np.array([0.01, 0.0, -0.01]),
                              {"pelvis": -0.25, "torso": -0.75}, "m.osim")
    assert "<mass_center>-0.01 0.3 0.0</mass_center>" in text
    assert "<mass>9.75</mass>" in text and "<mass>29.25</mass>" in text
    assert text.replace("-0.01 0.3 0.0", "-0.02 0.3 0.01").replace(
        "9.75", "10").replace("29.25", "30") == _OSIM
    with pytest.raises(InputError, match="no <Body"):
        adjusted_osim_text(_OSIM, "head", np.zeros(3), None, "m.osim")


def test_adjusted_mjcf_text_compiles_to_the_adjusted_mjmodel():
    shift = np.array([0.02, 0.0, 0.01])
    model = mujoco.MjModel.from_xml_string(_STATIC_MJCF)
    changes = {"torso": -0.3}
    from_text = mujoco.MjModel.from_xml_string(
        adjusted_mjcf_text(_STATIC_MJCF, "torso", shift, changes, "m.xml"))
    in_place = adjusted_mjmodel(model, "torso", shift, changes)
    np.testing.assert_allclose(from_text.body_ipos, in_place.body_ipos, atol=1e-12)
    np.testing.assert_allclose(from_text.body_mass, in_place.body_mass, atol=1e-12)
    np.testing.assert_allclose(model.body_ipos[2], [-0.02, 0.3, 0.01])  # the input is kept


# --------------------------------------------------------------------- gait2354 walk1


@pytest.fixture(scope="module")
def walk1(data_dir, tmp_path_factory):
    """``tsmc rra`` on OpenSim's IK of walk1 with the shipped setup (0.75–1.25 s), written."""
    gait = data_dir / "gait2354"
    inputs = rra_inputs(setup=gait / "subject01_Setup_RRA.xml",
                        motion=gait / "reference" / "subject01_walk1_ik.mot")
    run = run_rra(inputs)
    out = tmp_path_factory.mktemp("rra_walk1")
    summary = write_rra(run, out)
    return run, summary, out


def test_walk1_adjustment_matches_opensim(walk1, data_dir):
    """OpenSim 4.6 here: torso COM [0.0158, 0.3455, 0.0167] m, total mass change
    −0.62 kg; the shipped adjusted model (an older OpenSim) has [0.01612, 0.34551,
    0.01669]. The margins (2 mm, 5 %) cover the spline and filter details that differ,
    ~0.1 mm and ~1 % here."""
    _, summary, _ = walk1
    assert summary["adjusted_body"] == "torso"
    np.testing.assert_allclose(summary["com_adjusted_m"], [0.0158, 0.34551, 0.0167],
                               atol=2e-3)
    assert summary["mass_change_total_kg"] == pytest.approx(-0.62, rel=0.05)
    assert summary["com_shift_m"][1] == 0.0


def test_walk1_residuals_and_kinematics_are_opensims(walk1, data_dir):
    """Residual averages on the scale of OpenSim's shipped ones (|value| ≤ 1.42; 4.6's
    own reach 1.31, so the bound is 2 N / 2 N m); maxima within 20 % over OpenSim 4.6's
    24.3 N / 13.5 N m of the same run; kinematics within 1° (3 mm) RMS of OpenSim's
    shipped RRA kinematics (an older OpenSim), with which ours agree to 0.2° (1.6 mm,
    pelvis_ty) here."""
    run, summary, _ = walk1
    averages = summary["residual_average"]
    assert set(averages) == {"FX", "FY", "FZ", "MX", "MY", "MZ"}
    assert max(abs(v) for v in averages.values()) < 2.0
    assert max(summary["residual_force_max_N"].values()) < 1.2 * 24.3
    assert max(summary["residual_moment_max_Nm"].values()) < 1.2 * 13.5
    assert summary["bounded_solves"] == 0 and summary["constraint_violation_max"] < 1e-4
    reference, _ = read_storage(data_dir / "gait2354" / "reference" / "ResultsRRA" /
                                "subject01_walk1_RRA_Kinematics_q.sto",
                                rotational=lambda c: c not in _TRANSLATIONS)
    time = run.result.run.time
    rows = (reference.index >= time[0]) & (reference.index <= time[-1])
    for name, adr, rotational in run.result.coordinates:
        ours = np.interp(reference.index[rows], time, run.result.run.q[:, adr])
        theirs = reference[name].to_numpy()[rows]
        scale, bound = (180.0 / math.pi, 1.0) if rotational else (1e3, 3.0)
        rms = float(np.sqrt(np.mean(((ours - theirs) * scale) ** 2)))
        assert rms < bound, (name, rms)


def test_walk1_outputs_read_back_in_tsmc_and_opensim(walk1, opensim):
    """The adjusted .osim loads in OpenSim with the adjusted torso COM; the kinematics
    storage reads in OpenSim and in tsmc (degrees), the average residuals in OpenSim's
    form."""
    run, summary, out = walk1
    trial = "subject01_walk1_ik"
    model = opensim.Model(str(out / f"{trial}_adjusted_model.osim"))
    com = model.getBodySet().get("torso").getMassCenter()
    np.testing.assert_allclose([com.get(i) for i in range(3)], summary["com_adjusted_m"],
                               atol=1e-12)
    storage = opensim.Storage(str(out / f"{trial}_rra_kinematics_q.sto"))
    assert storage.isInDegrees() and storage.getSize() == run.result.run.time.size
    data, _ = read_storage(out / f"{trial}_rra_kinematics_q.sto",
                           rotational=lambda c: c not in _TRANSLATIONS)
    adr = {name: a for name, a, _ in run.result.coordinates}["knee_angle_r"]
    np.testing.assert_allclose(data["knee_angle_r"].to_numpy(), run.result.run.q[:, adr],
                               atol=1e-6)
    lines = (out / f"{trial}_avg_residuals.txt").read_text().splitlines()
    assert lines[:2] == ["Average Residuals:", ""] and lines[2].startswith("FX average = ")
    mjcf = mujoco.MjModel.from_xml_path(str(out / f"{trial}_adjusted_model.xml"))
    np.testing.assert_allclose(mjcf.body_ipos[mjcf.body("torso").id],
                               summary["com_adjusted_m"], atol=1e-12)


def test_rra_setup_naming_an_unknown_body_is_a_one_line_error(data_dir, tmp_path, capsys):
    gait = data_dir / "gait2354"
    text = (gait / "subject01_Setup_RRA.xml").read_text().replace(
        "<adjusted_com_body> torso </adjusted_com_body>",
        "<adjusted_com_body> trunk </adjusted_com_body>")
    setup = tmp_path / "setup.xml"
    setup.write_text(text.replace("subject01_simbody.osim </model_file>",
                                  f"{gait / 'subject01_simbody.osim'} </model_file>"))
    for name in ("gait2354_RRA_Actuators.xml", "gait2354_RRA_Tasks.xml",
                 "gait2354_RRA_ControlConstraints.xml", "subject01_walk1_grf.xml",
                 "subject01_walk1_grf.mot"):
        shutil.copy(gait / name, tmp_path / name)
    out = tmp_path / "out"
    code = cli_main(["rra", str(gait / "reference" / "subject01_walk1_ik.mot"),
                     "--setup", str(setup), "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1
    assert "body 'trunk' is unknown" in err and "adjusted_com_body" in err
    assert "pelvis" in err and "torso" in err and "calcn_l" in err
    assert not out.exists() or not any(out.iterdir())
    with pytest.raises(UnknownNameError):
        rra_inputs_run = rra_inputs(setup=setup,
                                    motion=gait / "reference" / "subject01_walk1_ik.mot")
        run_rra(rra_inputs_run)


def test_cli_without_adjustment_or_filter_writes_no_model(data_dir, tmp_path, capsys):
    gait = data_dir / "gait2354"
    out = tmp_path / "out"
    code = cli_main(["rra", str(gait / "reference" / "subject01_walk1_ik.mot"),
                     "--setup", str(gait / "subject01_Setup_RRA.xml"), "--com-body", "none",
                     "--filter", "none", "--t1", "0.85", "--steps", "2", "-o", str(out),
                     "--json", "-"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["adjusted_body"] is None and summary["filter_hz"] is None
    assert summary["com_shift_m"] == [0.0, 0.0, 0.0] and summary["mass_change_total_kg"] is None
    assert summary["sim_t1"] == pytest.approx(0.849)
    assert sorted(p.name for p in out.iterdir()) == [
        f"subject01_walk1_ik_{part}" for part in (
            "actuation_force.sto", "avg_residuals.txt", "report.md", "rra_kinematics_q.sto",
            "summary.json")]
    assert cli_main(["rra", str(gait / "reference" / "subject01_walk1_ik.mot"), "--setup",
                     str(gait / "subject01_Setup_RRA.xml"), "--filter", "40",
                     "-o", str(tmp_path / "x")]) == 2
    assert "Nyquist" in capsys.readouterr().err


def test_inputs_without_a_setup_take_the_defaults(data_dir):
    gait = data_dir / "gait2354"
    inputs = rra_inputs(model=gait / "subject01_simbody.osim",
                        motion=gait / "reference" / "subject01_walk1_ik.mot",
                        actuators=gait / "gait2354_RRA_Actuators.xml")
    config = inputs.config
    assert config.com_body == "torso"  # the heaviest body
    assert (config.filter_hz, config.time_window, config.steps) == (6.0, 0.001, 1)
    assert inputs.tasks is None and inputs.constraints is None
    with pytest.raises(InputError, match="no model"):
        rra_inputs(motion=gait / "reference" / "subject01_walk1_ik.mot")


def test_applied_mass_changes_reach_the_written_models(data_dir, tmp_path):
    """With --apply-mass-changes each body of the .osim and of the MJCF gets its share
    Δm m_i / Σ m, so the total mass changes by Δm (gait2354 subject01: 72.6 kg); the torso
    COM is shifted as without."""
    gait = data_dir / "gait2354"
    inputs = rra_inputs(setup=gait / "subject01_Setup_RRA.xml",
                        motion=gait / "reference" / "subject01_walk1_ik.mot", t1=0.8,
                        apply_mass_changes=True)
    run = run_rra(inputs)
    summary = write_rra(run, tmp_path)
    total = summary["mass_change_total_kg"]
    assert summary["mass_changes_applied"] and abs(total) > 0.1
    written = mujoco.MjModel.from_xml_path(
        str(tmp_path / "subject01_walk1_ik_adjusted_model.xml"))
    np.testing.assert_allclose(np.sum(written.body_mass), 72.6 + total, atol=1e-3)
    np.testing.assert_allclose(written.body_ipos[written.body("torso").id],
                               summary["com_adjusted_m"], atol=1e-12)
    osim = (tmp_path / "subject01_walk1_ik_adjusted_model.osim").read_text()
    masses = [float(m) for m in re.findall(r"<mass>([^<]+)</mass>", osim)]
    assert sum(masses) == pytest.approx(72.6 + total, abs=1e-3)
