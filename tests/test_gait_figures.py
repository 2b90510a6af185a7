"""The paper's gait figures (Fig. 7, S-9, S-10): the scripts on shortened walk1 windows,
and what their figures draw, on small inputs.

``examples/gait_ik.py`` runs over 0.1 s (7 frames) instead of 1.2 s and
``examples/gait_cmc.py`` over 0.05 s of CMC instead of 0.37 s, so that both stay quick; the
full windows' figures are in ``examples/FIGURES.md``.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from examples_loader import load_example


def _run(name: str, argv: list[str], capsys) -> dict:
    assert load_example(name).main(argv) == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def _visible(fig) -> list:
    return [ax for ax in fig.axes if ax.axison]


def test_gait_ik_script(tmp_path, capsys, data_dir):
    figures = _run("gait_ik", ["-o", str(tmp_path), "--duration", "0.1", "--plot",
                               "--data", str(data_dir)], capsys)
    assert figures["frames"] == 7 and figures["markers"] == 31
    for key in ("tsdik", "opt", "opensim"):
        assert 15.0 < figures[key]["rms_mean"] < 30.0, (key, figures[key])
        assert figures[key]["min_mean"] < figures[key]["rms_mean"] < figures[key]["max_max"]
    # tsmc's optimisation solves OpenSim's problem; TSDIK tracks the markers within 1 mm of it
    assert figures["opt_vs_opensim_rms_max_diff"] < 0.05
    assert figures["tsdik_vs_opensim_rms_max_diff"] < 1.0
    assert (tmp_path / "gait_ik_marker_errors.png").stat().st_size > 10_000
    assert (tmp_path / "tsdik" / "subject01_walk1_ik.mot").is_file()


def test_fig7_draws_each_solutions_rms_band_and_difference():
    gait_ik = load_example("gait_ik")
    time = np.linspace(0.4, 0.5, 5)
    rms = {"tsdik": 0.022, "opt": 0.021, "opensim": 0.020}
    solutions = {key: gait_ik.FrameErrors(gait_ik.LABELS[key], time, value + 0.001 * time,
                                          np.full(5, 0.002), np.full(5, 0.08))
                 for key, value in rms.items()}
    fig = gait_ik.draw_errors(solutions)
    axes = _visible(fig)
    assert len(axes) == 4
    for ax, (key, solution) in zip(axes, solutions.items(), strict=False):
        assert ax.get_ylabel() == "marker error [mm]" and ax.get_xlabel() == "time [s]"
        assert ax.get_title().startswith(gait_ik.LABELS[key])
        (line,) = ax.get_lines()
        np.testing.assert_allclose(line.get_ydata(), 1e3 * solution.rms)
        assert len(ax.collections) == 1  # the min-max band
    differences = axes[3].get_lines()[:2]
    for line, key in zip(differences, ("tsdik", "opt"), strict=True):
        np.testing.assert_allclose(line.get_ydata(),
                                   1e3 * (solutions[key].rms - solutions["opensim"].rms))
    assert axes[3].get_ylabel() == "RMS difference [mm]"


def test_gait_cmc_script(tmp_path, capsys, data_dir):
    figures = _run("gait_cmc", ["-o", str(tmp_path), "--duration", "0.05", "--plot",
                                "--data", str(data_dir)], capsys)
    assert figures["muscles"] == 54 and 0 < figures["muscles_with_r"] <= 54
    assert -1.0 <= figures["median_r"] <= 1.0
    assert set(figures["residual_max"]) == {"FX", "FY", "FZ", "MX", "MY", "MZ"}
    assert all(value > 0.0 for value in figures["residual_max"].values())
    assert figures["task_error_rms_mm"] < 5.0
    for name in ("gait_cmc_excitations_r.png", "gait_cmc_excitations_l.png",
                 "gait_cmc_residuals.png"):
        assert (tmp_path / name).stat().st_size > 10_000, name
    assert (tmp_path / "cmc" / "walk1_controls.sto").is_file()


@pytest.fixture()
def runs() -> tuple[pd.DataFrame, pd.DataFrame]:
    time = pd.Index(np.linspace(0.83, 0.9, 8), name="time")
    muscles = ["soleus_r", "tib_ant_r", "soleus_l"]
    rng = np.random.default_rng(3)
    ours = pd.DataFrame(rng.uniform(0.0, 1.0, (8, 3)), index=time, columns=muscles)
    theirs = pd.DataFrame(rng.uniform(0.0, 1.0, (8, 3)), index=time, columns=muscles)
    return ours, theirs


def test_fig_s9_draws_one_titled_panel_per_muscle_and_side(runs):
    gait_cmc = load_example("gait_cmc")
    ours, theirs = runs
    r = {"soleus_r": 0.5, "tib_ant_r": float("nan"), "soleus_l": -0.25}
    pages = gait_cmc.draw_excitations(ours, theirs, r)
    assert list(pages) == ["_r", "_l"]
    right, left = (_visible(pages[side]) for side in ("_r", "_l"))
    assert [ax.get_title() for ax in right] == ["soleus_r: r = 0.50", "tib_ant_r: flat"]
    assert [ax.get_title() for ax in left] == ["soleus_l: r = -0.25"]
    for ax, muscle in zip(right + left, ["soleus_r", "tib_ant_r", "soleus_l"], strict=True):
        reference, tscmc = ax.get_lines()
        np.testing.assert_allclose(reference.get_ydata(), theirs[muscle])
        np.testing.assert_allclose(tscmc.get_ydata(), ours[muscle])
        assert ax.get_ylim() == (-0.02, 1.02)
    assert "median r = 0.50 over the 1 of 2 that vary" in pages["_r"]._suptitle.get_text()


def test_fig_s10_draws_the_six_residuals_with_units():
    gait_cmc = load_example("gait_cmc")
    time = pd.Index(np.linspace(0.83, 1.2, 6), name="time")
    ours = pd.DataFrame(np.arange(36.0).reshape(6, 6), index=time, columns=gait_cmc.RESIDUALS)
    theirs = -ours
    axes = _visible(gait_cmc.draw_residuals(ours, theirs))
    assert [ax.get_title() for ax in axes] == ["FX [N]", "FY [N]", "FZ [N]",
                                               "MX [N m]", "MY [N m]", "MZ [N m]"]
    for ax, column in zip(axes, gait_cmc.RESIDUALS, strict=True):
        reference, tscmc = ax.get_lines()[:2]
        np.testing.assert_allclose(reference.get_ydata(), theirs[column])
        np.testing.assert_allclose(tscmc.get_ydata(), ours[column])
        assert ax.get_xlabel() == "time [s]"
