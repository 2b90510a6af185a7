"""Tests of tsmc.io.loads: ExternalLoads XML, GRF data, interpolation and the low-pass filter."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from tsmc.errors import FileFormatError, InputError
from tsmc.io.loads import lowpass, read_external_loads
from tsmc.io.storage import read_storage

AXES = ("x", "y", "z")


def _grf_xml(data_dir: Path) -> Path:
    return data_dir / "gait2354" / "subject01_walk1_grf.xml"


def _raw_grf(path: Path) -> tuple[list[str], np.ndarray]:
    """Independent parse of the GRF .mot: labels and numbers (numpy's text reader)."""
    lines = path.read_text().split("\n")
    end = [i for i, s in enumerate(lines) if s.strip() == "endheader"][0]
    return lines[end + 1].split("\t"), np.loadtxt(path, skiprows=end + 2)


# ---------------------------------------------------------------------------------------
# Real data


@pytest.mark.parametrize(
    "relative",
    ["gait2354/subject01_walk1_grf.xml", "gait10dof18musc/subject01_walk_grf.xml"],
)
def test_real_external_loads(data_dir, relative):
    loads = read_external_loads(data_dir / relative)
    assert [f.spec.name for f in loads.forces] == ["right", "left"]
    assert [f.spec.applied_to_body for f in loads.forces] == ["calcn_r", "calcn_l"]
    right, left = loads.forces
    assert right.spec.force_identifier == "ground_force_v"
    assert left.spec.torque_identifier == "1_ground_torque_"
    assert {f.spec.force_expressed_in_body for f in loads.forces} == {"ground"}
    assert not any(f.spec.disabled for f in loads.forces)
    assert loads.lowpass_cutoff_hz is None
    assert loads.time_range == (0.0, 2.5)
    assert loads.datafile == (data_dir / relative).parent / loads.datafile.name
    labels, raw = _raw_grf(loads.datafile)
    assert raw.shape == (1501, 19)
    # 600 Hz: 1500 steps over 2.5 s
    assert np.diff(right.time).mean() == pytest.approx(1 / 600, rel=1e-12)
    for series in loads.forces:
        spec = series.spec
        for array, ident in ((series.force, spec.force_identifier),
                             (series.point, spec.point_identifier),
                             (series.torque, spec.torque_identifier)):
            columns = [labels.index(ident + a) for a in AXES]
            # never converted although the file says inDegrees=yes
            np.testing.assert_array_equal(array, raw[:, columns])
        assert np.all(np.abs(series.point) < 2.0)  # metres, not millimetres
    assert read_storage(loads.datafile)[1].in_degrees  # the header does say degrees


def test_interpolation_at_samples_and_midpoints(data_dir):
    left = read_external_loads(_grf_xml(data_dir)).forces[1]
    k = 700
    force, point, torque = left.at(float(left.time[k]))
    np.testing.assert_array_equal(force, left.force[k])
    np.testing.assert_array_equal(point, left.point[k])
    np.testing.assert_array_equal(torque, left.torque[k])
    mid = 0.5 * (left.time[k] + left.time[k + 1])
    force, point, torque = left.at(mid)
    np.testing.assert_allclose(force, 0.5 * (left.force[k] + left.force[k + 1]), rtol=1e-12)
    np.testing.assert_allclose(point, 0.5 * (left.point[k] + left.point[k + 1]), rtol=1e-12)
    np.testing.assert_allclose(torque, 0.5 * (left.torque[k] + left.torque[k + 1]),
                               rtol=1e-12, atol=1e-12)
    # vectorised query against numpy's interpolation, column by column
    times = np.linspace(0.0, 2.5, 37)
    forces, points, _ = left.at(times)
    assert forces.shape == (37, 3)
    for j in range(3):
        np.testing.assert_allclose(forces[:, j], np.interp(times, left.time, left.force[:, j]),
                                   rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(points[:, j], np.interp(times, left.time, left.point[:, j]),
                                   rtol=1e-12, atol=1e-12)
    assert left.at(2.5)[0].tolist() == left.force[-1].tolist()


@pytest.mark.parametrize("t", [-0.001, 2.5001, math.nan, [0.1, 3.0]])
def test_time_outside_range(data_dir, t):
    right = read_external_loads(_grf_xml(data_dir)).forces[0]
    with pytest.raises(InputError, match=r"outside the data range \[0\.0, 2\.5\] s"):
        right.at(t)


def test_series_are_read_only(data_dir):
    right = read_external_loads(_grf_xml(data_dir)).forces[0]
    with pytest.raises(ValueError):
        right.force[0, 0] = 1.0


def test_lowpass_option_filters_every_channel(data_dir):
    plain = read_external_loads(_grf_xml(data_dir))
    filtered = read_external_loads(_grf_xml(data_dir), lowpass_hz=6.0)
    for a, b in zip(plain.forces, filtered.forces, strict=True):
        for raw, smooth in ((a.force, b.force), (a.point, b.point), (a.torque, b.torque)):
            np.testing.assert_array_equal(smooth, lowpass(a.time, raw, 6.0))
    vy = filtered.forces[0].force[:, 1]
    assert 0.0 < np.abs(vy - plain.forces[0].force[:, 1]).max() < 200.0


# ---------------------------------------------------------------------------------------
# Filter


def _amplitude(t: np.ndarray, y: np.ndarray, f: float) -> float:
    """Amplitude of the f-Hz component by least squares on the middle half (no edges)."""
    mid = slice(len(t) // 4, 3 * len(t) // 4)
    basis = np.column_stack([np.sin(2 * np.pi * f * t[mid]), np.cos(2 * np.pi * f * t[mid])])
    coeff, *_ = np.linalg.lstsq(basis, y[mid], rcond=None)
    return float(np.hypot(*coeff))


def test_lowpass_passes_low_and_attenuates_high_frequencies():
    rate = 600.0
    t = np.arange(0, 4.0, 1 / rate)
    slow = np.sin(2 * np.pi * 1.0 * t)
    fast = np.sin(2 * np.pi * 60.0 * t)
    out = lowpass(t, np.column_stack([slow, fast]), 6.0)
    mid = slice(600, 1800)
    np.testing.assert_allclose(out[mid, 0], slow[mid], atol=2e-3)
    assert np.abs(out[mid, 1]).max() < 1e-3
    # combined -3 dB point exactly at the cutoff (corrected cutoff, two passes)
    at_cutoff = lowpass(t, np.sin(2 * np.pi * 6.0 * t), 6.0)
    assert _amplitude(t, at_cutoff, 6.0) == pytest.approx(1 / math.sqrt(2), abs=2e-3)
    # no phase lag: the filtered sine is in phase with the input
    assert _amplitude(t, at_cutoff - np.sin(2 * np.pi * 6.0 * t) / math.sqrt(2), 6.0) < 2e-3


def test_lowpass_order_sets_roll_off():
    t = np.arange(0, 4.0, 1 / 600.0)
    f = 24.0  # two octaves above the cutoff
    gains = {
        order: _amplitude(t, lowpass(t, np.sin(2 * np.pi * f * t), 6.0, order=order), f)
        for order in (2, 4, 8)
    }
    # |H|^2 = 1/(1 + (f/fc')^(2n)) per pass: higher order, steeper roll-off
    assert gains[2] > gains[4] > gains[8]
    assert gains[4] < 0.01


def test_lowpass_rounded_times_count_as_uniform():
    exact = np.arange(1501) / 600.0
    rounded = np.round(exact, 4)  # how the GRF .mot prints its times
    x = np.sin(2 * np.pi * 2.0 * exact) + 0.1 * np.sin(2 * np.pi * 80.0 * exact)
    np.testing.assert_array_equal(lowpass(rounded, x, 6.0), lowpass(exact, x, 6.0))


def test_lowpass_resamples_non_uniform_times():
    rng = np.random.default_rng(1)
    n = 2401
    uniform = np.arange(n) / 600.0
    t = uniform + rng.uniform(-0.3, 0.3, n) / 600.0  # jitter beyond the uniform tolerance
    t[0], t[-1] = uniform[0], uniform[-1]

    def signal_at(times):
        return np.sin(2 * np.pi * 1.0 * times) + 0.2 * np.sin(2 * np.pi * 40.0 * times)

    out = lowpass(t, signal_at(t), 6.0)
    assert out.shape == t.shape
    inner = (t > 1.0) & (t < 3.0)
    np.testing.assert_allclose(out[inner], np.sin(2 * np.pi * 1.0 * t[inner]), atol=5e-3)
    # same as filtering the uniformly sampled signal, then interpolating to t
    reference = np.interp(t, uniform, lowpass(uniform, signal_at(uniform), 6.0))
    np.testing.assert_allclose(out[inner], reference[inner], atol=5e-3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"cutoff_hz": 300.0}, "Nyquist"),
        ({"cutoff_hz": 0.0}, "must be in"),
        ({"order": 3}, "even integer"),
        ({"t": np.arange(8) / 600.0, "x": np.zeros(8)}, "too few"),
        ({"t": np.array([0.0, 0.1, 0.1] + [0.2 + k for k in range(20)])}, "strictly increasing"),
        ({"x": np.full(23, np.nan)}, "finite"),
        ({"x": np.zeros(5)}, "must be"),
    ],
)
def test_lowpass_errors(kwargs, match):
    arguments = {"t": np.arange(23) / 600.0, "x": np.zeros(23), "cutoff_hz": 6.0} | kwargs
    with pytest.raises(InputError, match=match):
        lowpass(**arguments)


# ---------------------------------------------------------------------------------------
# Small synthetic files and malformed cases

MOT = (
    "grf\nversion=1\nnRows=3\nnColumns=10\ninDegrees=yes\nendheader\n"
    "time\tF_vx\tF_vy\tF_vz\tF_px\tF_py\tF_pz\tT_x\tT_y\tT_z\n"
    "0.0\t1\t2\t3\t0.1\t0.2\t0.3\t7\t8\t9\n"
    "0.5\t2\t4\t6\t0.2\t0.4\t0.6\t8\t9\t10\n"
    "1.0\t3\t6\t9\t0.3\t0.6\t0.9\t9\t10\t11\n"
)


def _force(name="plate", body="calcn_r", force="F_v", point="F_p", torque="T_", extra=""):
    return (
        f'<ExternalForce name="{name}">{extra}<applied_to_body>{body}</applied_to_body>'
        f"<force_identifier>{force}</force_identifier><point_identifier>{point}"
        f"</point_identifier><torque_identifier>{torque}</torque_identifier></ExternalForce>"
    )


def _xml(*forces: str, datafile="grf.mot", tail="") -> str:
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n<OpenSimDocument Version="40000">\n'
        '<ExternalLoads name="L">\n<objects>\n' + "\n".join(forces) + "\n</objects>\n"
        f"<datafile>{datafile}</datafile>{tail}\n</ExternalLoads>\n</OpenSimDocument>\n"
    )


def _write(tmp_path: Path, xml: str, mot: str = MOT) -> Path:
    (tmp_path / "grf.mot").write_text(mot)
    path = tmp_path / "loads.xml"
    path.write_text(xml)
    return path


def test_synthetic_loads_defaults_and_options(tmp_path):
    xml = _xml(
        _force(),
        _force("torque_free", torque="", point="", extra="<appliesForce>false</appliesForce>"),
        tail="<lowpass_cutoff_frequency_for_load_kinematics>6</lowpass_cutoff_frequency_for_"
             "load_kinematics>",
    )
    loads = read_external_loads(_write(tmp_path, xml))
    plate, other = loads.forces
    assert loads.lowpass_cutoff_hz == 6.0
    assert plate.spec.force_expressed_in_body == "ground"  # default when absent
    np.testing.assert_array_equal(plate.torque[2], [9, 10, 11])
    np.testing.assert_array_equal(other.torque, np.zeros((3, 3)))
    np.testing.assert_array_equal(other.point, np.zeros((3, 3)))
    assert other.spec.disabled and loads.enabled() == (plate,)
    np.testing.assert_allclose(plate.at(0.25)[0], [1.5, 3.0, 4.5], rtol=1e-15)
    # datafile override, relative to the current folder / absolute
    (tmp_path / "other.mot").write_text(MOT.replace("\t1\t2\t3\t", "\t5\t2\t3\t"))
    override = read_external_loads(tmp_path / "loads.xml", datafile=tmp_path / "other.mot")
    assert override.forces[0].force[0, 0] == 5.0
    assert override.datafile == tmp_path / "other.mot"
    minus_one = _xml(_force(), tail="<lowpass_cutoff_frequency_for_load_kinematics>-1"
                     "</lowpass_cutoff_frequency_for_load_kinematics>")
    assert read_external_loads(_write(tmp_path, minus_one)).lowpass_cutoff_hz is None


BAD_XML = [
    (
        '<?xml version="1.0"?>\n<!DOCTYPE x [<!ENTITY big "aaaa">]>\n'
        + _xml(_force()).split("\n", 1)[1],
        "loads.xml", 2, "DOCTYPE",
    ),
    (_xml(_force()).replace("</objects>", "</object>"), "loads.xml", 6, "not well-formed XML"),
    (_xml(_force(body="")), "loads.xml", 5, "must not be empty"),
    (_xml(_force().replace("<applied_to_body>calcn_r</applied_to_body>", "")), "loads.xml", 5,
     "<applied_to_body> is required"),
    (_xml(_force(force="F_q")), "grf.mot", 7,
     "identifier 'F_q' needs column(s) F_qx, F_qy, F_qz; columns: F_vx, F_vy"),
    (_xml(_force(), datafile="missing.mot"), "loads.xml", 7, "datafile 'missing.mot' not found"),
    (_xml(_force(), datafile=""), "loads.xml", 7, "<datafile> is required"),
    (_xml(_force(), _force()), "loads.xml", 6, "duplicate ExternalForce name 'plate'"),
    (_xml(_force(extra="<isDisabled>maybe</isDisabled>")), "loads.xml", 5, "expected true/false"),
    (_xml(_force(force="", point="", torque="")), "loads.xml", 5, "names no force"),
    (_xml(), "loads.xml", 3, "holds no <ExternalForce>"),
    ('<OpenSimDocument Version="1">\n<Model/>\n</OpenSimDocument>', "loads.xml", 1,
     "expected a <ExternalLoads>"),
    (_xml(_force(), tail="<lowpass_cutoff_frequency_for_load_kinematics>six</lowpass_cutoff_"
          "frequency_for_load_kinematics>"), "loads.xml", 7, "expected numeric"),
    (_xml(_force()).replace("calcn_r", "&ext;"), "loads.xml", 5, "undefined entity"),
]


@pytest.mark.parametrize(("xml", "file", "line", "reason"), BAD_XML)
def test_malformed_loads(tmp_path, xml, file, line, reason):
    path = _write(tmp_path, xml)
    with pytest.raises(FileFormatError) as info:
        read_external_loads(path)
    error = info.value
    assert reason in error.reason
    assert Path(error.path).name == file
    assert error.line == line


@pytest.mark.parametrize(
    ("mot", "line", "column", "reason"),
    [
        (MOT.replace("0.5\t2", "0.0\t2"), 9, None, "strictly increasing"),
        (MOT.replace("1.0\t3", "0.5\t3"), 10, None, "strictly increasing"),
        (MOT.replace("\t4\t6\t", "\t4\tnan\t"), 9, 4, "column 'F_vz' has the non-finite"),
        (MOT.replace("\t4\t6\t", "\t4\tinf\t"), 9, 4, "is not finite"),
        (MOT.replace("\t4\t6\t", "\t4\t1e300\t"), 9, 4, "the implausible value 1e+300"),
        (MOT.replace("1.0\t3", "0.3\t3"), 10, 1, "before the previous"),
        (MOT.replace("nRows=3", "nRows=4"), 3, None, "nRows=4"),
    ],
)
def test_malformed_load_data(tmp_path, mot, line, column, reason):
    path = _write(tmp_path, _xml(_force()), mot)
    with pytest.raises(FileFormatError) as info:
        read_external_loads(path)
    assert reason in info.value.reason
    assert Path(info.value.path).name == "grf.mot"
    assert (info.value.line, info.value.column) == (line, column)
