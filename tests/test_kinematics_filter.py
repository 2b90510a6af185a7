"""Which kinematics tsmc filters (:mod:`tsmc.io.kinematics_filter`), ``--filter`` of
``tsmc ik`` and ``tsmc cmc``, and the Nyquist check."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from tsmc.cli.main import main

from tsmc.defaults import DEFAULT_FILTER_HZ
from tsmc.errors import InputError
from tsmc.io.goals import read_goals
from tsmc.io.kinematics_filter import AUTO, check_cutoff, cmc_filter, sampling_rate
from tsmc.io.storage import read_storage, write_storage

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "models" / "arm26.xml"
ARM_TRIAL = ROOT / "examples" / "data" / "arm26_reach.trc"
ARM_GOALS = ROOT / "examples" / "data" / "arm26_reach_goals.sto"
T_100HZ = np.arange(101) / 100.0


# ----------------------------------------------------------------------------- library


def test_sampling_rate_and_nyquist() -> None:
    assert sampling_rate(T_100HZ) == pytest.approx(100.0)
    check_cutoff(49.9, 100.0, source="q.mot")
    check_cutoff(None, 100.0, source="q.mot")
    with pytest.raises(InputError, match=r"q.mot: .*50 Hz is at or above the Nyquist "
                       r"frequency 50 Hz of its 100 Hz samples"):
        check_cutoff(50.0, 100.0, source="q.mot")


@pytest.mark.parametrize(("name", "metadata", "requested", "cutoff", "reason"), [
    ("walk_ik.mot", {}, AUTO, DEFAULT_FILTER_HZ, "measured"),
    ("walk_ik.mot", {"filter_hz": "6.0"}, AUTO, None, "already"),
    ("walk_ik.mot", {"tsmc_mode": "task"}, AUTO, None, "tsmc simulation"),
    ("walk_RRA_Kinematics_q.sto", {}, AUTO, None, "OpenSim simulation"),
    ("walk_states.sto", {}, AUTO, None, "OpenSim simulation"),
    ("walk_RRA_Kinematics_q.sto", {}, 15.0, 15.0, "as asked"),
    ("walk_ik.mot", {"filter_hz": "6.0"}, 4.0, 4.0, "as asked"),
    ("walk_ik.mot", {}, None, None, "as asked"),
    ("walk_ik.mot", {}, -1.0, None, "as asked"),  # OpenSim's "no filter"
])
def test_cmc_filter_of_coordinate_files(name, metadata, requested, cutoff, reason) -> None:
    chosen = cmc_filter(name, requested, metadata=metadata, times=T_100HZ)
    assert chosen.cutoff_hz == cutoff and reason in chosen.reason
    assert chosen.summary() == {"filter_hz": cutoff, "filter": chosen.reason}


def test_cmc_filter_of_task_goals() -> None:
    chosen = cmc_filter("walk_goals.sto", AUTO, metadata={"filter_hz": "6.0"}, times=None)
    assert chosen.cutoff_hz is None and "filter_hz=6.0" in chosen.reason
    assert cmc_filter("walk_goals.sto", None, metadata={}, times=None).cutoff_hz is None
    with pytest.raises(InputError, match="walk_goals.sto: a low-pass cutoff applies to "
                       "coordinate goals only"):
        cmc_filter("walk_goals.sto", 6.0, metadata={}, times=None)


def test_cmc_filter_refuses_a_cutoff_at_nyquist() -> None:
    with pytest.raises(InputError, match="Nyquist frequency 50 Hz"):
        cmc_filter("q.mot", 60.0, metadata={}, times=T_100HZ)
    # the default is not asked for: samples too slow for it are not filtered
    slow = cmc_filter("q.mot", AUTO, metadata={}, times=np.arange(11) / 4.0)
    assert slow.cutoff_hz is None and "Nyquist frequency 2 Hz of these 4 Hz" in slow.reason


# ----------------------------------------------------------------------------- tsmc ik


def _ik(tmp_path: Path, *extra: str) -> tuple[int, dict | None]:
    out = tmp_path / "ik"
    code = main(["ik", str(ARM_TRIAL), "--model", str(ARM), "--method", "opt", "-o", str(out),
                 "--quiet", *extra])
    summary = out / "arm26_reach_summary.json"
    return code, json.loads(summary.read_text()) if summary.exists() else None


def test_ik_filters_the_goals_at_6_hz_by_default_and_records_it(tmp_path: Path) -> None:
    """By default the goals come from the coordinates low-passed at 6 Hz (OpenSim's
    kinematics filter); the markers are tracked as recorded and ``_ik.mot`` holds the
    unfiltered solution, with no ``filter_hz`` so that ``tsmc cmc`` filters it."""
    code, summary = _ik(tmp_path)
    assert code == 0 and summary["filter_hz"] == DEFAULT_FILTER_HZ
    assert summary["marker_filter_hz"] is None
    report = (tmp_path / "ik" / "arm26_reach_report.md").read_text()
    assert "goals: from the solved coordinates low-passed at 6 Hz" in report
    assert "markers tracked: as recorded" in report
    _, header = read_storage(tmp_path / "ik" / "arm26_reach_ik.mot")
    assert "filter_hz" not in header.metadata and "marker_filter_hz" not in header.metadata
    goals = read_goals(tmp_path / "ik" / "arm26_reach_goals.sto")
    assert goals.metadata["filter_hz"] == "6.0"


def test_ik_filter_none(tmp_path: Path) -> None:
    code, summary = _ik(tmp_path, "--filter", "none", "--marker-filter", "4")
    assert code == 0 and summary["filter_hz"] is None and summary["marker_filter_hz"] == 4.0
    report = (tmp_path / "ik" / "arm26_reach_report.md").read_text()
    assert "goals: from the solved coordinates as solved (not filtered)" in report
    assert "markers tracked: low-pass 4 Hz" in report
    _, header = read_storage(tmp_path / "ik" / "arm26_reach_ik.mot")
    assert "filter_hz" not in header.metadata and header.metadata["marker_filter_hz"] == "4.0"
    assert "filter_hz" not in read_goals(tmp_path / "ik" / "arm26_reach_goals.sto").metadata


@pytest.mark.parametrize(("value", "expected"), [
    ("30", "arm26_reach.trc: the low-pass cutoff 30 Hz is at or above the Nyquist frequency "
           "30 Hz of its 60 Hz samples"),
    ("six", "argument --filter: expected a cutoff > 0 [Hz] or 'none', got 'six'"),
    ("0", "argument --filter: expected a cutoff > 0 [Hz] or 'none', got '0'"),
])
def test_ik_bad_filter(tmp_path: Path, capsys, value: str, expected: str) -> None:
    code, summary = _ik(tmp_path, "--filter", value)
    err = capsys.readouterr().err
    assert code == 2 and summary is None
    assert err.startswith("tsmc: error: ") and err.count("\n") == 1 and expected in err


# ----------------------------------------------------------------------------- tsmc cmc


@pytest.fixture(scope="module")
def arm_motion(tmp_path_factory) -> Path:
    """arm26's reach as measured coordinates: the q of a TSCMC run, in degrees, in a
    ``.mot`` with no tsmc header lines."""
    out = tmp_path_factory.mktemp("arm_task")
    assert main(["cmc", str(ARM_GOALS), "--model", str(ARM), "-o", str(out), "--quiet"]) == 0
    states, _ = read_storage(out / "arm26_reach_states.sto")
    # radians: write_storage converts the rotational columns to degrees
    columns = {c.split("/")[0]: states[c].to_numpy()
               for c in states.columns if c.endswith("/value")}
    motion = out / "reach.mot"
    write_storage(motion, pd.DataFrame(columns, index=states.index), name="Coordinates",
                  in_degrees=True, rotational=tuple(columns))
    return motion


def _cmc(goals: Path, out: Path, *extra: str) -> tuple[int, dict | None]:
    code = main(["cmc", str(goals), "--model", str(ARM), "-o", str(out), "--quiet",
                 "--trial", "run", *extra])
    summary = out / "run_summary.json"
    return code, json.loads(summary.read_text()) if summary.exists() else None


@pytest.mark.parametrize(("extra", "cutoff"), [
    ((), DEFAULT_FILTER_HZ), (("--filter", "none"), None), (("--filter", "15"), 15.0)])
def test_cmc_filter_of_measured_coordinates(arm_motion: Path, tmp_path: Path, extra,
                                            cutoff) -> None:
    code, summary = _cmc(arm_motion, tmp_path, *extra)
    assert code == 0 and summary["mode"] == "joint" and summary["filter_hz"] == cutoff
    report = (tmp_path / "run_report.md").read_text()
    assert f"- goals filter: {summary['filter']}" in report
    assert ("as asked" in summary["filter"]) == bool(extra)


def test_cmc_does_not_filter_its_own_states_or_task_goals(arm_motion: Path,
                                                          tmp_path: Path) -> None:
    states = arm_motion.parent / "arm26_reach_states.sto"
    code, summary = _cmc(states, tmp_path / "joint")
    assert code == 0 and summary["filter_hz"] is None
    assert "tsmc simulation output" in summary["filter"]
    code, summary = _cmc(ARM_GOALS, tmp_path / "task")
    assert code == 0 and summary["filter_hz"] is None and "task goals" in summary["filter"]


@pytest.mark.parametrize(("goals", "value", "expected"), [
    ("motion", "50", "the low-pass cutoff 50 Hz is at or above the Nyquist frequency 50 Hz "
                     "of its 100 Hz samples"),
    ("goals", "6", "a low-pass cutoff applies to coordinate goals only"),
])
def test_cmc_bad_filter(arm_motion: Path, tmp_path: Path, capsys, goals, value,
                        expected) -> None:
    path = arm_motion if goals == "motion" else ARM_GOALS
    code, summary = _cmc(path, tmp_path, "--filter", value)
    err = capsys.readouterr().err
    assert code == 2 and summary is None
    assert err.startswith("tsmc: error: ") and err.count("\n") == 1 and expected in err
    assert path.name in err
