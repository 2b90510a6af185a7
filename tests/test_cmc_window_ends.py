"""No transients at a window's ends: in windows that start and end mid-stance (walk1's
right foot is on the ground from about 0.61 s to 1.35 s), the residuals and reserves of
the first and last control intervals stay within twice their maxima over the rest (or
within a few newtons).

A transient there is what a plan that did not start in its own solution, or that met the
window's end with loads of another instant, produces: a spike of hundreds of newtons at
the first or last instant against a few tens elsewhere.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from tsmc.cli.main import main

from tsmc.io.storage import read_storage

END_RATIO = 2.0
"""Largest allowed |first| or |last| over the max |value| of the rest of the window."""
END_FLOOR = 5.0
"""[N or N m] |first| or |last| values up to this are never a transient: the transients
looked for are hundreds of newtons, and a reserve of about 1 N m that rises towards the
window's end (hip rotation's, 0.9-1.1 s) may pass twice its small maximum elsewhere."""


def _gait(data_dir: Path) -> Path:
    return data_dir / "gait2354"


def _end_excesses(path: Path) -> list[str]:
    """Residual and reserve columns whose first or last record exceeds END_RATIO times their
    maximum over the rest of the window."""
    forces, _ = read_storage(path, rotational=lambda c: False)
    columns = [c for c in forces.columns
               if c in ("FX", "FY", "FZ", "MX", "MY", "MZ") or c.endswith("reserve")]
    assert len(columns) == 23  # 6 residuals, 17 coordinate reserves
    excesses = []
    for column in columns:
        x = forces[column].abs().to_numpy()
        assert x.size >= 10 and np.isfinite(x).all()
        inner = x[1:-1].max()
        for where, value in (("first", x[0]), ("last", x[-1])):
            if value > max(END_RATIO * inner, END_FLOOR):
                excesses.append(f"{column} {where} {value:.3g} (rest {inner:.3g})")
    return excesses


@pytest.fixture(scope="module")
def ik_goals(data_dir: Path, tmp_path_factory) -> Path:
    """``tsmc ik`` of walk1 with the defaults."""
    g = _gait(data_dir)
    out = tmp_path_factory.mktemp("ik")
    assert main(["ik", str(g / "subject01_walk1.trc"), "--model", str(g / "subject01_simbody.osim"),
                 "--setup", str(g / "subject01_Setup_IK.xml"), "-o", str(out), "--quiet"]) == 0
    return out / "subject01_walk1_goals.sto"


@pytest.mark.parametrize("window", [(0.85, 1.05), (0.9, 1.1)])
def test_joint_space_cmc_on_rra_kinematics(data_dir: Path, tmp_path: Path, window) -> None:
    g = _gait(data_dir)
    assert main([
        "cmc", str(g / "reference/ResultsRRA/subject01_walk1_RRA_Kinematics_q.sto"),
        "--model", str(g / "subject01_simbody_adjusted.osim"),
        "--tasks", str(g / "gait2354_CMC_Tasks.xml"),
        "--actuators", str(g / "gait2354_CMC_Actuators.xml"),
        "--external-loads", str(g / "subject01_walk1_grf.xml"),
        "--t0", str(window[0]), "--t1", str(window[1]), "-o", str(tmp_path), "--quiet"]) == 0
    assert _end_excesses(tmp_path / "subject01_walk1_RRA_Kinematics_q_actuation_force.sto") == []


@pytest.mark.parametrize("window", [(0.8, 1.1)])
def test_tscmc_on_the_goals_of_tsmc_ik(data_dir: Path, tmp_path: Path, ik_goals: Path,
                                        window) -> None:
    g = _gait(data_dir)
    assert main([
        "cmc", str(ik_goals), "--model", str(g / "subject01_simbody.osim"),
        "--actuators", str(g / "gait2354_CMC_Actuators.xml"),
        "--external-loads", str(g / "subject01_walk1_grf.xml"),
        "--t0", str(window[0]), "--t1", str(window[1]), "-o", str(tmp_path), "--quiet"]) == 0
    assert _end_excesses(tmp_path / "subject01_walk1_actuation_force.sto") == []
