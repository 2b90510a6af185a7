"""The upper-limb reaching experiment (section III-A, Eq. 44) on the converted MoBL-ARMS model.

The run is shortened to 0.5 s (the example's default is the paper's 2 s): it covers the
first leaf of the rose, where the goal speed is largest (2πA at t = 0) and the hand turns
back through x₀ at t = 0.5 s. The run also draws the figures (``--plot``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
from examples_loader import load_example
from figure_checks import assert_figures

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def example():
    return load_example("upper_limb_reach")


def _last_json(capsys) -> dict:
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_rose_goal_matches_eq44_and_its_finite_differences(example):
    x0 = np.array([0.4, 0.1, 0.3])
    amplitude = 0.07
    goal = example.rose_goal(x0, amplitude)
    for t in np.linspace(0.0, 2.0, 17):
        g = goal(t)
        theta = np.pi * t
        r = amplitude * np.sin(2 * theta)
        np.testing.assert_allclose(
            g.x, x0 + [0.0, r * np.sin(theta), r * np.cos(theta)], rtol=0, atol=1e-15
        )
        step = 1e-5
        v_fd = (goal(t + step).x - goal(t - step).x) / (2 * step)
        a_fd = (goal(t + step).v - goal(t - step).v) / (2 * step)
        np.testing.assert_allclose(g.v, v_fd, rtol=0, atol=1e-8)
        np.testing.assert_allclose(g.a, a_fd, rtol=0, atol=1e-7)
    np.testing.assert_allclose(goal(0.0).v, [0.0, 0.0, 2 * np.pi * amplitude], atol=1e-15)


def test_upper_limb_reach_meets_the_figures(example, data_dir, tmp_path, capsys):
    argv = ["-o", str(tmp_path), "--duration", "0.5", "--data", str(data_dir), "--plot"]
    assert example.main(argv) == 0
    figures = _last_json(capsys)
    assert figures["task_error_rms"] <= 1e-3
    assert figures["model_a_vs_b_q_max_diff"] <= 1e-4
    assert figures["constraint_violation_max"] <= 1e-6
    for key in ("motion_force_norm_mean_a", "motion_force_norm_mean_b",
                "constraint_force_norm_mean_a", "constraint_force_norm_mean_b"):
        assert np.isfinite(figures[key]) and figures[key] > 0.0
    # the two projections issue different forces for the same motion (section III-A)
    assert figures["motion_force_norm_mean_a"] != pytest.approx(
        figures["motion_force_norm_mean_b"], rel=1e-3
    )
    written = {p.name for p in tmp_path.iterdir()}
    for name in ("A", "B"):
        for part in ("q", "u", "tasks", "forces", "constraints"):
            assert f"upper_limb_{name}_{part}.sto" in written
    names = ["upper_limb_coordinates.png", "upper_limb_force_norms.png", "upper_limb_task_yz.png"]
    assert sorted(p.name for p in tmp_path.glob("*.png")) == names
    assert_figures(tmp_path, names)


def test_upper_limb_plot_without_matplotlib_fails_before_converting(
    example, tmp_path, capsys, monkeypatch
):
    data = tmp_path / "data"
    (data / example.MODEL_FILE).parent.mkdir(parents=True)
    (data / example.MODEL_FILE).write_text("not read")
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # `import matplotlib` fails
    calls = []
    monkeypatch.setattr(example, "run_experiment", lambda **inputs: calls.append(inputs) or {})
    argv = ["-o", str(tmp_path / "out"), "--data", str(data)]
    assert example.main([*argv, "--plot"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err.count("\n") == 1
    assert "matplotlib" in captured.err and "tsmc[plot]" in captured.err
    assert calls == [] and not (tmp_path / "out").exists()
    # control: without --plot the (stubbed) experiment is reached
    assert example.main(argv) == 0
    assert [c["plot"] for c in calls] == [False]


def test_upper_limb_initial_velocity_is_consistent(example, data_dir):
    from tsmc.control import CoordinateTask, PositionTask
    from tsmc.osim.convert import convert_osim
    from tsmc.plant import Plant

    xml, _ = convert_osim(data_dir / example.MODEL_FILE)
    model = mujoco.MjModel.from_xml_string(xml)
    assert (model.nv, model.neq) == (28, 21)  # 8 of each for the moving-point carriers
    plant = Plant(model)
    plant.set_state(model.key_qpos[0], np.zeros(model.nv))
    assert np.max(np.abs(plant.phi)) <= 1e-12
    assert np.linalg.matrix_rank(plant.J_c) == 21  # 28 − 21 = 7 independent DoF
    hand = PositionTask(plant, body=example.HAND_BODY, point=example.INDEX_OFFSET)
    held = [CoordinateTask(plant, joint=j) for j in example.HELD_COORDINATES]
    v_hand = np.array([0.0, 0.0, 0.44])
    qd = example.consistent_velocity(plant, hand, held, v_hand)
    plant.set_state(model.key_qpos[0], qd)
    np.testing.assert_allclose(plant.J_c @ qd, 0.0, atol=1e-12)
    np.testing.assert_allclose(hand.velocity(plant), v_hand, atol=1e-12)
    # independently: the index velocity by finite differences of the index position
    step = 1e-7
    q1 = model.key_qpos[0].copy()
    mujoco.mj_integratePos(model, q1, qd, step)
    plant.set_state(q1, qd)
    moved = hand.value(plant)
    plant.set_state(model.key_qpos[0], qd)
    np.testing.assert_allclose((moved - hand.value(plant)) / step, v_hand, atol=1e-6)
    for task in held:
        assert task.velocity(plant)[0] == pytest.approx(0.0, abs=1e-12)


def test_upper_limb_reach_skips_without_reference_data(example, tmp_path, capsys):
    assert example.main(["--data", str(tmp_path / "absent")]) == 0
    out = _last_json(capsys)
    assert "skipped" in out and "not found" in out["skipped"]


@pytest.fixture(scope="module")
def cmc_example():
    return load_example("upper_limb_cmc")


def test_upper_limb_muscle_driven_reach(cmc_example, data_dir, tmp_path, capsys):
    """The Eq. (44) reach driven by the 47 MoBL muscles; the index error written by the run
    equals the goal minus the index point recomputed from the written states."""
    from tsmc.io.goals import read_goals
    from tsmc.model.coupling import default_qpos
    from tsmc.model.loading import load_model_any

    argv = ["-o", str(tmp_path), "--duration", "0.5", "--data", str(data_dir), "--plot"]
    assert cmc_example.main(argv) == 0
    figures = _last_json(capsys)
    print(f"\nMoBL muscle-driven reach 0-0.5 s: index RMS {figures['index_error_rms'] * 1e3:.3f}"
          f" mm, max {figures['index_error_max'] * 1e3:.3f} mm, reserves max "
          f"{figures['reserve_max_Nm']:.3f} N m, activation mean {figures['activation_mean']:.3f}"
          f", wall {figures['wall_s']:.2f} s")
    assert figures["index_error_rms"] <= 5e-3 and figures["index_error_max"] <= 5e-3
    assert figures["held_error_rms_max"] <= np.radians(1.0)
    assert figures["so_failures"] == 0 and figures["constraint_violation_max"] <= 1e-6
    assert 0.0 < figures["activation_mean"] < 0.5 and figures["reserve_max_Nm"] < 10.0
    assert_figures(tmp_path, ["upper_limb_cmc.png"])

    from tsmc.io.storage import read_storage

    model = load_model_any(data_dir / cmc_example.MODEL_FILE)
    data = mujoco.MjData(model)
    states, _ = read_storage(tmp_path / "upper_limb_states.sto", rotational=lambda c: False)
    errors, _ = read_storage(tmp_path / "upper_limb_task_errors.sto",
                             rotational=lambda c: False)
    goals = read_goals(tmp_path / "upper_limb_goals.sto")
    index = next(t for t in goals.tasks if t.spec.name == "index")
    hand = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, cmc_example.HAND_BODY)
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
    columns = [c for c in errors.columns if c.startswith("index")]
    # the goals start at the default pose's index point: the run starts at that pose,
    # not on another branch of the shoulder reaching the same point
    start = np.array([states[f"{n}/value"].iloc[0] for n in names])
    np.testing.assert_allclose(start, default_qpos(model), atol=1e-6)
    for k in (0, len(states) // 2, len(states) - 1):
        data.qpos[:] = [states[f"{n}/value"].iloc[k] for n in names]
        mujoco.mj_kinematics(model, data)
        point = data.xpos[hand] + data.xmat[hand].reshape(3, 3) @ cmc_example.INDEX_OFFSET
        t = states.index[k]
        goal = np.array([np.interp(t, goals.time, index.x[:, i]) for i in range(3)])
        np.testing.assert_allclose(goal - point, errors[columns].iloc[k], atol=1e-9)
