"""Muscles on sliders, for checking a muscle model state by state against OpenSim itself.

Muscle i runs from the ground origin to the origin of body i, which slides along the
ground's x axis on its own joint, so its path length is the coordinate q_i and its
lengthening speed q̇_i.
"""

from __future__ import annotations

import numpy as np

OUTPUTS = ("fiber_length", "fiber_velocity", "tendon_force", "active_fiber_force",
           "passive_fiber_force", "pennation_angle", "tendon_length")
_GETTERS = {"fiber_length": "getFiberLength", "fiber_velocity": "getFiberVelocity",
            "tendon_force": "getTendonForce", "active_fiber_force": "getActiveFiberForce",
            "passive_fiber_force": "getPassiveFiberForce",
            "pennation_angle": "getPennationAngle", "tendon_length": "getTendonLength"}


def slider_model(opensim, muscles):
    """A model with one slider per muscle; ``muscles`` are OpenSim muscle objects."""
    model = opensim.Model()
    model.setName("sliders")
    for i, muscle in enumerate(muscles):
        body = opensim.Body(f"b{i}", 1.0, opensim.Vec3(0), opensim.Inertia(1e-3))
        model.addBody(body)
        joint = opensim.SliderJoint(f"j{i}", model.getGround(), body)
        joint.updCoordinate().setName(f"q{i}")
        joint.updCoordinate().setRangeMin(0.0)
        joint.updCoordinate().setRangeMax(5.0)
        model.addJoint(joint)
        muscle.addNewPathPoint(f"{muscle.getName()}_o", model.getGround(), opensim.Vec3(0))
        muscle.addNewPathPoint(f"{muscle.getName()}_i", body, opensim.Vec3(0))
        model.addForce(muscle)
    model.finalizeConnections()
    return model


def evaluate(opensim, model, L, dL, a, *, fiber_scale=None, tendon_force_scale=None,
             excitation=None):
    """OpenSim's outputs ``(n, m)`` after ``equilibrateMuscles`` at path lengths ``L``,
    speeds ``dL`` and activations ``a`` (each ``(n, m)``); with ``fiber_scale``
    (``tendon_force_scale``), the outputs after setting each fibre length (normalised
    tendon force state) to that multiple of its equilibrium value; with ``excitation``
    ``(n, m)`` as controls, also ``activation_derivative``."""
    state = model.initSystem()
    n, m = L.shape
    muscles = [model.getMuscles().get(j) for j in range(m)]
    muscles = [getattr(opensim, mu.getConcreteClassName()).safeDownCast(mu) for mu in muscles]
    out = {k: np.full((n, m), np.nan) for k in (*OUTPUTS, "activation_derivative")}
    for s in range(n):
        for j, muscle in enumerate(muscles):
            coordinate = model.getCoordinateSet().get(j)
            coordinate.setValue(state, float(L[s, j]), False)
            coordinate.setSpeedValue(state, float(dL[s, j]))
            muscle.setActivation(state, float(a[s, j]))
        model.equilibrateMuscles(state)
        if fiber_scale is not None:
            model.realizePosition(state)
            for muscle in muscles:
                if not muscle.get_ignore_tendon_compliance():
                    muscle.setFiberLength(state, fiber_scale * muscle.getFiberLength(state))
        if tendon_force_scale is not None:
            for muscle in muscles:
                if not muscle.get_ignore_tendon_compliance():
                    muscle.setNormalizedTendonForce(
                        state, tendon_force_scale * muscle.getNormalizedTendonForce(state))
        if excitation is not None:
            model.realizeVelocity(state)
            controls = model.updControls(state)
            for j in range(m):
                controls.set(j, float(excitation[s, j]))
            model.setControls(state, controls)
            model.realizeAcceleration(state)
            for j, muscle in enumerate(muscles):
                out["activation_derivative"][s, j] = muscle.getStateVariableDerivativeValue(
                    state, "activation")
        model.realizeDynamics(state)
        for j, muscle in enumerate(muscles):
            for key in OUTPUTS:
                out[key][s, j] = getattr(muscle, _GETTERS[key])(state)
    return out
