"""``tsmc so``: optimality of each frame's solution (KKT and a second solver), bounds, the
outputs, OpenSim's static optimisation as an oracle and bad input."""

from __future__ import annotations

import json
import shutil

import clarabel
import numpy as np
import pytest
import scipy.sparse as sp
from tsmc.cli.main import main

from tsmc.io.storage import read_storage
from tsmc.pipelines.static_optimization import static_optimization, write_static_optimization


def _inputs(data_dir):
    gait = data_dir / "gait2354"
    return gait / "reference" / "subject01_walk1_ik.mot", {
        "model": gait / "subject01_simbody.osim",
        "external_loads": gait / "subject01_walk1_grf.xml",
        "actuators": gait / "gait2354_CMC_Actuators.xml", "t0": 0.4, "t1": 1.6}


@pytest.fixture(scope="module")
def walk1(data_dir):
    motion, options = _inputs(data_dir)
    return static_optimization(motion, **options)


def _active_bounds(result):
    """The finite bounds the solver used (OpenSim's infinite ones are 1e6 there)."""
    return np.maximum(result.lower, -1e6), np.minimum(result.upper, 1e6)


@pytest.mark.parametrize("k", [0, 36, 72])
def test_each_frame_meets_kkt_and_a_second_solver(walk1, k):
    A, b = walk1.problems.A[k], walk1.problems.b[k]  # noqa: N806
    x = walk1.solutions.controls[k]
    low, high = _active_bounds(walk1)
    assert np.all(np.isfinite(x))
    np.testing.assert_allclose(A @ x, b, atol=1e-6)  # N m: the rows are met
    # stationarity of Σx² − λᵀ(Ax − b) − μ_l(x − l) + μ_u(x − u) with signed μ
    free = (x > low + 1e-9) & (x < high - 1e-9)
    lam = np.linalg.lstsq(A[:, free].T, 2.0 * x[free], rcond=None)[0]
    mu = 2.0 * x - A.T @ lam
    np.testing.assert_allclose(mu[free], 0.0, atol=1e-6)
    assert np.all(mu[x <= low + 1e-9] >= -1e-6) and np.all(mu[x >= high - 1e-9] <= 1e-6)
    # Clarabel on the same QP, rows scaled to O(1): min xᵀx s.t. A x = b, the muscles'
    # bounds (the actuators' are infinite)
    n, m = x.size, len(walk1.muscles)
    scale = 1.0 / np.abs(A).max(axis=1)
    box = sp.hstack([sp.identity(m), sp.csc_matrix((m, n - m))])
    stacked = sp.vstack([sp.csc_matrix(A * scale[:, None]), box, -box], format="csc")
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-12
    solver = clarabel.DefaultSolver(sp.identity(n, format="csc") * 2.0, np.zeros(n), stacked,
                                    np.concatenate([b * scale, high[:m], -low[:m]]),
                                    [clarabel.ZeroConeT(b.size), clarabel.NonnegativeConeT(2 * m)],
                                    settings)
    other = np.asarray(solver.solve().x)
    np.testing.assert_allclose(x, other, atol=1e-6)


def test_activations_within_bounds_no_failed_frame(walk1):
    m = len(walk1.muscles)
    a = walk1.solutions.controls[:, :m]
    assert a.min() >= 0.01 - 1e-12 and a.max() <= 1.0 + 1e-12  # Thelen's minimum activation
    assert walk1.solutions.converged.all()
    forces = walk1.solutions.forces[:, :m]
    np.testing.assert_allclose(forces, a * walk1.problems.capacity, rtol=1e-12)
    assert np.all(walk1.problems.capacity >= 0.0)
    assert np.all(walk1.problems.capacity <= walk1.problems.capacity.max())


def test_without_physiology_the_capacity_is_f0(data_dir):
    motion, options = _inputs(data_dir)
    result = static_optimization(motion, use_muscle_physiology=False,
                                 **{**options, "t0": 0.5, "t1": 0.55})
    capacity = result.problems.capacity
    assert np.all(capacity == capacity[0]) and capacity[0].min() > 100.0  # F0 [N]


def test_outputs_read_back(walk1, tmp_path):
    summary = write_static_optimization(walk1, tmp_path, trial="w")
    activation, header = read_storage(tmp_path / "w_StaticOptimization_activation.sto")
    force, _ = read_storage(tmp_path / "w_StaticOptimization_force.sto")
    assert header.name == "Static Optimization"
    assert tuple(activation.columns) == (*walk1.muscles, *walk1.actuators)
    assert tuple(force.columns[-18:]) == walk1.load_labels
    assert force.columns[-18] == "calcn_r_right_Fx"
    np.testing.assert_allclose(activation.to_numpy(), walk1.solutions.controls, atol=1e-7)
    assert json.loads((tmp_path / "w_summary.json").read_text()) == summary
    assert summary["failed_frames"] == []
    assert "Failed frames: 0" in (tmp_path / "w_report.md").read_text()


def test_activations_match_opensims_static_optimization(walk1, opensim, data_dir, tmp_path):
    """OpenSim's AnalyzeTool + StaticOptimization on the same inputs (0.4–1.6 s, 6 Hz,
    the CMC actuator set as reserves and residuals). Bounds: the issue's median per-muscle
    r ≥ 0.9 and median RMS ≤ 0.03 (measured 0.994 and 0.006: the knee translations are
    polynomial fits of OpenSim's splines, the fibre curves the same), and each muscle
    within 0.15 RMS (worst measured 0.10, a muscle near the activation bound)."""
    gait = data_dir / "gait2354"
    for name in ("subject01_simbody.osim", "subject01_walk1_grf.xml",
                 "subject01_walk1_grf.mot", "gait2354_CMC_Actuators.xml"):
        shutil.copy(gait / name, tmp_path / name)
    shutil.copy(gait / "reference" / "subject01_walk1_ik.mot", tmp_path / "walk1_ik.mot")
    model = opensim.Model(str(tmp_path / "subject01_simbody.osim"))
    tool = opensim.AnalyzeTool()
    tool.setName("walk1")
    tool.setModel(model)
    tool.setModelFilename(str(tmp_path / "subject01_simbody.osim"))
    files = opensim.ArrayStr()
    files.append(str(tmp_path / "gait2354_CMC_Actuators.xml"))
    tool.setForceSetFiles(files)
    tool.setReplaceForceSet(False)
    tool.setCoordinatesFileName(str(tmp_path / "walk1_ik.mot"))
    tool.setLowpassCutoffFrequency(6.0)
    tool.setExternalLoadsFileName(str(tmp_path / "subject01_walk1_grf.xml"))
    tool.setInitialTime(0.4)
    tool.setFinalTime(1.6)
    tool.setResultsDir(str(tmp_path / "results"))
    analysis = opensim.StaticOptimization()
    analysis.setStartTime(0.4)
    analysis.setEndTime(1.6)
    tool.getAnalysisSet().cloneAndAppend(analysis)
    tool.printToXML(str(tmp_path / "setup.xml"))
    assert opensim.AnalyzeTool(str(tmp_path / "setup.xml")).run()
    reference, _ = read_storage(tmp_path / "results" / "walk1_StaticOptimization_activation.sto")
    assert tuple(reference.columns) == (*walk1.muscles, *walk1.actuators)
    m = len(walk1.muscles)
    ours, theirs = walk1.solutions.controls[:, :m], reference.to_numpy()[:, :m]
    assert ours.shape == theirs.shape
    r = [np.corrcoef(ours[:, i], theirs[:, i])[0, 1] for i in range(m)
         if np.ptp(theirs[:, i]) > 1e-6]
    rms = np.sqrt(np.mean((ours - theirs) ** 2, axis=0))
    assert np.median(r) >= 0.9 and np.median(rms) <= 0.03, (np.median(r), np.median(rms))
    assert rms.max() <= 0.15, (walk1.muscles[int(np.argmax(rms))], rms.max())


@pytest.mark.parametrize("case", ["exponent", "coordinate", "no_muscles"])
def test_bad_input_is_one_line_exit_2(case, data_dir, tmp_path, capsys):
    motion, options = _inputs(data_dir)
    args = ["so", str(motion), "--model", str(options["model"]), "-o", str(tmp_path / "o")]
    if case == "exponent":
        setup = tmp_path / "so.xml"
        setup.write_text(
            "<OpenSimDocument><AnalyzeTool name='x'><AnalysisSet><objects>"
            "<StaticOptimization><activation_exponent>3</activation_exponent>"
            "</StaticOptimization></objects></AnalysisSet></AnalyzeTool></OpenSimDocument>")
        args += ["--setup", str(setup)]
    elif case == "coordinate":
        actuators = tmp_path / "acts.xml"
        actuators.write_text(
            "<OpenSimDocument><ForceSet><objects><CoordinateActuator name='r'>"
            "<coordinate>no_such_knee</coordinate><optimal_force>1</optimal_force>"
            "</CoordinateActuator></objects></ForceSet></OpenSimDocument>")
        args += ["--actuators", str(actuators)]
    else:
        args[3] = str(data_dir / "gait2354" / "subject01_walk1_grf.xml")  # not a model
    code = main(args)
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0 and err.startswith("tsmc"), err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())
