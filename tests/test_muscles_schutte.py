"""Schutte1993Muscle_Deprecated and SimmSpline against OpenSim 4.6."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
import pytest

from tsmc.errors import FileFormatError, InputError
from tsmc.muscles.schutte1993 import Schutte1993
from tsmc.muscles.simm_spline import SimmSplines
from tsmc.osim.document import read_document
from tsmc.osim.muscles import muscle_properties

ORACLE = "oracle/MUSCLE_mobl_arms_module3.npz"
MODEL = "upper_limb/MoBL_ARMS_module3_samemuscles.osim"
GATE = 1e-3


@dataclass(frozen=True)
class Item:
    name: str
    properties: dict[str, str] = field(default_factory=dict)
    where: str = "arm.osim:40"


def _muscle(**properties) -> Item:
    base = {"max_isometric_force": "800", "optimal_fiber_length": "0.12",
            "tendon_slack_length": "0.1", "pennation_angle_at_optimal": "0.3"}
    base.update(properties)
    return Item("DELT1", base)


@pytest.fixture(scope="module")
def oracle(data_dir):
    path = data_dir / ORACLE
    if not path.is_file():
        pytest.skip(f"OpenSim muscle oracle not found at {path}")
    model = Schutte1993.from_properties(muscle_properties(read_document(data_dir / MODEL)))
    return model, dict(np.load(path))


def _within(error, bound) -> float:
    return float(np.mean(np.where(np.isfinite(error), error, np.inf) <= bound))


def _report(name, error):
    print(f"MoBL Schutte {name}: p99 {np.percentile(error, 99):.2e}, max {error.max():.2e}")


def test_equilibrium_matches_opensim(oracle):
    model, d = oracle
    assert tuple(d["muscle_names"]) == model.names and len(model.names) == 47
    eq = model.equilibrium(d["mt_length"], d["mt_speed"], d["activation"])
    force = np.abs(eq.tendon_force - d["tendon_force"]) / model.max_isometric_force
    length = np.abs(eq.fiber_length - d["fiber_length"]) / model.optimal_fiber_length
    _report("equilibrium |dF_T|/F0", force)
    _report("equilibrium |dl_m|/l0", length)
    # OpenSim stops at a 0.01 N residual; the same search from the same start ends at the
    # same fibre length, far inside that residual (1e-7 F0 is > 0.1 N for every muscle).
    assert _within(force, GATE) >= 0.99 and _within(length, GATE) >= 0.99
    assert _within(force, 1e-7) >= 0.99
    for key in ("pennation_angle", "tendon_strain", "active_force_length_multiplier",
                "passive_force_multiplier"):
        assert _within(np.abs(getattr(eq, key) - d[key]), 1e-9) >= 0.99, key
    assert np.all(np.isnan(eq.force_velocity_multiplier))


def test_derivatives_match_opensim(oracle):
    model, d = oracle
    out = model.derivatives(d["mt_length"], d["mt_speed"], d["activation"], d["excitation"],
                            d["fiber_length"])
    # This file gives max_contraction_velocity 0 (Schutte's model does not use it): the
    # fibre velocity is normalised by its own unit, l0 / time_scale.
    scale = model.optimal_fiber_length / model.time_scale
    velocity = np.abs(out.fiber_length_derivative - d["fiber_length_derivative"]) / scale
    rate = np.abs(out.activation_derivative - d["activation_derivative"])
    rate = rate / np.abs(d["activation_derivative"])
    _report("|dl_m/dt|/(l0/time_scale)", velocity)
    _report("relative |da/dt| error", rate)
    assert _within(velocity, GATE) >= 0.99 and _within(velocity, 1e-9) >= 0.99
    assert _within(rate, 1e-6) >= 0.99


def test_simm_spline_matches_opensim(opensim):
    rng = np.random.default_rng(3)
    for n in (2, 3, 4, 7, 21):
        x = np.cumsum(rng.uniform(0.05, 1.0, n)) - 1.0
        y = rng.normal(size=n)
        theirs = opensim.SimmSpline()
        for xi, yi in zip(x, y, strict=True):
            theirs.addPoint(float(xi), float(yi))
        ours = SimmSplines.from_knots([(x, y)])
        probe = np.concatenate([np.linspace(x[0] - 0.5, x[-1] + 0.5, 60), x])
        expected = [theirs.calcValue(opensim.Vector(1, float(v))) for v in probe]
        np.testing.assert_allclose(ours.value(probe[:, None])[:, 0], expected,
                                   rtol=1e-12, atol=1e-12)


def test_simm_spline_interpolates_extrapolates_and_has_its_slope():
    x = np.array([0.0, 0.3, 0.5, 1.0, 1.4, 2.0])
    y = np.array([0.0, 0.2, 0.1, 0.7, 0.6, 1.0])
    spline = SimmSplines.from_knots([(x, y), (x[:2], y[:2])])
    np.testing.assert_allclose(spline.value(np.stack([x, x], axis=1))[:, 0], y, atol=1e-14)
    inner = np.linspace(0.01, 1.99, 50) + 1.3e-4
    h = 1e-6
    both = np.stack([inner, inner], axis=1)
    numeric = (spline.value(both + h) - spline.value(both - h)) / (2 * h)
    np.testing.assert_allclose(spline.slope(both), numeric, rtol=1e-6, atol=1e-8)
    outside = np.array([[-1.0, -1.0], [3.0, 3.0]])
    slope_end = spline.slope(np.array([[x[0], x[0]], [x[-1], x[-1]]]))
    expected = np.array([y[0] - slope_end[0, 0], y[-1] + slope_end[1, 0]])
    np.testing.assert_allclose(spline.value(outside)[:, 0], expected, rtol=1e-14)
    np.testing.assert_allclose(spline.value(np.array([[0.15, 0.15]]))[0, 1], 0.1)  # a line


def test_defaults_and_exponential_passive_curve():
    model = Schutte1993.from_properties([_muscle()])
    assert bool(model.exponential_passive[0])
    assert float(model.activation2[0]) == 1.459854 and float(model.damping[0]) == 0.1
    lengths = np.array([0.8, 1.0, 1.5])
    np.testing.assert_allclose(model.passive(lengths, np.zeros(3, dtype=int)),
                               np.exp(8 * (lengths - 1)) / np.exp(4), rtol=1e-15)
    assert abs(model.tendon(np.array([0.0]), np.zeros(1, dtype=int))[0]) < 1e-15


def test_rows_round_trip(oracle):
    model, d = oracle
    mixed = Schutte1993.from_properties([_muscle(), *muscle_properties_sample(model)])
    # 9 scalars, the default tendon (17 knots) and active (21 knots) curves, then the
    # exponential passive curve (count 0) or the file's 5 knots
    default = 9 + (1 + 2 * 17) + (1 + 2 * 21)
    assert [r.size for r in mixed.rows()] == [default + 1, default + 1 + 2 * 5]
    for built in (model, mixed):
        rows = built.rows()
        assert all(r.ndim == 1 and np.all(np.isfinite(r)) for r in rows)
        rebuilt = Schutte1993.from_rows(built.names, rows)
        for a, b in zip(rebuilt.rows(), rows, strict=True):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(rebuilt.exponential_passive, built.exponential_passive)
    a = model.equilibrium(d["mt_length"], d["mt_speed"], d["activation"])
    b = Schutte1993.from_rows(model.names, model.rows()).equilibrium(
        d["mt_length"], d["mt_speed"], d["activation"])
    for f in fields(a):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name), err_msg=f.name)


@pytest.mark.parametrize(("edit", "words"), [
    (lambda r: r[:-1], "the row ends before <passive_force_length_curve>"),
    (lambda r: r[:5], "9 numbers"),
    (lambda r: np.append(r, 0.0), "1 entries after the last curve"),
    (lambda r: np.concatenate([r[:9], [2.5], r[10:]]), "knot count 2.5"),
    (lambda r: np.concatenate([r[:9], [0.0], r[10:]]), "tendon_force_length_curve"),
    (lambda r: np.concatenate([r[:3], [2.0], r[4:]]), "pennation_angle_at_optimal"),
])
def test_malformed_rows_name_the_muscle(edit, words):
    model = Schutte1993.from_properties([_muscle()])
    with pytest.raises(InputError) as caught:
        Schutte1993.from_rows(model.names, [edit(model.rows()[0])])
    message = str(caught.value)
    assert "Schutte1993Muscle_Deprecated row of muscle 'DELT1'" in message
    assert words in message


def muscle_properties_sample(model: Schutte1993) -> list[Item]:
    """A muscle with a file passive curve of another knot count than the default ones."""
    x = " ".join(str(v) for v in (0.9, 1.0, 1.2, 1.4, 1.6))
    y = " ".join(str(v) for v in (0.0, 0.0, 0.1, 0.5, 1.2))
    return [_muscle(**{"passive_force_length_curve/SimmSpline/x": x,
                       "passive_force_length_curve/SimmSpline/y": y})]


@pytest.mark.parametrize(("properties", "words"), [
    ({"optimal_fiber_length": "-0.1"}, "optimal_fiber_length"),
    ({"max_isometric_force": "0"}, "max_isometric_force"),
    ({"time_scale": "fast"}, "time_scale"),
    ({"active_force_length_curve/SimmSpline/x": "0 1 2",
      "active_force_length_curve/SimmSpline/y": "0 1"}, "active_force_length_curve"),
    ({"tendon_force_length_curve/Constant/value": "1"}, "SimmSpline"),
])
def test_bad_parameters_name_the_muscle(properties, words):
    with pytest.raises(FileFormatError) as caught:
        Schutte1993.from_properties([_muscle(**properties)])
    message = str(caught.value)
    assert "\n" not in message and message.startswith("arm.osim:40: muscle 'DELT1'")
    assert words in message
