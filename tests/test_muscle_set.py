""":class:`~tsmc.muscles.muscle_set.MuscleSet` through the real path: ``.osim`` →
``tsmc.load_model`` (the converter writes the custom numerics ``tsmc_muscle_<name>``) →
``MuscleSet.from_mjmodel``, against OpenSim 4.6's own muscle outputs (the ``MUSCLE_*``
oracle of ``../shared/data/oracle``); the records through an MJCF file written and read
back by MuJoCo; corrupted records; and a set mixing two OpenSim classes against each class
evaluated alone.

Measured (OpenSim 4.6 oracle, 200 samples): gait2354's 54 Thelen2003 muscles equal
OpenSim's equilibrium tendon force and fibre length exactly (99th percentile and maximum
0), and their off-equilibrium l̇_m to 1.1e-11 vmax·l0; gait10dof18musc's 18 Millard2012
muscles to 7e-13 F0, 9e-14 l0 and 6e-12 vmax·l0. Every gate below is 1e-3 for >= 99 % of
the (sample, muscle) pairs (the issue's bounds): the one sample OpenSim could not
equilibrate on gait2354 (NaN there) is 0.5 % of the pairs.
"""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from dataclasses import fields

import mujoco
import numpy as np
import pytest

import tsmc
from tsmc.errors import InputError
from tsmc.model.keys import MUSCLE_PREFIX
from tsmc.muscles.muscle_set import MUSCLE_MODELS, MuscleSet
from tsmc.muscles.state import FiberState
from tsmc.osim.document import read_document
from tsmc.osim.muscles import muscle_properties

CASES = {
    "thelen": ("gait2354/subject01_simbody_adjusted.osim",
               "oracle/MUSCLE_gait2354_subject01_simbody_adjusted.npz", 54,
               "Thelen2003Muscle"),
    "millard": ("gait10dof18musc/subject01.osim",
                "oracle/MUSCLE_gait10dof18musc_subject01.npz", 18,
                "Millard2012EquilibriumMuscle"),
}
GATE = 1e-3
"""Bound on each normalised error (the issue's gate)."""
SHARE = 0.99
"""Share of (sample, muscle) pairs that must be within :data:`GATE`."""
ACTIVATION_RTOL = 1e-6
"""Relative bound on the activation derivative (first-order dynamics: closed form)."""


def _within(error: np.ndarray, bound: float) -> float:
    """Share of the pairs within ``bound``; a NaN counts as outside."""
    return float(np.mean(np.where(np.isfinite(error), error, np.inf) <= bound))


@pytest.fixture(scope="module", params=list(CASES))
def case(request, data_dir):
    model_file, oracle_file, count, cls = CASES[request.param]
    if not (data_dir / oracle_file).is_file():
        pytest.skip(f"OpenSim muscle oracle not found at {data_dir / oracle_file}")
    model = tsmc.load_model(data_dir / model_file)
    return (request.param, data_dir / model_file, model, MuscleSet.from_mjmodel(model),
            dict(np.load(data_dir / oracle_file)), count, cls)


def _forceset_muscles(path) -> list[str]:
    """The muscles of the ``.osim`` ForceSet in file order, read with plain ElementTree."""
    force_set = ET.parse(path).getroot().find("Model/ForceSet/objects")
    return [e.get("name") for e in force_set if e.tag.endswith("Muscle")]


def test_records_give_every_muscle_in_forceset_order(case, data_dir):
    name, path, model, muscles, oracle, count, cls = case
    oracle_json = (data_dir / CASES[name][1]).with_suffix(".json")
    assert muscles.m == count
    assert muscles.names == tuple(_forceset_muscles(path))
    assert muscles.names == tuple(str(n) for n in oracle["muscle_names"])
    assert set(muscles.types) == {cls}
    numerics = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_NUMERIC, i)
                for i in range(model.nnumeric)]
    assert [n for n in numerics if n.startswith(MUSCLE_PREFIX)] == [
        MUSCLE_PREFIX + n for n in muscles.names]
    # every record pulls on a muscle actuator of its name
    actuators = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i)
                 for i in range(model.nu)}
    assert set(muscles.names) <= actuators
    # the common parameters are OpenSim's (the oracle's sidecar lists them)
    listed = json.loads(oracle_json.read_text())["muscles"]
    assert [m["name"] for m in listed] == list(muscles.names)
    assert [m["type"] for m in listed] == list(muscles.types)
    for key in ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length",
                "pennation_angle_at_optimal", "max_contraction_velocity"):
        np.testing.assert_allclose(muscles.parameter(key), [m[key] for m in listed],
                                   rtol=1e-15, err_msg=key)
    np.testing.assert_array_equal(muscles.parameter("compliant"),
                                  [not m["ignore_tendon_compliance"] for m in listed])


def test_from_model_of_the_osim_path_equals_from_mjmodel(case):
    _, path, _, muscles, _, _, _ = case
    again = MuscleSet.from_model(path)
    assert again.names == muscles.names and again.types == muscles.types
    for (c1, r1), (c2, r2) in zip(again.rows(), muscles.rows(), strict=True):
        assert c1 == c2
        np.testing.assert_array_equal(r1, r2)


def test_equilibrium_matches_opensim(case):
    name, _, _, muscles, d, _, _ = case
    eq = muscles.equilibrium(d["mt_length"], d["mt_speed"], d["activation"])
    assert eq.tendon_force.shape == d["tendon_force"].shape
    F0 = muscles.parameter("max_isometric_force")  # noqa: N806
    l0 = muscles.parameter("optimal_fiber_length")
    force = np.abs(eq.tendon_force - d["tendon_force"]) / F0
    length = np.abs(eq.fiber_length - d["fiber_length"]) / l0
    print(f"{name}: |dF_T|/F0 p99 {np.nanpercentile(force, 99):.1e}, "
          f"|dl_m|/l0 p99 {np.nanpercentile(length, 99):.1e}")
    assert _within(force, GATE) >= SHARE
    assert _within(length, GATE) >= SHARE
    # where OpenSim has an equilibrium, so do we
    assert np.all(np.isfinite(eq.tendon_force[np.isfinite(d["tendon_force"])]))


@pytest.mark.parametrize("scale", ["0.97", "1.03"])
def test_fiber_length_derivative_off_equilibrium_matches_opensim(case, scale):
    name, _, _, muscles, d, _, _ = case
    fiber = d["fiber_length"] * float(scale)
    out = muscles.derivatives(d["mt_length"], d["mt_speed"], d["activation"],
                              d["excitation"], fiber)
    vmax_l0 = muscles.parameter("max_contraction_velocity") * muscles.parameter(
        "optimal_fiber_length")
    reference = d[f"fiber_length_derivative_at_{scale}"]
    error = np.abs(out.fiber_length_derivative - reference) / vmax_l0
    F0 = muscles.parameter("max_isometric_force")  # noqa: N806
    force = np.abs(out.tendon_force - d[f"tendon_force_at_{scale}"]) / F0
    print(f"{name} x{scale}: |dl_m'|/(vmax l0) p99 {np.nanpercentile(error, 99):.1e}")
    assert _within(error, GATE) >= SHARE
    assert _within(force, GATE) >= SHARE
    # the state is off equilibrium: the derivative is not the equilibrium one
    assert np.nanmedian(np.abs(reference - d["fiber_length_derivative"]) / vmax_l0) > 10 * GATE


def test_activation_derivative_matches_opensim(case):
    _, _, _, muscles, d, _, _ = case
    out = muscles.derivatives(d["mt_length"], d["mt_speed"], d["activation"],
                              d["excitation"], d["fiber_length"])
    reference = d["activation_derivative"]
    error = np.abs(out.activation_derivative - reference) / np.abs(reference)
    assert _within(error, ACTIVATION_RTOL) >= SHARE


def test_rows_round_trip(case):
    _, _, _, muscles, d, _, _ = case
    rows = muscles.rows()
    assert len(rows) == muscles.m
    assert all(code == MUSCLE_MODELS.index(type(muscles.groups[0][0])) for code, _ in rows)
    again = MuscleSet.from_rows(muscles.names, muscles.types, [r.tolist() for _, r in rows])
    assert again.names == muscles.names and again.types == muscles.types
    for (c1, r1), (c2, r2) in zip(again.rows(), rows, strict=True):
        assert c1 == c2
        np.testing.assert_array_equal(r1, r2)
    args = (d["mt_length"][:20], d["mt_speed"][:20], d["activation"][:20])
    a, b = muscles.equilibrium(*args), again.equilibrium(*args)
    for f in fields(a):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name), err_msg=f.name)


@pytest.fixture(scope="module")
def millard_xml(data_dir):
    """gait10dof18musc converted (the smaller model: ~1 s)."""
    xml, _ = tsmc.convert(data_dir / CASES["millard"][0])
    return xml


def test_records_survive_an_mjcf_file(millard_xml, data_dir, tmp_path):
    path = tsmc.write_convert(millard_xml, tmp_path / "gait10dof18musc.xml")
    reloaded = MuscleSet.from_mjmodel(mujoco.MjModel.from_xml_path(str(path)))
    cached = MuscleSet.from_mjmodel(tsmc.load_model(data_dir / CASES["millard"][0]))
    assert reloaded.names == cached.names and reloaded.types == cached.types
    assert reloaded.m == 18
    for (c1, r1), (c2, r2) in zip(reloaded.rows(), cached.rows(), strict=True):
        assert c1 == c2
        np.testing.assert_array_equal(r1, r2)  # the xml carries 17 significant digits
    # the reloaded file loads through tsmc's own loader too
    again = MuscleSet.from_model(path)
    assert again.names == cached.names


def _corrupt(xml: str, muscle: str, data: str) -> str:
    pattern = rf'(<numeric name="{MUSCLE_PREFIX}{muscle}" data=")[^"]*(")'
    out, n = re.subn(pattern, rf"\g<1>{data}\g<2>", xml)
    assert n == 1
    return out


def _row(xml: str, muscle: str) -> list[str]:
    found = re.search(rf'<numeric name="{MUSCLE_PREFIX}{muscle}" data="([^"]*)"', xml)
    return found.group(1).split()


@pytest.mark.parametrize("code", ["7", "-1", "0.5", "1e9"])
def test_a_bad_type_code_gives_a_one_line_input_error(millard_xml, code):
    row = _row(millard_xml, "vasti_r")
    xml = _corrupt(millard_xml, "vasti_r", " ".join([code, *row[1:]]))
    model = mujoco.MjModel.from_xml_string(xml)
    with pytest.raises(InputError) as info:
        MuscleSet.from_mjmodel(model)
    message = str(info.value)
    assert "\n" not in message
    assert f"{MUSCLE_PREFIX}vasti_r" in message and "type code" in message


def test_a_truncated_row_gives_a_one_line_input_error(millard_xml):
    row = _row(millard_xml, "soleus_r")
    model = mujoco.MjModel.from_xml_string(_corrupt(millard_xml, "soleus_r",
                                                    " ".join(row[:5])))
    with pytest.raises(InputError) as info:
        MuscleSet.from_mjmodel(model)
    assert "\n" not in str(info.value) and "soleus_r" in str(info.value)


def test_a_record_of_another_class_changes_only_that_muscle(millard_xml, data_dir):
    """A Millard record relabelled Thelen (code 0) with a Thelen row: the set has two
    classes and the other muscles are unchanged."""
    thelen = MuscleSet.from_model(data_dir / CASES["thelen"][0])
    k = thelen.names.index("soleus_r")
    code, row = thelen.rows()[k]
    xml = _corrupt(millard_xml, "soleus_r", " ".join(repr(float(v)) for v in [code, *row]))
    mixed = MuscleSet.from_mjmodel(mujoco.MjModel.from_xml_string(xml))
    millard = MuscleSet.from_mjmodel(mujoco.MjModel.from_xml_string(millard_xml))
    j = mixed.names.index("soleus_r")
    assert mixed.names == millard.names
    assert mixed.types[j] == "Thelen2003Muscle"
    assert {t for i, t in enumerate(mixed.types) if i != j} == {"Millard2012EquilibriumMuscle"}
    np.testing.assert_array_equal(mixed.rows()[j][1], row)


# ------------------------------------------------------------ mixed classes, one set
@pytest.fixture(scope="module")
def mixed(data_dir):
    """Thelen (gait2354) and Millard (gait10dof18musc) muscles interleaved in one set
    (2 Thelen, 1 Millard, …), with the oracle inputs of each in the same columns."""
    parts = {}
    for key in ("thelen", "millard"):
        model_file, oracle_file, _, _ = CASES[key]
        if not (data_dir / oracle_file).is_file():
            pytest.skip(f"OpenSim muscle oracle not found at {data_dir / oracle_file}")
        items = list(muscle_properties(read_document(data_dir / model_file)))
        parts[key] = (items, dict(np.load(data_dir / oracle_file)))
    thelen, millard = parts["thelen"][0], parts["millard"][0]
    order: list[tuple[str, int]] = []
    t = m = 0
    while t < len(thelen) or m < len(millard):
        for _ in range(2):
            if t < len(thelen):
                order.append(("thelen", t))
                t += 1
        if m < len(millard):
            order.append(("millard", m))
            m += 1
    items = [parts[key][0][i] for key, i in order]
    inputs = {name: np.stack([parts[key][1][name][:, i] for key, i in order], axis=1)
              for name in ("mt_length", "mt_speed", "activation", "excitation",
                           "fiber_length")}
    columns = {key: np.array([c for c, (k, _) in enumerate(order) if k == key])
               for key in parts}
    alone = {key: MuscleSet.from_properties(parts[key][0]) for key in parts}
    return MuscleSet.from_properties(items), inputs, columns, alone, items


def test_mixed_set_keeps_the_given_order(mixed):
    muscles, _, columns, alone, items = mixed
    assert muscles.names == tuple(i.name for i in items)
    assert muscles.types == tuple(i.force_type for i in items)
    assert len(muscles.groups) == 2
    for key, cls in (("thelen", "Thelen2003Muscle"), ("millard", "Millard2012EquilibriumMuscle")):
        assert {muscles.types[c] for c in columns[key]} == {cls}
        np.testing.assert_array_equal(muscles.parameter("optimal_fiber_length")[columns[key]],
                                      alone[key].parameter("optimal_fiber_length"))
        np.testing.assert_array_equal(muscles.minimum_activation[columns[key]],
                                      alone[key].minimum_activation)
        for c, (code, row) in zip(columns[key], alone[key].rows(), strict=True):
            assert muscles.rows()[c][0] == code
            np.testing.assert_array_equal(muscles.rows()[c][1], row)


# Same muscles, same inputs, same elementwise code: the two evaluations differ at most by
# the rounding of differently laid-out vector kernels.
_RTOL, _ATOL = 1e-12, 1e-12


def test_mixed_set_equilibrium_scatters_back_each_class(mixed):
    muscles, x, columns, alone, _ = mixed
    eq = muscles.equilibrium(x["mt_length"], x["mt_speed"], x["activation"])
    for key, c in columns.items():
        ref = alone[key].equilibrium(x["mt_length"][:, c], x["mt_speed"][:, c],
                                     x["activation"][:, c])
        for f in fields(ref):
            value = getattr(eq, f.name)
            assert value.shape == x["mt_length"].shape
            np.testing.assert_allclose(value[:, c], getattr(ref, f.name), rtol=_RTOL,
                                       atol=_ATOL, err_msg=f"{key} {f.name}")
    assert np.isfinite(eq.tendon_force[:, columns["millard"]]).all()
    # one sample, (m,) inputs, gives the same row
    row = muscles.equilibrium(x["mt_length"][3], x["mt_speed"][3], x["activation"][3])
    assert row.fiber_length.shape == (muscles.m,)
    np.testing.assert_allclose(row.fiber_length, eq.fiber_length[3], rtol=_RTOL, atol=_ATOL)


def test_mixed_set_derivatives_scatter_back_each_class(mixed):
    muscles, x, columns, alone, _ = mixed
    fiber = x["fiber_length"] * 1.03
    args = (x["mt_length"], x["mt_speed"], x["activation"], x["excitation"], fiber)
    out = muscles.derivatives(*args)
    for key, c in columns.items():
        ref = alone[key].derivatives(*(a[:, c] for a in args))
        for name in ("activation_derivative", "fiber_length_derivative", "tendon_force"):
            np.testing.assert_allclose(getattr(out, name)[:, c], getattr(ref, name),
                                       rtol=_RTOL, atol=_ATOL, err_msg=f"{key} {name}")
        for f in fields(FiberState):
            np.testing.assert_allclose(getattr(out.state, f.name)[:, c],
                                       getattr(ref.state, f.name), rtol=_RTOL, atol=_ATOL,
                                       err_msg=f"{key} state.{f.name}")
    # nothing left unfilled (the scatter starts from NaN); the oracle's inputs are NaN at
    # the sample OpenSim could not equilibrate
    rows = np.isfinite(fiber).all(axis=1)
    assert rows.sum() >= 199
    assert np.isfinite(out.tendon_force[rows]).all()
    assert np.isfinite(out.activation_derivative[rows]).all()


def test_mixed_set_rejects_inputs_of_the_wrong_width(mixed):
    muscles, x, _, _, _ = mixed
    with pytest.raises(InputError, match=rf"\({muscles.m},\)"):
        muscles.equilibrium(x["mt_length"][:, :-1], x["mt_speed"][:, :-1],
                            x["activation"][:, :-1])


def test_nan_inputs_do_not_give_a_finite_state(data_dir):
    """A NaN path length or fibre length gives NaN (not a plausible finite state), for
    that muscle alone."""
    muscles = MuscleSet.from_model(data_dir / CASES["thelen"][0])
    m = muscles.m
    L = muscles.parameter("tendon_slack_length") + muscles.parameter("optimal_fiber_length")  # noqa: N806
    a = np.full(m, 0.3)
    bad_path = L.copy()
    bad_path[0] = np.nan
    bad_fiber = muscles.parameter("optimal_fiber_length").copy()
    bad_fiber[0] = np.nan
    try:
        eq = muscles.equilibrium(bad_path, np.zeros(m), a)
        d = muscles.derivatives(L, np.zeros(m), a, a, bad_fiber)
    except InputError:
        return
    assert np.isnan(eq.fiber_length[0]) and np.isnan(eq.tendon_force[0])
    assert np.isnan(d.tendon_force[0])
    # the other muscles are untouched by the NaN of the first
    assert np.isfinite(eq.tendon_force[1:]).all() and np.isfinite(d.tendon_force[1:]).all()


def test_type_codes_name_their_model_classes():
    """Each type code's OpenSim class is the one its model class reads."""
    from tsmc.muscles.muscle_set import MUSCLE_TYPES, model_class

    assert [model_class(code).TYPE for code in range(len(MUSCLE_TYPES))] == list(MUSCLE_TYPES)
    assert [cls.TYPE for cls in MUSCLE_MODELS] == list(MUSCLE_TYPES)


def test_a_set_imports_only_the_models_of_its_classes(loaded_modules):
    """The pipelines and a Thelen2003 model leave the other muscle models' modules
    unimported (a fresh interpreter)."""
    code = ("import tsmc.pipelines.ik, tsmc.pipelines.cmc\n"
            "from tsmc.muscles.muscle_set import MUSCLE_TYPES, model_class\n"
            "model_class(MUSCLE_TYPES.index('Thelen2003Muscle'))")
    models = tuple(f"tsmc.muscles.{k}" for k in ("thelen", "millard", "schutte", "degroote"))
    assert loaded_modules(code, models) == ["tsmc.muscles.thelen2003",
                                            "tsmc.muscles.thelen2003_curves",
                                            "tsmc.muscles.thelen2003_equilibrium"]
