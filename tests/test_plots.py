"""``--plot``, ``tsmc plot`` and the figures: what is drawn (panels, labels, units, the
plotted data against the output files' columns), not pixels; all-or-none output; the
missing-matplotlib message; the quality verdict."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from tsmc.cli import main as cli_main

from tsmc.io.storage import read_storage
from tsmc.reports.quality import LIMITS, SOURCE, quality, quality_payload, report_lines

matplotlib = pytest.importorskip("matplotlib")

REPO = Path(__file__).resolve().parents[1]
ARM_TRC = REPO / "examples" / "data" / "arm26_reach.trc"
ARM_GOALS = REPO / "examples" / "data" / "arm26_reach_goals.sto"
ARM = REPO / "models" / "arm26.xml"
PNG = b"\x89PNG\r\n\x1a\n"


def _run(*argv) -> int:
    return cli_main.main([str(a) for a in argv])


def _pngs(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.glob("*.png"))


def _lines(ax) -> dict[str, np.ndarray]:
    """Label → y data of an axes' labelled lines."""
    return {line.get_label(): np.asarray(line.get_ydata(), dtype=float)
            for line in ax.get_lines() if not line.get_label().startswith("_")}


# ----------------------------------------------------------------------------- quality


@pytest.mark.parametrize(("key", "value", "verdict"), [
    ("residual_force", 9.99, "pass"), ("residual_force", 10.01, "warning"),
    ("residual_force", 20.0, "warning"), ("residual_force", 20.01, "fail"),
    ("residual_moment", 74.9, "pass"), ("residual_moment", 75.1, "fail"),
    ("reserve", 9.9, "pass"), ("reserve", 10.1, "fail"),
    ("marker_rms", 1.99, "pass"), ("marker_rms", 2.01, "fail"),
    ("marker_max", 1.9, "pass"), ("marker_max", 3.9, "warning"), ("marker_max", 4.1, "fail"),
])
def test_limit_verdicts(key, value, verdict):
    assert LIMITS[key].verdict(value) == verdict


def test_quality_reads_the_summary_keys_and_reports_each_line():
    summary = {"residual_force_max_N": {"FX": 3.0, "FY": 15.0},
               "residual_moment_max_Nm": {"MX": 80.0},
               "reserve_share_max": {"reserve": "knee_reserve", "share": 0.05},
               "marker_rms_max_m": 0.012, "marker_error_max_m": 0.05}
    checks = {c.key: c for c in quality(summary)}
    assert [checks[k].verdict for k in LIMITS] == ["warning", "fail", "pass", "pass", "fail"]
    assert checks["residual_force"].where == "FY" and checks["residual_force"].value == 15.0
    assert checks["marker_rms"].value == pytest.approx(1.2)
    assert checks["reserve"].value == pytest.approx(5.0)
    payload = quality_payload(summary)
    assert payload["verdict"] == "fail" and payload["source"] == SOURCE
    text = "\n".join(report_lines(quality(summary)))
    assert "warning: peak residual force 15 N (FY); limit < 10-20 N" in text
    assert "Best+Practices" in text
    assert quality({}) == [] and quality_payload({})["verdict"] is None


# ----------------------------------------------------------------------------- ik


@pytest.fixture(scope="module")
def arm_ik(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("plots") / "ik"
    assert _run("ik", ARM_TRC, "--model", ARM, "-o", out, "--plot", "--quiet") == 0
    return out


def test_ik_plot_writes_the_figures_beside_the_outputs(arm_ik):
    assert _pngs(arm_ik) == ["arm26_reach_marker_bars.png", "arm26_reach_marker_rms.png"]
    for name in _pngs(arm_ik):
        assert (arm_ik / name).read_bytes()[:8] == PNG
    summary = json.loads((arm_ik / "arm26_reach_summary.json").read_text())
    checks = {c["check"]: c for c in summary["quality"]["checks"]}
    assert set(checks) == {"marker_rms", "marker_max"}
    assert checks["marker_rms"]["value"] == pytest.approx(100 * summary["marker_rms_max_m"])
    assert "## Quality" in (arm_ik / "arm26_reach_report.md").read_text()


def test_ik_figures_draw_the_marker_error_file(arm_ik):
    from tsmc.plots.ik import WORST_NAMED, ik_figures

    errors, _ = read_storage(arm_ik / "arm26_reach_marker_errors.sto")
    figures = dict(ik_figures(errors, stem="arm26_reach"))
    (ax,) = figures["arm26_reach_marker_rms.png"].axes
    assert ax.get_ylabel() == "marker error [mm]" and ax.get_xlabel() == "time [s]"
    np.testing.assert_array_equal(_lines(ax)["marker RMS"],
                                  errors["marker_error_RMS"].to_numpy() * 1e3)
    (bars,) = figures["arm26_reach_marker_bars.png"].axes
    distances = [c for c in errors.columns if c.endswith("_distance")]
    heights = np.array([p.get_height() for p in bars.patches])
    assert heights.size == len(distances) and np.all(np.diff(heights) <= 0)
    rms = np.sqrt(np.nanmean(errors[distances].to_numpy() ** 2, axis=0)) * 1e3
    np.testing.assert_allclose(heights, np.sort(rms)[::-1], rtol=1e-12)
    assert len(bars.texts) == min(WORST_NAMED, len(distances))
    assert bars.get_ylabel() == "marker RMS [mm]"


def test_tsmc_plot_redraws_a_finished_run(arm_ik, tmp_path):
    assert _run("plot", arm_ik, "-o", tmp_path / "again", "--quiet") == 0
    assert _pngs(tmp_path / "again") == _pngs(arm_ik)


def test_ik_reference_grid_titles_each_coordinate_with_its_rms(arm_ik, tmp_path):
    """The run's own motion as reference: one panel per coordinate, RMS 0, both lines the
    file's column in degrees."""
    from tsmc.plots.runs import folder_figures, read_result_folder

    motion = arm_ik / "arm26_reach_ik.mot"
    figures = dict(folder_figures(read_result_folder(arm_ik), reference=motion))
    frame, header = read_storage(motion, to_radians=False)
    assert header.in_degrees
    axes = figures["arm26_reach_coordinates.png"].panels
    assert len(axes) == len(frame.columns)
    for ax, name in zip(axes, frame.columns, strict=True):
        assert ax.get_title() == f"{name}\nRMS 0 deg" and ax.get_ylabel() == "deg"
        for values in _lines(ax).values():
            np.testing.assert_array_equal(values, frame[name].to_numpy())


# ----------------------------------------------------------------------------- cmc


@pytest.fixture(scope="module")
def arm_cmc(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("plots") / "cmc"
    assert _run("cmc", ARM_GOALS, "--model", ARM, "-o", out, "--plot", "--quiet") == 0
    return out


def test_cmc_plot_draws_the_output_files(arm_cmc):
    from tsmc.plots.runs import folder_figures, read_result_folder

    assert _pngs(arm_cmc) == ["arm26_reach_excitations.png", "arm26_reach_reserves.png",
                              "arm26_reach_task_errors.png"]
    result = read_result_folder(arm_cmc)
    assert result.command == "cmc"
    figures = dict(folder_figures(result))
    controls = result.tables["controls"]
    axes = figures["arm26_reach_excitations.png"].panels
    muscles = [c[:-11] for c in result.tables["states"].columns if c.endswith("/activation")]
    assert len(axes) == len(muscles) == 6
    for ax, name in zip(axes, muscles, strict=True):
        assert ax.get_title() == name and ax.get_ylabel() == "excitation"
        np.testing.assert_array_equal(_lines(ax)["tsmc"], controls[name].to_numpy())
    (reserves,) = figures["arm26_reach_reserves.png"].panels
    assert reserves.get_ylabel() == "reserve [N m]"
    forces = result.tables["actuation_force"]
    drawn = _lines(reserves)
    for name, values in drawn.items():
        np.testing.assert_array_equal(values, forces[name].to_numpy())
    (task,) = figures["arm26_reach_task_errors.png"].panels
    assert task.get_ylabel() == "tracking error [mm]" and task.get_xlabel() == "time [s]"
    np.testing.assert_allclose(_lines(task)["hand"],
                               result.tables["task_errors"]["hand/x"].to_numpy() * 1e3)


def test_cmc_summary_and_report_carry_the_quality_verdict(arm_cmc):
    summary = json.loads((arm_cmc / "arm26_reach_summary.json").read_text())
    share = summary["reserve_share_max"]
    assert share["share"] == pytest.approx(share["reserve_max"] / share["joint_torque_max"])
    (check,) = summary["quality"]["checks"]  # arm26: no residuals, reserves only
    assert check["check"] == "reserve" and check["value"] == pytest.approx(100 * share["share"])
    assert check["where"] == share["reserve"]
    report = (arm_cmc / "arm26_reach_report.md").read_text()
    assert f"{check['verdict']}: peak reserve / peak joint torque" in report


def test_an_interrupted_plot_leaves_no_output(tmp_path, monkeypatch, capsys):
    """An interrupt while the second figure is drawn: no PNG and no other output."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    saved = []
    original = FigureCanvasAgg.draw

    def draw(self, *args, **kwargs):
        if saved:
            raise KeyboardInterrupt
        saved.append(1)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(FigureCanvasAgg, "draw", draw)
    out = tmp_path / "cmc"
    assert _run("cmc", ARM_GOALS, "--model", ARM, "-o", out, "--plot", "--quiet") == 130
    assert saved and not out.exists()


def test_missing_matplotlib_fails_before_any_work(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # `import matplotlib` fails
    out = tmp_path / "ik"
    assert _run("ik", ARM_TRC, "--model", ARM, "-o", out, "--plot") == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "pip install 'tsmc[plot]'" in err
    assert not out.exists()


def test_reference_without_plot_and_a_missing_reference_are_input_errors(tmp_path, capsys):
    assert _run("cmc", ARM_GOALS, "--model", ARM, "-o", tmp_path / "a",
                "--reference", ARM_GOALS) == 2
    assert "give --plot too" in capsys.readouterr().err
    assert _run("cmc", ARM_GOALS, "--model", ARM, "-o", tmp_path / "b", "--plot",
                "--reference", tmp_path / "none.sto") == 2
    assert "no such file (--reference)" in capsys.readouterr().err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def test_plot_of_a_folder_without_a_summary(tmp_path, capsys):
    assert _run("plot", tmp_path) == 2
    assert "no *_summary.json" in capsys.readouterr().err


def test_plotting_is_not_imported_by_the_cli():
    code = ("import sys, tsmc.cli.main, tsmc.plots.runs; "
            "print(any(m.startswith('matplotlib') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


# ----------------------------------------------------------------------------- layouts


def test_grids_page_fifty_four_muscles():
    from tsmc.plots.figures import paged

    grids = paged([f"m{k}" for k in range(54)], title="t", per_page=24, cols=6)
    assert [len(g.panels) for g in grids] == [24, 24, 6]
    assert grids[0].figure.texts[0].get_text() == "t (page 1/3)"
    assert len(grids[2].figure.panels) == 6 and not grids[2].figure.axes


def test_panels_keep_their_data_inside_their_own_cells():
    from tsmc.plots.figures import paged, tidy

    (grid,) = paged(["a", "b", "c", "d"], title="t", cols=2)
    rng = np.random.default_rng(3)
    time = np.linspace(0.2, 1.4, 30)
    data = [rng.normal(scale=10.0 ** k, size=time.size) for k in range(4)]
    for panel, values in zip(grid.panels, data, strict=True):
        panel.plot(time, values, label="tsmc")
    tidy(grid.panels)
    boxes = [p.box for p in grid.panels]
    for (x0, y0, w, _), other in zip(boxes, boxes[1:], strict=False):
        assert x0 + w <= other[0] or y0 >= other[1] + other[3]  # cells do not overlap
    for panel, values in zip(grid.panels, data, strict=True):
        (line,) = panel.get_lines()
        np.testing.assert_array_equal(line.get_ydata(), values)  # the data, as given
        to_axes = line.get_transform() - panel.figure.transFigure
        xy = to_axes.transform(np.column_stack([time, values]))
        x0, y0, w, h = panel.box
        assert np.all((xy[:, 0] >= x0 - 1e-12) & (xy[:, 0] <= x0 + w + 1e-12))
        assert np.all((xy[:, 1] > y0) & (xy[:, 1] < y0 + h))


def test_residual_panels_carry_units_and_the_limit_bands():
    import pandas as pd

    from tsmc.plots.cmc import residual_figure

    time = np.linspace(0.0, 1.0, 11)
    forces = pd.DataFrame({n: np.sin(time + k) * 5 for k, n in enumerate(
        ("FX", "FY", "FZ", "MX", "MY", "MZ"))}, index=pd.Index(time, name="time"))
    fig = residual_figure(forces, (["FX", "FY", "FZ"], ["MX", "MY", "MZ"]), title="r")
    axes = fig.panels
    assert [ax.get_ylabel() for ax in axes] == ["FX [N]", "FY [N]", "FZ [N]", "MX [N m]",
                                                "MY [N m]", "MZ [N m]"]
    for ax, name in zip(axes, forces.columns, strict=True):
        np.testing.assert_array_equal(_lines(ax)["tsmc"], forces[name].to_numpy())
        fail = LIMITS["residual_force" if name.startswith("F") else "residual_moment"].fail
        dashed = sorted(float(line.get_ydata()[0]) for line in ax.get_lines()
                        if line.get_linestyle() == "--")
        assert dashed == [-fail, fail]


def test_reserve_legend_names_the_largest_first_in_their_line_colours():
    import pandas as pd
    from matplotlib.lines import Line2D

    from tsmc.plots.cmc import RESERVES_NAMED, reserve_figure

    time = np.linspace(0.0, 1.0, 11)
    names = [f"r{k}" for k in range(RESERVES_NAMED + 3)]
    forces = pd.DataFrame({n: (k + 1) * np.sin(3 * time) for k, n in enumerate(names)},
                          index=pd.Index(time, name="time"))
    fig = reserve_figure(forces, names, title="reserves")
    (panel,) = fig.panels
    largest = names[::-1][:RESERVES_NAMED]
    labels = [t for t in fig.texts if t.get_text() in names]
    assert [t.get_text() for t in labels] == largest
    drawn = {line.get_label(): line for line in panel.get_lines()}
    samples = [a for a in fig.artists if isinstance(a, Line2D) and a not in panel.lines]
    assert len(samples) == RESERVES_NAMED
    for sample, label in zip(samples, labels, strict=True):
        assert sample.get_color() == drawn[label.get_text()].get_color()
        # the label sits right of its sample, on its height [figure fraction]
        assert label.get_position()[0] > max(sample.get_xdata())
        assert label.get_position()[1] == pytest.approx(sample.get_ydata()[0])
    grey = panel.collections[0][0]  # the unnamed reserves as one collection
    assert len(grey.get_segments()) == len(names) - RESERVES_NAMED


def test_compare_plot_overlays_a_and_b_and_their_difference(tmp_path):
    a = REPO / "examples" / "data" / "arm26_swing_rk4.mot"
    b = REPO / "examples" / "data" / "arm26_swing_implicit.mot"
    out = tmp_path / "diff.sto"
    assert _run("compare", a, b, "--output", out, "--plot") == 0
    assert _pngs(tmp_path) == ["diff_difference.png", "diff_overlay.png"]
    from tsmc.plots.runs import compare_plots
    from tsmc.reports.compare import run_compare

    result = run_compare(a, b)
    figures = dict(compare_plots(result, a, stem="diff"))
    frame_a, _ = read_storage(a, to_radians=False)
    worst = max(result.columns, key=lambda c: c.rms)
    overlay = figures["diff_overlay.png"].panels[0]
    assert overlay.get_title().startswith(worst.name)
    lines = _lines(overlay)
    diff = result.difference[worst.name].to_numpy()
    np.testing.assert_array_equal(lines["A"], frame_a[worst.name].reindex(
        result.difference.index).to_numpy())
    np.testing.assert_allclose(lines["B"] - lines["A"], diff, atol=1e-12)
    np.testing.assert_array_equal(_lines(figures["diff_difference.png"].panels[0])["B − A"], diff)


def test_batch_dashboard_ranks_trials_worst_first():
    from tsmc.batch.steps import summary_metrics
    from tsmc.plots.batch import dashboard_figure

    rows = [{"subject": "s", "trial": t, "step": "cmc", "status": "ok",
             "residual_force_max_N": f, "residual_moment_max_Nm": m}
            for t, f, m in (("a", 5.0, 80.0), ("b", 25.0, 10.0), ("c", math.nan, 1.0))]
    rows.append({"subject": "s", "trial": "a", "step": "ik", "status": "failed",
                 "marker_rms_max_m": 0.5})
    fig = dashboard_figure(rows, title="d")
    force, moment = fig.axes
    assert [t.get_text() for t in force.get_yticklabels()] == ["s/b", "s/a"]
    assert list(force.get_yticks()) == [1, 0]  # the worst on top
    widths = [p.get_width() for p in force.patches]
    assert widths == [25.0, 5.0] and force.get_xlabel() == "peak residual force [N]"
    assert [p.get_width() for p in moment.patches] == [80.0, 10.0, 1.0]
    metrics = summary_metrics({"residual_force_max_N": {"FX": 25.0}})
    assert metrics["quality"] == "fail" and "residual_force 25 N" in metrics["quality_issues"]


def test_walk1_cmc_against_opensim_pages_the_muscles_and_titles_r(data_dir, tmp_path):
    """Joint-space CMC on OpenSim's RRA kinematics over a short window: 54 muscles in three
    pages, each title's r that of ``tsmc compare`` on the same columns, OpenSim's
    residuals drawn from its file."""
    from tsmc.reports.compare import compare_frames

    gait = data_dir / "gait2354"
    cmc = gait / "reference" / "ResultsCMC"
    out = tmp_path / "cmc"
    assert _run("cmc", gait / "reference" / "ResultsRRA" / "subject01_walk1_RRA_Kinematics_q.sto",
                "--model", gait / "subject01_simbody_adjusted.osim",
                "--tasks", gait / "gait2354_CMC_Tasks.xml",
                "--actuators", gait / "gait2354_CMC_Actuators.xml",
                "--external-loads", gait / "subject01_walk1_grf.xml", "--t0", 0.83, "--t1", 0.9,
                "-o", out, "--plot", "--quiet",
                "--reference", cmc / "subject01_walk1_controls.sto",
                "--reference-forces", cmc / "subject01_walk1_Actuation_force.sto") == 0
    stem = "subject01_walk1_RRA_Kinematics_q"
    assert _pngs(out) == [f"{stem}_{part}.png" for part in (
        "excitations_1", "excitations_2", "excitations_3", "reserves", "residuals",
        "task_errors")]
    from tsmc.plots.runs import folder_figures, read_result_folder

    result = read_result_folder(out)
    figures = dict(folder_figures(result, reference=cmc / "subject01_walk1_controls.sto",
                                  reference_forces=cmc / "subject01_walk1_Actuation_force.sto"))
    reference, _ = read_storage(cmc / "subject01_walk1_controls.sto")
    ours = result.tables["controls"]
    axes = [ax for k in (1, 2, 3) for ax in figures[f"{stem}_excitations_{k}.png"].panels]
    assert len(axes) == 54
    muscles = [ax.get_title().split()[0] for ax in axes]
    stats = {c.name: c.r for c in compare_frames(ours[muscles], reference[muscles],
                                                 angles=False).columns}
    for ax, name in zip(axes, muscles, strict=True):
        if math.isfinite(stats[name]):
            assert ax.get_title() == f"{name}  r = {stats[name]:.2f}"
        np.testing.assert_array_equal(_lines(ax)["reference"], reference[name].to_numpy())
    forces, _ = read_storage(cmc / "subject01_walk1_Actuation_force.sto")
    residuals = figures[f"{stem}_residuals.png"].panels
    assert [ax.get_title() for ax in residuals] == ["FX", "FY", "FZ", "MX", "MY", "MZ"]
    for ax in residuals:
        np.testing.assert_array_equal(_lines(ax)["reference"], forces[ax.get_title()].to_numpy())
        np.testing.assert_array_equal(_lines(ax)["tsmc"],
                                      result.tables["actuation_force"][ax.get_title()].to_numpy())
