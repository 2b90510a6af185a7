"""``tsmc cmc`` with OpenSim's muscles (``--muscle-model opensim``, the default for a model
converted from ``.osim``) against OpenSim's own CMC, end to end, in process.

gait2354, joint-space CMC on OpenSim's RRA kinematics, 0.83–1.19 s, OpenSim's CMC task and
actuator sets and the trial's ground reactions. Measured: 0 SO failures in both runs; the
median Pearson r of our excitations against OpenSim's
``ResultsCMC/subject01_walk1_controls.sto`` (ours interpolated onto OpenSim's times, r
undefined where either series is flat, standard deviation ≤ 1e-4: a muscle held at its
floor) is 0.79 over the 41 of 54 muscles that vary with OpenSim's muscles, and 0.59 over
39 with MuJoCo's (its curves fitted to OpenSim's by the converter).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from tsmc.cli.main import main

from tsmc.io.storage import read_storage
from tsmc.muscles.muscle_set import MuscleSet

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "models" / "arm26.xml"
ARM_GOALS = ROOT / "examples" / "data" / "arm26_reach_goals.sto"
MODEL = "gait2354/subject01_simbody_adjusted.osim"
TRIAL = "subject01_walk1_RRA_Kinematics_q"
REFERENCE = "gait2354/reference/ResultsCMC/subject01_walk1_controls.sto"
OUTPUTS = ("controls", "states", "actuation_force", "task_errors")
MEDIAN_R = 0.7
"""Required median r of the excitations against OpenSim's (0.79 measured)."""
MARGIN = 0.1
"""Required lead of OpenSim's muscles over MuJoCo's in median r: half the measured
0.79 − 0.59."""
FLAT = 1e-4
"""Standard deviation [excitation] at or below which a series is flat (r undefined)."""


def _cmc(data_dir, out, *extra: str) -> int:
    return main([
        "cmc", str(data_dir / "gait2354/reference/ResultsRRA" / f"{TRIAL}.sto"),
        "--model", str(data_dir / MODEL),
        "--tasks", str(data_dir / "gait2354/gait2354_CMC_Tasks.xml"),
        "--actuators", str(data_dir / "gait2354/gait2354_CMC_Actuators.xml"),
        "--external-loads", str(data_dir / "gait2354/subject01_walk1_grf.xml"),
        "--t0", "0.83", "--t1", "1.19", "-o", str(out), *extra])


@pytest.fixture(scope="module")
def runs(data_dir, tmp_path_factory):
    """The default run (no --muscle-model: OpenSim's muscles) and the MuJoCo-muscle run."""
    out = {}
    for key, extra in (("opensim", ()), ("mujoco", ("--muscle-model", "mujoco"))):
        folder = tmp_path_factory.mktemp(f"cmc_{key}")
        assert _cmc(data_dir, folder, *extra) == 0, key
        out[key] = folder
    return out


def _median_r(folder, reference, names) -> tuple[float, int]:
    """Median Pearson r of our excitations (interpolated onto OpenSim's times inside ours)
    against OpenSim's, over the muscles where r is defined (neither series flat). Returns
    (median, count of muscles where it is not)."""
    ours, _ = read_storage(folder / f"{TRIAL}_controls.sto")
    t, t_ref = ours.index.to_numpy(), reference.index.to_numpy()
    assert t_ref[0] <= t[0] + 1e-9 and t[-1] <= t_ref[-1] + 1e-9
    inside = (t_ref >= t[0]) & (t_ref <= t[-1])
    r = []
    for name in names:
        assert np.isfinite(ours[name]).all() and ours[name].between(0.0, 1.0).all(), name
        x = np.interp(t_ref[inside], t, ours[name].to_numpy())
        y = reference[name].to_numpy()[inside]
        flat = x.std() <= FLAT or y.std() <= FLAT
        r.append(np.nan if flat else np.corrcoef(x, y)[0, 1])
    r = np.array(r)
    return float(np.nanmedian(r)), int(np.isnan(r).sum())


def test_excitations_follow_opensims_cmc(runs, data_dir, capsys):
    names = MuscleSet.from_model(data_dir / MODEL).names
    reference, _ = read_storage(data_dir / REFERENCE)
    assert len(names) == 54 and set(names) <= set(reference.columns)
    with np.errstate(invalid="ignore", divide="ignore"):
        r_opensim, flat_opensim = _median_r(runs["opensim"], reference, names)
        r_mujoco, flat_mujoco = _median_r(runs["mujoco"], reference, names)
    with capsys.disabled():
        print(f"\nmedian r vs OpenSim CMC: opensim muscles {r_opensim:.2f} ({flat_opensim} "
              f"flat), mujoco muscles {r_mujoco:.2f} ({flat_mujoco} flat)")
    assert flat_opensim <= 20  # most muscles move (13 stay at their floor in both runs)
    assert r_opensim >= MEDIAN_R
    assert r_opensim >= r_mujoco + MARGIN


@pytest.mark.parametrize("key", ["opensim", "mujoco"])
def test_no_so_failures_and_the_muscle_model_is_recorded(runs, key):
    folder = runs[key]
    summary = json.loads((folder / f"{TRIAL}_summary.json").read_text())
    assert summary["so_failures"] == 0
    assert summary["actuation"] == "muscles"
    for output in OUTPUTS:
        _, header = read_storage(folder / f"{TRIAL}_{output}.sto")
        assert header.metadata.get("muscle_model") == key, output


def test_opensim_muscle_forces_are_physical(runs, data_dir):
    """Tendon forces pull (≥ 0) and stay below 2 F0 (Thelen2003's eccentric force-velocity
    limit is 1.8 F0 at full activation); activations stay in [a_min, 1]."""
    muscles = MuscleSet.from_model(data_dir / MODEL)
    forces, _ = read_storage(runs["opensim"] / f"{TRIAL}_actuation_force.sto")
    F = forces[list(muscles.names)].to_numpy()  # noqa: N806
    F0 = muscles.parameter("max_isometric_force")  # noqa: N806
    assert np.isfinite(F).all()
    assert np.all(F >= -1e-9 * F0) and np.all(F <= 2.0 * F0)
    assert np.max(F / F0) > 0.05  # some muscle works
    states, _ = read_storage(runs["opensim"] / f"{TRIAL}_states.sto")
    a = states[[f"{n}/activation" for n in muscles.names]].to_numpy()
    # (the activation step reaches its floor up to rounding: 0.01 − 1.6e-12 seen)
    assert np.all(a >= muscles.minimum_activation - 1e-9) and np.all(a <= 1.0 + 1e-9)


def test_opensim_muscles_need_records(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["cmc", str(ARM_GOALS), "--model", str(ARM),
                 "-o", str(out), "--muscle-model", "opensim"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and "records no OpenSim muscles" in err
    assert "--muscle-model mujoco" in err
    assert not out.exists()


def test_unknown_muscle_model_lists_the_choices(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["cmc", str(ARM_GOALS), "--model", str(ARM),
                 "-o", str(out), "--muscle-model", "bogus"])
    err = capsys.readouterr().err
    assert code == 2
    assert "bogus" in err and "opensim" in err and "mujoco" in err
    assert not out.exists()


RESIDUAL_MARGIN = 1.05
"""Allowed ratio of our pelvis residual maxima to those of OpenSim's shipped CMC results
(the issue's gate; measured 0.79 for the forces, 0.89 for the moments)."""


def test_residuals_within_opensims(runs, data_dir):
    """The residuals planned for each interval's target time (OpenSim CMC's timing): their
    maxima over the window, forces and moments, within 1.05× those of OpenSim's
    ``ResultsCMC/subject01_walk1_Actuation_force.sto`` on the same inputs and window."""
    reference, _ = read_storage(data_dir / "gait2354/reference/ResultsCMC"
                                / "subject01_walk1_Actuation_force.sto")
    ours, _ = read_storage(runs["opensim"] / f"{TRIAL}_actuation_force.sto")
    inside = (ours.index >= reference.index[0] - 1e-9) & (ours.index <= reference.index[-1] + 1e-9)
    for columns in (["FX", "FY", "FZ"], ["MX", "MY", "MZ"]):
        mine = float(ours.loc[inside, columns].abs().to_numpy().max())
        theirs = float(reference[columns].abs().to_numpy().max())
        assert mine <= RESIDUAL_MARGIN * theirs, (columns, mine, theirs)
