"""The interface the four muscle model classes share (:class:`tsmc.muscles.model.MuscleModel`):
OpenSim class names, common per-muscle arrays, rows that rebuild a model exactly, and
one-line errors; and the first-order activation dynamics against OpenSim 4.6 for
excitations outside [0, 1]."""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
import pytest
from opensim_muscles import evaluate, slider_model

from tsmc.errors import InputError
from tsmc.muscles.degroote2016 import DeGroote2016
from tsmc.muscles.millard2012 import Millard2012
from tsmc.muscles.schutte1993 import Schutte1993
from tsmc.muscles.thelen2003 import Thelen2003
from tsmc.osim.document import read_document
from tsmc.osim.muscles import muscle_properties

MODELS = {Thelen2003: "Thelen2003Muscle", Millard2012: "Millard2012EquilibriumMuscle",
          Schutte1993: "Schutte1993Muscle_Deprecated", DeGroote2016: "DeGrooteFregly2016Muscle"}
COMMON = ("max_isometric_force", "optimal_fiber_length", "tendon_slack_length",
          "pennation_angle_at_optimal", "max_contraction_velocity")


@dataclass(frozen=True)
class Item:
    name: str
    properties: dict[str, str] = field(default_factory=dict)
    where: str = "model.osim:7"


def _items(cls) -> list[Item]:
    """A pennated muscle, an unpennated one and, where the class has it, a rigid tendon."""
    base = {"max_isometric_force": "900", "optimal_fiber_length": "0.1",
            "tendon_slack_length": "0.2", "pennation_angle_at_optimal": "0.2"}
    items = [Item("pennate", base), Item("plain", {**base, "pennation_angle_at_optimal": "0"})]
    if cls is not Schutte1993:
        items.append(Item("rigid", {**base, "ignore_tendon_compliance": "true"}))
    return items


def _inputs(model, n=25, seed=2):
    rng = np.random.default_rng(seed)
    m = len(model.names)
    L = model.tendon_slack_length * (1 + 0.02 * rng.random((n, m))) + (
        model.optimal_fiber_length * (0.7 + 0.5 * rng.random((n, m))))
    dL = 0.3 * (2 * rng.random((n, m)) - 1)
    return L, dL, 0.05 + 0.9 * rng.random((n, m))


@pytest.mark.parametrize("cls", list(MODELS))
def test_type_names_and_common_arrays(cls):
    assert cls.TYPE == MODELS[cls]
    model = cls.from_properties(_items(cls))
    m = len(model.names)
    assert model.names == tuple(i.name for i in _items(cls))
    for key in COMMON:
        value = getattr(model, key)
        assert value.shape == (m,) and value.dtype == np.float64, key
    np.testing.assert_array_equal(model.max_isometric_force, 900.0)
    np.testing.assert_array_equal(model.pennation_angle_at_optimal, [0.2, 0.0, 0.2][:m])
    assert model.compliant.dtype == np.bool_
    np.testing.assert_array_equal(model.compliant, [True, True, False][:m])


@pytest.mark.parametrize("cls", list(MODELS))
def test_rows_rebuild_the_model_bit_for_bit(cls):
    model = cls.from_properties(_items(cls))
    rows = model.rows()
    assert isinstance(rows, tuple) and len(rows) == len(model.names)
    for row in rows:
        assert row.ndim == 1 and row.dtype == np.float64 and np.all(np.isfinite(row))
    again = cls.from_rows(model.names, [r.tolist() for r in rows])
    assert again.names == model.names
    for a, b in zip(again.rows(), rows, strict=True):
        np.testing.assert_array_equal(a, b)
    L, dL, a = _inputs(model)
    first, second = model.equilibrium(L, dL, a), again.equilibrium(L, dL, a)
    for f in fields(first):
        np.testing.assert_array_equal(getattr(second, f.name), getattr(first, f.name),
                                      err_msg=f.name)
    u = np.clip(a + 0.2, 0.0, 1.0)
    d1 = model.derivatives(L, dL, a, u, 1.02 * first.fiber_length)
    d2 = again.derivatives(L, dL, a, u, 1.02 * first.fiber_length)
    np.testing.assert_array_equal(d1.activation_derivative, d2.activation_derivative)
    np.testing.assert_array_equal(d1.fiber_length_derivative, d2.fiber_length_derivative)


@pytest.mark.parametrize("cls", list(MODELS))
def test_malformed_rows_and_inputs_give_one_line_errors(cls):
    model = cls.from_properties(_items(cls))
    rows = list(model.rows())
    cases = [
        (model.names[:1], rows, f"{cls.TYPE}: 1 names but {len(rows)} rows"),
        (model.names, [rows[0], rows[1][:2], *rows[2:]],
         f"{cls.TYPE} row of muscle 'plain': "),
        (model.names, [rows[0], np.full_like(rows[1], np.inf), *rows[2:]],
         "row of muscle 'plain': holds a non-finite value"),
        (model.names, [rows[0], np.stack([rows[1], rows[1]]), *rows[2:]],
         "row of muscle 'plain': must be"),
        (model.names, [rows[0], ["a"] * len(rows[1]), *rows[2:]],
         "row of muscle 'plain': not a vector of numbers"),
    ]
    for names, bad, words in cases:
        with pytest.raises(InputError) as caught:
            cls.from_rows(names, bad)
        assert "\n" not in str(caught.value) and words in str(caught.value)
    wide = np.full((5, len(rows) + 1), 0.3)
    for L, dL, a in ((wide, 0.0, 0.5), (wide[0, :-1], 0.0, 0.5)):
        with pytest.raises(InputError, match=rf"{cls.TYPE}: inputs must be \(samples, "):
            model.equilibrium(L, dL, a)


@pytest.mark.parametrize("cls", [Thelen2003, Millard2012])
def test_activation_rate_outside_the_unit_interval_is_opensims(opensim, cls, tmp_path):
    """OpenSim 4.6 does not clamp the excitation of these two classes."""
    muscle = getattr(opensim, cls.TYPE)("m", 1000.0, 0.1, 0.2, 0.1)
    model = slider_model(opensim, [muscle])
    path = tmp_path / "one.osim"
    model.printToXML(str(path))
    ours = cls.from_properties(muscle_properties(read_document(path)))
    u = np.array([[1.5], [-0.3], [0.8], [0.2]])
    L, dL, a = np.full((4, 1), 0.29), np.zeros((4, 1)), np.full((4, 1), 0.4)
    theirs = evaluate(opensim, model, L, dL, a, excitation=u)["activation_derivative"]
    eq = ours.equilibrium(L, dL, a)
    rate = ours.derivatives(L, dL, a, u, eq.fiber_length).activation_derivative
    np.testing.assert_allclose(rate, theirs, rtol=1e-12)
