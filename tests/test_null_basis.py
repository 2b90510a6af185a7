"""The constraint null-space basis: the closed form of joint equalities and the numerical one
are one basis.

:func:`tsmc.plant.reduction.null_basis` builds Z (J_c Z = 0, Z[ind] = I) from the constraint
Jacobian for any equality; :class:`tsmc.model.coupling.Coupling` gives G = ∂q̇/∂q̇_ind of
joint equalities in closed form, batched and without a plant, with the column of a joint
that holds a · q scaled by a. On the converted gait2354 (knee translations driven by the
knee angle) and MoBL (shoulder couplers and moving path points) models the two must agree:
G = Z diag(a), at random assembled poses.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import tsmc
from tsmc.model.coupling import Coupling, coordinate_scale, independent_dofs
from tsmc.plant import Plant
from tsmc.plant.mujoco_compat import object_names
from tsmc.plant.reduction import dependent_dofs, null_basis

MODELS = ("gait2354/subject01_simbody.osim",
          "upper_limb/MoBL_ARMS_module3_samemuscles_pathact.osim")


@pytest.mark.parametrize("relative", MODELS)
def test_closed_form_coupling_is_the_null_basis(data_dir, relative):
    model = tsmc.load_model(data_dir / relative)
    plant, coupling = Plant(model), Coupling(model)
    ind = independent_dofs(model)
    names = object_names(model, mujoco.mjtObj.mjOBJ_JOINT)
    scale = np.array([coordinate_scale(model, names[model.dof_jntid[d]]) for d in ind])
    rng = np.random.default_rng(3)
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    checked = 0
    for _ in range(5):
        q = model.qpos0.copy()
        for j in range(model.njnt):
            if model.jnt_type[j] in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
                if model.jnt_limited[j]:
                    q[model.jnt_qposadr[j]] = lo[j] + rng.random() * (hi[j] - lo[j])
        q = coupling.complete(q)
        plant.set_state(q, np.zeros(model.nv))
        assert np.max(np.abs(plant.phi)) < 1e-9  # completing the equalities assembles
        dep = dependent_dofs(plant)
        assert np.array_equal(np.setdiff1d(np.arange(model.nv), dep), ind)
        Z = null_basis(np.array(plant.J_c), dep, ind)  # noqa: N806
        G = coupling.matrix(q)  # noqa: N806
        # both are ∂q̇/∂q̇_ind; entries are moment-arm-like slopes of order 1 (m/rad, rad/rad)
        np.testing.assert_allclose(G, Z * scale, rtol=1e-9, atol=1e-9)
        checked += int(np.count_nonzero(Z[dep]))
    assert checked > 0  # the models do couple coordinates
