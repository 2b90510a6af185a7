"""DeGrooteFregly2016Muscle against OpenSim 4.6 on muscles built here (no reference model
uses it), and its closed-form curves against finite differences and their defining
points.

Bounds: OpenSim's equilibrium is a bisection to 1e-10 in normalised tendon force, which
this model repeats step by step; 1e-8 (relative to F0, l0, v_max l0) leaves a hundredfold
margin over rounding on any platform. The activation derivative is closed form.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
import pytest
from opensim_muscles import OUTPUTS, evaluate, slider_model

from tsmc.errors import FileFormatError, InputError
from tsmc.muscles import degroote2016 as dg
from tsmc.muscles.degroote2016 import DeGroote2016
from tsmc.osim.document import read_document
from tsmc.osim.muscles import muscle_properties

TIGHT = 1e-8


@dataclass
class Item:
    name: str
    properties: dict[str, str] = field(default_factory=dict)
    where: str = "model.osim:40"


def _muscles(opensim):
    def muscle(name, f0, l0, ls, alpha0):
        m = opensim.DeGrooteFregly2016Muscle()
        m.setName(name)
        m.set_max_isometric_force(f0)
        m.set_optimal_fiber_length(l0)
        m.set_tendon_slack_length(ls)
        m.set_pennation_angle_at_optimal(alpha0)
        return m

    plain = muscle("plain", 800.0, 0.09, 0.25, 0.2)
    custom = muscle("damped_wide", 1200.0, 0.12, 0.3, 0.0)
    custom.set_fiber_damping(0.2)
    custom.set_active_force_width_scale(1.5)
    custom.set_tendon_strain_at_one_norm_force(0.08)
    custom.set_activation_time_constant(0.02)
    rigid = muscle("rigid", 600.0, 0.1, 0.2, 0.3)
    rigid.set_ignore_tendon_compliance(True)
    pennate = muscle("pennate_no_passive", 2000.0, 0.05, 0.22, 0.4)
    pennate.set_passive_fiber_strain_at_one_norm_force(0.4)
    pennate.set_ignore_passive_fiber_force(True)
    stiff = muscle("passive_stiff", 900.0, 0.07, 0.18, 0.1)
    stiff.set_passive_fiber_strain_at_one_norm_force(0.4)
    stiff.set_deactivation_time_constant(0.08)
    return [plain, custom, rigid, pennate, stiff]


@pytest.fixture(scope="module")
def setup(opensim, tmp_path_factory):
    model = slider_model(opensim, _muscles(opensim))
    path = tmp_path_factory.mktemp("degroote") / "degroote.osim"
    model.printToXML(str(path))
    ours = DeGroote2016.from_properties(muscle_properties(read_document(path)))
    rng = np.random.default_rng(11)
    n, m = 30, len(ours.names)
    l0, ls = ours.optimal_fiber_length, ours.tendon_slack_length
    cos0 = np.cos(ours.pennation_angle_at_optimal)
    L = ls * (1 + 0.03 * rng.random((n, m))) + l0 * cos0 * (0.6 + 0.7 * rng.random((n, m)))
    dL = l0 * ours.max_contraction_velocity * 0.3 * (2 * rng.random((n, m)) - 1)
    a = 0.05 + 0.95 * rng.random((n, m))
    u = rng.random((n, m))
    return opensim, model, ours, L, dL, a, u


def _compare(ours, state, theirs, label):
    f0 = ours.max_isometric_force
    l0 = ours.optimal_fiber_length
    scales = {"fiber_length": l0, "tendon_length": l0, "pennation_angle": 1.0,
              "fiber_velocity": l0 * ours.max_contraction_velocity}
    for key in OUTPUTS:
        value = getattr(state, key)
        assert np.all(np.isfinite(value)), key
        err = np.abs(value - theirs[key]) / scales.get(key, f0)
        print(f"{label} {key:24s} max {err.max():.2e}")
        assert err.max() <= TIGHT, key


def test_equilibrium_matches_opensim(setup):
    opensim, model, ours, L, dL, a, _ = setup
    _compare(ours, ours.equilibrium(L, dL, a), evaluate(opensim, model, L, dL, a),
             "equilibrium")


def test_derivatives_match_opensim_off_equilibrium(setup):
    """OpenSim's state is the normalised tendon force: scale it, then compare at the fibre
    length OpenSim reports."""
    opensim, model, ours, L, dL, a, u = setup
    theirs = evaluate(opensim, model, L, dL, a, tendon_force_scale=1.3, excitation=u)
    der = ours.derivatives(L, dL, a, u, theirs["fiber_length"])
    _compare(ours, der.state, theirs, "x1.3 tendon force")
    # OpenSim 4.6 keeps the time constants of the first DeGrooteFregly2016Muscle it
    # differentiates in the process (function-local statics), so only muscles with the
    # default constants, like the first one here, can be checked against it.
    default = ((ours.parameter("activation_time_constant") == 0.015)
               & (ours.parameter("deactivation_time_constant") == 0.06))
    assert default[0] and not default.all()
    rel = np.abs(der.activation_derivative - theirs["activation_derivative"]) / np.abs(
        theirs["activation_derivative"])
    print(f"activation derivative relative max {rel[:, default].max():.2e}")
    assert rel[:, default].max() <= 1e-12
    z = 0.5 + 1.5 * a
    f = 0.5 * np.tanh(0.1 * (u - a))
    own = ((f + 0.5) / (ours.parameter("activation_time_constant") * z)
           + (0.5 - f) * z / ours.parameter("deactivation_time_constant")) * (u - a)
    np.testing.assert_allclose(der.activation_derivative, own, rtol=1e-14)
    np.testing.assert_array_equal(der.fiber_length_derivative[:, ~ours.compliant], 0.0)


def test_rows_rebuild_the_model(setup):
    _, _, ours, L, dL, a, _ = setup
    rows = ours.rows()
    assert all(r.shape == (len(DeGroote2016.PARAMETERS),) and np.all(np.isfinite(r))
               for r in rows)
    again = DeGroote2016.from_rows(ours.names, rows)
    first, second = ours.equilibrium(L, dL, a), again.equilibrium(L, dL, a)
    for f in fields(first):
        np.testing.assert_array_equal(getattr(second, f.name), getattr(first, f.name),
                                      err_msg=f.name)
    bad = [r.copy() for r in rows]
    bad[0][DeGroote2016.PARAMETERS.index("active_force_width_scale")] = 0.5
    with pytest.raises(InputError, match="muscle 'plain': active_force_width_scale must be >= 1"):
        DeGroote2016.from_rows(ours.names, bad)
    bad[0][0] = np.nan
    with pytest.raises(InputError, match="muscle 'plain': holds a non-finite value"):
        DeGroote2016.from_rows(ours.names, bad)


def test_curves_pass_through_their_points_and_their_slopes_are_derivatives():
    assert dg.active_force_length(1.0)[0] == pytest.approx(1.0, abs=1e-6)
    assert dg.force_velocity(-1.0) == pytest.approx(0.0, abs=1e-12)
    assert dg.force_velocity(0.0) == pytest.approx(1.0, abs=1e-12)
    k_t = dg.tendon_stiffness_parameter(0.049)
    assert dg.tendon_force_length(1.0, k_t)[0] == pytest.approx(0.0, abs=1e-15)
    assert dg.tendon_force_length(1.049, k_t)[0] == pytest.approx(1.0, abs=1e-12)
    assert dg.passive_force_length(0.2, 0.6)[0] == pytest.approx(0.0, abs=1e-15)
    assert dg.passive_force_length(1.6, 0.6)[0] == pytest.approx(1.0, abs=1e-12)
    v = np.linspace(-1, 1, 401)
    np.testing.assert_allclose(dg.force_velocity_inverse(dg.force_velocity(v)), v, atol=1e-12)
    ft = np.linspace(0.0, 3.0, 301)
    np.testing.assert_allclose(dg.tendon_force_length(
        dg.tendon_force_length_inverse(ft, k_t), k_t)[0], ft, atol=1e-12)
    x, h = np.linspace(0.3, 1.8, 301), 1e-6
    for curve in (lambda y: dg.active_force_length(y, 1.3),
                  lambda y: dg.passive_force_length(y, 0.5),
                  lambda y: dg.tendon_force_length(y, k_t)):
        fd = (curve(x + h)[0] - curve(x - h)[0]) / (2 * h)
        np.testing.assert_allclose(curve(x)[1], fd, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("properties, message", [
    ({"fiber_damping": "-1"}, "fiber_damping must be >= 0"),
    ({"tendon_compliance_dynamics_mode": "sideways"},
     "<tendon_compliance_dynamics_mode> is 'sideways'; valid: explicit, implicit"),
    ({"default_activation": "0"}, "default_activation must be > 0"),
    ({"ignore_passive_fiber_force": "yes"}, "not a boolean: 'yes'"),
])
def test_bad_parameters_give_one_line_errors(properties, message):
    with pytest.raises(FileFormatError) as info:
        DeGroote2016.from_properties([Item("soleus_r", properties)])
    text = str(info.value)
    assert "\n" not in text and text.startswith("model.osim:40: muscle 'soleus_r': ")
    assert message in text
