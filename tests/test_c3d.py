"""C3D import: walking2.c3d against OpenSim's reading of it, synthetic plates of types 2,
3 and 4 against loads applied at known points, and every malformed case."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from tsmc.cli.main import main

from tsmc.errors import FileFormatError, InputError
from tsmc.io.c3d import parse_rotation, read_c3d, read_c3d_markers
from tsmc.io.loads import ExternalForceSpec, read_external_loads, write_external_loads
from tsmc.io.trc import read_trc

ezc3d = pytest.importorskip("ezc3d", reason="ezc3d (the tsmc[c3d] extra) is not installed")

# Plate corners (mm, lab) whose plate frame is x_plate = -y_lab, y_plate = +x_lab, z up.
_CORNERS = np.array([[300, 0, 0], [300, 500, 0], [0, 500, 0], [0, 0, 0]], float)
_R_LAB_PLATE = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
_CENTRE_MM = _CORNERS.mean(axis=0)
_KISTLER = (120.0, 200.0, -40.0)  # a, b, az0 [mm]


def _std(path) -> pd.DataFrame:
    return pd.read_csv(path, sep=r"\s+", skiprows=5)


@pytest.fixture(scope="module")
def walking2(data_dir):
    return data_dir / "c3d" / "walking2.c3d"


def test_walking2_markers_match_opensim(walking2, data_dir):
    """Every marker value within 0.01 mm of OpenSim's TRC beyond the TRC's own rounding
    (it prints 5 significant digits: half a unit of the last one), gaps where it has NaN."""
    ours = read_c3d(walking2).markers
    ref = read_trc(data_dir / "c3d" / "std_walking2_markers.trc", to_metres=False)
    assert ours.units == ref.units == "mm" and ours.labels == ref.labels
    rows = np.rint(ref.time * ours.header.data_rate).astype(int)
    got, want = ours.positions[rows], ref.positions
    assert np.array_equal(np.isnan(got), np.isnan(want)) and np.isnan(want).any()
    finite = np.isfinite(want)
    half_digit = 0.5 * 10.0 ** (np.floor(np.log10(np.abs(want[finite]) + 1e-300)) - 4)
    assert np.all(np.abs(got[finite] - want[finite]) <= half_digit + 0.01)


@pytest.mark.parametrize("kind", ["origin", "cop"])
def test_walking2_plates_match_opensim(walking2, data_dir, kind):
    """Forces within 0.01 N; origin: points and moments; cop: COP within 0.1 mm and the
    free moment within 1 N mm where the vertical force exceeds 20 N."""
    trial = read_c3d(walking2)
    name = "std_walking2_grfs.sto" if kind == "origin" else "std_cop_walking2_grfs.sto"
    ref = _std(data_dir / "c3d" / name)
    rows = np.rint(ref["time"].to_numpy() * 2000.0).astype(int)
    assert len(trial.plates) == 2
    for wrench in trial.plates:
        n = wrench.plate.number

        def col(q, n=n):
            return ref[[f"{q}{n}_{i}" for i in (1, 2, 3)]].to_numpy()

        assert np.abs(wrench.force[rows] - col("f")).max() <= 0.01
        if kind == "origin":
            assert np.abs(wrench.plate.centre * 1e3 - col("p")).max() <= 1e-3
            assert np.abs(wrench.moment[rows] * 1e3 - col("m")).max() <= 1.0
        else:
            loaded = col("f")[:, 2] > 20.0
            assert loaded.sum() >= 5
            assert np.abs(wrench.cop[rows] * 1e3 - col("p"))[loaded].max() <= 0.1
            assert np.abs(wrench.free_moment[rows] * 1e3 - col("m"))[loaded].max() <= 1.0


def _load_channels(kind: int, force, cop, torque, calibration=None):
    """Analog channels (C, S) of a plate loaded by ``force`` (S, 3) [N] at ``cop`` (S, 2)
    [mm] on the surface with free torque ``torque`` (S,) [N mm], all in plate axes, from
    the moments of point forces (not from the reader's formulas)."""
    s = force.shape[0]
    p = np.column_stack([cop, np.zeros(s)])
    moment_centre = np.cross(p, force) + np.column_stack([np.zeros((s, 2)), torque])
    if kind in (2, 4):
        d = np.array([0.0, 0.0, -40.0])  # sensor -> surface centre (ORIGIN = (0, 0, 40))
        moment_sensor = moment_centre + np.cross(d, force)  # about the sensor origin
        channels = np.hstack([force, moment_sensor]).T
        return channels if kind == 2 else np.linalg.solve(calibration, channels)
    a, b, az0 = _KISTLER
    sensors = np.array([[a, b], [-a, b], [-a, -b], [a, -b]])
    rows = []  # wrench about the surface centre of unit channel values
    for k in range(8):
        f, r = np.zeros(3), np.zeros(3)
        if k < 2:
            f[0], r[:] = 1.0, (0.0, b if k == 0 else -b, -az0)
        elif k < 4:
            f[1], r[:] = 1.0, (a if k == 2 else -a, 0.0, -az0)
        else:
            f[2], r[:2], r[2] = 1.0, sensors[k - 4], -az0
        rows.append(np.concatenate([f, np.cross(r, f)]))
    A = np.array(rows).T  # (6, 8)
    return np.linalg.lstsq(A, np.hstack([force, moment_centre]).T, rcond=None)[0]


def _write_c3d(path, *, kind=2, analog=None, plates=True, calibration=None, n=10):
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [100]
    c["parameters"]["POINT"]["LABELS"]["value"] = ("A", "B")
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    points = np.ones((4, 2, n))
    points[:3] = np.arange(6 * n, dtype=float).reshape(3, 2, n)
    c["data"]["points"] = points
    channels = 8 if kind == 3 else 6
    if analog is None:
        analog = np.zeros((channels, 10 * n))
    c["parameters"]["ANALOG"]["RATE"]["value"] = [1000]
    c["parameters"]["ANALOG"]["LABELS"]["value"] = tuple(f"c{i}" for i in range(channels))
    c["data"]["analogs"] = analog[None]
    if plates:
        c.add_parameter("FORCE_PLATFORM", "USED", [1])
        c.add_parameter("FORCE_PLATFORM", "TYPE", [kind])
        c.add_parameter("FORCE_PLATFORM", "CORNERS", _CORNERS.T[:, :, None])
        origin = _KISTLER if kind == 3 else (0.0, 0.0, 40.0)
        c.add_parameter("FORCE_PLATFORM", "ORIGIN", np.array(origin)[:, None])
        c.add_parameter("FORCE_PLATFORM", "CHANNEL",
                        np.arange(1, channels + 1, dtype=float)[:, None])
        if calibration is not None:
            c.add_parameter("FORCE_PLATFORM", "CAL_MATRIX", calibration[:, :, None])
    c.write(str(path))
    return path


@pytest.mark.parametrize("kind", [2, 3, 4])
def test_plate_types_recover_a_known_load(tmp_path, kind):
    """Force, COP and free moment of random loads come back in the lab frame (plate axes
    rotated by the corners); below the threshold the COP is the plate centre. C3D stores
    analog values as float32 (relative error 6e-8): on moments up to 2e5 N mm that is
    0.01 N mm, hence the tolerances."""
    rng = np.random.default_rng(kind)
    s = 100
    force = np.column_stack([rng.uniform(-80, 80, (s, 2)), rng.uniform(30, 900, s)])
    force[:7, 2] = rng.uniform(0, 19, 7)  # unloaded samples
    cop = rng.uniform(-140, 140, (s, 2))
    torque = rng.uniform(-3e3, 3e3, s)
    calibration = np.eye(6) + 0.1 * rng.normal(size=(6, 6)) if kind == 4 else None
    analog = _load_channels(kind, force, cop, torque, calibration)
    path = _write_c3d(tmp_path / f"t{kind}.c3d", kind=kind, analog=analog,
                      calibration=calibration)
    wrench = read_c3d(path, cop_threshold=20.0).plates[0]
    assert wrench.plate.type == kind and not np.isnan(wrench.force).any()
    assert np.allclose(wrench.force, force @ _R_LAB_PLATE.T, atol=1e-3)
    loaded = force[:, 2] >= 20.0
    assert np.array_equal(wrench.loaded, loaded)
    cop_lab = np.column_stack([cop, np.zeros(s)]) @ _R_LAB_PLATE.T + _CENTRE_MM
    assert np.allclose(wrench.cop[loaded] * 1e3, cop_lab[loaded], atol=1e-2)
    assert np.allclose(wrench.cop[~loaded] * 1e3, _CENTRE_MM, atol=1e-9)
    assert np.allclose(wrench.free_moment[loaded, 2] * 1e3, torque[loaded], atol=0.5)
    assert np.allclose(wrench.free_moment[:, :2], 0.0, atol=1e-9)
    assert np.allclose(wrench.free_moment[~loaded], 0.0)


def test_parse_rotation():
    R = parse_rotation("x:-90")
    assert np.array_equal(R @ [0.0, 0.0, 1.0], [0.0, 1.0, 0.0])  # Z-up -> Y-up, exact
    both = parse_rotation("x:-90,y:30")
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    assert np.allclose(both, np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ R)
    assert np.array_equal(parse_rotation(None), np.eye(3))
    for bad in ("q:90", "x:abc", "x"):
        with pytest.raises(InputError, match="axis:degrees"):
            parse_rotation(bad)


def test_cli_outputs_read_by_tsmc_and_opensim(walking2, tmp_path, opensim):
    """The TRC keeps the gaps as NaN; the GRF and ExternalLoads load in tsmc and OpenSim,
    rotated to Y-up with the vertical force upward."""
    out = tmp_path / "out"
    assert main(["c3d", str(walking2), "--rotate", "x:-90", "-o", str(out), "--quiet"]) == 0
    markers = read_trc(out / "walking2.trc")
    raw = read_c3d_markers(walking2, rotation=parse_rotation("x:-90"))
    assert np.array_equal(np.isnan(markers.positions), np.isnan(raw.positions))
    assert np.nanmax(np.abs(markers.positions - raw.positions)) < 1e-12
    assert "\t0\t0\t0\t" not in (out / "walking2.trc").read_text()
    loads = read_external_loads(out / "walking2_grf.xml")
    assert [f.spec.applied_to_body for f in loads.forces] == ["calcn_r", "calcn_l"]
    assert loads.forces[0].force[:, 1].max() > 700.0  # vertical is Y, upward
    unloaded = loads.forces[0].force[:, 1] == 0.0
    assert unloaded.any() and np.all(loads.forces[0].torque[unloaded] == 0.0)
    external = opensim.ExternalLoads(str(out / "walking2_grf.xml"), True)
    assert external.getSize() == 2 and external.get(1).get_applied_to_body() == "calcn_l"
    storage = opensim.Storage(str(out / "walking2_grf.mot"))
    assert storage.getSize() == loads.forces[0].time.size
    assert opensim.TimeSeriesTableVec3(str(out / "walking2.trc")).getNumColumns() == 44


def test_c3d_bad_input(walking2, tmp_path):
    truncated = tmp_path / "cut.c3d"
    truncated.write_bytes(walking2.read_bytes()[:700_000])
    with pytest.raises(FileFormatError, match="truncated"):
        read_c3d(truncated)
    tiny = tmp_path / "tiny.c3d"
    tiny.write_bytes(walking2.read_bytes()[:1000])
    with pytest.raises(FileFormatError, match="truncated"):
        read_c3d(tiny)
    text = tmp_path / "text.c3d"
    text.write_text("not a c3d\n" * 100)
    with pytest.raises(FileFormatError, match="not a C3D"):
        read_c3d(text)
    with pytest.raises(FileFormatError, match="type 5; supported types: 2, 3, 4"):
        read_c3d(_write_c3d(tmp_path / "t5.c3d", kind=5))
    with pytest.raises(FileFormatError, match="CAL_MATRIX"):
        read_c3d(_write_c3d(tmp_path / "t4.c3d", kind=4))
    no_plates = _write_c3d(tmp_path / "none.c3d", plates=False)
    assert read_c3d(no_plates).plates == ()
    with pytest.raises(InputError, match="no force plate"):
        read_c3d(no_plates, require_plates=True)
    for path, needle in ((truncated, "truncated"), (no_plates, "no force plate")):
        code = main(["c3d", str(path), "-o", str(tmp_path / "o"), "--quiet"])
        assert code == 2
        assert not (tmp_path / "o").exists(), needle


def test_ik_takes_a_c3d(walking2, tmp_path):
    """``tsmc ik`` on the C3D (rotated to Y-up) fits a rigid body carrying the four pelvis
    markers as measured at 2.4 s: the fitted markers are where the C3D puts them."""
    markers = read_c3d_markers(walking2, rotation=parse_rotation("x:-90"))
    row = 600  # 2.4 s, all four markers present
    names = ("RASI", "LASI", "RPSI", "LPSI")
    points = np.array([markers.marker(n)[row] for n in names])
    assert np.isfinite(points).all()
    local = points - points.mean(axis=0)
    sites = "".join(f'<site name="{n}" pos="{x:.9f} {y:.9f} {z:.9f}"/>'
                    for n, (x, y, z) in zip(names, local, strict=True))
    model = tmp_path / "pelvis.xml"
    joints = "".join(f'<joint name="{kind}{axis}" type="{kind}" axis="{v}" range="-9 9"/>'
                     for kind in ("slide", "hinge")
                     for axis, v in zip("xyz", ("1 0 0", "0 1 0", "0 0 1"), strict=True))
    model.write_text(f'<mujoco><worldbody><body name="pelvis">{joints}'
                     f'<geom size="0.1" mass="1"/>{sites}</body></worldbody></mujoco>')
    out = tmp_path / "ik"
    t = row / markers.header.data_rate
    assert main(["ik", str(walking2), "--model", str(model), "--method", "opt",
                 "--rotate", "x:-90", "--t0", str(t), "--t1", str(t + 0.008),
                 "--filter", "none", "-o", str(out), "--quiet"]) == 0
    errors = pd.read_csv(out / "walking2_marker_errors.sto", sep="\t", skiprows=6)
    assert errors.shape[0] == 3
    assert errors.iloc[0, 1:].abs().max() < 1e-4  # metres; the rigid fit is exact here


def test_external_loads_writer_refuses_duplicate_or_no_forces(tmp_path):
    spec = ExternalForceSpec("plate1", "calcn_r", "ground", "ground", "ground_force_v",
                             "ground_force_p", "ground_torque_", "Unassigned", False)
    for specs in ((), (spec, spec)):
        with pytest.raises(InputError, match="unique names"):
            write_external_loads(tmp_path / "loads.xml", specs, datafile="grf.mot")
    assert not (tmp_path / "loads.xml").exists()
