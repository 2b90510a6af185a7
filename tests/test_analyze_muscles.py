"""``tsmc analyze MODEL --coordinates IK.mot -o OUT --muscles`` (OpenSim's MuscleAnalysis):
the files, their values against :meth:`MuscleSet.equilibrium` at path speeds computed here
independently, the speeds against finite differences, and the whole chain against OpenSim
4.6 at gait frames; and the one-line errors of bad option combinations.

gait2354 (``subject01_simbody.osim``, 54 Thelen2003) on OpenSim's IK of the walking trial
(73 frames at 60 Hz, degrees). Measured against OpenSim at frames 5, 30 and 70 (coordinate
speeds from the not-a-knot spline of the IK coordinates): 34 of 54 paths equal OpenSim's to
1e-16 m, the 20 with wrap objects differ by up to 2.9 mm; the tendon force differs by up to
1.1e-2 F0 and every difference is explained, to a factor 1.37 at most, by the first-order
effect of the path length and speed differences (on the same path the speeds differ by up
to 6.2e-4 m/s: OpenSim differentiates the coordinates, we the path lengths); at OpenSim's
own path length and speed our equilibrium equals OpenSim's exactly. Our speeds differ from
central differences of the path lengths by up to 2.3e-2 m/s on this noisy motion, 1.15
times the central difference's own error bound h²/6 max|L‴|.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.interpolate import CubicSpline
from tsmc.cli.main import main

import tsmc
from tsmc.io.storage import read_storage, write_storage
from tsmc.muscles.muscle_set import MuscleSet
from tsmc.pipelines.muscle_analysis import OUTPUTS, run_muscle_analysis

ROOT = Path(__file__).resolve().parents[1]
MODEL = "gait2354/subject01_simbody.osim"
MOTION = "gait2354/reference/subject01_walk1_ik.mot"
STEM = "subject01_walk1_ik"
ACTIVATION = 0.3
FRAMES = (5, 30, 70)
"""Frames checked against OpenSim."""
GATE = 1e-3
"""The issue's bound on |ΔF_T|/F0 and |Δl_m|/l0."""


def _analyze(*args: str) -> int:
    return main(["analyze", *map(str, args)])


@pytest.fixture(scope="module")
def muscles(data_dir) -> MuscleSet:
    return MuscleSet.from_model(data_dir / MODEL)


@pytest.fixture(scope="module")
def constant(data_dir, tmp_path_factory):
    """``--muscles --activation 0.3`` on the whole IK motion."""
    out = tmp_path_factory.mktemp("analyze_constant")
    assert _analyze(data_dir / MODEL, "--coordinates", data_dir / MOTION, "-o", out,
                    "--muscles", "--activation", ACTIVATION) == 0
    return out


def _short_motion(data_dir, path, rows: int):
    """The IK motion's first ``rows`` rows, as a file of its own (header kept)."""
    lines = (data_dir / MOTION).read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip() == "endheader")
    header = [f"nRows={rows}" if line.startswith("nRows=") else line
              for line in lines[: end + 2]]
    path.write_text("\n".join(header + lines[end + 2 : end + 2 + rows]) + "\n")
    return path


def _states_file(path, names, times, *, drop: str | None = None):
    """An OpenSim 4 states file of activations on a coarse grid (``times``), each muscle
    its own smooth curve in [0.05, 0.95]."""
    k = np.arange(len(names))[None, :]
    t = np.asarray(times)[:, None]
    values = 0.5 + 0.45 * np.sin(2 * np.pi * 1.3 * t + 0.7 * k)
    frame = pd.DataFrame(values, index=pd.Index(times, name="time"),
                         columns=[f"/forceset/{n}/activation" for n in names])
    if drop is not None:
        frame = frame.drop(columns=f"/forceset/{drop}/activation")
    frame["/jointset/hip_r/hip_flexion_r/value"] = 0.1  # other states are ignored
    write_storage(path, frame)
    return path


def _lengths_and_speeds(folder):
    """The path lengths the analysis wrote, and their speeds from scipy's not-a-knot cubic
    spline (a second implementation of the same interpolant)."""
    lengths, _ = read_storage(folder / f"{STEM}_muscle_lengths.sto")
    t = lengths.index.to_numpy()
    return t, lengths, CubicSpline(t, lengths.to_numpy(), bc_type="not-a-knot")(t, 1)


def _check_outputs(folder, muscles, activation):
    t, lengths, V = _lengths_and_speeds(folder)  # noqa: N806
    L = lengths[list(muscles.names)].to_numpy()  # noqa: N806
    eq = muscles.equilibrium(L, V[:, [list(lengths.columns).index(n) for n in muscles.names]],
                             activation)
    l0 = muscles.parameter("optimal_fiber_length")
    F0 = muscles.parameter("max_isometric_force")  # noqa: N806
    scales = {"FiberLength": l0, "NormalizedFiberLength": 1.0, "TendonLength": l0,
              "FiberVelocity": l0 * muscles.parameter("max_contraction_velocity"),
              "PennationAngle": 1.0, "ActiveFiberForce": F0, "PassiveFiberForce": F0,
              "TendonForce": F0}
    assert set(scales) == set(OUTPUTS)
    for suffix, (field, _) in OUTPUTS.items():
        table, header = read_storage(folder / f"{STEM}_MuscleAnalysis_{suffix}.sto")
        assert tuple(table.columns) == muscles.names, suffix
        np.testing.assert_array_equal(table.index.to_numpy(), t)
        expected = getattr(eq, field)
        if suffix == "PennationAngle":
            assert header.in_degrees
            expected = np.degrees(expected)
        values = table.to_numpy()
        # NaN exactly where OpenSim's equilibrium solve fails (a tendon going slack while
        # the path shortens), which is rare
        finite = np.isfinite(expected)
        np.testing.assert_array_equal(np.isfinite(values), finite, err_msg=suffix)
        assert finite.mean() > 0.99, suffix
        # the same equilibrium at speeds that differ by rounding (two spline codes): the
        # equilibrium solve's own tolerance, far below the 1e-3 gate
        np.testing.assert_allclose((values / scales[suffix])[finite],
                                   (expected / scales[suffix])[finite],
                                   rtol=0, atol=1e-7, err_msg=suffix)
    return eq


def test_muscle_analysis_files_are_the_equilibrium(constant, muscles):
    eq = _check_outputs(constant, muscles, ACTIVATION)
    # a real gait: every tendon taut somewhere, forces within physical bounds
    F0 = muscles.parameter("max_isometric_force")  # noqa: N806
    assert np.all(eq.tendon_force >= 0.0) and np.all(eq.tendon_force <= 1.8 * F0)
    assert np.all(eq.tendon_force.max(axis=0) > 0.0)
    # pennation and tendon length are consistent: L = l_t + l_m cos α
    _, lengths, _ = _lengths_and_speeds(constant)
    np.testing.assert_allclose(eq.tendon_length + eq.fiber_length * np.cos(eq.pennation_angle),
                               lengths[list(muscles.names)].to_numpy(), rtol=0, atol=1e-9)


def test_states_give_each_muscle_its_activation(data_dir, muscles, tmp_path):
    motion = _short_motion(data_dir, tmp_path / "walk.mot", 25)
    times = np.linspace(0.35, 0.85, 11)  # coarser than the motion: interpolated
    states = _states_file(tmp_path / "states.sto", muscles.names, times)
    out = tmp_path / "out"
    assert _analyze(data_dir / MODEL, "--coordinates", motion, "-o", out, "--muscles",
                    "--states", states, "--name", STEM) == 0
    table, _ = read_storage(states)
    t = read_storage(out / f"{STEM}_muscle_lengths.sto")[0].index.to_numpy()
    activation = np.stack([np.interp(t, times, table[f"/forceset/{n}/activation"])
                           for n in muscles.names], axis=1)
    assert np.ptp(activation, axis=1).min() > 0.1  # the muscles differ at every row
    _check_outputs(out, muscles, activation)


def test_speeds_agree_with_finite_differences(data_dir, muscles):
    model = tsmc.load_model(data_dir / MODEL)
    paths = tsmc.analyze(model, data_dir / MOTION)
    result = run_muscle_analysis(muscles, paths, activation=ACTIVATION)
    t, L, V = result.time, result.mt_length, result.mt_speed  # noqa: N806
    assert result.muscles == muscles.names and V.shape == L.shape == (73, 54)
    # the same interpolant from scipy
    np.testing.assert_allclose(V, CubicSpline(t, L, bc_type="not-a-knot")(t, 1),
                               rtol=0, atol=1e-9)
    # central differences: error h²/6 L''' of their own, and a spline's derivative at its
    # knots errs by as much again: bound h²/3 max|L'''| per muscle, L''' from the third
    # differences of the data (uniform h = 1/60 s)
    h = np.diff(t)
    assert np.ptp(h) < 1e-6
    h = float(h.mean())
    central = (L[2:] - L[:-2]) / (2 * h)
    third = np.max(np.abs(np.diff(L, 3, axis=0)), axis=0) / h**3
    error = np.abs(V[1:-1] - central)
    print(f"|V - central difference| max {error.max():.1e} m/s, "
          f"largest ratio to h^2/6 max|L'''| {np.max(error / (h**2 / 6 * third)):.2f}")
    assert np.all(error <= h**2 / 3 * third)
    assert np.max(np.abs(V)) > 0.1  # the muscles do move [m/s]


@pytest.fixture(scope="module")
def opensim_frames(opensim, data_dir):
    """OpenSim at :data:`FRAMES`: coordinates (and their spline speeds) from the IK
    motion, activation 0.3, ``equilibrateMuscles``. Returns per frame (L, L̇, l_m, F_T)."""
    motion, header = read_storage(data_dir / MOTION)
    assert header.in_degrees
    t = motion.index.to_numpy()
    speeds = CubicSpline(t, motion.to_numpy(), axis=0, bc_type="not-a-knot")(t, 1)
    model = opensim.Model(str(data_dir / MODEL))
    state = model.initSystem()
    coordinates = model.getCoordinateSet()
    muscles = model.getMuscles()
    columns = list(motion.columns)
    out = {}
    for i in FRAMES:
        for j in range(coordinates.getSize()):
            c = coordinates.get(j)
            k = columns.index(c.getName())
            scale = np.pi / 180 if c.getMotionType() == 1 else 1.0  # 1: rotational
            c.setValue(state, float(motion.iloc[i, k]) * scale, False)
            c.setSpeedValue(state, float(speeds[i, k]) * scale)
        model.assemble(state)
        for j in range(muscles.getSize()):
            muscles.get(j).setActivation(state, ACTIVATION)
        model.equilibrateMuscles(state)
        model.realizeVelocity(state)
        out[i] = tuple(np.array([getattr(muscles.get(j), get)(state)
                                 for j in range(muscles.getSize())])
                       for get in ("getLength", "getLengtheningSpeed", "getFiberLength",
                                   "getTendonForce"))
    names = tuple(muscles.get(j).getName() for j in range(muscles.getSize()))
    return names, out


def test_muscle_analysis_against_opensim(constant, muscles, opensim_frames):
    names, frames = opensim_frames
    assert names == muscles.names
    t, lengths, V_all = _lengths_and_speeds(constant)  # noqa: N806
    columns = [list(lengths.columns).index(n) for n in muscles.names]
    fiber, _ = read_storage(constant / f"{STEM}_MuscleAnalysis_FiberLength.sto")
    tendon, _ = read_storage(constant / f"{STEM}_MuscleAnalysis_TendonForce.sto")
    l0 = muscles.parameter("optimal_fiber_length")
    F0 = muscles.parameter("max_isometric_force")  # noqa: N806
    a = np.full(muscles.m, ACTIVATION)
    same_path, worst_ratio, worst_force, worst_dV = 0, 0.0, 0.0, 0.0  # noqa: N806
    for i, (L_os, V_os, lm_os, F_os) in frames.items():  # noqa: N806
        L, V = lengths.to_numpy()[i, columns], V_all[i, columns]  # noqa: N806
        lm, F = fiber.to_numpy()[i], tendon.to_numpy()[i]  # noqa: N806
        # at OpenSim's own path length and speed, our equilibrium is OpenSim's
        eq = muscles.equilibrium(L_os, V_os, a)
        assert np.all(np.abs(eq.tendon_force - F_os) / F0 <= GATE), i
        assert np.all(np.abs(eq.fiber_length - lm_os) / l0 <= GATE), i
        # ours differs only through the path: first-order propagation of ΔL and ΔL̇
        # (central differences of our own equilibrium), with a factor 3 for curvature
        # over the millimetres of the wrapped paths and a 1e-4 floor
        dL, dV = np.abs(L - L_os), np.abs(V - V_os)  # noqa: N806
        same = dL <= 1e-9
        same_path += int(same.sum())

        def slope(field, step_L=0.0, step_V=0.0, L=L, V=V):  # noqa: N803
            up = getattr(muscles.equilibrium(L + step_L, V + step_V, a), field)
            down = getattr(muscles.equilibrium(L - step_L, V - step_V, a), field)
            return np.abs(up - down) / (2 * (step_L + step_V))

        for field, ours, theirs, scale in (("tendon_force", F, F_os, F0),
                                           ("fiber_length", lm, lm_os, l0)):
            linear = (slope(field, step_L=1e-5) * dL + slope(field, step_V=1e-3) * dV)
            error = np.abs(ours - theirs)
            assert np.all(error <= 3 * linear + 1e-4 * scale), (i, field)
            worst_ratio = max(worst_ratio, float(np.max(error / (linear + 1e-6 * scale))))
        worst_force = max(worst_force, float(np.max(np.abs(F - F_os) / F0)))
        worst_dV = max(worst_dV, float(dV[same].max()))  # noqa: N806
        # on the same path, the two differentiations of the motion agree closely [m/s]
        assert np.all(dV[same] <= 0.01)
    print(f"vs OpenSim: {same_path} of {muscles.m * len(frames)} paths equal, |dF_T| <= "
          f"{worst_force:.1e} F0, error / first-order <= {worst_ratio:.2f}, "
          f"|dV| (same path) <= {worst_dV:.1e} m/s")
    assert same_path >= 30 * len(frames)  # the paths without wrap objects are OpenSim's


# ---------------------------------------------------------------- bad combinations
@pytest.fixture(scope="module")
def short(data_dir, tmp_path_factory):
    folder = tmp_path_factory.mktemp("analyze_short")
    return _short_motion(data_dir, folder / "walk.mot", 4), folder


def _fails(capsys, *args) -> str:
    capsys.readouterr()
    code = _analyze(*args)
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and err.startswith("tsmc: error:"), err
    return err


@pytest.mark.parametrize(("extra", "words"), [
    (("--muscles",), "--muscles needs the activations"),
    (("--muscles", "--activation", "0.3", "--states", "{states}"), "exactly one of"),
    (("--states", "{states}"), "need --muscles"),
    (("--activation", "0.3"), "need --muscles"),
    (("--muscles", "--activation", "1.5"), "[0, 1]"),
    (("--muscles", "--states", "{missing}"), "no activation column for muscle 'soleus_r'"),
    (("--muscles", "--states", "{late}"), "covers"),
])
def test_bad_combinations_give_one_line_errors(data_dir, muscles, short, tmp_path, capsys,
                                               extra, words):
    motion, folder = short
    files = {
        "states": _states_file(folder / "states.sto", muscles.names, np.linspace(0, 2, 5)),
        "missing": _states_file(folder / "missing.sto", muscles.names, np.linspace(0, 2, 5),
                                drop="soleus_r"),
        "late": _states_file(folder / "late.sto", muscles.names, np.linspace(0.5, 2, 5)),
    }
    out = tmp_path / "out"
    args = [a.format(**{k: str(v) for k, v in files.items()}) for a in extra]
    err = _fails(capsys, data_dir / MODEL, "--coordinates", motion, "-o", out, *args)
    assert words in err
    assert not out.exists() or not any(out.iterdir())  # nothing half written


def test_muscles_of_a_model_without_records(tmp_path, capsys):
    err = _fails(capsys, ROOT / "models" / "arm26.xml", "--coordinates",
                 ROOT / "examples" / "data" / "arm26_swing_rk4.mot", "-o", tmp_path / "out",
                 "--muscles", "--activation", "0.3")
    assert "records no OpenSim muscles" in err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
