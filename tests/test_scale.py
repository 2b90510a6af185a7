"""tsmc scale against OpenSim's ScaleTool: the shipped gait2354 results and OpenSim 4.6
run here on copies of the setup, plus the setup reader and the inertia scaling."""

from __future__ import annotations

import json
import shutil
import xml.etree.ElementTree as ET
from dataclasses import replace

import mujoco
import numpy as np
import pytest
from tsmc.cli.main import main

from tsmc.errors import FileFormatError
from tsmc.io.scale_setup import read_scale_setup
from tsmc.io.storage import read_storage
from tsmc.model.coupling import qpos_from_coordinates
from tsmc.model.loading import load_model_any
from tsmc.osim.scale_model import scale_inertia
from tsmc.pipelines.ik import IkConfig, run_ik
from tsmc.pipelines.scale import run_scale, static_markers

_TORSO_MARKERS = ("Top.Head", "Sternum", "R.Acromium", "L.Acromium")
_SETUP_FILES = ("subject01_Setup_Scale.xml", "gait2354_simbody.osim",
                "gait2354_Scale_MarkerSet.xml", "subject01_static.trc")


def _box_inertia(mass, a, b, c):
    return np.array([mass * (b * b + c * c) / 12, mass * (a * a + c * c) / 12,
                     mass * (a * a + b * b) / 12, 0.0, 0.0, 0.0])


def test_stretched_inertia_is_that_of_the_stretched_box():
    """A box a x b x c of mass m scaled by s has the inertia of the box sa x sb x sc of
    mass m sx sy sz (the second-moment formula against the box formula)."""
    dims, s = np.array([0.3, 0.1, 0.2]), np.array([1.2, 0.9, 1.05])
    body = ET.fromstring(f"<Body><mass>2.0</mass><inertia>"
                         f"{' '.join(map(str, _box_inertia(2.0, *dims)))}</inertia></Body>")
    scale_inertia(body, float(np.prod(s)), s)
    mass = float(body.findtext("mass"))
    assert mass == pytest.approx(2.0 * np.prod(s))
    got = np.array(body.findtext("inertia").split(), dtype=float)
    assert np.allclose(got, _box_inertia(mass, *(dims * s)), rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize(("old", "new", "match"), [
    ("measurements manualScale", "measurements bogus", "unknown step 'bogus'"),
    ("<markers> R.ASIS L.ASIS </markers>", "<markers> R.ASIS </markers>", "two marker"),
    ("<axes> X Y Z </axes>", "<axes> X W </axes>", "axes must be among"),
])
def test_setup_errors(data_dir, tmp_path, old, new, match):
    text = (data_dir / "gait2354" / "subject01_Setup_Scale.xml").read_text()
    assert old in text
    bad = tmp_path / "setup.xml"
    bad.write_text(text.replace(old, new, 1))
    with pytest.raises(FileFormatError, match=match):
        read_scale_setup(bad)
    assert main(["scale", "--setup", str(bad), "-o", str(tmp_path / "o"), "--quiet"]) == 2
    assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def scaled(data_dir, tmp_path_factory):
    """tsmc scale's outputs and OpenSim 4.6's ScaleTool outputs on a copy of the setup."""
    out = tmp_path_factory.mktemp("scale")
    setup = data_dir / "gait2354" / "subject01_Setup_Scale.xml"
    assert main(["scale", "--setup", str(setup), "-o", str(out / "tsmc"), "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def opensim_scaled(data_dir, scaled, opensim):
    folder = scaled / "opensim"
    folder.mkdir()
    for name in _SETUP_FILES:
        shutil.copy(data_dir / "gait2354" / name, folder)
    assert opensim.ScaleTool(str(folder / "subject01_Setup_Scale.xml")).run()
    return folder


def _markers(path):
    return {m.get("name"): np.array(m.findtext("location").split(), dtype=float)
            for m in ET.parse(path).getroot().iter("Marker")}


def test_scale_factors_and_masses_match_opensim(scaled, data_dir):
    """Every body's factors within 0.5 % and mass within 0.1 % of OpenSim's shipped
    results; muscle fibre lengths within 2 % (path lengths of the converted model's
    tendons, whose conditional and moving points are approximated), most of them exact."""
    reference = data_dir / "gait2354" / "reference" / "Scale"
    ours = {s.findtext("segment").strip(): np.array(s.findtext("scales").split(), dtype=float)
            for s in ET.parse(scaled / "tsmc" / "subject01_scaleSet_applied.xml").iter("Scale")}
    want = ET.parse(reference / "subject01_scaleSet_applied.xml").getroot()
    for scale in want.iter("Scale"):
        body = scale.findtext("segment").strip()
        factors = np.array(scale.findtext("scales").split(), dtype=float)
        assert np.all(np.abs(ours[body] / factors - 1.0) <= 0.005), body
    got_model = ET.parse(scaled / "tsmc" / "subject01_scaledOnly.osim").getroot()
    ref_model = ET.parse(reference / "subject01_scaledOnly.osim").getroot()
    masses = {b.get("name"): float(b.findtext("mass")) for b in got_model.iter("Body")}
    total = 0.0
    for body in ref_model.iter("Body"):
        assert masses[body.get("name")] == pytest.approx(float(body.findtext("mass")),
                                                          rel=1e-3)
        total += masses[body.get("name")]
    assert total == pytest.approx(72.6, rel=1e-9)  # the setup's subject mass
    fibres = {m.get("name"): float(m.findtext("optimal_fiber_length"))
              for m in got_model.iter() if m.find("optimal_fiber_length") is not None}
    ratios = np.array([fibres[m.get("name")] / float(m.findtext("optimal_fiber_length"))
                       for m in ref_model.iter() if m.find("optimal_fiber_length") is not None])
    assert ratios.size == 54
    assert np.all(np.abs(ratios - 1.0) <= 0.02) and np.median(np.abs(ratios - 1.0)) < 1e-9
    def frames(model):
        return {(joint.get("name"), f.get("name")): np.array(
                    f.findtext("translation").split(), dtype=float)
                for joint in model.iter("CustomJoint") for f in joint.iter("PhysicalOffsetFrame")}

    want_frames, got_frames = frames(ref_model), frames(got_model)
    assert len(want_frames) == 24 and set(got_frames) == set(want_frames)
    for key, translation in want_frames.items():  # 0.05 mm: factors agree to 1.3e-4
        assert np.abs(got_frames[key] - translation).max() <= 5e-5, key


def _ik_cost(model, setup, frame, coordinates):
    """The marker placer's IK objective at ``coordinates`` (rad, m) on ``model``."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_from_coordinates(model, coordinates)
    mujoco.mj_kinematics(model, data)
    weights = {t.name: t.weight for t in setup.marker_tasks if t.apply}
    cost = sum(t.weight * coordinates.get(t.name, 0.0) ** 2 for t in setup.coordinate_tasks)
    for k, name in enumerate(frame.labels):
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, name)
        if site >= 0 and name in weights and np.isfinite(frame.positions[0, k]).all():
            cost += weights[name] * np.sum((data.site_xpos[site] - frame.positions[0, k]) ** 2)
    return cost


def test_placed_markers_match_opensim(scaled, opensim_scaled, data_dir):
    """Placed markers within 2 mm of OpenSim 4.6's; the four torso markers, which only
    the three lumbar angles place (weight 1 against 1000 for the pelvis and legs, a flat
    optimum), within 12 mm, and our static pose is at least as good an optimum of the
    placer's objective as OpenSim's."""
    ours = _markers(scaled / "tsmc" / "subject01_simbody.osim")
    theirs = _markers(opensim_scaled / "subject01_simbody.osim")
    assert set(ours) == set(theirs) and len(ours) == 39
    for name, location in theirs.items():
        bound = 0.012 if name in _TORSO_MARKERS else 0.002
        assert np.linalg.norm(ours[name] - location) <= bound, name
    setup = read_scale_setup(data_dir / "gait2354" / "subject01_Setup_Scale.xml")
    run = run_scale(setup.source)
    model = load_model_any(scaled / "tsmc" / "subject01_scaledOnly.osim")
    frame = static_markers(setup)
    pose, _ = read_storage(opensim_scaled / "subject01_static_output.mot", to_radians=False)
    theirs_q = {k.split("/")[3]: float(v) for k, v in pose.iloc[0].items()
                if k.endswith("/value")}
    ours_q = {k: float(v) for k, v in run.static_pose.iloc[0].items()}
    assert _ik_cost(model, setup, frame, ours_q) <= _ik_cost(model, setup, frame, theirs_q)


def test_walk1_ik_with_our_model_matches_opensims(scaled, opensim_scaled, data_dir):
    """IK marker RMS on walk1 (setup window, opt) with our scaled and placed model within
    0.5 mm of that with OpenSim 4.6's, and not worse than the shipped model's by more."""
    gait = data_dir / "gait2354"
    config = IkConfig(method="opt")

    def rms(model):
        run = run_ik(model, gait / "subject01_walk1.trc", setup=gait / "subject01_Setup_IK.xml",
                     config=config)
        return float(np.mean(run.errors.rms))

    ours = rms(scaled / "tsmc" / "subject01_simbody.xml")
    assert abs(ours - rms(opensim_scaled / "subject01_simbody.osim")) <= 5e-4
    assert ours <= rms(gait / "subject01_simbody.osim") + 5e-4


def test_outputs_load_in_opensim(scaled, opensim):
    summary = json.loads((scaled / "tsmc" / "subject01_summary.json").read_text())
    assert summary["markers_placed"] == 39 and summary["mass_kg"] == pytest.approx(72.6)
    for name in ("subject01_scaledOnly.osim", "subject01_simbody.osim"):
        model = opensim.Model(str(scaled / "tsmc" / name))
        state = model.initSystem()
        assert model.getTotalMass(state) == pytest.approx(72.6)
        assert model.getMarkerSet().getSize() == 39
    storage = opensim.Storage(str(scaled / "tsmc" / "subject01_static_output.mot"))
    assert storage.getSize() == 1 and storage.getColumnLabels().getSize() == 24


def _trc_spread_mm(path, t0, t1):
    """Largest per-axis range [mm] of each marker over ``[t0, t1]``, read from the
    text with numpy alone (the file is in mm)."""
    lines = path.read_text().splitlines()
    names = [n for n in lines[3].split("\t")[2:] if n.strip()]
    rows = np.array([[float(v) for v in line.split("\t")[:2 + 3 * len(names)]]
                     for line in lines[5:] if line.strip()])
    window = rows[(rows[:, 1] >= t0 - 1e-9) & (rows[:, 1] <= t1 + 1e-9), 2:]
    spread = (window.max(axis=0) - window.min(axis=0)).reshape(len(names), 3).max(axis=1)
    return dict(zip(names, spread, strict=True))


def test_max_marker_movement_notes_the_moving_markers(data_dir):
    """``max_marker_movement`` is OpenSim's averaging check: a note for each marker whose
    x, y or z range over the averaged frames exceeds it (trial units, mm here), the
    average itself unchanged."""
    setup = replace(read_scale_setup(data_dir / "gait2354" / "subject01_Setup_Scale.xml"),
                    placer_time_range=(1.0, 2.0))
    spread = _trc_spread_mm(data_dir / "gait2354" / "subject01_static.trc", 1.0, 2.0)
    ordered = sorted(spread.values())  # a limit halfway between two markers' ranges
    limit = float(ordered[len(ordered) // 2] + ordered[len(ordered) // 2 + 1]) / 2
    notes: list[str] = []
    frame = static_markers(replace(setup, max_marker_movement=limit), notes)
    noted = {note.split()[3] for note in notes}
    assert noted == {name for name, value in spread.items() if value > limit}
    assert 0 < len(noted) < len(spread)
    plain = static_markers(setup, [])
    assert np.array_equal(frame.positions, plain.positions, equal_nan=True)


def test_placer_moves_markers_fully_and_drops_unrecorded_ones(data_dir, tmp_path, opensim):
    """A tiny ``max_marker_movement`` does not limit how far markers move, and a model
    marker the static trial lacks is left out of the placed model (kept in the scaled
    one), as OpenSim 4.6's ScaleTool does on the same copy."""
    for name in _SETUP_FILES:
        shutil.copy(data_dir / "gait2354" / name, tmp_path)
    marker_set = tmp_path / "gait2354_Scale_MarkerSet.xml"
    tree = ET.parse(marker_set)
    objects = next(tree.getroot().iter("objects"))
    extra = ET.fromstring(ET.tostring(objects.find("Marker")))
    extra.set("name", "Unrecorded")
    objects.append(extra)
    tree.write(marker_set)
    setup_path = tmp_path / "subject01_Setup_Scale.xml"
    text = setup_path.read_text()
    old = "<max_marker_movement>      -1.00000000 </max_marker_movement>"
    assert old in text
    setup_path.write_text(text.replace(old, "<max_marker_movement> 0.001 </max_marker_movement>"))
    run = run_scale(setup_path)
    assert max(run.moved.values()) > 0.05  # the old reading capped every move at 1 mm
    ours = {m.get("name"): np.array(m.findtext("location").split(), dtype=float)
            for m in ET.fromstring(run.placed_osim).iter("Marker")}
    assert "Unrecorded" in {m.get("name") for m in ET.fromstring(run.scaled_osim).iter("Marker")}
    assert any("Unrecorded" in note for note in run.notes)
    assert opensim.ScaleTool(str(setup_path)).run()
    theirs = _markers(tmp_path / "subject01_simbody.osim")
    assert "Unrecorded" in _markers(tmp_path / "subject01_scaledOnly.osim")
    assert set(ours) == set(theirs) and "Unrecorded" not in ours
    for name, location in theirs.items():
        bound = 0.012 if name in _TORSO_MARKERS else 0.002
        assert np.linalg.norm(ours[name] - location) <= bound, name


def test_without_marker_set_file_the_models_own_markers_are_used(scaled, data_dir, tmp_path,
                                                                  opensim):
    """A setup whose generic model already carries the markers (no marker set file)
    scales and places as the original setup does (OpenSim 4.6 gives both the same)."""
    for name in _SETUP_FILES:
        shutil.copy(data_dir / "gait2354" / name, tmp_path)
    model = opensim.Model(str(tmp_path / "gait2354_simbody.osim"))
    model.updateMarkerSet(opensim.MarkerSet(str(tmp_path / "gait2354_Scale_MarkerSet.xml")))
    model.printToXML(str(tmp_path / "generic_with_markers.osim"))
    setup = tmp_path / "subject01_Setup_Scale.xml"
    text = setup.read_text()
    for old, new in (("<model_file> gait2354_simbody.osim </model_file>",
                      "<model_file> generic_with_markers.osim </model_file>"),
                     ("<marker_set_file> gait2354_Scale_MarkerSet.xml </marker_set_file>",
                      "<marker_set_file> Unassigned </marker_set_file>")):
        assert old in text
        text = text.replace(old, new)
    setup.write_text(text)
    run = run_scale(setup)
    ours = {m.get("name"): np.array(m.findtext("location").split(), dtype=float)
            for m in ET.fromstring(run.placed_osim).iter("Marker")}
    want = _markers(scaled / "tsmc" / "subject01_simbody.osim")
    assert set(ours) == set(want) and len(ours) == 39
    for name, location in want.items():  # same inputs, same solver: 1 µm
        assert np.linalg.norm(ours[name] - location) <= 1e-6, name
