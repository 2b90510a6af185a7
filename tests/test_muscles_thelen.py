"""Thelen2003Muscle against OpenSim 4.6's own numbers, and its curves against finite
differences and their defining properties."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
import pytest

from tsmc.errors import FileFormatError, InputError
from tsmc.muscles import thelen2003_curves as curves
from tsmc.muscles.thelen2003 import PARAMETERS, Thelen2003
from tsmc.osim.document import read_document
from tsmc.osim.muscles import muscle_properties

ORACLE = "oracle/MUSCLE_gait2354_subject01_simbody_adjusted.npz"
MODEL = "gait2354/subject01_simbody_adjusted.osim"
GATE = 1e-3
"""The required bound on every normalised error, for >= 99 % of (sample, muscle) pairs."""


@dataclass(frozen=True)
class Item:
    name: str
    properties: dict[str, str] = field(default_factory=dict)
    where: str = "model.osim:12"


def _muscle(**properties) -> Item:
    base = {"max_isometric_force": "1000", "optimal_fiber_length": "0.1",
            "tendon_slack_length": "0.2", "pennation_angle_at_optimal": "0.2"}
    base.update({k: str(v) for k, v in properties.items()})
    return Item("vastus", base)


@pytest.fixture(scope="module")
def oracle(data_dir):
    path = data_dir / ORACLE
    if not path.is_file():
        pytest.skip(f"OpenSim muscle oracle not found at {path}")
    model = Thelen2003.from_properties(muscle_properties(read_document(data_dir / MODEL)))
    return model, dict(np.load(path))


def _figures(name: str, error: np.ndarray) -> tuple[float, float]:
    error = error[np.isfinite(error)]
    p99, worst = float(np.percentile(error, 99)), float(error.max())
    print(f"gait2354 Thelen {name}: p99 {p99:.2e}, max {worst:.2e}")
    return p99, worst


def _fraction_within(error: np.ndarray, bound: float) -> float:
    return float(np.mean(np.where(np.isfinite(error), error, np.inf) <= bound))


def test_oracle_has_the_model_muscles(oracle):
    model, d = oracle
    assert tuple(d["muscle_names"]) == model.names
    assert len(model.names) == 54


def test_equilibrium_matches_opensim(oracle):
    model, d = oracle
    eq = model.equilibrium(d["mt_length"], d["mt_speed"], d["activation"])
    valid = np.isfinite(d["fiber_length"])
    # OpenSim failed on one sample; everywhere else the solver converges.
    assert valid.mean() > 0.99
    assert np.all(np.isfinite(eq.fiber_length[valid]))
    force = np.abs(eq.tendon_force - d["tendon_force"]) / model.max_isometric_force
    length = np.abs(eq.fiber_length - d["fiber_length"]) / model.optimal_fiber_length
    force, length = np.where(valid, force, np.nan), np.where(valid, length, np.nan)
    _figures("equilibrium |dF_T|/F0", force)
    _figures("equilibrium |dl_m|/l0", length)
    assert _fraction_within(force[valid], GATE) >= 0.99
    assert _fraction_within(length[valid], GATE) >= 0.99
    # Same iteration as OpenSim's, stopped at a force residual of 1e-8 F0: agreement is
    # far inside that residual on any libm (margin 10x on 1e-8 F0 for the force).
    assert _fraction_within(force[valid], 1e-7) >= 0.99
    for key in ("pennation_angle", "tendon_strain", "active_force_length_multiplier",
                "passive_force_multiplier", "force_velocity_multiplier"):
        assert _fraction_within(np.abs(getattr(eq, key) - d[key])[valid], 1e-6) >= 0.99, key


def test_fiber_length_derivative_matches_opensim_off_equilibrium(oracle):
    model, d = oracle
    scale = model.max_contraction_velocity * model.optimal_fiber_length
    for factor in ("0.97", "1.03"):
        key = f"fiber_length_derivative_at_{factor}"
        valid = np.isfinite(d[key])
        out = model.derivatives(d["mt_length"], d["mt_speed"], d["activation"],
                                d["excitation"], d["fiber_length"] * float(factor))
        error = np.abs(out.fiber_length_derivative - d[key]) / scale
        _figures(f"l_m x {factor}: |dl_m/dt|/(vmax l0)", np.where(valid, error, np.nan))
        assert _fraction_within(error[valid], GATE) >= 0.99
        assert _fraction_within(error[valid], 1e-9) >= 0.99  # closed form at a given l_m
        force = np.abs(out.tendon_force - d[f"tendon_force_at_{factor}"])
        assert _fraction_within((force / model.max_isometric_force)[valid], 1e-9) >= 0.99


def test_activation_derivative_matches_opensim(oracle):
    model, d = oracle
    out = model.derivatives(d["mt_length"], d["mt_speed"], d["activation"], d["excitation"],
                            d["fiber_length"])
    valid = np.isfinite(d["activation_derivative"])
    error = np.abs(out.activation_derivative - d["activation_derivative"])
    error = error / np.abs(d["activation_derivative"])
    _figures("relative |da/dt| error", np.where(valid, error, np.nan))
    assert _fraction_within(error[valid], 1e-6) >= 0.99
    velocity = np.abs(out.fiber_length_derivative - d["fiber_length_derivative"])
    scale = model.max_contraction_velocity * model.optimal_fiber_length
    assert _fraction_within((velocity / scale)[valid], 1e-9) >= 0.99


def _central(f, x, h=1e-6):
    return (f(x + h) - f(x - h)) / (2 * h)


def test_curve_slopes_match_central_differences():
    x = np.linspace(0.3, 1.9, 97) + 1e-3  # keeps the samples off the kinks at 1
    np.testing.assert_allclose(curves.active_force_length_slope(x, 0.45),
                               _central(lambda v: curves.active_force_length(v, 0.45), x),
                               rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(curves.passive_force_length_slope(x, 0.6, 5.0),
                               _central(lambda v: curves.passive_force_length(v, 0.6, 5.0), x),
                               rtol=1e-6, atol=1e-8)
    strain = np.linspace(-0.01, 0.08, 91) + 1.3e-4
    np.testing.assert_allclose(curves.tendon_force_length_slope(strain, 0.04),
                               _central(lambda v: curves.tendon_force_length(v, 0.04), strain,
                                        h=1e-8), rtol=1e-5, atol=1e-5)
    kwargs = {"af": 0.25, "flen": 1.4, "threshold": 0.95}
    force = np.linspace(-0.2, 1.0, 121) + 1.7e-3
    np.testing.assert_allclose(
        curves.fiber_velocity_from_force_slope(0.6, 0.9, force, **kwargs),
        _central(lambda v: curves.fiber_velocity_from_force(0.6, 0.9, v, **kwargs), force),
        rtol=1e-5, atol=1e-7)


def test_curve_limits():
    assert curves.active_force_length(1.0, 0.45) == 1.0
    assert curves.active_force_length_slope(1.0, 0.45) == 0.0
    assert curves.active_force_length(np.array([-5.0, 7.0]), 0.45).max() < 1e-30
    assert curves.passive_force_length(np.array([0.2, 1.0]), 0.6, 5.0).max() == 0.0
    np.testing.assert_allclose(curves.passive_force_length(1.6, 0.6, 5.0), 1.0, rtol=1e-14)
    assert curves.tendon_force_length(np.array([-0.1, 0.0]), 0.04).max() == 0.0
    np.testing.assert_allclose(curves.tendon_force_length(0.04, 0.04), 1.0, rtol=1e-14)
    toe, k_lin = curves.tendon_toe(0.04)
    below, above = toe * (1 - 1e-12), toe * (1 + 1e-12)
    np.testing.assert_allclose(curves.tendon_force_length([below, above], 0.04), 0.33,
                               rtol=1e-9)
    np.testing.assert_allclose(curves.tendon_force_length_slope(below, 0.04), k_lin, rtol=1e-9)


@pytest.mark.parametrize("activation", [0.01, 0.3, 1.0])
def test_force_velocity_inverse_round_trip(activation):
    kwargs = {"af": 0.25, "flen": 1.4, "threshold": 0.95}
    fal = 0.8
    force = activation * fal * np.linspace(0.0, 1.6, 161)  # both extrapolated lines too
    velocity = curves.fiber_velocity_from_force(activation, fal, force, **kwargs)
    assert np.all(np.diff(velocity) > 0)
    fv = curves.force_velocity_multiplier(activation, fal, velocity, tolerance=1e-12, **kwargs)
    np.testing.assert_allclose(fv, force / (activation * fal), rtol=1e-9, atol=1e-9)
    assert curves.fiber_velocity_from_force(activation, fal, activation * fal, **kwargs) == 0.0
    np.testing.assert_allclose(
        curves.force_velocity_multiplier(activation, fal, 0.0, tolerance=1e-12, **kwargs), 1.0)


def test_defaults_are_opensims():
    model = Thelen2003.from_properties([_muscle()])
    assert float(model.FmaxTendonStrain[0]) == 0.04 and float(model.Flen[0]) == 1.4
    assert float(model.minimum_activation[0]) == 0.01
    np.testing.assert_allclose(model.maximum_pennation_angle, np.arccos(0.1))
    shortest = 0.1 * np.sin(0.2) / np.sin(np.arccos(0.1))
    np.testing.assert_allclose(model.minimum_fiber_length, shortest)


def test_rows_round_trip(oracle):
    model, d = oracle
    rows = model.rows()
    assert len(rows) == len(model.names)
    assert all(r.shape == (len(PARAMETERS),) and np.all(np.isfinite(r)) for r in rows)
    rebuilt = Thelen2003.from_rows(model.names, rows)
    np.testing.assert_array_equal(np.array(rebuilt.rows()), np.array(rows))
    a = rebuilt.equilibrium(d["mt_length"], d["mt_speed"], d["activation"])
    b = model.equilibrium(d["mt_length"], d["mt_speed"], d["activation"])
    for f in fields(a):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name), err_msg=f.name)
    rigid = Thelen2003.from_properties([_muscle(ignore_tendon_compliance="true")])
    again = Thelen2003.from_rows(rigid.names, rigid.rows())
    assert not again.compliant[0] and bool(again.ignore_tendon_compliance[0])
    with pytest.raises(InputError, match="row of muscle 'vastus': must be 18 numbers"):
        Thelen2003.from_rows(rigid.names, [rigid.rows()[0][:-1]])
    bad = rigid.rows()[0].copy()
    bad[PARAMETERS.index("Flen")] = 0.5
    with pytest.raises(InputError, match="row of muscle 'vastus': <Flen> must exceed 1"):
        Thelen2003.from_rows(rigid.names, [bad])


def test_rigid_tendon_and_activation_clamp():
    model = Thelen2003.from_properties([_muscle(ignore_tendon_compliance="true")])
    length, speed = np.array([[0.28], [0.31]]), np.array([[0.2], [-0.3]])
    eq = model.equilibrium(length, speed, np.full((2, 1), 0.5))
    h = 0.1 * np.sin(0.2)
    np.testing.assert_allclose(eq.fiber_length, np.sqrt(h * h + (length - 0.2) ** 2), rtol=1e-14)
    np.testing.assert_allclose(eq.fiber_velocity, speed * np.cos(eq.pennation_angle), rtol=1e-14)
    along = (eq.active_fiber_force + eq.passive_fiber_force) * np.cos(eq.pennation_angle)
    np.testing.assert_allclose(eq.tendon_force, along, rtol=1e-12)
    low, off = np.full((2, 1), 0.001), np.zeros((2, 1))
    out = model.derivatives(length, speed, low, off, eq.fiber_length)
    assert np.all(out.fiber_length_derivative == 0.0)
    # activation below a_min acts as a_min: u = 0 decays from 0.01 at the deactivation rate
    np.testing.assert_allclose(out.activation_derivative, -0.01 * (0.5 + 1.5 * 0.01) / 0.05)


@pytest.mark.parametrize(("properties", "words"), [
    ({"optimal_fiber_length": "0"}, "optimal_fiber_length"),
    ({"max_isometric_force": "-5"}, "max_isometric_force"),
    ({"KshapeActive": "wide"}, "KshapeActive"),
    ({"Flen": "0.9"}, "Flen"),
    ({"ignore_tendon_compliance": "maybe"}, "ignore_tendon_compliance"),
])
def test_bad_parameters_name_the_muscle(properties, words):
    with pytest.raises(FileFormatError) as caught:
        Thelen2003.from_properties([_muscle(**properties)])
    message = str(caught.value)
    assert "\n" not in message
    assert message.startswith("model.osim:12: muscle 'vastus'") and words in message
