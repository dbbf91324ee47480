"""Tests of daejnea.sim.plant: the elastic-joint (closed-chain) simulator.

References: Pinocchio's ABA with armature (rigid mode), Pinocchio's constrained
dynamics with a free-floating object (closed chain, rigid and elastic), energy
conservation, statics, finite differences in time. Numbers in the comments are
the values measured when the tests were written (2 s runs unless said).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from oracles import closure_error, random_urdf

from daejnea.core.errors import FrameNotFound, ModelError, ParameterError, UnsupportedJoint
from daejnea.robots import load_robot
from daejnea.sim.plant import Dissipation, ElasticPlant
from daejnea.sim.twins.pinocchio_reference import PinocchioConstraintReference
from daejnea.system import ClosedChainSystem, Grasp

G = [0.0, 0.0, -9.8]


@pytest.fixture(scope="module")
def arm():
    return load_robot("paper", visuals=False)


def _open_plant(arm, **kw):
    return ElasticPlant.from_elastic(arm.model, arm.elastic, **kw)


def _energies(plant, r):
    return np.array([plant.energy(*x) for x in zip(r.q, r.dq, r.theta, r.dtheta, strict=True)])


# ----------------------------------------------------------------------------- rigid mode


def test_rigid_open_chain_equals_aba_with_armature():
    """Rigid mode: (M + B) q'' + n = tau, i.e. pin.aba on the model with armature B."""
    model = pin.buildModelFromXML(random_urdf(3, 6))  # revolute and prismatic joints
    rng = np.random.default_rng(3)
    B = rng.uniform(0.1, 2.0, model.nv)
    plant = ElasticPlant(model, None, B, rigid=True, gravity=G)
    ref = model.copy()
    ref.armature = B
    ref.gravity = pin.Motion(np.r_[G, 0, 0, 0])
    data = ref.createData()
    for _ in range(5):
        q, dq, tau = pin.randomConfiguration(ref), rng.normal(size=model.nv), rng.normal(size=model.nv)
        ddq, ddth = plant.accelerations(q, dq, None, None, tau)
        expected = pin.aba(ref, data, q, dq, tau)
        np.testing.assert_allclose(ddq, expected, rtol=0, atol=1e-10 * (1 + np.abs(expected).max()))
        np.testing.assert_array_equal(ddth, ddq)
    # and the simulation is the integral of that: RK4 of aba at a fine step
    q0 = pin.neutral(ref) + 0.3
    r = plant.simulate(q0, duration=0.2, substeps=4, tau_of_t=lambda t: np.sin(5 * t) * np.ones(model.nv))
    q, v, h = q0.copy(), np.zeros(model.nv), 1e-4
    for k in range(2000):
        t = k * h

        def f(t, q, v):
            return v, pin.aba(ref, data, q, v, np.sin(5 * t) * np.ones(model.nv))

        k1 = f(t, q, v)
        k2 = f(t + h / 2, q + h / 2 * k1[0], v + h / 2 * k1[1])
        k3 = f(t + h / 2, q + h / 2 * k2[0], v + h / 2 * k2[1])
        k4 = f(t + h, q + h * k3[0], v + h * k3[1])
        q = q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        v = v + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    assert np.abs(q - q0).max() > 0.05  # it moved
    np.testing.assert_allclose(r.q[-1], q, atol=1e-9)  # measured 3e-15
    np.testing.assert_array_equal(r.theta, r.q)


def test_rigid_closed_chain_equals_pinocchio_constraint_dynamics(arm):
    """Rigid closed chain: KKT accelerations and hand wrenches vs pinocchio.constraintDynamics
    on a model where the object floats freely and both hands hold it (armature = B)."""
    plant = ElasticPlant(arm.closed_chain(gravity=G), rigid=True)
    ref = PinocchioConstraintReference(plant)
    rng = np.random.default_rng(7)
    q = arm.q0
    for _ in range(3):
        dq = plant.project_velocity(q, rng.normal(size=arm.nv))
        tau = rng.normal(scale=5.0, size=arm.nv)
        ddq, Fb = plant.link_acceleration(q, dq, tau)
        qf, vf = ref.full_state(q, dq)
        a_ref = ref.accelerations(qf, vf, tau)
        np.testing.assert_allclose(ddq, a_ref[:arm.nv], atol=1e-9)  # measured 3e-13
        F = plant.object_wrenches(q, dq, ddq, Fb)
        np.testing.assert_allclose(F, ref.wrenches(qf, vf, tau), atol=1e-8)  # measured 1e-12


# ----------------------------------------------------------------------------- closed chain


def test_elastic_closed_chain_accelerations_and_wrenches_equal_reference(arm):
    plant = ElasticPlant(arm.closed_chain(gravity=G))
    ref = PinocchioConstraintReference(plant)
    rng = np.random.default_rng(0)
    q = arm.q0
    dq = plant.project_velocity(q, rng.normal(size=arm.nv))
    theta = q + 0.01 * rng.normal(size=arm.nv)
    dtheta = rng.normal(size=arm.nv)
    tau = rng.normal(scale=10.0, size=arm.nv)
    ddq, ddth = plant.accelerations(q, dq, theta, dtheta, tau)
    qf, vf = ref.full_state(q, dq)
    tau_e = arm.elastic.stiffness_vector(arm.nv) * (theta - q)
    np.testing.assert_allclose(ddq, ref.accelerations(qf, vf, tau_e)[:arm.nv], atol=1e-9)
    np.testing.assert_allclose(ddth, (tau - tau_e) / arm.elastic.motor_inertia_vector(arm.nv), atol=1e-12)
    _, Fb = plant.link_acceleration(q, dq, tau_e)
    F = plant.object_wrenches(q, dq, ddq, Fb)
    assert np.abs(F).max() > 10
    np.testing.assert_allclose(F, ref.wrenches(qf, vf, tau_e), atol=1e-8)  # measured 1e-12
    # the compiled per-sample diagnostics (what simulate logs) give the same q'', wrenches and object pose
    s = plant.sample(np.concatenate([q, dq, theta, dtheta]), tau, False)
    np.testing.assert_allclose(s["ddq"], ddq, rtol=0, atol=1e-10 * np.abs(ddq).max())
    np.testing.assert_allclose(s["F"], F, rtol=0, atol=1e-10 * np.abs(F).max())
    np.testing.assert_allclose(s["pose"], plant.object_pose(q), rtol=0, atol=1e-14)
    pin.forwardKinematics(plant.model, plant.data, q, dq)
    V = pin.getFrameVelocity(plant.model, plant.data, plant.model.getFrameId("object"), pin.LOCAL_WORLD_ALIGNED).vector
    np.testing.assert_allclose(s["V"], V, rtol=0, atol=1e-12 * np.abs(V).max())
    np.testing.assert_allclose(s["e"], closure_error(plant.system, q), atol=1e-14)  # the Python oracle
    e, de = plant.closure_error(q, dq)
    np.testing.assert_allclose(s["e"], e, atol=1e-14)
    np.testing.assert_allclose(s["de"], de, atol=1e-12)


def test_static_torque_holds_the_object(arm):
    """At the static torque the closed chain stays at rest and the hands carry the object's weight."""
    plant = ElasticPlant(arm.closed_chain(gravity=G))
    tau, theta = plant.static_torque(arm.q0)
    zero = np.zeros(arm.nv)
    ddq, ddth = plant.accelerations(arm.q0, zero, theta, zero, tau)
    assert np.abs(ddq).max() < 1e-10 and np.abs(ddth).max() < 1e-10
    ddq, Fb = plant.link_acceleration(arm.q0, zero, plant.K * (theta - arm.q0))
    F = plant.object_wrenches(arm.q0, zero, ddq, Fb)
    # statics of the object (eq. 48 at rest): forces sum to -m g ...
    np.testing.assert_allclose(F[:3] + F[6:9], [0, 0, arm.payload.mass * 9.8], atol=1e-9)
    # ... and moments about the object origin to zero
    oMa, oMb = arm.ee_placements(arm.q0)
    po = plant.object_pose(arm.q0)[:3, 3]
    moment = F[3:6] + F[9:12] + np.cross(oMa.translation - po, F[:3]) + np.cross(oMb.translation - po, F[6:9])
    np.testing.assert_allclose(moment, 0, atol=1e-9)
    r = plant.simulate(arm.q0, theta0=theta, duration=0.5, controller=lambda *a: tau)
    assert np.abs(r.q - arm.q0).max() < 1e-9


def test_default_grasp_places_object_between_the_hands(arm):
    grasp = Grasp.from_configuration(arm)
    a_M_obj, b_M_obj = pin.SE3(grasp.a_M_obj), pin.SE3(grasp.b_M_obj)
    oMa, oMb = arm.ee_placements(arm.q0)
    oMo_a, oMo_b = oMa * a_M_obj, oMb * b_M_obj
    assert oMo_a.isApprox(oMo_b, 1e-12)
    np.testing.assert_allclose(oMo_a.translation, 0.5 * (oMa.translation + oMb.translation), atol=1e-14)
    np.testing.assert_allclose(oMo_a.rotation, np.eye(3), atol=1e-14)


def test_closure_residual_stays_tiny(arm):
    """Gravity, a moving torque profile, 1 s: the loop closes to round-off level."""
    plant = ElasticPlant(arm.closed_chain(gravity=G))
    tau_s, theta0 = plant.static_torque(arm.q0)
    r = plant.simulate(arm.q0, theta0=theta0, duration=1.0,
                       controller=lambda t, *a: tau_s + 3.0 * np.sin(2 * np.pi * t))
    assert np.abs(r.q - arm.q0).max() > 0.1  # the chain moved
    pos, vel = r.max_closure_error
    assert pos < 1e-10 and vel < 1e-8  # measured 1e-13 m, 1e-11 m/s
    # the recorded closure error is the one of the recorded pose: hand b where the grasp puts it
    k = len(r.t) // 2
    oMo = pin.SE3(r.object_pose[k])
    oMb = pin.SE3(arm.ee_placements(r.q[k])[1])
    assert (oMo * pin.SE3(plant.system.grasp.b_M_obj).inverse()).isApprox(oMb, 1e-9)


def test_closed_chain_energy_is_conserved(arm):
    """No gravity, no input, links moving (velocity consistent with the closure), springs loaded."""
    plant = ElasticPlant(arm.closed_chain(gravity=[0, 0, 0]))
    rng = np.random.default_rng(1)
    q0 = arm.q0
    dq0 = plant.project_velocity(q0, rng.normal(size=arm.nv))
    theta0 = q0 + 0.02 * rng.normal(size=arm.nv)
    dtheta0 = 0.5 * rng.normal(size=arm.nv)
    r = plant.simulate(q0, dq0, theta0, dtheta0, duration=2.0, tau_of_t=lambda t: np.zeros(arm.nv))
    assert r.substeps == 2
    E = _energies(plant, r)
    assert np.abs(r.q - q0).max() > 0.1
    springs = 0.5 * np.sum(plant.K * (r.theta - r.q) ** 2, axis=1)
    assert springs.min() > 0.01 * E[0]  # the springs carry energy throughout
    assert np.abs(E - E[0]).max() / E[0] < 1e-6  # measured 5.9e-8
    assert max(r.max_closure_error) < 1e-8  # measured 2.6e-11 m, 2.7e-9 m/s


def test_open_chain_energy_is_conserved(arm):
    """Two free arms, no gravity, no input, moving from a loaded state."""
    plant = _open_plant(arm, gravity=[0, 0, 0])
    rng = np.random.default_rng(1)
    q0 = arm.q0 + 0.1 * rng.normal(size=arm.nv)
    dq0 = rng.normal(size=arm.nv)
    theta0 = q0 + 0.02 * rng.normal(size=arm.nv)
    dtheta0 = 0.5 * rng.normal(size=arm.nv)
    r = plant.simulate(q0, dq0, theta0, dtheta0, duration=2.0, tau_of_t=lambda t: np.zeros(arm.nv),
                       diagnostics=False)
    E = _energies(plant, r)
    assert np.abs(E - E[0]).max() / E[0] < 1e-6  # measured 2.5e-9 (3 sub-steps)
    # with gravity the energy is conserved too (gravity is conservative)
    plant_g = _open_plant(arm, gravity=G)
    r = plant_g.simulate(q0, dq0, theta0, dtheta0, duration=0.5, tau_of_t=lambda t: np.zeros(arm.nv),
                         diagnostics=False)
    E = _energies(plant_g, r)
    assert np.abs(E - E[0]).max() / np.abs(E).max() < 1e-6


def test_energy_balance_with_input():
    """With a motor torque, dE/dt = tau . theta' (the only external power)."""
    model = pin.buildModelFromXML(random_urdf(5, 3))
    plant = ElasticPlant(model, 500.0, 0.5, gravity=G)

    def tau(t):
        return 2.0 * np.sin(3 * t) * np.ones(model.nv)

    r = plant.simulate(pin.neutral(model), duration=1.0, dt=1e-3, substeps=8, tau_of_t=tau)
    E = _energies(plant, r)
    power = np.sum(r.tau * r.dtheta, axis=1)
    work = np.concatenate([[0], np.cumsum(0.5 * (power[1:] + power[:-1]) * 1e-3)])  # trapezoid
    assert np.abs(E - E[0]).max() > 1e-2
    np.testing.assert_allclose(E - E[0], work, atol=1e-5 * np.abs(E - E[0]).max())


@pytest.mark.parametrize("friction", [False, True],
                         ids=["spring damping", "spring damping and motor friction"])
def test_energy_falls_at_the_rate_of_the_losses(friction):
    """No input, gravity on, from a moving state with loaded springs: the total energy (links, rotors,
    springs, gravity) falls at the rate of the losses, dE/dt = -sum D (theta' - q')^2 (the spring damping
    D (theta' - q') acts between link and rotor), minus theta' . (viscous theta' + coulomb tanh(theta' /
    coulomb_velocity)) with motor friction. The loss rate at the samples is integrated by Simpson's rule.

    Measured (dt = 5e-4 s, 1 s): energy drop 1.29 J (spring damping alone) and 3.12 J (with friction) of
    13.4 J; |drop - integrated losses| / drop = 3.1e-8 and 1.4e-8 (Simpson's quadrature error: 4.4e-7
    and 1.8e-7 at dt = 1e-3 s). D off by 1% moves it by 1e-2 and 3.9e-3."""
    from scipy.integrate import cumulative_simpson

    model = pin.buildModelFromXML(random_urdf(5, 3))  # revolute and prismatic joints
    nv = model.nv
    D = np.linspace(0.5, 1.5, nv)  # [N m s/rad], a different one per joint
    diss = (Dissipation(spring_damping=D, viscous=0.05, coulomb=0.2, coulomb_velocity=0.05, friction_model="tanh")
            if friction else Dissipation(spring_damping=D))
    plant = ElasticPlant(model, 500.0, 0.5, gravity=G, dissipation=diss)
    rng = np.random.default_rng(5)
    q0 = pin.neutral(model) + 0.3 * rng.standard_normal(nv)
    dq0 = rng.standard_normal(nv)
    theta0 = q0 + 0.05 * rng.standard_normal(nv)
    dtheta0 = rng.standard_normal(nv)
    dt = 5e-4
    r = plant.simulate(q0, dq0, theta0, dtheta0, duration=1.0, dt=dt, controller=lambda *a: np.zeros(nv),
                       diagnostics=False)
    E = _energies(plant, r)
    v = diss.vectors(nv)
    bv, fc = v.viscous, v.coulomb
    rate = np.sum(D * (r.dtheta - r.dq) ** 2, axis=1)  # [W]
    rate += np.sum(r.dtheta * (bv * r.dtheta + fc * np.tanh(r.dtheta / diss.coulomb_velocity)), axis=1)
    lost = np.concatenate([[0.0], cumulative_simpson(rate, dx=dt)])
    drop = E[0] - E
    assert drop[-1] > 0.05 * E[0]  # the losses matter: 1.29 J / 3.12 J of 13.4 J
    err = np.abs(drop - lost).max() / drop.max()
    assert err < 1e-6, err  # measured 3.1e-8 / 1.4e-8


# ----------------------------------------------------------------------------- diagnostics


@pytest.mark.parametrize("closed", [False, True])
def test_jerk_equals_time_derivative_of_acceleration(arm, closed):
    """d3q (exact ABA derivatives open chain, directional difference closed) vs central
    differences of the logged ddq under a smooth (continuous) torque, dt = 2e-5 s (the
    differences' own error is ~h^2 q^(5) / 6: measured 2e-5 relative at 1e-4 s, 2e-7 at 1e-5 s)."""
    plant = ElasticPlant(arm.closed_chain(gravity=G)) if closed else _open_plant(arm, gravity=G)
    tau_s, theta0 = plant.static_torque(arm.q0)
    rng = np.random.default_rng(2)
    w = rng.uniform(1, 3, arm.nv)
    dt = 2e-5
    r = plant.simulate(arm.q0, theta0=theta0, duration=0.02, dt=dt, substeps=1, jerk=True,
                       tau_of_t=lambda t: tau_s + 20 * np.sin(w * t + 0.3))
    fd = (r.ddq[2:] - r.ddq[:-2]) / (2 * dt)
    scale = np.abs(r.d3q).max()
    assert scale > 10
    np.testing.assert_allclose(r.d3q[1:-1], fd, atol=1e-5 * scale)  # measured 9e-7 / 2e-7 relative


# ----------------------------------------------------------------------------- checks


def test_bad_inputs(arm):
    model = arm.model.copy()
    model.armature[:] = 1.0
    with pytest.raises(ModelError, match="armature"):
        ElasticPlant(model, 1000.0, 3.0)
    with pytest.raises(ParameterError):
        ElasticPlant(arm.model, -1.0, 3.0)
    with pytest.raises(FrameNotFound):
        ElasticPlant(ClosedChainSystem(arm.model, ("a_ee", "nope"), Grasp(np.eye(4), np.eye(4)), arm.payload, 1000.0,
                                       3.0))
    with pytest.raises(ModelError, match="pinocchio.Model or a ClosedChainSystem"):
        ElasticPlant(arm, 1000.0, 3.0)
    ff = pin.Model()
    ff.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "free")
    with pytest.raises(UnsupportedJoint):
        ElasticPlant(ff, 1.0, 1.0)
    plant = ElasticPlant(arm.closed_chain())
    with pytest.raises(ParameterError, match="closure"):
        plant.simulate(arm.q0 + 0.01, duration=0.01, controller=lambda *a: np.zeros(arm.nv))
    with pytest.raises(ParameterError, match="exactly one"):
        plant.simulate(arm.q0, duration=0.01)
    q = plant.project_configuration(arm.q0 + 0.01)
    assert np.abs(plant.closure_error(q, np.zeros(arm.nv))[0]).max() < 1e-12
