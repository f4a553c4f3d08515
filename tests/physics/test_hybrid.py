"""Domains, guards and resets of the shipped hybrid models."""

from pathlib import Path

import numpy as np

from gaitopt.model import load_model
from gaitopt.numeric import call

MODELS = Path(__file__).resolve().parents[2] / "configs" / "models"


def _flat_stance_configuration(model, joints: dict[str, float]) -> np.ndarray:
    """q with the given joint angles, the stance foot flat on level ground, heel at the origin."""
    q = np.zeros(model.n_q)
    for name, value in joints.items():
        q[model.coordinates.index(name)] = value
    links = model.link_names
    foot_angle = call(model.link_frames, q)[2, links.index("stance_foot")]
    q[2] -= foot_angle
    heel = call(model.point_position("stance_heel"), q)
    q[:2] -= heel
    return q


def test_static_flat_foot_contact_force_and_centre_of_pressure():
    """Standing still: the contact wrench carries the weight and the COP lies under the COM."""
    m = load_model(MODELS / "exo_flatfoot.yaml")
    d = m.hybrid["single_support"]
    c = d.contact
    q = _flat_stance_configuration(m, {"stance_hip": 0.2, "stance_knee": -0.3,
                                       "stance_ankle": 0.05, "swing_hip": -0.4,
                                       "swing_knee": -0.6, "torso_pitch": 0.1})
    dq = np.zeros(m.n_q)
    N = call(m.gravity_vector, q)
    A = call(c.A, q)
    lam_static = np.linalg.solve(A[:, :3].T, N[:3])
    tau = N - A.T @ lam_static
    assert np.abs(tau[:3]).max() < 1e-9  # no force on the unactuated base
    lam = call(c.lam, q, dq, tau)
    np.testing.assert_allclose(lam, lam_static, atol=1e-8)
    assert abs(lam[1] - m.spec.total_mass * m.gravity) < 1e-8  # normal force = weight
    assert abs(lam[0]) < 1e-8                                  # no friction needed
    com = call(m.com_position, q)
    np.testing.assert_allclose(float(c.cop_offset(lam)), com[0], atol=1e-9)
    assert np.abs(call(c.ddq, q, dq, tau)).max() < 1e-9        # it really is an equilibrium


def test_exo8_step_sequence_and_guards():
    m = load_model(MODELS / "exo8.yaml")
    names = [d.name for d in m.hybrid]
    assert names == ["heel_contact", "flat_foot", "toe_contact"]
    heel, flat, toe = m.hybrid
    assert heel.reset.has_impact and not flat.reset.has_impact and toe.reset.has_impact
    assert toe.reset.relabel and flat.reset.reframe == "stance_toe"
    assert [d.next_index for d in m.hybrid] == [1, 2, 0]
    # foot flat on the slope: the heel-contact guard (toe height) is zero
    q = np.zeros(m.n_q)
    q[2] = m.slope
    assert abs(float(call(heel.guard.function, q, np.zeros(8), np.zeros(8)))) < 1e-12
    q[2] = m.slope + 0.1  # toe up: positive
    assert float(call(heel.guard.function, q, np.zeros(8), np.zeros(8))) > 0
    # the heel-to-toe pivot: q(1:2)+ = q(1:2)- - R with R = l_f (cos gamma, sin gamma)
    q[2] = m.slope
    qp, _ = call(flat.reset.function, q, np.zeros(8))
    l_f = 0.2
    np.testing.assert_allclose(qp[:2], -l_f * np.array([np.cos(m.slope), np.sin(m.slope)]),
                               atol=1e-12)


def test_cop_guard_on_a_slope_in_static_equilibrium():
    """Standing still on the slope, the ground force is vertical through the COM, so the COP is
    at x_com / cos(gamma) along the sole and the flat-foot guard equals l_f minus that."""
    m = load_model(MODELS / "exo8.yaml")
    flat = m.hybrid["flat_foot"]
    c = flat.contact
    q = np.zeros(m.n_q)
    q[2] = m.slope
    q[3:] = [-0.05, 0.1, -0.4, 0.3, -0.2]
    dq = np.zeros(m.n_q)
    N = call(m.gravity_vector, q)
    tau = N.copy()
    tau[:3] = 0.0  # joints hold the posture; the base rows are carried by the contact
    assert np.abs(call(c.ddq, q, dq, tau)).max() < 1e-9
    com = call(m.com_position, q)
    g = float(call(flat.guard.function, q, dq, tau))
    assert abs(g - (0.2 - com[0] / np.cos(m.slope))) < 1e-9
    # leaning the posture forward moves the COP towards the toe
    q2 = q.copy()
    q2[3] -= 0.1
    tau2 = call(m.gravity_vector, q2)
    tau2[:3] = 0.0
    assert float(call(flat.guard.function, q2, dq, tau2)) < g


def test_rabbit_reset_lands_on_the_next_domain():
    """After the rabbit reset, the new stance foot is at the origin and at rest."""
    m = load_model(MODELS / "rabbit.yaml")
    d = m.hybrid[0]
    # symmetric double-support configuration: both feet on the ground
    q = np.array([0.0, 0.0, 0.05, 0.25, -0.2, -0.25, 0.2])
    foot = call(m.point_position("stance_foot"), q)
    q[:2] -= foot
    swing = call(m.point_position("swing_foot"), q)
    assert abs(swing[1]) < 0.05
    q[1] -= 0.0
    dq = np.array([0.5, -0.1, 0.2, -0.3, 0.1, 0.8, -0.5])
    A = call(d.contact.A, q)
    dq -= np.linalg.pinv(A) @ (A @ dq)
    qp, dqp = call(d.reset.function, q, dq)
    np.testing.assert_allclose(call(m.point_position("stance_foot"), qp), 0.0, atol=1e-12)
    np.testing.assert_allclose(call(m.point_velocity("stance_foot"), qp, dqp), 0.0, atol=1e-10)
