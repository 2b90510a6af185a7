"""Frame times of marker trials (:mod:`tsmc.io.frame_times`) and ``tsmc ik --times``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from tsmc.cli.main import main

from tsmc.errors import InputError, UnknownNameError
from tsmc.io.frame_times import column_resolution, frame_times
from tsmc.io.goals import read_goals
from tsmc.io.marker_trajectory import MarkerTrajectory, TrcHeader
from tsmc.io.storage import read_storage
from tsmc.io.trc import read_trc, write_trc

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "models" / "arm26.xml"
ARM_TRIAL = ROOT / "examples" / "data" / "arm26_reach.trc"


def _on_rate_grid(time: np.ndarray, rate: float = 60.0) -> bool:
    """Every time is a multiple of 1/rate to 1e-9 of a frame."""
    scaled = np.asarray(time) * rate
    return bool(np.all(np.abs(scaled - np.round(scaled)) <= 1e-9))


def _trial(time, frames=None, rate: float = 60.0) -> MarkerTrajectory:
    """One marker at the given times (positions 0..T-1 mm on x)."""
    time = np.asarray(time, dtype=np.float64)
    frames = np.arange(1, time.size + 1) if frames is None else np.asarray(frames)
    positions = np.zeros((time.size, 1, 3))
    positions[:, 0, 0] = np.arange(time.size)
    header = TrcHeader("4", "trial.trc", rate, rate, time.size, 1, "mm", rate, 1, time.size)
    return MarkerTrajectory(time=time, frames=frames, labels=("M",), positions=positions,
                            units="mm", header=header)


# ----------------------------------------------------------------------------- library


def test_column_resolution_is_the_fewest_decimals_that_write_every_time() -> None:
    assert column_resolution(np.array([0.0, 0.017, 0.033, 2.5])) == pytest.approx(1e-3)
    assert column_resolution(np.array([0.0, 0.0166667, 0.0333333])) == pytest.approx(1e-7)
    assert column_resolution(np.array([0.0, 1.0, 2.0])) == 1.0
    assert column_resolution(np.arange(4) / 60.0) is None  # full float precision


def test_walk1_times_are_a_rounding_and_become_exact(data_dir: Path) -> None:
    markers = read_trc(data_dir / "gait2354" / "subject01_walk1.trc")
    assert markers.time[1] == 0.017  # the file's rounding
    chosen = frame_times(markers)
    assert chosen.used == "rate" and chosen.mode == "auto"
    assert _on_rate_grid(chosen.time)
    np.testing.assert_allclose(chosen.time, (markers.frames - 1) / 60.0, rtol=0, atol=1e-15)
    # a rounding to 1 ms: off by at most half a millisecond, but not zero
    assert 0.3e-3 < chosen.max_difference <= 0.5e-3
    assert chosen.tolerance == pytest.approx(0.5e-3) and chosen.rounding == "3 decimals"
    assert "rounding" in chosen.note
    assert chosen.apply(markers).time[1] == 1.0 / 60.0


def test_times_with_six_significant_digits_are_a_rounding(data_dir: Path) -> None:
    markers = read_trc(data_dir / "gait2354" / "subject01_walk1_simulated.trc")
    assert markers.time[1] == 0.0166667 and markers.time[61] == 1.01667  # 6 digits
    chosen = frame_times(markers)
    assert chosen.used == "rate" and _on_rate_grid(chosen.time)
    assert chosen.rounding == "6 significant digits"
    assert 0.0 < chosen.max_difference <= 0.5e-5


def test_significant_digits() -> None:
    from tsmc.io.frame_times import significant_digits

    assert significant_digits(np.array([0.0, 0.0166667, 1.01667, 2.5])) == 6
    assert significant_digits(np.array([0.0, 0.017, 2.483])) == 4
    assert significant_digits(np.arange(1, 5) / 60.0) is None


def test_irregular_exact_times_are_kept(tmp_path: Path) -> None:
    """Times jittered by up to 0.2 ms and written to the microsecond: a measurement, not a
    rounding of 1/60 s steps (a fixed 0.5 ms tolerance would replace them)."""
    rng = np.random.default_rng(3)
    n = 61
    jitter = rng.uniform(-0.2e-3, 0.2e-3, n)
    jitter[0] = 0.0
    time = np.round(np.arange(n) / 60.0 + jitter, 6)
    write_trc(tmp_path / "irregular.trc", _trial(time))
    markers = read_trc(tmp_path / "irregular.trc")
    chosen = frame_times(markers)
    assert chosen.used == "column"
    np.testing.assert_array_equal(chosen.time, markers.time)
    assert chosen.max_difference < 0.5e-3  # within what a fixed 0.5 ms would accept
    assert chosen.max_difference > 100 * chosen.tolerance
    assert "disagrees with DataRate by more than rounding" in chosen.note


def test_first_time_snaps_to_the_rate_grid() -> None:
    """A trial cut from frame 26 of a 60 Hz recording: 0.417 is 25/60 s rounded."""
    frames = np.arange(26, 40)
    time = np.round((frames - 1) / 60.0, 3)
    chosen = frame_times(_trial(time, frames))
    assert chosen.used == "rate"
    np.testing.assert_allclose(chosen.time, (frames - 1) / 60.0, rtol=0, atol=1e-15)


def test_column_and_rate_modes() -> None:
    time = np.round(np.arange(20) / 60.0, 3)
    kept = frame_times(_trial(time), mode="column")
    assert kept.used == "column" and kept.time[1] == 0.017
    shifted = time + np.where(np.arange(20) > 10, 0.004, 0.0)  # 4 ms off after frame 11
    forced = frame_times(_trial(shifted), mode="rate")
    assert forced.used == "rate" and _on_rate_grid(forced.time)
    assert forced.max_difference == pytest.approx(0.004, abs=0.5e-3)
    auto = frame_times(_trial(shifted))
    assert auto.used == "column" and "more than rounding" in auto.note


def test_rate_mode_needs_consecutive_frames_and_a_rate() -> None:
    frames = np.array([1, 2, 4, 5, 6])
    time = (frames - 1) / 60.0
    with pytest.raises(InputError, match="frame 4 follows frame 2.*auto, column"):
        frame_times(_trial(time, frames), mode="rate")
    # auto takes the frame numbers into the exact times: the gap is one dropped frame
    assert frame_times(_trial(time, frames)).used == "rate"
    with pytest.raises(InputError, match="DataRate > 0"):
        frame_times(_trial(np.arange(5) / 60.0, rate=0.0), mode="rate")
    no_rate = frame_times(_trial(np.arange(5) / 60.0, rate=0.0))
    assert no_rate.used == "column" and "not positive" in no_rate.note
    with pytest.raises(UnknownNameError, match="auto, rate, column"):
        frame_times(_trial(np.arange(5) / 60.0), mode="exact")


# ----------------------------------------------------------------------------- tsmc ik


def _ik(data_dir: Path, out: Path, *extra: str) -> dict:
    g = data_dir / "gait2354"
    assert main(["ik", str(g / "subject01_walk1.trc"), "--model",
                 str(g / "subject01_simbody.osim"), "--setup", str(g / "subject01_Setup_IK.xml"),
                 "-o", str(out), "--quiet", *extra]) == 0
    return json.loads((out / "subject01_walk1_summary.json").read_text())


def _output_times(out: Path) -> list[np.ndarray]:
    motion, _ = read_storage(out / "subject01_walk1_ik.mot")
    errors, _ = read_storage(out / "subject01_walk1_marker_errors.sto")
    goals = read_goals(out / "subject01_walk1_goals.sto")
    return [motion.index.to_numpy(), errors.index.to_numpy(), goals.time]


@pytest.mark.parametrize("method", ["opt", "tsdik"])
def test_ik_outputs_are_at_the_exact_times(data_dir: Path, tmp_path: Path, method: str) -> None:
    summary = _ik(data_dir, tmp_path, "--method", method)
    assert summary["frame_times"]["used"] == "rate" and summary["frame_times"]["mode"] == "auto"
    assert 0.0 < summary["frame_times"]["max_difference_s"] <= 0.5e-3
    for time in _output_times(tmp_path):
        assert time.size == 73 and _on_rate_grid(time)
        assert time[0] == pytest.approx(0.4, abs=1e-12)
    report = (tmp_path / "subject01_walk1_report.md").read_text()
    assert "frame times: exact, from DataRate" in report
    header = (tmp_path / "subject01_walk1_ik.mot").read_text().split("endheader")[0]
    assert "frame_times=rate" in header


def test_ik_times_column_keeps_the_file_times(data_dir: Path, tmp_path: Path) -> None:
    summary = _ik(data_dir, tmp_path, "--method", "opt", "--times", "column")
    assert summary["frame_times"]["used"] == "column"
    for time in _output_times(tmp_path):
        assert 0.417 in time.tolist() and not _on_rate_grid(time)
    assert "the file's time column" in (tmp_path / "subject01_walk1_report.md").read_text()


def test_ik_times_rate_without_consecutive_frames(tmp_path: Path, capsys) -> None:
    markers = read_trc(ARM_TRIAL)
    keep = np.ones(markers.time.size, dtype=bool)
    keep[10] = False  # frame 11 dropped
    gapped = MarkerTrajectory(time=markers.time[keep], frames=markers.frames[keep],
                              labels=markers.labels, positions=markers.positions[keep],
                              units=markers.units, header=markers.header)
    write_trc(tmp_path / "gapped.trc", gapped)
    out = tmp_path / "out"
    code = main(["ik", str(tmp_path / "gapped.trc"), "--model", str(ARM), "--method", "opt",
                 "--times", "rate", "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("tsmc: error: gapped.trc:") and err.count("\n") == 1
    assert "frame 12 follows frame 10" in err
    assert not out.exists() or not any(out.iterdir())


def test_ik_keeps_irregular_times_and_says_so(tmp_path: Path) -> None:
    markers = read_trc(ARM_TRIAL)
    rng = np.random.default_rng(5)
    time = markers.time + rng.uniform(-0.2e-3, 0.2e-3, markers.time.size)
    jittered = MarkerTrajectory(time=time, frames=markers.frames, labels=markers.labels,
                                positions=markers.positions, units=markers.units,
                                header=markers.header)
    write_trc(tmp_path / "jittered.trc", jittered)
    out = tmp_path / "out"
    assert main(["ik", str(tmp_path / "jittered.trc"), "--model", str(ARM), "--method", "opt",
                 "-o", str(out), "--quiet"]) == 0
    summary = json.loads((out / "jittered_summary.json").read_text())
    assert summary["frame_times"]["used"] == "column"
    # jitter of ±0.2 ms on every frame, the first one included (t₀ as written)
    assert 0.1e-3 < summary["frame_times"]["max_difference_s"] <= 0.4e-3
    report = (out / "jittered_report.md").read_text()
    assert "disagrees with DataRate by more than rounding" in report
    motion, _ = read_storage(out / "jittered_ik.mot")
    np.testing.assert_array_equal(motion.index.to_numpy(), time)
